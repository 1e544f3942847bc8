//! The image chain of a camera step (`[sensors] pipeline = "images"`): each frame rendered,
//! its markers extracted, the scenario's feature-level faults applied to what was extracted;
//! and an audit of the extraction against the camera model's exact projections.

use nalgebra::{Point3, Vector2};
use smsnav_evaluation::images::{AuditedFeature, ImageAudit};
use smsnav_render::Renderer;
use smsnav_sensors::{CameraRig, Frame, Rejection, Scene};
use smsnav_vision::{Extraction, Extractor, VisionError};

/// Renderer, extractors and the two cameras' image buffers.
pub struct ImageChain {
    renderer: Renderer,
    extractors: [Extractor; 2],
    images: [Vec<u8>; 2],
    audit: ImageAudit,
}

impl ImageChain {
    /// The chain of `scenario`.
    pub fn new(scenario: &smsnav_config::Scenario) -> Result<ImageChain, VisionError> {
        let renderer = Renderer::new(scenario);
        let make = |c: usize| {
            let [w, h] = renderer.intrinsics(c).size_px;
            Extractor::new(renderer.layout().clone(), w, h)
        };
        let extractors = [make(0)?, make(1)?];
        let images = [0, 1].map(|c| {
            let [w, h] = renderer.intrinsics(c).size_px;
            vec![0u8; w as usize * h as usize]
        });
        Ok(ImageChain {
            renderer,
            extractors,
            images,
            audit: ImageAudit::default(),
        })
    }

    /// Camera `c`'s last rendered image (row-major 8-bit).
    pub fn image(&self, c: usize) -> &[u8] {
        &self.images[c]
    }

    /// The audit so far.
    pub fn audit(&self) -> &ImageAudit {
        &self.audit
    }

    /// Camera `c`'s frame at `t_ns` of `scene`: rendered, extracted, with the scenario's faults
    /// on the extracted features; the features' covariances in marker order of the detections.
    pub fn frame(
        &mut self,
        rig: &CameraRig,
        c: usize,
        t_ns: u64,
        scene: &Scene,
    ) -> Result<(Frame, Vec<[f64; 3]>), VisionError> {
        let noise = rig.noise(c);
        let index = rig.frame_index(c, t_ns);
        if !noise.delivers(t_ns) {
            return Ok((noise.faults_on(index, t_ns, &[], rig.ids()), Vec::new()));
        }
        let t0 = std::time::Instant::now();
        self.renderer
            .render(c, index, t_ns, scene, &mut self.images[c])
            .expect("the buffer is the camera's size");
        let t1 = std::time::Instant::now();
        let ex = self.extractors[c].extract(&self.images[c])?;
        self.audit.render_s[c] += (t1 - t0).as_secs_f64();
        self.audit.extract_s[c] += t1.elapsed().as_secs_f64();
        self.audit.max_frame_s[c] = self.audit.max_frame_s[c].max(t0.elapsed().as_secs_f64());
        self.audit.frames[c] += 1;
        let (intr, margin) = rig.intrinsics(c);
        let inside: Vec<_> = ex
            .features
            .iter()
            .filter(|f| intr.inside(&f.uv, margin))
            .collect();
        let measured: Vec<(u32, Result<Vector2<f64>, Rejection>)> =
            inside.iter().map(|f| (f.marker_id, Ok(f.uv))).collect();
        let frame = noise.faults_on(index, t_ns, &measured, rig.ids());
        // the detections keep the extracted order (every entry is measured)
        let covs = inside
            .iter()
            .map(|f| [f.cov_px2[(0, 0)], f.cov_px2[(0, 1)], f.cov_px2[(1, 1)]])
            .collect();
        self.record(rig, c, t_ns, scene, &ex);
        Ok((frame, covs))
    }

    fn record(&mut self, rig: &CameraRig, c: usize, t_ns: u64, scene: &Scene, ex: &Extraction) {
        let a = &mut self.audit;
        a.unknown_tags[c] += ex.unknown_tags as u64;
        a.inconsistent[c] += ex.inconsistent_markers as u64;
        a.unrefined_tags[c] += ex.unrefined_tags as u64;
        a.saturated_tags[c] += ex.saturated_tags as u64;
        a.blurred_tags[c] += ex.blurred_tags as u64;
        let ideal = rig.ideal(c, scene);
        let (intr, _) = rig.intrinsics(c);
        let layout = self.renderer.layout();
        a.visible[c] += ideal.iter().filter(|(_, seen)| seen.is_ok()).count() as u64;
        // range and the best-facing lit face's incidence of a marker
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
                    (n.dot(&to_cam.normalize()), n.dot(scene.sun_dir))
                })
                .filter(|(view, sun)| *view > 0.0 && *sun > 0.0)
                .map(|(view, _)| view)
                .fold(0.0, f64::max);
            (p_lvlh, to_cam.norm(), best.acos().to_degrees())
        };
        for f in &ex.features {
            if !layout.tags.iter().any(|t| t.marker_id == f.marker_id) {
                a.wrong_identity[c] += 1;
                continue;
            }
            let (p_lvlh, range_m, incidence_deg) = geometry(f.marker_id);
            let p_cam = scene.camera.inverse_transform_point(&Point3::from(p_lvlh));
            let Some(exact) = intr
                .project(&p_cam.coords)
                .filter(|e| (f.uv - e).norm() <= 3.0)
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
                    });
                }
                _ => a.extra[c] += 1,
            }
        }
        for (id, seen) in &ideal {
            if seen.is_ok() && !ex.features.iter().any(|f| f.marker_id == *id) {
                let (_, range_m, incidence_deg) = geometry(*id);
                a.missed.push(AuditedFeature {
                    t_ns,
                    camera: c,
                    marker_id: *id,
                    error_px: Vector2::zeros(),
                    cov_px2: [0.0; 3],
                    range_m,
                    incidence_deg,
                });
            }
        }
    }
}
