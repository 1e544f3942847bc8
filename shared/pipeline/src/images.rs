//! The image chain (`[sensors] pipeline = "images"`) in the two halves its processes run:
//! [`RenderStep`] (truth side: a truth sample → the frame's images, written into the caller's
//! buffer — a loaned shared-memory sample in `smsnav-render`) and [`FeatureStep`] (an image
//! frame → the feature frame, `smsnav-features`: extraction, then the scenario's feature-level
//! faults on what was extracted); and the audit of an extraction against the camera model's
//! exact projections, where the truth is at hand (in-process).

use crate::sensors::{Poses, StepError};
use nalgebra::{Point3, Vector2};
use smsnav_config::ImageFault;
use smsnav_evaluation::images::{AuditedFeature, ImageAudit};
use smsnav_msgs::{
    FLAG_END_OF_RUN, Feature, FeatureFrameHeader, Header, ImageFrameHeader, MAX_PREVIEW_BYTES,
    PreviewHeader, Source, TruthState, ValidationError, validate::validate_image_frame,
};
use smsnav_render::Renderer;
use smsnav_sensors::{CameraRig, Rejection};
use smsnav_vision::{Extraction, Extractor};
use std::time::Instant;

/// Wall time of one half of the chain per camera (diagnostics: never part of an output).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timing {
    /// Frames timed.
    pub frames: [u64; 2],
    /// Their total, s.
    pub total_s: [f64; 2],
    /// The longest, s.
    pub max_s: [f64; 2],
}

impl Timing {
    fn add(&mut self, c: usize, s: f64) {
        self.frames[c] += 1;
        self.total_s[c] += s;
        self.max_s[c] = self.max_s[c].max(s);
    }

    /// Camera `c`'s mean and longest frame, ms.
    pub fn ms(&self, c: usize) -> (f64, f64) {
        (
            1e3 * self.total_s[c] / self.frames[c].max(1) as f64,
            1e3 * self.max_s[c],
        )
    }
}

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

/// The extraction half: the scenario's cameras (frame numbering, border margins, feature
/// faults) and one extractor a camera. It links no simulation of the scene.
pub struct FeatureStep {
    rig: CameraRig,
    extractors: [Extractor; 2],
    extractions: [Option<Extraction>; 2],
    features: Vec<Feature>,
    timing: Timing,
}

impl FeatureStep {
    /// The extractor of `scenario`'s cameras and fiducials.
    pub fn new(scenario: &smsnav_config::Scenario) -> Result<FeatureStep, String> {
        let rig = CameraRig::new(scenario).map_err(|e| e.to_string())?;
        let layout =
            smsnav_vision::Layout::new(&scenario.file.target, &scenario.file.sensors.images);
        let make = |c: usize| {
            let [w, h] = rig.intrinsics(c).0.size_px;
            Extractor::new(layout.clone(), w, h).map_err(|e| e.to_string())
        };
        let extractors = [make(0)?, make(1)?];
        Ok(FeatureStep {
            rig,
            extractors,
            extractions: [None, None],
            features: Vec::with_capacity(64),
            timing: Timing::default(),
        })
    }

    /// Extraction time per camera so far.
    pub fn timing(&self) -> &Timing {
        &self.timing
    }

    /// Camera `c`'s extraction of the last frame (`None` if it had no image).
    pub fn extraction(&self, c: usize) -> Option<&Extraction> {
        self.extractions[c].as_ref()
    }

    /// The feature frame of image frame `header` with `pixels` (its features in
    /// [`FeatureStep::features`]): each camera of `camera_mask`
    /// with an image extracted (in place, no copy), the features inside the border margin, the
    /// scenario's feature faults on them (the same draws as the projected camera's); numbered,
    /// timed and flagged as the image frame. A frame that fails validation, or whose images
    /// are not the scenario's cameras' size, is refused whole ([`StepError::ImageFrame`]).
    pub fn on_frame(
        &mut self,
        header: &ImageFrameHeader,
        pixels: &[u8],
    ) -> Result<FeatureFrameHeader, StepError> {
        validate_image_frame(header, pixels)?;
        for c in 0..2 {
            let [w, h] = self.rig.intrinsics(c).0.size_px;
            if header.delivered_mask & (1 << c) != 0
                && [header.width[c], header.height[c]] != [w, h]
            {
                return Err(ValidationError::LengthMismatch {
                    field: "image width × height (the scenario's camera)",
                    declared: header.width[c] as usize * header.height[c] as usize,
                    actual: w as usize * h as usize,
                }
                .into());
            }
        }
        let t_ns = header.header.t_sim_ns;
        self.features.clear();
        self.extractions = [None, None];
        let mut mask = 0u32;
        for c in 0..2 {
            if header.camera_mask & (1 << c) == 0 {
                continue;
            }
            let noise = self.rig.noise(c);
            let index = self.rig.frame_index(c, t_ns);
            let ids = self.rig.ids();
            let range = header.image_range(c);
            let (frame, covs) = if range.is_empty() {
                (noise.faults_on(index, t_ns, &[], ids), Vec::new())
            } else {
                let t0 = Instant::now();
                let ex = self.extractors[c].extract(&pixels[range])?;
                self.timing.add(c, t0.elapsed().as_secs_f64());
                let (intr, margin) = self.rig.intrinsics(c);
                let inside: Vec<_> = ex
                    .features
                    .iter()
                    .filter(|f| intr.inside(&f.uv, margin))
                    .collect();
                let measured: Vec<(u32, Result<Vector2<f64>, Rejection>)> =
                    inside.iter().map(|f| (f.marker_id, Ok(f.uv))).collect();
                let frame = noise.faults_on(index, t_ns, &measured, ids);
                // the detections keep the extracted order (every entry is measured)
                let covs: Vec<[f64; 3]> = inside
                    .iter()
                    .map(|f| [f.cov_px2[(0, 0)], f.cov_px2[(0, 1)], f.cov_px2[(1, 1)]])
                    .collect();
                self.extractions[c] = Some(ex);
                (frame, covs)
            };
            if frame.delivered {
                mask |= 1 << c;
            }
            self.features
                .extend(frame.detections.iter().enumerate().map(|(k, d)| Feature {
                    camera: c as u32,
                    marker_id: d.marker_id,
                    u_px: d.uv.x,
                    v_px: d.uv.y,
                    cov_px2: covs.get(k).copied().unwrap_or([0.0; 3]),
                }));
        }
        let mut h = Header::new(Source::Features, header.header.seq, t_ns);
        h.flags = header.header.flags & FLAG_END_OF_RUN;
        Ok(FeatureFrameHeader {
            header: h,
            n_features: self.features.len() as u32,
            camera_mask: mask,
        })
    }

    /// The features of the last frame, camera by camera in marker order.
    pub fn features(&self) -> &[Feature] {
        &self.features
    }
}

/// JPEG quality of the recording's previews, before any lowering to fit.
pub const PREVIEW_QUALITY: u8 = 75;
/// Camera pixels per preview pixel along each axis: 2 × 2 binning makes a quarter of the
/// pixels to encode (the JPEG cost of full-resolution previews, 38 ms a two-camera frame,
/// was the image chain's bottleneck) and still shows the tags' cells at the default ranges.
pub const PREVIEW_BINNING: u32 = 2;

/// The recording's preview of image frame `header` with `pixels`: each delivered image binned
/// [`PREVIEW_BINNING`] × [`PREVIEW_BINNING`] (the mean, rounded) and encoded as a JPEG file,
/// appended to `out` — at [`PREVIEW_QUALITY`], lowered in steps of 15 while it exceeds its half
/// of [`MAX_PREVIEW_BYTES`]. The recording scales it back onto the camera's pixels, so the
/// detections lie on it.
pub fn preview(
    header: &ImageFrameHeader,
    pixels: &[u8],
    out: &mut Vec<u8>,
) -> Result<PreviewHeader, String> {
    let mut p = PreviewHeader {
        header: header.header,
        ..Default::default()
    };
    p.header.source = Source::Features as u32;
    out.clear();
    let b = PREVIEW_BINNING as usize;
    let mut binned = Vec::new();
    for c in 0..2 {
        let range = header.image_range(c);
        if range.is_empty() {
            continue;
        }
        let (w, h) = (header.width[c] as usize, header.height[c] as usize);
        let (pw, ph) = (w / b, h / b);
        let image = &pixels[range];
        binned.clear();
        binned.resize(pw * ph, 0);
        let mut sums = vec![0u32; pw];
        for (y, row) in binned.chunks_exact_mut(pw).enumerate() {
            sums.fill(0);
            for line in image[y * b * w..(y + 1) * b * w].chunks_exact(w) {
                for (s, px) in sums.iter_mut().zip(line.chunks_exact(b)) {
                    *s += px.iter().map(|&v| v as u32).sum::<u32>();
                }
            }
            let n = (b * b) as u32;
            for (o, s) in row.iter_mut().zip(&sums) {
                *o = ((s + n / 2) / n) as u8;
            }
        }
        let (w16, h16) = (
            u16::try_from(pw).map_err(|_| format!("camera {c}: {pw} px wide for a JPEG"))?,
            u16::try_from(ph).map_err(|_| format!("camera {c}: {ph} px high for a JPEG"))?,
        );
        let start = out.len();
        let mut quality = PREVIEW_QUALITY;
        loop {
            out.truncate(start);
            jpeg_encoder::Encoder::new(&mut *out, quality)
                .encode(&binned, w16, h16, jpeg_encoder::ColorType::Luma)
                .map_err(|e| format!("JPEG of camera {c}: {e}"))?;
            if out.len() - start <= MAX_PREVIEW_BYTES / 2 || quality <= 15 {
                break;
            }
            quality -= 15;
        }
        if out.len() - start > MAX_PREVIEW_BYTES / 2 {
            out.truncate(start);
            continue;
        }
        (p.width[c], p.height[c]) = (pw as u32, ph as u32);
        p.jpeg_len[c] = (out.len() - start) as u32;
        p.quality[c] = quality as u32;
        p.binning[c] = PREVIEW_BINNING;
    }
    Ok(p)
}
