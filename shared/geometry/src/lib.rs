//! Frames and attitude conventions of smsnav, written once.
//!
//! # Quaternion convention
//!
//! Every attitude in the project is a nalgebra [`UnitQuaternion`] (Hamilton product,
//! `q = w + xi + yj + zk`) named `q_<to>_from_<from>`: `q_lvlh_from_base * v_base = v_lvlh`.
//! nalgebra stores the components as `[x, y, z, w]` (`coords`), and
//! `Quaternion::new(w, x, y, z)` takes the scalar **first**: use [`quat_from_xyzw`] /
//! [`quat_to_xyzw`] at every boundary (shared memory, Rerun, files) instead.
//!
//! The paper (and Crassidis & Markley's USQUE) write Shuster's scalar-last convention: an attitude
//! quaternion `[ϱ; q4]` whose attitude matrix `A(q)` maps *reference* to *body* components, and a
//! product `⊗` with `A(q ⊗ p) = A(q)·A(p)`. The translation, proven by the tests of [`shuster`]:
//!
//! * the Shuster quaternion of the attitude `A = body_from_lvlh` has the **same four numbers**
//!   (vector part, then scalar) as the Hamilton `q_lvlh_from_body`;
//! * `q ⊗ p` (Shuster) `= p * q` (Hamilton);
//! * the kinematics `q̇ = ½ [ω; 0] ⊗ q` (ω in body axes) become `q̇ = ½ q * (0, ω)`;
//! * the error `δq = q ⊗ q̂⁻¹` becomes `δq = q̂⁻¹ * q`, i.e. `q = q̂ * δq`: a body-frame error
//!   applied on the **right**.
//!
//! # Frames
//!
//! LVLH (CCSDS / Fehse / Franzini–Innocenti), see [`lvlh`]: x ≈ along-track (V-bar),
//! y = −orbit normal (−H-bar), z = towards Earth (R-bar). Body frames of the chaser base, the
//! end-effector and the cameras are defined by the URDF.

pub mod grp;
pub mod kinematics;
pub mod lvlh;
pub mod shuster;

pub use grp::Grp;
pub use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// Errors of the geometry crate.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GeometryError {
    /// GRP parameters outside their admissible domain.
    #[error("GRP parameter {name} = {value} outside the allowed range {allowed}")]
    GrpParameterOutOfRange {
        /// `a` or `f`.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Human-readable range.
        allowed: &'static str,
    },
    /// A quaternion whose norm is too far from 1 (or not finite) to be an attitude.
    #[error("quaternion norm {norm} is not 1 within {tolerance}")]
    QuaternionNotUnit {
        /// Norm of the rejected quaternion.
        norm: f64,
        /// Accepted deviation from 1.
        tolerance: f64,
    },
    /// Degenerate orbit state (zero position or zero angular momentum).
    #[error("degenerate orbit state: {0}")]
    DegenerateOrbit(&'static str),
}

/// Tolerance on `| |q| − 1 |` accepted from outside sources before renormalizing.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;

/// Builds an attitude from `[x, y, z, w]` (scalar last), the order used on every boundary.
///
/// Rejects non-finite components and norms farther than [`QUATERNION_NORM_TOLERANCE`] from 1,
/// then renormalizes.
pub fn quat_from_xyzw(xyzw: [f64; 4]) -> Result<UnitQuaternion<f64>, GeometryError> {
    let q = Quaternion::new(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
    let norm = q.norm();
    if !norm.is_finite() || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(GeometryError::QuaternionNotUnit {
            norm,
            tolerance: QUATERNION_NORM_TOLERANCE,
        });
    }
    Ok(UnitQuaternion::new_normalize(q))
}

/// Like [`quat_from_xyzw`], but keeps the components bit for bit instead of renormalizing:
/// for restoring an attitude this system wrote itself (a checkpoint), so a resumed filter
/// continues with exactly the numbers it had.
pub fn quat_from_xyzw_exact(xyzw: [f64; 4]) -> Result<UnitQuaternion<f64>, GeometryError> {
    quat_from_xyzw(xyzw)?;
    Ok(UnitQuaternion::new_unchecked(Quaternion::new(
        xyzw[3], xyzw[0], xyzw[1], xyzw[2],
    )))
}

/// `[x, y, z, w]` (scalar last) components of an attitude.
pub fn quat_to_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.as_ref().coords;
    [c[0], c[1], c[2], c[3]]
}

/// The motion of a rigid body relative to LVLH: where its frame is and how it moves (the
/// truth's, the guidance's, the estimate's, the controller's; one type for all of them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyMotion {
    /// Position of the body frame origin, m, LVLH axes.
    pub r_lvlh: Vector3<f64>,
    /// Velocity of the origin relative to LVLH, m/s, LVLH axes.
    pub v_lvlh: Vector3<f64>,
    /// Attitude `q_lvlh_from_body`.
    pub q_lvlh_from_body: UnitQuaternion<f64>,
    /// Angular velocity relative to LVLH, rad/s, body axes.
    pub omega_body: Vector3<f64>,
}

impl BodyMotion {
    /// At rest at the LVLH origin, axes aligned.
    pub fn identity() -> BodyMotion {
        BodyMotion {
            r_lvlh: Vector3::zeros(),
            v_lvlh: Vector3::zeros(),
            q_lvlh_from_body: UnitQuaternion::identity(),
            omega_body: Vector3::zeros(),
        }
    }

    /// The pose `lvlh_from_body`.
    pub fn pose(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(self.r_lvlh.into(), self.q_lvlh_from_body)
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.q_lvlh_from_body
            .coords
            .iter()
            .chain(self.r_lvlh.iter())
            .chain(self.v_lvlh.iter())
            .chain(self.omega_body.iter())
            .all(|x| x.is_finite())
    }
}

/// Skew-symmetric cross-product matrix: `skew(a) * b = a × b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn xyzw_round_trip_keeps_scalar_last() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let xyzw = quat_to_xyzw(&q);
        assert_relative_eq!(xyzw[3], q.w, epsilon = 1e-15);
        assert_relative_eq!(xyzw[0], q.i, epsilon = 1e-15);
        let back = quat_from_xyzw(xyzw).unwrap();
        assert_relative_eq!(back.angle_to(&q), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn xyzw_rejects_non_unit_and_nan() {
        assert!(matches!(
            quat_from_xyzw([0.0, 0.0, 0.0, 2.0]),
            Err(GeometryError::QuaternionNotUnit { .. })
        ));
        assert!(quat_from_xyzw([f64::NAN, 0.0, 0.0, 1.0]).is_err());
    }

    #[test]
    fn skew_is_cross_product() {
        let a = Vector3::new(0.3, -1.2, 2.0);
        let b = Vector3::new(-0.7, 0.4, 0.9);
        assert_relative_eq!(skew(&a) * b, a.cross(&b), epsilon = 1e-15);
    }
}
