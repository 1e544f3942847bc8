//! The filter state: base and end-effector, each attitude, position, rate and velocity relative
//! to LVLH (26 components), and its 24-dimensional error state.

use nalgebra::{SVector, Vector3};
use smsnav_geometry::Grp;
use smsnav_msgs::{ERROR_STATE_DIM, error_state as es};

/// Error-state vector (GRP, m, rad/s, m/s per body; `msgs::error_state` order).
pub type ErrorVec = SVector<f64, ERROR_STATE_DIM>;

/// One body's estimate relative to LVLH: the system's one rigid-body state type.
pub use smsnav_geometry::BodyMotion;

pub use smsnav_gnc::body::{body_from_msg, body_to_msg};

/// `b` perturbed by the error block `e` (δp, δr, δω, δv): `q = q̂ δq(δp)`.
pub(crate) fn perturbed(b: &BodyMotion, grp: &Grp, e: &[f64]) -> BodyMotion {
    let v3 = |k: usize| Vector3::new(e[k], e[k + 1], e[k + 2]);
    BodyMotion {
        q_lvlh_from_body: b.q_lvlh_from_body * grp.to_quaternion(&v3(0)),
        r_lvlh: b.r_lvlh + v3(3),
        omega_body: b.omega_body + v3(6),
        v_lvlh: b.v_lvlh + v3(9),
    }
}

/// The error block of `b` relative to `reference` (δp of `q_ref⁻¹ q`, then differences).
pub(crate) fn error_from(b: &BodyMotion, reference: &BodyMotion, grp: &Grp, out: &mut [f64]) {
    let dp = grp.from_quaternion(&(reference.q_lvlh_from_body.inverse() * b.q_lvlh_from_body));
    for (k, x) in dp
        .iter()
        .chain((b.r_lvlh - reference.r_lvlh).iter())
        .chain((b.omega_body - reference.omega_body).iter())
        .chain((b.v_lvlh - reference.v_lvlh).iter())
        .enumerate()
    {
        out[k] = *x;
    }
}

/// Base and end-effector estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    /// Base frame (the URDF base link origin).
    pub base: BodyMotion,
    /// End-effector (tool) frame.
    pub ee: BodyMotion,
}

impl NavState {
    /// `self ⊞ e`: both bodies perturbed by their error blocks.
    pub fn perturbed(&self, grp: &Grp, e: &ErrorVec) -> NavState {
        NavState {
            base: perturbed(
                &self.base,
                grp,
                &e.as_slice()[es::BASE_ATTITUDE..es::EE_ATTITUDE],
            ),
            ee: perturbed(&self.ee, grp, &e.as_slice()[es::EE_ATTITUDE..]),
        }
    }

    /// `self ⊟ reference`: the error state of `self` relative to `reference`.
    pub fn error_from(&self, reference: &NavState, grp: &Grp) -> ErrorVec {
        let mut e = ErrorVec::zeros();
        error_from(
            &self.base,
            &reference.base,
            grp,
            &mut e.as_mut_slice()[es::BASE_ATTITUDE..es::EE_ATTITUDE],
        );
        error_from(
            &self.ee,
            &reference.ee,
            grp,
            &mut e.as_mut_slice()[es::EE_ATTITUDE..],
        );
        e
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.base.is_finite() && self.ee.is_finite()
    }
}

/// Most constant parameters a filter carries (the arm's calibration: 4 per joint).
pub const MAX_PARAMS: usize = 40;

/// A filter's constant parameters (the first `n` used).
pub type Params = SVector<f64, MAX_PARAMS>;

/// What one sigma point of a filter is: the navigation state and the constant parameters it
/// carries (all zero and unused in the paper's filter; the arm's calibration in a calibrated
/// one, whose EE is then the kinematic output of base, joints and calibration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterPoint {
    /// Base and EE.
    pub nav: NavState,
    /// Constant parameters.
    pub c: Params,
}

impl FilterPoint {
    /// `nav` without parameters.
    pub fn of(nav: NavState) -> FilterPoint {
        FilterPoint {
            nav,
            c: Params::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::UnitQuaternion;

    fn state() -> NavState {
        let b = BodyMotion {
            q_lvlh_from_body: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            r_lvlh: Vector3::new(-15.0, 2.0, 4.0),
            omega_body: Vector3::new(1e-3, -2e-3, 5e-4),
            v_lvlh: Vector3::new(0.01, 0.0, -0.02),
        };
        let e = BodyMotion {
            q_lvlh_from_body: UnitQuaternion::from_euler_angles(-1.0, 0.4, 0.2),
            r_lvlh: Vector3::new(-12.0, 2.5, 3.0),
            ..b
        };
        NavState { base: b, ee: e }
    }

    /// `(x ⊞ e) ⊟ x = e` for errors of every block, and the attitude error is body-frame: the
    /// perturbed attitude is `q δq`.
    #[test]
    fn box_plus_and_box_minus_are_inverse() {
        let grp = Grp::A1_F4;
        let x = state();
        let e = ErrorVec::from_fn(|i, _| 0.01 * ((i as f64) * 0.7).sin());
        let y = x.perturbed(&grp, &e);
        assert_relative_eq!(y.error_from(&x, &grp), e, epsilon = 1e-14);
        let dq = grp.to_quaternion(&Vector3::new(e[0], e[1], e[2]));
        assert_relative_eq!(
            y.base.q_lvlh_from_body,
            x.base.q_lvlh_from_body * dq,
            epsilon = 1e-15
        );
    }
}
