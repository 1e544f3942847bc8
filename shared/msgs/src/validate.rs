//! Validation of samples received from other processes. A faulty or malicious peer can put any
//! bytes in shared memory: counts beyond capacity, unknown code bytes, non-finite numbers. Nothing
//! from shared memory is used before it passes [`Validate::validate`].
//!
//! Feature frames are validated in two levels: the frame structure (counts, camera mask) by
//! [`validate_feature_frame`], and each feature by [`Feature::check`], so a consumer can drop and
//! count one bad feature (a NaN pixel, an unknown marker id) and keep the rest of the frame.

use crate::payloads::*;

/// Accepted deviation of a transported quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;

/// Why a sample was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValidationError {
    /// `header.source` is no known [`Source`] code.
    #[error("unknown source code {0}")]
    UnknownSource(u32),
    /// A flag word has bits outside the known set.
    #[error("{field}: unknown flag bits {bits:#x}")]
    UnknownFlags {
        /// Field name.
        field: &'static str,
        /// The unknown bits.
        bits: u32,
    },
    /// A code field holds no valid code.
    #[error("{field}: invalid code {code}")]
    InvalidCode {
        /// Field name.
        field: &'static str,
        /// Value found.
        code: u32,
    },
    /// A count exceeds its array's capacity.
    #[error("{field} = {count} exceeds the capacity {capacity}")]
    CountBeyondCapacity {
        /// Field name.
        field: &'static str,
        /// Value found.
        count: usize,
        /// Capacity.
        capacity: usize,
    },
    /// The declared number of slice items differs from the slice length.
    #[error("{field} = {declared} but the slice holds {actual}")]
    LengthMismatch {
        /// Field name.
        field: &'static str,
        /// Declared count.
        declared: usize,
        /// Actual slice length.
        actual: usize,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite {
        /// Field name.
        field: &'static str,
    },
    /// A quaternion whose norm is not 1.
    #[error("{field}: quaternion norm {norm} is not 1")]
    NotUnitQuaternion {
        /// Field name.
        field: &'static str,
        /// Norm found.
        norm: f64,
    },
    /// A sequence number beyond [`MAX_SEQ`] (and not the "none yet" marker `u64::MAX`).
    #[error("{field} = {value} beyond the largest sequence number {max}", max = MAX_SEQ)]
    SequenceOutOfRange {
        /// Field name.
        field: &'static str,
        /// Value found.
        value: u64,
    },
    /// A value outside its physical range (a negative variance, a non-unit direction…).
    #[error("{field} = {value} outside {allowed}")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Value found.
        value: f64,
        /// Allowed range.
        allowed: &'static str,
    },
}

/// Why one feature of an otherwise valid frame is unusable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FeatureDefect {
    /// Camera index ≥ [`N_CAMERAS`].
    #[error("unknown camera {0}")]
    UnknownCamera(u32),
    /// Marker id ≥ [`MAX_MARKER_ID`].
    #[error("marker id {0} out of range")]
    MarkerIdOutOfRange(u32),
    /// A pixel coordinate is NaN or infinite.
    #[error("non-finite pixel coordinate")]
    NonFinitePixel,
    /// The covariance is given but not positive definite (or not finite).
    #[error("feature covariance is not positive definite")]
    BadCovariance,
}

/// Implemented by every fixed-size payload.
pub trait Validate {
    /// `Ok` when the sample may be trusted.
    fn validate(&self) -> Result<(), ValidationError>;
}

fn finite(field: &'static str, xs: &[f64]) -> Result<(), ValidationError> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ValidationError::NonFinite { field })
    }
}

fn unit_quaternion(field: &'static str, q: &[f64; 4]) -> Result<(), ValidationError> {
    finite(field, q)?;
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(ValidationError::NotUnitQuaternion { field, norm });
    }
    Ok(())
}

fn unit_vector(field: &'static str, v: &[f64; 3]) -> Result<(), ValidationError> {
    finite(field, v)?;
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(ValidationError::OutOfRange {
            field,
            value: norm,
            allowed: "unit norm",
        });
    }
    Ok(())
}

fn count(field: &'static str, n: u32, capacity: usize) -> Result<usize, ValidationError> {
    let n = n as usize;
    if n > capacity {
        return Err(ValidationError::CountBeyondCapacity {
            field,
            count: n,
            capacity,
        });
    }
    Ok(n)
}

fn flags(field: &'static str, value: u32, known: u32) -> Result<(), ValidationError> {
    if value & !known != 0 {
        return Err(ValidationError::UnknownFlags {
            field,
            bits: value & !known,
        });
    }
    Ok(())
}

fn boolean(field: &'static str, value: u32) -> Result<(), ValidationError> {
    if value > 1 {
        return Err(ValidationError::InvalidCode { field, code: value });
    }
    Ok(())
}

impl Validate for Header {
    fn validate(&self) -> Result<(), ValidationError> {
        Source::try_from(self.source).map_err(ValidationError::UnknownSource)?;
        if self.seq > MAX_SEQ {
            return Err(ValidationError::SequenceOutOfRange {
                field: "header.seq",
                value: self.seq,
            });
        }
        flags("header.flags", self.flags, HEADER_FLAGS_KNOWN)
    }
}

impl Validate for BodyState {
    fn validate(&self) -> Result<(), ValidationError> {
        finite("r_lvlh_m", &self.r_lvlh_m)?;
        finite("v_lvlh_m_s", &self.v_lvlh_m_s)?;
        unit_quaternion("q_lvlh_from_body_xyzw", &self.q_lvlh_from_body_xyzw)?;
        finite("omega_body_rad_s", &self.omega_body_rad_s)
    }
}

impl Validate for TruthState {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.base.validate()?;
        self.ee.validate()?;
        for c in 0..N_CAMERAS {
            finite("r_cam_lvlh_m", &self.r_cam_lvlh_m[c])?;
            unit_quaternion("q_lvlh_from_cam_xyzw", &self.q_lvlh_from_cam_xyzw[c])?;
        }
        unit_quaternion("q_lvlh_from_target_xyzw", &self.q_lvlh_from_target_xyzw)?;
        finite("omega_target_body_rad_s", &self.omega_target_body_rad_s)?;
        unit_vector("sun_dir_lvlh", &self.sun_dir_lvlh)?;
        boolean("in_shadow", self.in_shadow)?;
        let n = count("n_joints", self.n_joints, MAX_JOINTS)?;
        finite("q_link_rad", &self.q_link_rad[..n])?;
        finite("qd_link_rad_s", &self.qd_link_rad_s[..n])?;
        finite("q_motor_rad", &self.q_motor_rad[..n])?;
        finite("qd_motor_rad_s", &self.qd_motor_rad_s[..n])
    }
}

impl Validate for Commands {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        finite("torque_base_body_nm", &self.torque_base_body_nm)?;
        finite("force_base_body_n", &self.force_base_body_n)?;
        let n = count("n_joints", self.n_joints, MAX_JOINTS)?;
        finite("tau_joint_nm", &self.tau_joint_nm[..n])?;
        finite("tau_ff_nm", &self.tau_ff_nm[..n])?;
        finite("q_ref_rad", &self.q_ref_rad[..n])?;
        finite("qd_ref_rad_s", &self.qd_ref_rad_s[..n])?;
        finite("qdd_ref_rad_s2", &self.qdd_ref_rad_s2[..n])?;
        finite("mission_time_s", &[self.mission_time_s])?;
        // the mission clock stops in a hold, it never runs (much) ahead of the real one
        if self.mission_time_s < 0.0
            || self.mission_time_s > self.header.t_sim_ns as f64 * 1e-9 + 1.0
        {
            return Err(ValidationError::OutOfRange {
                field: "mission_time_s",
                value: self.mission_time_s,
                allowed: "[0, the command's time]",
            });
        }
        count("mode", self.mode, crate::CONTROL_MODE_HOLD as usize)?;
        flags(
            "control_flags",
            self.control_flags,
            crate::CONTROL_FLAGS_KNOWN,
        )?;
        let reason = count(
            "hold_reason",
            self.hold_reason,
            crate::HOLD_REASON_MAX as usize,
        )?;
        if (reason != 0) != (self.mode == crate::CONTROL_MODE_HOLD) {
            return Err(ValidationError::OutOfRange {
                field: "hold_reason",
                value: reason as f64,
                allowed: "non-zero exactly in hold",
            });
        }
        let captured = self.control_flags & crate::CONTROL_FLAG_CAPTURED != 0;
        if captured && self.captured_t_ns > self.header.t_sim_ns
            || !captured && self.captured_t_ns != 0
        {
            return Err(ValidationError::OutOfRange {
                field: "captured_t_ns",
                value: self.captured_t_ns as f64,
                allowed: "0 before capture, at most the command's time after",
            });
        }
        Ok(())
    }
}

impl Validate for JointReadings {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        let n = count("n_joints", self.n_joints, MAX_JOINTS)?;
        let all = if n == 32 { u32::MAX } else { (1u32 << n) - 1 };
        flags("valid_mask", self.valid_mask, all)?;
        // Only readings marked valid must be finite: an invalid reading is reported, not used.
        for i in (0..n).filter(|i| self.valid_mask & (1 << i) != 0) {
            finite("q_link_rad", &self.q_link_rad[i..=i])?;
            finite("qd_link_rad_s", &self.qd_link_rad_s[i..=i])?;
        }
        Ok(())
    }
}

impl Feature {
    /// Whether this feature can be used (see [`FeatureDefect`]).
    pub fn check(&self) -> Result<(), FeatureDefect> {
        if self.camera as usize >= N_CAMERAS {
            return Err(FeatureDefect::UnknownCamera(self.camera));
        }
        if self.marker_id >= MAX_MARKER_ID {
            return Err(FeatureDefect::MarkerIdOutOfRange(self.marker_id));
        }
        if !(self.u_px.is_finite() && self.v_px.is_finite()) {
            return Err(FeatureDefect::NonFinitePixel);
        }
        let [uu, uv, vv] = self.cov_px2;
        if self.has_covariance()
            && !(uu > 0.0 && vv > 0.0 && uv * uv < uu * vv && uu.is_finite() && vv.is_finite())
        {
            return Err(FeatureDefect::BadCovariance);
        }
        Ok(())
    }
}

/// Structural validation of an image frame: its header, the camera masks, each delivered
/// image's size against [`MAX_IMAGE_BYTES`], and the slice's length against the images'.
pub fn validate_image_frame(
    header: &ImageFrameHeader,
    bytes: &[u8],
) -> Result<(), ValidationError> {
    header.header.validate()?;
    let all = (1u32 << N_CAMERAS) - 1;
    if header.camera_mask & !all != 0 || header.delivered_mask & !header.camera_mask != 0 {
        return Err(ValidationError::UnknownFlags {
            field: "image camera_mask / delivered_mask",
            bits: header.camera_mask ^ header.delivered_mask | header.camera_mask & !all,
        });
    }
    for c in 0..N_CAMERAS {
        if header.delivered_mask & (1 << c) != 0 {
            let (w, h) = (header.width[c] as usize, header.height[c] as usize);
            if w == 0 || h == 0 || w * h > MAX_IMAGE_BYTES / 2 {
                return Err(ValidationError::CountBeyondCapacity {
                    field: "image width × height",
                    count: w * h,
                    capacity: MAX_IMAGE_BYTES / 2,
                });
            }
            finite("exposure_s", &header.exposure_s[c..=c])?;
        }
    }
    if bytes.len() != header.payload_len() {
        return Err(ValidationError::LengthMismatch {
            field: "image bytes",
            declared: header.payload_len(),
            actual: bytes.len(),
        });
    }
    Ok(())
}

/// Structural validation of a preview frame: header, image sizes, the JPEG files' lengths
/// against the slice's (each starts with the JPEG start-of-image marker).
pub fn validate_preview(header: &PreviewHeader, bytes: &[u8]) -> Result<(), ValidationError> {
    header.header.validate()?;
    let declared = header.jpeg_len.iter().map(|&n| n as usize).sum::<usize>();
    if declared != bytes.len() || declared > MAX_PREVIEW_BYTES {
        return Err(ValidationError::LengthMismatch {
            field: "preview jpeg_len",
            declared,
            actual: bytes.len(),
        });
    }
    for c in 0..N_CAMERAS {
        let r = header.jpeg_range(c);
        if !r.is_empty() && !(1..=16).contains(&header.binning[c]) {
            return Err(ValidationError::InvalidCode {
                field: "preview binning",
                code: header.binning[c],
            });
        }
        if !r.is_empty() && !bytes[r].starts_with(&[0xFF, 0xD8]) {
            return Err(ValidationError::LengthMismatch {
                field: "preview JPEG start-of-image marker",
                declared: 2,
                actual: 0,
            });
        }
    }
    Ok(())
}

/// Structural validation of a feature frame: header, counts, camera mask. Individual features
/// are checked with [`Feature::check`].
pub fn validate_feature_frame(
    header: &FeatureFrameHeader,
    features: &[Feature],
) -> Result<(), ValidationError> {
    header.header.validate()?;
    let n = count("n_features", header.n_features, MAX_FEATURES)?;
    if n != features.len() {
        return Err(ValidationError::LengthMismatch {
            field: "n_features",
            declared: n,
            actual: features.len(),
        });
    }
    flags("camera_mask", header.camera_mask, (1 << N_CAMERAS) - 1)
}

impl Validate for Estimate {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.base.validate()?;
        self.ee.validate()?;
        finite("sigma3", &self.sigma3)?;
        if let Some(s) = self.sigma3.iter().find(|s| **s < 0.0) {
            return Err(ValidationError::OutOfRange {
                field: "sigma3",
                value: *s,
                allowed: "[0, inf)",
            });
        }
        finite("nis", &[self.nis])?;
        // a filter step is at most a few camera periods: a day is beyond any
        if self.t_frame_ns < self.header.t_sim_ns
            || self.t_frame_ns - self.header.t_sim_ns > 86_400_000_000_000
        {
            return Err(ValidationError::OutOfRange {
                field: "t_frame_ns",
                value: self.t_frame_ns as f64,
                allowed: "from the estimate's time to a day after it",
            });
        }
        flags("flags", self.flags, EST_FLAGS_KNOWN)
    }
}

/// Structural validation of an innovation sample.
pub fn validate_innovations(
    header: &InnovationHeader,
    items: &[Innovation],
) -> Result<(), ValidationError> {
    header.header.validate()?;
    let n = count("n_innovations", header.n_innovations, MAX_INNOVATIONS)?;
    if n != items.len() {
        return Err(ValidationError::LengthMismatch {
            field: "n_innovations",
            declared: n,
            actual: items.len(),
        });
    }
    finite("nis", &[header.nis])?;
    for it in items {
        if it.camera as usize >= N_CAMERAS {
            return Err(ValidationError::InvalidCode {
                field: "innovation.camera",
                code: it.camera,
            });
        }
        boolean("innovation.accepted", it.accepted)?;
        finite("innovation.nu_px", &it.nu_px)?;
        finite("innovation.s_px2", &it.s_px2)?;
    }
    Ok(())
}

impl Validate for EstimatorCheckpoint {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        self.base.validate()?;
        self.ee.validate()?;
        finite("covariance", &self.covariance)?;
        const N: usize = ERROR_STATE_DIM;
        for i in 0..N {
            let d = self.covariance[i * N + i];
            if d < 0.0 {
                return Err(ValidationError::OutOfRange {
                    field: "covariance (diagonal)",
                    value: d,
                    allowed: "[0, inf)",
                });
            }
            for j in 0..i {
                let (a, b) = (self.covariance[i * N + j], self.covariance[j * N + i]);
                if (a - b).abs() > 1e-9 * (a.abs() + b.abs()).max(f64::MIN_POSITIVE) {
                    return Err(ValidationError::OutOfRange {
                        field: "covariance (symmetry)",
                        value: a - b,
                        allowed: "symmetric",
                    });
                }
            }
        }
        let n = self.chart_dim as usize;
        if n != 0 && !(13..=CHECKPOINT_MAX_CHART).contains(&n) {
            return Err(ValidationError::OutOfRange {
                field: "chart_dim",
                value: n as f64,
                allowed: "0 or [13, 52]",
            });
        }
        finite("params", &self.params)?;
        finite("chart_covariance", &self.chart_covariance)?;
        const M: usize = CHECKPOINT_MAX_CHART;
        for i in 0..n {
            if self.chart_covariance[i * M + i] < 0.0 {
                return Err(ValidationError::OutOfRange {
                    field: "chart_covariance (diagonal)",
                    value: self.chart_covariance[i * M + i],
                    allowed: "[0, inf)",
                });
            }
            for j in 0..i {
                let (a, b) = (
                    self.chart_covariance[i * M + j],
                    self.chart_covariance[j * M + i],
                );
                if (a - b).abs() > 1e-9 * (a.abs() + b.abs()).max(f64::MIN_POSITIVE) {
                    return Err(ValidationError::OutOfRange {
                        field: "chart_covariance (symmetry)",
                        value: a - b,
                        allowed: "symmetric",
                    });
                }
            }
        }
        self.last_command.validate()?;
        self.last_joints.validate()
    }
}

impl Validate for Health {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate()?;
        HealthState::try_from(self.state).map_err(|code| ValidationError::InvalidCode {
            field: "state",
            code,
        })?;
        if self.progress_seq != u64::MAX && self.progress_seq > MAX_SEQ {
            return Err(ValidationError::SequenceOutOfRange {
                field: "progress_seq",
                value: self.progress_seq,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body() -> BodyState {
        BodyState {
            q_lvlh_from_body_xyzw: [0.0, 0.0, 0.0, 1.0],
            ..BodyState::default()
        }
    }

    fn truth() -> TruthState {
        TruthState {
            header: Header::new(Source::Truth, 3, 30_000_000),
            base: body(),
            ee: body(),
            q_lvlh_from_cam_xyzw: [[0.0, 0.0, 0.0, 1.0]; 2],
            q_lvlh_from_target_xyzw: [0.0, 0.0, 0.0, 1.0],
            sun_dir_lvlh: [0.0, 0.6, 0.8],
            n_joints: 7,
            ..TruthState::default()
        }
    }

    #[test]
    fn a_well_formed_truth_sample_passes() {
        assert_eq!(truth().validate(), Ok(()));
    }

    #[test]
    fn count_beyond_capacity_is_rejected() {
        let mut t = truth();
        t.n_joints = 9;
        assert!(matches!(
            t.validate(),
            Err(ValidationError::CountBeyondCapacity {
                field: "n_joints",
                ..
            })
        ));
        let mut c = Commands {
            header: Header::new(Source::Truth, 0, 0),
            n_joints: u32::MAX,
            ..Commands::default()
        };
        assert!(c.validate().is_err());
        c.n_joints = 7;
        assert!(c.validate().is_ok());
        // a hold carries its reason, and only a hold does; a capture its time, not after now
        c.mode = crate::CONTROL_MODE_HOLD;
        assert!(c.validate().is_err());
        c.hold_reason = crate::HOLD_REASON_SILENCE;
        assert!(c.validate().is_ok());
        c.mode = crate::CONTROL_MODE_CLOSED_LOOP;
        assert!(c.validate().is_err());
        c.hold_reason = crate::HOLD_REASON_MAX + 1;
        assert!(c.validate().is_err());
        c.hold_reason = 0;
        c.mode = 3;
        assert!(c.validate().is_err());
        c.mode = crate::CONTROL_MODE_CLOSED_LOOP;
        c.header.t_sim_ns = 10;
        c.captured_t_ns = 5;
        assert!(c.validate().is_err(), "a capture time without the flag");
        c.control_flags = crate::CONTROL_FLAG_CAPTURED;
        assert!(c.validate().is_ok());
        c.captured_t_ns = 11;
        assert!(c.validate().is_err(), "a capture after the command");
        c.captured_t_ns = 5;
        c.q_ref_rad[6] = f64::NAN;
        assert!(c.validate().is_err());
    }

    #[test]
    fn invalid_code_bytes_are_rejected() {
        let mut t = truth();
        t.header.source = 200;
        assert_eq!(t.validate(), Err(ValidationError::UnknownSource(200)));
        let mut t = truth();
        t.in_shadow = 2;
        assert!(matches!(
            t.validate(),
            Err(ValidationError::InvalidCode { .. })
        ));
        let mut t = truth();
        t.header.flags = 1 << 17;
        assert!(matches!(
            t.validate(),
            Err(ValidationError::UnknownFlags { .. })
        ));
        let h = Health {
            header: Header::new(Source::Camera, 0, 0),
            state: 6,
            ..Health::default()
        };
        assert!(matches!(
            h.validate(),
            Err(ValidationError::InvalidCode { field: "state", .. })
        ));
        // progress near u64::MAX would overflow a producer's window arithmetic
        for (seq, ok) in [
            (u64::MAX, true),
            (MAX_SEQ, true),
            (MAX_SEQ + 1, false),
            (u64::MAX - 1, false),
        ] {
            let h = Health {
                header: Header::new(Source::Camera, 0, 0),
                progress_seq: seq,
                ..Health::default()
            };
            assert_eq!(h.validate().is_ok(), ok, "progress_seq {seq}");
        }
        let mut t = truth();
        t.header.seq = u64::MAX;
        assert!(matches!(
            t.validate(),
            Err(ValidationError::SequenceOutOfRange {
                field: "header.seq",
                ..
            })
        ));
    }

    #[test]
    fn non_finite_and_non_unit_values_are_rejected() {
        let mut t = truth();
        t.base.r_lvlh_m[1] = f64::NAN;
        assert_eq!(
            t.validate(),
            Err(ValidationError::NonFinite { field: "r_lvlh_m" })
        );
        let mut t = truth();
        t.ee.q_lvlh_from_body_xyzw = [0.0, 0.0, 0.0, 1.1];
        assert!(matches!(
            t.validate(),
            Err(ValidationError::NotUnitQuaternion { .. })
        ));
        let mut t = truth();
        t.sun_dir_lvlh = [0.0, 0.0, 0.0];
        assert!(matches!(
            t.validate(),
            Err(ValidationError::OutOfRange { .. })
        ));
        // unused joint slots may hold anything
        let mut t = truth();
        t.q_link_rad[7] = f64::NAN;
        assert_eq!(t.validate(), Ok(()));
    }

    #[test]
    fn feature_frames_are_checked_structurally_and_per_feature() {
        let h = FeatureFrameHeader {
            header: Header::new(Source::Camera, 0, 1_000_000_000),
            n_features: 2,
            camera_mask: 0b11,
        };
        let good = Feature {
            camera: 1,
            marker_id: 3,
            u_px: 10.0,
            v_px: 20.0,
            cov_px2: [0.0; 3],
        };
        assert_eq!(validate_feature_frame(&h, &[good, good]), Ok(()));
        assert!(matches!(
            validate_feature_frame(&h, &[good]),
            Err(ValidationError::LengthMismatch { .. })
        ));
        let too_many = FeatureFrameHeader {
            n_features: 65,
            ..h
        };
        assert!(matches!(
            validate_feature_frame(&too_many, &[good; 65]),
            Err(ValidationError::CountBeyondCapacity { .. })
        ));
        let bad_mask = FeatureFrameHeader {
            camera_mask: 0b100,
            ..h
        };
        assert!(validate_feature_frame(&bad_mask, &[good, good]).is_err());
        assert_eq!(good.check(), Ok(()));
        assert_eq!(
            Feature { camera: 2, ..good }.check(),
            Err(FeatureDefect::UnknownCamera(2))
        );
        assert_eq!(
            Feature {
                marker_id: 999,
                ..good
            }
            .check(),
            Err(FeatureDefect::MarkerIdOutOfRange(999))
        );
        assert_eq!(
            Feature {
                v_px: f64::INFINITY,
                ..good
            }
            .check(),
            Err(FeatureDefect::NonFinitePixel)
        );
        let measured = Feature {
            cov_px2: [0.01, 0.002, 0.04],
            ..good
        };
        assert_eq!(measured.check(), Ok(()));
        for bad in [[0.01, 0.03, 0.04], [-0.01, 0.0, 0.04], [f64::NAN, 0.0, 1.0]] {
            assert_eq!(
                Feature {
                    cov_px2: bad,
                    ..good
                }
                .check(),
                Err(FeatureDefect::BadCovariance),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn image_frames_are_checked_against_their_images_sizes() {
        let h = ImageFrameHeader {
            header: Header::new(Source::Camera, 0, 1_000_000_000),
            width: [4, 3],
            height: [2, 2],
            camera_mask: 0b11,
            delivered_mask: 0b11,
            exposure_s: [0.002; 2],
            electrons_per_dn: [40.0; 2],
        };
        assert_eq!(h.image_range(0), 0..8);
        assert_eq!(h.image_range(1), 8..14);
        assert_eq!(validate_image_frame(&h, &[0u8; 14]), Ok(()));
        assert!(matches!(
            validate_image_frame(&h, &[0u8; 13]),
            Err(ValidationError::LengthMismatch { .. })
        ));
        // an outage: camera 1 had its frame time, delivered nothing
        let out = ImageFrameHeader {
            delivered_mask: 0b01,
            ..h
        };
        assert_eq!(out.image_range(1), 8..8);
        assert_eq!(validate_image_frame(&out, &[0u8; 8]), Ok(()));
        // delivered without a frame time, an unknown camera, an oversized image
        for bad in [
            ImageFrameHeader {
                camera_mask: 0b01,
                ..h
            },
            ImageFrameHeader {
                camera_mask: 0b111,
                ..h
            },
            ImageFrameHeader {
                width: [4096, 3],
                height: [4096, 2],
                ..h
            },
            // the corrupt_image_header fault: the width's high bit flipped
            ImageFrameHeader {
                width: [4 | 1 << 31, 3],
                ..h
            },
        ] {
            assert!(validate_image_frame(&bad, &[0u8; 14]).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn previews_are_checked_against_their_jpeg_files() {
        let p = PreviewHeader {
            header: Header::new(Source::Features, 3, 3_000_000_000),
            width: [4, 3],
            height: [2, 2],
            jpeg_len: [4, 3],
            quality: [75, 75],
            binning: [2, 2],
        };
        let bytes = [0xFF, 0xD8, 1, 2, 0xFF, 0xD8, 3];
        assert_eq!(p.jpeg_range(1), 4..7);
        assert_eq!(validate_preview(&p, &bytes), Ok(()));
        assert!(validate_preview(&p, &bytes[..6]).is_err(), "short slice");
        let mut not_jpeg = bytes;
        not_jpeg[4] = 0;
        assert!(validate_preview(&p, &not_jpeg).is_err(), "no JPEG marker");
        let unbinned = PreviewHeader {
            binning: [0, 2],
            ..p
        };
        assert!(validate_preview(&unbinned, &bytes).is_err(), "binning 0");
    }

    #[test]
    fn checkpoint_covariance_must_be_symmetric_with_non_negative_diagonal() {
        let mut cp = EstimatorCheckpoint {
            header: Header::new(Source::Estimator, 0, 0),
            base: body(),
            ee: body(),
            ..EstimatorCheckpoint::default()
        };
        cp.last_command.header.source = Source::Truth as u32;
        cp.last_joints.header.source = Source::Encoders as u32;
        for i in 0..ERROR_STATE_DIM {
            cp.covariance[i * ERROR_STATE_DIM + i] = 1e-4;
        }
        cp.covariance[1] = 1e-6;
        cp.covariance[ERROR_STATE_DIM] = 1e-6;
        assert_eq!(cp.validate(), Ok(()));
        cp.covariance[ERROR_STATE_DIM] = 2e-6;
        assert!(cp.validate().is_err());
        cp.covariance[ERROR_STATE_DIM] = 1e-6;
        cp.covariance[0] = -1.0;
        assert!(cp.validate().is_err());
        cp.covariance[0] = 1e-4;
        // a calibrated filter's chart: its size in range, symmetric, non-negative diagonal
        const M: usize = CHECKPOINT_MAX_CHART;
        cp.chart_dim = 40;
        for i in 0..40 {
            cp.chart_covariance[i * M + i] = 1e-6;
        }
        cp.chart_covariance[3 * M + 5] = 1e-8;
        cp.chart_covariance[5 * M + 3] = 1e-8;
        assert_eq!(cp.validate(), Ok(()));
        cp.chart_covariance[5 * M + 3] = 2e-8;
        assert!(cp.validate().is_err());
        cp.chart_covariance[5 * M + 3] = 1e-8;
        cp.chart_covariance[39 * M + 39] = -1e-6;
        assert!(cp.validate().is_err());
        cp.chart_covariance[39 * M + 39] = 1e-6;
        cp.chart_dim = 12;
        assert!(cp.validate().is_err());
        cp.chart_dim = (M + 1) as u32;
        assert!(cp.validate().is_err());
    }

    #[test]
    fn joint_valid_mask_beyond_joint_count_is_rejected() {
        let mut j = JointReadings {
            header: Header::new(Source::Encoders, 0, 0),
            n_joints: 7,
            valid_mask: 0x7f,
            ..JointReadings::default()
        };
        assert_eq!(j.validate(), Ok(()));
        j.valid_mask = 0xff;
        assert!(j.validate().is_err());
        // a NaN in a reading marked invalid is allowed, in a valid one it is not
        j.valid_mask = 0x7e;
        j.q_link_rad[0] = f64::NAN;
        assert_eq!(j.validate(), Ok(()));
        j.valid_mask = 0x7f;
        assert!(j.validate().is_err());
    }

    #[test]
    fn codes_round_trip() {
        for s in Source::ALL {
            assert_eq!(Source::try_from(s as u32), Ok(s));
        }
        assert_eq!(Source::try_from(0), Err(0));
        for code in 0..6 {
            assert_eq!(HealthState::try_from(code).map(|s| s as u32), Ok(code));
        }
    }
}
