//! The filter state: base and end-effector, each attitude, position, rate and velocity relative
//! to LVLH (26 components), and its 24-dimensional error state.

use nalgebra::{SVector, UnitQuaternion, Vector3};
use smsnav_geometry::{Grp, quat_from_xyzw_exact, quat_to_xyzw};
use smsnav_msgs::{BodyState, ERROR_STATE_DIM, error_state as es};

/// Error-state vector (GRP, m, rad/s, m/s per body; `msgs::error_state` order).
pub type ErrorVec = SVector<f64, ERROR_STATE_DIM>;

/// One body's estimate relative to LVLH.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyEst {
    /// Attitude `q_lvlh_from_body`.
    pub q: UnitQuaternion<f64>,
    /// Position of the frame origin, m, LVLH.
    pub r: Vector3<f64>,
    /// Angular rate relative to LVLH, rad/s, body axes.
    pub w: Vector3<f64>,
    /// Velocity relative to LVLH, m/s, LVLH axes.
    pub v: Vector3<f64>,
}

impl BodyEst {
    /// At rest at the LVLH origin.
    pub fn identity() -> BodyEst {
        BodyEst {
            q: UnitQuaternion::identity(),
            r: Vector3::zeros(),
            w: Vector3::zeros(),
            v: Vector3::zeros(),
        }
    }

    /// From the shared-memory form, bit for bit (a checkpoint restores exactly the state it
    /// saved).
    pub fn from_msg(b: &BodyState) -> Result<BodyEst, smsnav_geometry::GeometryError> {
        Ok(BodyEst {
            q: quat_from_xyzw_exact(b.q_lvlh_from_body_xyzw)?,
            r: Vector3::from(b.r_lvlh_m),
            w: Vector3::from(b.omega_body_rad_s),
            v: Vector3::from(b.v_lvlh_m_s),
        })
    }

    /// The shared-memory form.
    pub fn to_msg(&self) -> BodyState {
        BodyState {
            r_lvlh_m: self.r.into(),
            v_lvlh_m_s: self.v.into(),
            q_lvlh_from_body_xyzw: quat_to_xyzw(&self.q),
            omega_body_rad_s: self.w.into(),
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.q.coords.iter().all(|x| x.is_finite())
            && self
                .r
                .iter()
                .chain(self.w.iter())
                .chain(self.v.iter())
                .all(|x| x.is_finite())
    }

    /// This body perturbed by the error block `e` (δp, δr, δω, δv): `q = q̂ δq(δp)`.
    pub(crate) fn perturbed(&self, grp: &Grp, e: &[f64]) -> BodyEst {
        let v3 = |k: usize| Vector3::new(e[k], e[k + 1], e[k + 2]);
        BodyEst {
            q: self.q * grp.to_quaternion(&v3(0)),
            r: self.r + v3(3),
            w: self.w + v3(6),
            v: self.v + v3(9),
        }
    }

    /// The error block of `self` relative to `reference` (δp of `q_ref⁻¹ q`, then differences).
    pub(crate) fn error_from(&self, reference: &BodyEst, grp: &Grp, out: &mut [f64]) {
        let dp = grp.from_quaternion(&(reference.q.inverse() * self.q));
        for (k, x) in dp
            .iter()
            .chain((self.r - reference.r).iter())
            .chain((self.w - reference.w).iter())
            .chain((self.v - reference.v).iter())
            .enumerate()
        {
            out[k] = *x;
        }
    }
}

/// Base and end-effector estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    /// Base frame (the URDF base link origin).
    pub base: BodyEst,
    /// End-effector (tool) frame.
    pub ee: BodyEst,
}

impl NavState {
    /// `self ⊞ e`: both bodies perturbed by their error blocks.
    pub fn perturbed(&self, grp: &Grp, e: &ErrorVec) -> NavState {
        NavState {
            base: self
                .base
                .perturbed(grp, &e.as_slice()[es::BASE_ATTITUDE..es::EE_ATTITUDE]),
            ee: self.ee.perturbed(grp, &e.as_slice()[es::EE_ATTITUDE..]),
        }
    }

    /// `self ⊟ reference`: the error state of `self` relative to `reference`.
    pub fn error_from(&self, reference: &NavState, grp: &Grp) -> ErrorVec {
        let mut e = ErrorVec::zeros();
        self.base.error_from(
            &reference.base,
            grp,
            &mut e.as_mut_slice()[es::BASE_ATTITUDE..es::EE_ATTITUDE],
        );
        self.ee
            .error_from(&reference.ee, grp, &mut e.as_mut_slice()[es::EE_ATTITUDE..]);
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

    fn state() -> NavState {
        let b = BodyEst {
            q: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            r: Vector3::new(-15.0, 2.0, 4.0),
            w: Vector3::new(1e-3, -2e-3, 5e-4),
            v: Vector3::new(0.01, 0.0, -0.02),
        };
        let e = BodyEst {
            q: UnitQuaternion::from_euler_angles(-1.0, 0.4, 0.2),
            r: Vector3::new(-12.0, 2.5, 3.0),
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
        assert_relative_eq!(y.base.q, x.base.q * dq, epsilon = 1e-15);
    }
}
