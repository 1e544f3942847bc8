//! Translation of the paper's Shuster (scalar-last, reference→body) quaternion algebra into the
//! project's Hamilton convention. The only place where Shuster's convention appears.
//!
//! Shuster: `q = [ϱ; q4]`, attitude matrix `A(q) = (q4² − |ϱ|²) I + 2ϱϱᵀ − 2 q4 [ϱ×]`
//! (Shuster 1993, eq. 161; Crassidis & Markley 2003, eq. 3), product with `A(q ⊗ p) = A(q) A(p)`.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// A quaternion in Shuster's convention, `[ϱ1, ϱ2, ϱ3, q4]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShusterQuat(pub [f64; 4]);

impl ShusterQuat {
    /// Shuster's attitude matrix `A(q)` (reference → body components).
    pub fn attitude_matrix(&self) -> Matrix3<f64> {
        let [x, y, z, w] = self.0;
        let rho = Vector3::new(x, y, z);
        Matrix3::identity() * (w * w - rho.norm_squared()) + 2.0 * rho * rho.transpose()
            - 2.0 * w * crate::skew(&rho)
    }

    /// Shuster's product `self ⊗ other`, with `A(q ⊗ p) = A(q) A(p)`
    /// (Crassidis & Markley 2003, eq. 4: `q ⊗ p = [p4 ϱq + q4 ϱp − ϱq × ϱp; q4 p4 − ϱq·ϱp]`).
    pub fn mul(&self, other: &ShusterQuat) -> ShusterQuat {
        let [qx, qy, qz, q4] = self.0;
        let [px, py, pz, p4] = other.0;
        let rq = Vector3::new(qx, qy, qz);
        let rp = Vector3::new(px, py, pz);
        let v = rq * p4 + rp * q4 - rq.cross(&rp);
        ShusterQuat([v.x, v.y, v.z, q4 * p4 - rq.dot(&rp)])
    }

    /// The Hamilton attitude `q_ref_from_body` carrying the same rotation (same four numbers).
    pub fn to_hamilton_ref_from_body(&self) -> UnitQuaternion<f64> {
        let [x, y, z, w] = self.0;
        UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z))
    }

    /// The Shuster quaternion of the attitude whose Hamilton form is `q_ref_from_body`.
    pub fn from_hamilton_ref_from_body(q: &UnitQuaternion<f64>) -> ShusterQuat {
        ShusterQuat(crate::quat_to_xyzw(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn assert_same(a: [f64; 4], b: [f64; 4], eps: f64) {
        for (x, y) in a.iter().zip(b.iter()) {
            assert_relative_eq!(x, y, epsilon = eps);
        }
    }

    fn sample(i: usize) -> UnitQuaternion<f64> {
        let k = i as f64;
        UnitQuaternion::from_euler_angles(0.3 + k, -1.1 + 0.7 * k, 2.0 - 0.4 * k)
    }

    #[test]
    fn attitude_matrix_is_transpose_of_hamilton_rotation() {
        for i in 0..5 {
            let q = sample(i);
            let s = ShusterQuat::from_hamilton_ref_from_body(&q);
            // A maps reference → body, the Hamilton rotation maps body → reference.
            assert_relative_eq!(
                s.attitude_matrix(),
                q.to_rotation_matrix().matrix().transpose(),
                epsilon = 1e-14
            );
        }
    }

    #[test]
    fn shuster_product_is_reversed_hamilton_product() {
        for i in 0..5 {
            let (q, p) = (sample(i), sample(i + 7));
            let sq = ShusterQuat::from_hamilton_ref_from_body(&q);
            let sp = ShusterQuat::from_hamilton_ref_from_body(&p);
            let prod = sq.mul(&sp);
            // A(q ⊗ p) = A(q) A(p)
            assert_relative_eq!(
                prod.attitude_matrix(),
                sq.attitude_matrix() * sp.attitude_matrix(),
                epsilon = 1e-13
            );
            // q ⊗ p (Shuster) = p * q (Hamilton), same numbers.
            assert_same(prod.0, crate::quat_to_xyzw(&(p * q)), 1e-14);
        }
    }

    #[test]
    fn paper_kinematics_match_hamilton_kinematics() {
        // Paper eq. (3): q̇ = ½ [ω; 0] ⊗ q with ω in body axes.
        let omega = Vector3::new(0.02, -0.05, 0.11);
        for i in 0..5 {
            let q = sample(i);
            let s = ShusterQuat::from_hamilton_ref_from_body(&q);
            let w = ShusterQuat([omega.x, omega.y, omega.z, 0.0]).mul(&s);
            let h = crate::kinematics::quaternion_rate(&q, &omega);
            assert_same(w.0.map(|x| 0.5 * x), [h.i, h.j, h.k, h.w], 1e-15);
        }
    }

    #[test]
    fn shuster_error_is_right_multiplied_hamilton_error() {
        // Crassidis & Markley: δq = q ⊗ q̂⁻¹. In Hamilton numbers: δq = q̂⁻¹ * q.
        let (q, qhat) = (sample(1), sample(2));
        let sq = ShusterQuat::from_hamilton_ref_from_body(&q);
        let sqhat_inv = ShusterQuat::from_hamilton_ref_from_body(&qhat.inverse());
        let dq_s = sq.mul(&sqhat_inv);
        assert_same(dq_s.0, crate::quat_to_xyzw(&(qhat.inverse() * q)), 1e-14);
    }
}
