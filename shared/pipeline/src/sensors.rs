//! The camera and encoder processes' work on one truth sample.

use crate::images::{FeatureStep, FrameError, RenderStep};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use smsnav_config::SensorPipeline;
use smsnav_evaluation::images::ImageAudit;
use smsnav_geometry::quat_from_xyzw;
use smsnav_msgs::{
    FLAG_END_OF_RUN, Feature, FeatureFrameHeader, Header, ImageFrameHeader, JointReadings,
    MAX_JOINTS, Source, TruthState,
};
use smsnav_sensors::{CameraRig, EncoderError, Encoders, RigError, Truth};

/// Why a truth sample could not be turned into measurements.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A quaternion of the sample is not a unit quaternion.
    #[error("truth quaternion {field}: {message}")]
    Quaternion {
        /// Which one.
        field: &'static str,
        /// Why.
        message: String,
    },
    /// The camera rig refused the sample.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The marker extractor failed on an image.
    #[error(transparent)]
    Vision(#[from] smsnav_vision::VisionError),
    /// The encoders refused the sample.
    #[error(transparent)]
    Encoders(#[from] EncoderError),
}

fn pose(field: &'static str, r: &[f64; 3], q: &[f64; 4]) -> Result<Isometry3<f64>, StepError> {
    let q = quat_from_xyzw(*q).map_err(|e| StepError::Quaternion {
        field,
        message: e.to_string(),
    })?;
    Ok(Isometry3::from_parts(
        Translation3::from(Vector3::from(*r)),
        q,
    ))
}

/// What the cameras need of one truth sample, as poses (owned, for [`Truth`] to borrow).
#[derive(Debug, Clone)]
pub(crate) struct Poses {
    cameras: [Isometry3<f64>; 2],
    base: Isometry3<f64>,
    target: UnitQuaternion<f64>,
    sun: Vector3<f64>,
    q_link: [f64; MAX_JOINTS],
    n_joints: usize,
    in_shadow: bool,
    /// Each camera's angular rate in its own axes (the base camera turns with the base, the
    /// EE camera with the EE), rad/s.
    pub(crate) omega_cam: [Vector3<f64>; 2],
}

impl Poses {
    /// The poses of sample `t` (its quaternions checked).
    pub(crate) fn of(t: &TruthState) -> Result<Poses, StepError> {
        let cameras = [
            pose("camera 0", &t.r_cam_lvlh_m[0], &t.q_lvlh_from_cam_xyzw[0])?,
            pose("camera 1", &t.r_cam_lvlh_m[1], &t.q_lvlh_from_cam_xyzw[1])?,
        ];
        let base = pose("base", &t.base.r_lvlh_m, &t.base.q_lvlh_from_body_xyzw)?;
        let ee = pose("ee", &t.ee.r_lvlh_m, &t.ee.q_lvlh_from_body_xyzw)?;
        let in_cam = |c: usize, body: &Isometry3<f64>, w: &[f64; 3]| {
            cameras[c].rotation.inverse() * (body.rotation * Vector3::from(*w))
        };
        Ok(Poses {
            omega_cam: [
                in_cam(0, &base, &t.base.omega_body_rad_s),
                in_cam(1, &ee, &t.ee.omega_body_rad_s),
            ],
            cameras,
            base,
            target: pose("target", &[0.0; 3], &t.q_lvlh_from_target_xyzw)?.rotation,
            sun: Vector3::from(t.sun_dir_lvlh),
            q_link: t.q_link_rad,
            n_joints: (t.n_joints as usize).min(MAX_JOINTS),
            in_shadow: t.in_shadow == 1,
        })
    }

    /// The rig's view of them.
    pub(crate) fn truth(&self) -> Truth<'_> {
        Truth {
            cameras: &self.cameras,
            base: &self.base,
            q_link: &self.q_link[..self.n_joints],
            target: &self.target,
            sun_dir: &self.sun,
            in_shadow: self.in_shadow,
        }
    }
}

/// The image chain run in one process: both halves, the frame's buffer, the audit.
struct Chain {
    render: RenderStep,
    features: FeatureStep,
    header: ImageFrameHeader,
    pixels: Vec<u8>,
    audit: ImageAudit,
}

/// The camera process's step: one feature frame per frame time of either camera (and one,
/// possibly empty, with the end of the run), numbered by the frame times before it (a
/// function of simulation time, so a restarted process numbers as its predecessor did).
/// With `pipeline = "images"` it runs the image chain's two halves in one process, as
/// `smsnav-render` and `smsnav-features` run them in two, to the same feature frames.
pub struct CameraStep {
    rig: CameraRig,
    images: Option<Box<Chain>>,
    frames: u64,
    features: Vec<Feature>,
}

impl CameraStep {
    /// The scenario's cameras (the arm's links capsules of `chaser.link_radius_m` for
    /// occlusion).
    pub fn new(scenario: &smsnav_config::Scenario) -> Result<CameraStep, String> {
        let images = match scenario.file.sensors.pipeline {
            SensorPipeline::Projected => None,
            SensorPipeline::Images => Some(Box::new(Chain {
                render: RenderStep::new(scenario)?,
                features: FeatureStep::new(scenario)?,
                header: ImageFrameHeader::default(),
                pixels: Vec::new(),
                audit: ImageAudit::default(),
            })),
        };
        Ok(CameraStep {
            rig: CameraRig::new(scenario).map_err(|e| e.to_string())?,
            images,
            frames: 0,
            features: Vec::with_capacity(64),
        })
    }

    /// Camera `c`'s last rendered image (`pipeline = "images"`; empty if it had none).
    pub fn image(&self, c: usize) -> Option<&[u8]> {
        self.images
            .as_ref()
            .map(|i| &i.pixels[i.header.image_range(c)])
    }

    /// The image chain's audit (`pipeline = "images"`).
    pub fn image_audit(&self) -> Option<&ImageAudit> {
        self.images.as_ref().map(|i| &i.audit)
    }

    /// Frames produced by this step so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The frame of truth sample `t` (`last`: the run's final sample), if one is due: the header
    /// and the features, camera by camera in marker order. A camera contributes only at its own
    /// frame times, and its bit in `camera_mask` says it delivered an image. With images, a
    /// frame whose header the transport corrupted is refused (counted in the audit) and gives
    /// no feature frame, as the features process refuses it.
    pub fn on_truth(
        &mut self,
        t: &TruthState,
        last: bool,
    ) -> Result<Option<(FeatureFrameHeader, &[Feature])>, StepError> {
        if let Some(chain) = self.images.as_deref_mut() {
            let Some(header) = chain.render.due(t, last) else {
                return Ok(None);
            };
            let spent = |chain: &Chain| {
                let (r, x) = (chain.render.timing(), chain.features.timing());
                [0, 1].map(|c| r.total_s[c] + x.total_s[c])
            };
            let before = spent(chain);
            chain.pixels.resize(header.payload_len(), 0);
            chain.render.render(t, &header, &mut chain.pixels)?;
            chain.header = header;
            let published = chain.render.published(&header);
            let h = match chain.features.on_frame(&published, &chain.pixels) {
                Ok(frame) => frame,
                Err(FrameError::Refused(_)) => {
                    chain.audit.refused_frames += 1;
                    return Ok(None);
                }
                Err(FrameError::Vision(e)) => return Err(e.into()),
            };
            let after = spent(chain);
            let a = &mut chain.audit;
            let (r, x) = (chain.render.timing(), chain.features.timing());
            (a.frames, a.render_s, a.extract_s) = (r.frames, r.total_s, x.total_s);
            for c in 0..2 {
                a.max_frame_s[c] = a.max_frame_s[c].max(after[c] - before[c]);
                if chain.header.camera_mask & (1 << c) != 0 {
                    a.frame_s[c].push(after[c] - before[c]);
                }
                if let Some(ex) = chain.features.extraction(c) {
                    chain.render.audit(c, h.header.t_sim_ns, ex, a);
                }
            }
            self.frames += 1;
            return Ok(Some((h, chain.features.features())));
        }
        let t_ns = t.header.t_sim_ns;
        let frame_time = (0..2).any(|c| self.rig.is_frame_time(c, t_ns));
        if !frame_time && !last {
            return Ok(None);
        }
        self.features.clear();
        let mut mask = 0u32;
        if frame_time {
            let poses = Poses::of(t)?;
            let frames = self.rig.frames(t_ns, &poses.truth())?;
            for (c, frame) in frames.iter().enumerate() {
                let Some(frame) = frame else { continue };
                if frame.delivered {
                    mask |= 1 << c;
                }
                self.features
                    .extend(frame.detections.iter().map(|d| Feature {
                        camera: c as u32,
                        marker_id: d.marker_id,
                        u_px: d.uv.x,
                        v_px: d.uv.y,
                        cov_px2: [0.0; 3],
                    }));
            }
        }
        let mut header = FeatureFrameHeader {
            header: Header::new(Source::Camera, self.rig.frames_before(t_ns), t_ns),
            n_features: self.features.len() as u32,
            camera_mask: mask,
        };
        if last {
            header.header.flags |= FLAG_END_OF_RUN;
        }
        self.frames += 1;
        Ok(Some((header, &self.features)))
    }
}

/// The encoder process's step: one reading per encoder period (and one with the end of the
/// run), numbered `⌈t / period⌉` (a function of simulation time, so a restarted process
/// numbers as its predecessor did).
pub struct EncoderStep {
    encoders: Encoders,
    period_ns: u64,
    readings: u64,
}

impl EncoderStep {
    /// The scenario's encoders.
    pub fn new(scenario: &smsnav_config::Scenario) -> EncoderStep {
        EncoderStep {
            encoders: Encoders::new(scenario),
            period_ns: scenario.encoder_period_ns,
            readings: 0,
        }
    }

    /// Readings produced by this step so far.
    pub fn readings(&self) -> u64 {
        self.readings
    }

    /// The reading of truth sample `t`, if one is due.
    pub fn on_truth(
        &mut self,
        t: &TruthState,
        last: bool,
    ) -> Result<Option<JointReadings>, StepError> {
        let t_ns = t.header.t_sim_ns;
        if !t_ns.is_multiple_of(self.period_ns) && !last {
            return Ok(None);
        }
        let n = (t.n_joints as usize).min(MAX_JOINTS);
        let r = self
            .encoders
            .read(t_ns / self.period_ns, t_ns, &t.q_motor_rad[..n])?;
        let mut j = JointReadings {
            header: Header::new(Source::Encoders, t_ns.div_ceil(self.period_ns), t_ns),
            n_joints: n as u32,
            valid_mask: ((1u64 << n) - 1) as u32,
            counts: [0; MAX_JOINTS],
            q_link_rad: [0.0; MAX_JOINTS],
            qd_link_rad_s: [0.0; MAX_JOINTS],
        };
        if last {
            j.header.flags |= FLAG_END_OF_RUN;
        }
        j.counts[..n].copy_from_slice(&r.counts);
        j.q_link_rad[..n].copy_from_slice(&r.q_link_rad);
        j.qd_link_rad_s[..n].copy_from_slice(&r.qd_link_rad_s);
        self.readings += 1;
        Ok(Some(j))
    }
}
