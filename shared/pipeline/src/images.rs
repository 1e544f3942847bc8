//! The image chain (`[sensors] pipeline = "images"`) in the two halves its processes run:
//! [`RenderStep`] (truth side: a truth sample → the frame's images, written into the caller's
//! buffer — a loaned shared-memory sample in `smsnav-render`) and [`FeatureStep`] (an image
//! frame → the feature frame, `smsnav-features`; it lives in `smsnav-extraction`, which links
//! no simulation, and is re-exported here); and the audit of an extraction against the camera
//! model's exact projections, where the truth is at hand (in-process).

use crate::sensors::{Poses, StepError};
use nalgebra::{Matrix2, Point3, Vector2, Vector3};
use smsnav_config::ImageFault;
use smsnav_evaluation::images::{AuditedFeature, ImageAudit};
pub use smsnav_extraction::{
    FeatureStep, FrameError, PREVIEW_BINNING, PREVIEW_QUALITY, Timing, preview,
};
use smsnav_msgs::{FLAG_END_OF_RUN, Header, ImageFrameHeader, Source, TruthState};
use smsnav_render::Renderer;
use smsnav_sensors::CameraRig;
use smsnav_vision::Extraction;
use std::time::Instant;

/// The render half: the scenario's cameras, renderer and image faults.
pub struct RenderStep {
    rig: CameraRig,
    renderer: Renderer,
    poses: Option<Poses>,
    timing: Timing,
}

impl RenderStep {
    /// The renderer of `scenario`.
    pub fn new(scenario: &smsnav_config::Scenario) -> Result<RenderStep, String> {
        Ok(RenderStep {
            rig: CameraRig::new(scenario).map_err(|e| e.to_string())?,
            renderer: Renderer::new(scenario),
            poses: None,
            timing: Timing::default(),
        })
    }

    /// Render time per camera so far.
    pub fn timing(&self) -> &Timing {
        &self.timing
    }

    /// The header of truth sample `t`'s image frame, if one is due (`last`: the run's final
    /// sample always gives one, possibly without images): the cameras at their frame times in
    /// `camera_mask`, those outside an outage in `delivered_mask`, numbered as the feature frames
    /// (the frame times before `t`, a function of simulation time).
    pub fn due(&self, t: &TruthState, last: bool) -> Option<ImageFrameHeader> {
        let t_ns = t.header.t_sim_ns;
        let mut h = ImageFrameHeader {
            header: Header::new(Source::Render, self.rig.frames_before(t_ns), t_ns),
            ..Default::default()
        };
        for c in 0..2 {
            if !self.rig.is_frame_time(c, t_ns) {
                continue;
            }
            h.camera_mask |= 1 << c;
            if self.rig.noise(c).delivers(t_ns) {
                let [w, hh] = self.renderer.intrinsics(c).size_px;
                h.delivered_mask |= 1 << c;
                (h.width[c], h.height[c]) = (w, hh);
            }
        }
        if last {
            h.header.flags |= FLAG_END_OF_RUN;
        }
        let img = &self.renderer.image_config();
        h.exposure_s = [img.exposure_s; 2];
        h.electrons_per_dn = [img.electrons_per_dn; 2];
        (h.camera_mask != 0 || last).then_some(h)
    }

    /// Renders the images of `header` (from [`RenderStep::due`] for `t`) into `out`
    /// (`header.payload_len()` bytes, camera after camera).
    pub fn render(
        &mut self,
        t: &TruthState,
        header: &ImageFrameHeader,
        out: &mut [u8],
    ) -> Result<(), StepError> {
        let t_ns = t.header.t_sim_ns;
        let poses = Poses::of(t)?;
        let truth = poses.truth();
        self.rig.prepare(t_ns, &truth)?;
        for c in 0..2 {
            let range = header.image_range(c);
            if range.is_empty() {
                continue;
            }
            let t0 = Instant::now();
            let scene = self.rig.scene(c, &truth);
            let index = self.rig.frame_index(c, t_ns);
            self.renderer
                .render(c, index, t_ns, &scene, &poses.omega_cam[c], &mut out[range])
                .expect("the header gives the camera's size");
            self.timing.add(c, t0.elapsed().as_secs_f64());
        }
        self.poses = Some(poses);
        Ok(())
    }

    /// `header` as it is published: with the high bit of a camera's image width flipped while
    /// a `corrupt_image_header` fault acts on a camera of the frame (never the end of the
    /// run's frame, which its consumers need to finish).
    pub fn published(&self, header: &ImageFrameHeader) -> ImageFrameHeader {
        let mut h = *header;
        if h.header.flags & FLAG_END_OF_RUN != 0 {
            return h;
        }
        for c in 0..2 {
            if h.camera_mask & (1 << c) != 0
                && self
                    .renderer
                    .faults_at(c, h.header.t_sim_ns)
                    .any(|f| f == ImageFault::CorruptHeader)
            {
                h.width[c] ^= 1 << 31;
            }
        }
        h
    }

    /// Records camera `c`'s extraction `ex` of the last rendered frame (at `t_ns`) in `audit`,
    /// against the camera model's exact projections of that frame's truth.
    pub fn audit(&self, c: usize, t_ns: u64, ex: &Extraction, audit: &mut ImageAudit) {
        let Some(poses) = &self.poses else { return };
        let truth = poses.truth();
        let scene = self.rig.scene(c, &truth);
        let a = audit;
        a.unknown_tags[c] += ex.unknown_tags as u64;
        a.inconsistent[c] += ex.inconsistent_markers as u64;
        a.unrefined_tags[c] += ex.unrefined_tags as u64;
        a.saturated_tags[c] += ex.saturated_tags as u64;
        a.blurred_tags[c] += ex.blurred_tags as u64;
        let ideal = self.rig.ideal(c, &scene);
        let (intr, _) = self.rig.intrinsics(c);
        let layout = self.renderer.layout();
        a.visible[c] += ideal.iter().filter(|(_, seen)| seen.is_ok()).count() as u64;
        // range, the best-facing lit face's incidence, and the narrow side of one printed
        // cell of that face's tag in the image, px
        let cell_m = layout.tag_size_m / smsnav_vision::fiducials::CELLS as f64;
        let geometry = |marker: u32| {
            let tags: Vec<_> = layout
                .tags
                .iter()
                .filter(|t| t.marker_id == marker)
                .collect();
            let p_lvlh = scene.target * tags[0].vertex_body;
            let to_cam = scene.camera.translation.vector - p_lvlh;
            let best = tags
                .iter()
                .map(|t| {
                    let n = scene.target * t.normal_body;
                    (t, n.dot(&to_cam.normalize()), n.dot(scene.sun_dir))
                })
                .filter(|(_, view, sun)| *view > 0.0 && *sun > 0.0)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let (incidence_deg, cell_px) = match best {
                Some((t, view, _)) => (view.acos().to_degrees(), cell_px(intr, &scene, t, cell_m)),
                None => (90.0, 0.0),
            };
            (tags[0].vertex_body, to_cam.norm(), incidence_deg, cell_px)
        };
        for f in &ex.features {
            if !layout.tags.iter().any(|t| t.marker_id == f.marker_id) {
                a.wrong_identity[c] += 1;
                continue;
            }
            let (vertex, range_m, incidence_deg, cell_px) = geometry(f.marker_id);
            let Some(exact) = image_of(intr, &scene, &vertex).filter(|e| (f.uv - e).norm() <= 3.0)
            else {
                a.wrong_identity[c] += 1;
                continue;
            };
            match ideal.iter().find(|(id, _)| *id == f.marker_id) {
                Some((_, Ok(_))) => {
                    a.detected[c] += 1;
                    a.features.push(AuditedFeature {
                        t_ns,
                        camera: c,
                        marker_id: f.marker_id,
                        error_px: f.uv - exact,
                        cov_px2: [f.cov_px2[(0, 0)], f.cov_px2[(0, 1)], f.cov_px2[(1, 1)]],
                        range_m,
                        incidence_deg,
                        cell_px,
                    });
                }
                _ => a.extra[c] += 1,
            }
        }
        for (id, seen) in &ideal {
            if seen.is_ok() && !ex.features.iter().any(|f| f.marker_id == *id) {
                let (_, range_m, incidence_deg, cell_px) = geometry(*id);
                a.missed.push(AuditedFeature {
                    t_ns,
                    camera: c,
                    marker_id: *id,
                    error_px: Vector2::zeros(),
                    cov_px2: [0.0; 3],
                    range_m,
                    incidence_deg,
                    cell_px,
                });
            }
        }
    }
}

/// The narrow side of one printed cell of `tag` (edge `cell_m`) at its vertex in the image of
/// camera `intr` in `scene`, px: the smaller singular value of the cell's two edges from the
/// vertex, projected (0 if a corner is behind the camera).
pub(crate) fn cell_px(
    intr: &smsnav_sensors::Intrinsics,
    scene: &smsnav_sensors::Scene,
    tag: &smsnav_vision::Tag,
    cell_m: f64,
) -> f64 {
    let image = |body: &Vector3<f64>| image_of(intr, scene, body);
    let v = tag.vertex_body;
    image(&v)
        .zip(image(&(v + tag.x_body * cell_m)).zip(image(&(v + tag.y_body * cell_m))))
        .map_or(0.0, |(v, (x, y))| {
            Matrix2::from_columns(&[x - v, y - v])
                .singular_values()
                .min()
        })
}

/// The exact image of target-body point `body` in camera `intr` of `scene`, px.
fn image_of(
    intr: &smsnav_sensors::Intrinsics,
    scene: &smsnav_sensors::Scene,
    body: &Vector3<f64>,
) -> Option<Vector2<f64>> {
    let p = Point3::from(scene.target * body);
    intr.project(&scene.camera.inverse_transform_point(&p).coords)
}
