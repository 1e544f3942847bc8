//! Generalized Rodrigues parameters (GRP) ↔ error quaternion (Crassidis & Markley 2003,
//! eqs. 32–34; Schaub & Junkins). The USQUE attitude error state.
//!
//! Error quaternions are Hamilton body-frame errors: `q = q_ref * δq` (see the crate docs for the
//! translation from the paper's `δq = q ⊗ q̂⁻¹`). In scalar-last components `δq = [δϱ; δq4]`:
//!
//! * quaternion → GRP: `δp = f δϱ / (a + δq4)`, after flipping the sign of `δq` when `δq4 < 0`
//!   (`δq` and `−δq` are the same rotation; the flip keeps `|δp|` bounded);
//! * GRP → quaternion: `δq4 = (−a|δp|² + f √(f² + (1 − a²)|δp|²)) / (f² + |δp|²)`,
//!   `δϱ = (a + δq4) δp / f`.
//!
//! With `f = 2(a + 1)`, `|δp| ≈ θ` (the rotation angle, rad) for small angles. `a = 1, f = 4` is
//! the common choice and has a fast path; `a = 0, f = 1` gives Gibbs parameters, `a = 1, f = 1`
//! modified Rodrigues parameters (`|δp| ≈ θ/4`).

use crate::GeometryError;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// GRP parameters `a ∈ [0, 1]` and `f > 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grp {
    a: f64,
    f: f64,
}

impl Grp {
    /// `a = 1, f = 4`: `|δp| ≈ θ` for small angles, four times the modified Rodrigues parameters.
    pub const A1_F4: Grp = Grp { a: 1.0, f: 4.0 };

    /// Validated constructor.
    pub fn new(a: f64, f: f64) -> Result<Grp, GeometryError> {
        if !(0.0..=1.0).contains(&a) {
            return Err(GeometryError::GrpParameterOutOfRange {
                name: "a",
                value: a,
                allowed: "[0, 1]",
            });
        }
        if !(f.is_finite() && f > 0.0) {
            return Err(GeometryError::GrpParameterOutOfRange {
                name: "f",
                value: f,
                allowed: "(0, inf)",
            });
        }
        Ok(Grp { a, f })
    }

    /// Parameter `a`.
    pub fn a(&self) -> f64 {
        self.a
    }

    /// Parameter `f`.
    pub fn f(&self) -> f64 {
        self.f
    }

    /// GRP units per radian for small angles, `f / (2(a + 1))`: `|δp| ≈ θ · per_radian()`
    /// (1 for `a = 1, f = 4`; ¼ for modified Rodrigues parameters). Covariances of attitude
    /// errors in radians scale by its square into GRP units.
    pub fn per_radian(&self) -> f64 {
        self.f / (2.0 * (self.a + 1.0))
    }

    fn is_a1_f4(&self) -> bool {
        self.a == 1.0 && self.f == 4.0
    }

    /// Error quaternion `δq(δp)` (Crassidis & Markley eq. 34).
    pub fn to_quaternion(&self, dp: &Vector3<f64>) -> UnitQuaternion<f64> {
        let n2 = dp.norm_squared();
        if self.is_a1_f4() {
            // δq = [8 δp; 16 − |δp|²] / (16 + |δp|²)
            let s = 1.0 / (16.0 + n2);
            let v = dp * (8.0 * s);
            return UnitQuaternion::new_unchecked(Quaternion::new((16.0 - n2) * s, v.x, v.y, v.z));
        }
        self.quaternion_general_form(dp)
    }

    fn quaternion_general_form(&self, dp: &Vector3<f64>) -> UnitQuaternion<f64> {
        let (a, f, n2) = (self.a, self.f, dp.norm_squared());
        let w = (-a * n2 + f * (f * f + (1.0 - a * a) * n2).sqrt()) / (f * f + n2);
        let v = dp * ((a + w) / f);
        UnitQuaternion::new_normalize(Quaternion::new(w, v.x, v.y, v.z))
    }

    /// GRP `δp(δq)` (Crassidis & Markley eq. 32), with the `δq4 ≥ 0` sign flip.
    ///
    /// Finite for every rotation when `a > 0`; for `a = 0` (Gibbs) a 180° error maps to infinity.
    pub fn from_quaternion(&self, dq: &UnitQuaternion<f64>) -> Vector3<f64> {
        let (w, v) = if dq.w < 0.0 {
            (-dq.w, -dq.vector())
        } else {
            (dq.w, dq.vector().into_owned())
        };
        v * (self.f / (self.a + w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn grps() -> [Grp; 4] {
        [
            Grp::A1_F4,
            Grp::new(1.0, 1.0).unwrap(),
            Grp::new(0.5, 3.0).unwrap(),
            Grp::new(0.0, 2.0).unwrap(),
        ]
    }

    #[test]
    fn val_crassidis_test_vector() {
        // domain-notes §2: δp = (0.1, −0.2, 0.3) → δq = (0.04956629, −0.09913259, 0.14869888, 0.9826518)
        let dp = Vector3::new(0.1, -0.2, 0.3);
        let g = Grp::A1_F4;
        for q in [g.to_quaternion(&dp), g.quaternion_general_form(&dp)] {
            assert_relative_eq!(q.i, 0.04956629, epsilon = 5e-9);
            assert_relative_eq!(q.j, -0.09913259, epsilon = 5e-9);
            assert_relative_eq!(q.k, 0.14869888, epsilon = 5e-9);
            assert_relative_eq!(q.w, 0.9826518, epsilon = 5e-8);
        }
    }

    #[test]
    fn small_angle_norm_is_rotation_angle_when_f_is_2a_plus_2() {
        let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.8, 0.5));
        for a in [0.0, 0.5, 1.0] {
            let g = Grp::new(a, 2.0 * (a + 1.0)).unwrap();
            for theta in [1e-6, 1e-4, 1e-3] {
                let dq = UnitQuaternion::from_axis_angle(&axis, theta);
                let dp = g.from_quaternion(&dq);
                assert_relative_eq!(dp.norm(), theta, max_relative = theta);
                assert_relative_eq!(dp.normalize(), axis.into_inner(), epsilon = 1e-9);
            }
        }
        // MRP scaling (a = 1, f = 1): |δp| ≈ θ/4
        let mrp = Grp::new(1.0, 1.0).unwrap();
        let dp = mrp.from_quaternion(&UnitQuaternion::from_axis_angle(&axis, 1e-4));
        assert_relative_eq!(dp.norm(), 0.25e-4, max_relative = 1e-6);
    }

    #[test]
    fn negative_scalar_part_is_flipped_before_conversion() {
        let dq = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.3);
        let neg = UnitQuaternion::new_unchecked(-dq.into_inner());
        assert!(neg.w < 0.0);
        for g in grps() {
            let p = g.from_quaternion(&dq);
            let pn = g.from_quaternion(&neg);
            assert_relative_eq!(p, pn, epsilon = 1e-15);
            // without the flip the a = 1 GRP would be huge: f ϱ / (a − |q4|)
            assert!(p.norm() < 1.0);
        }
    }

    #[test]
    fn known_body_frame_perturbation_is_recovered_exactly() {
        // q_true = q_ref * δq_body; the error taken as q_ref⁻¹ * q_true gives back δp.
        let q_ref = UnitQuaternion::from_euler_angles(1.0, -0.4, 2.5);
        let dp_true = Vector3::new(0.01, -0.02, 0.015);
        for g in grps() {
            let q_true = q_ref * g.to_quaternion(&dp_true);
            let dp = g.from_quaternion(&(q_ref.inverse() * q_true));
            assert_relative_eq!(dp, dp_true, epsilon = 1e-14);
            // and the perturbation really is about body axes: rotating a body vector
            let v_body = Vector3::new(1.0, 0.0, 0.0);
            let expected = q_ref * (g.to_quaternion(&dp_true) * v_body);
            assert_relative_eq!(q_true * v_body, expected, epsilon = 1e-14);
        }
    }

    #[test]
    fn rejects_out_of_range_parameters() {
        assert!(Grp::new(1.5, 4.0).is_err());
        assert!(Grp::new(-0.1, 4.0).is_err());
        assert!(Grp::new(1.0, 0.0).is_err());
        assert!(Grp::new(1.0, f64::NAN).is_err());
    }

    proptest! {
        #[test]
        fn grp_round_trip(x in -2.0..2.0f64, y in -2.0..2.0f64, z in -2.0..2.0f64, gi in 0usize..4) {
            let g = grps()[gi];
            let dp = Vector3::new(x, y, z);
            let dq = g.to_quaternion(&dp);
            prop_assert!((dq.as_ref().norm() - 1.0).abs() < 1e-12);
            prop_assert!(dq.w >= 0.0 || dp.norm() > g.f());
            let back = g.from_quaternion(&dq);
            // GRPs are unique only for δq4 ≥ 0; compare rotations otherwise.
            let dq2 = g.to_quaternion(&back);
            prop_assert!(dq2.angle_to(&dq) < 1e-10);
            if dq.w >= 0.0 {
                prop_assert!((back - dp).norm() < 1e-10 * (1.0 + dp.norm()));
            }
        }

        #[test]
        fn quaternion_round_trip(r in -1.0..1.0f64, p in -1.0..1.0f64, yw in -3.0..3.0f64, gi in 0usize..3) {
            let g = grps()[gi]; // a > 0: finite everywhere
            let dq = UnitQuaternion::from_euler_angles(r, p, yw);
            let back = g.to_quaternion(&g.from_quaternion(&dq));
            prop_assert!(back.angle_to(&dq) < 1e-10);
        }
    }
}
