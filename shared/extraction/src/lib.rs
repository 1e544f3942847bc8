//! The image chain's extraction half, as `smsnav-features` runs it: an image frame → the
//! feature frame (the camera's contract, with the extractor's covariances), and the
//! recording's preview of the frame. It links the camera model (frame numbering, border
//! margins, the scenario's feature faults: `smsnav-sensors`) and the extractor
//! (`smsnav-vision`), nothing of the truth's simulation: neither the plant nor the renderer
//! (`tests/dependencies.rs`).

use nalgebra::Vector2;
use smsnav_msgs::{
    FLAG_END_OF_RUN, Feature, FeatureFrameHeader, Header, ImageFrameHeader, MAX_PREVIEW_BYTES,
    PreviewHeader, Source, ValidationError, validate::validate_image_frame,
};
use smsnav_sensors::{CameraRig, Rejection};
use smsnav_vision::{Extraction, Extractor, VisionError};
use std::time::Instant;

/// Why an image frame gave no feature frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// Refused whole: its header is invalid (corrupted), or its images are not the scenario's
    /// cameras' size.
    #[error("image frame: {0}")]
    Refused(#[from] ValidationError),
    /// The marker extractor failed on an image.
    #[error(transparent)]
    Vision(#[from] VisionError),
}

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
    /// Counts one frame of camera `c` that took `s`.
    pub fn add(&mut self, c: usize, s: f64) {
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
            let k = rig.intrinsics(c).0;
            let [w, h] = k.size_px;
            let ex = Extractor::new(layout.clone(), w, h).map_err(|e| e.to_string())?;
            // the pose pass predicts through a pinhole: not behind a distorting lens
            Ok::<_, String>(
                if scenario.file.sensors.images.identify_by_pose && k.is_pinhole() {
                    ex.with_pinhole(smsnav_vision::Pinhole {
                        fx: k.fx,
                        fy: k.fy,
                        cx: k.cx,
                        cy: k.cy,
                    })
                } else {
                    ex
                },
            )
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
    /// are not the scenario's cameras' size, is refused whole ([`FrameError::Refused`]).
    pub fn on_frame(
        &mut self,
        header: &ImageFrameHeader,
        pixels: &[u8],
    ) -> Result<FeatureFrameHeader, FrameError> {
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
