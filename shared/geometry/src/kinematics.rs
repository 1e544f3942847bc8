//! Quaternion kinematics for `q_ref_from_body` with the angular rate in body axes
//! (paper eq. (3), `q̇ = ½ [ω; 0] ⊗ q` in Shuster's convention, translated in [`crate::shuster`]).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// `q̇ = ½ q * (0, ω_body)` for `q = q_ref_from_body`, `ω_body` in rad/s (body axes).
pub fn quaternion_rate(q: &UnitQuaternion<f64>, omega_body: &Vector3<f64>) -> Quaternion<f64> {
    q.as_ref() * Quaternion::from_imag(*omega_body) * 0.5
}

/// Exact propagation over `dt_s` for a constant body rate: `q(t+dt) = q(t) * exp(½ ω dt)`.
pub fn integrate_body_rate(
    q: &UnitQuaternion<f64>,
    omega_body: &Vector3<f64>,
    dt_s: f64,
) -> UnitQuaternion<f64> {
    q * UnitQuaternion::from_scaled_axis(omega_body * dt_s)
}

/// Body angular rate from a quaternion and its derivative: `ω_body = 2 vec(q⁻¹ * q̇)`.
pub fn body_rate(q: &UnitQuaternion<f64>, q_dot: &Quaternion<f64>) -> Vector3<f64> {
    (q.as_ref().conjugate() * q_dot).imag() * 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rate_matches_finite_difference_of_exact_propagation() {
        let q = UnitQuaternion::from_euler_angles(0.4, 1.0, -2.0);
        let w = Vector3::new(0.03, -0.2, 0.07);
        let h = 1e-6;
        let qp = integrate_body_rate(&q, &w, h).into_inner();
        let qm = integrate_body_rate(&q, &w, -h).into_inner();
        let fd = (qp - qm) / (2.0 * h);
        assert_relative_eq!(fd, quaternion_rate(&q, &w), epsilon = 1e-9);
        assert_relative_eq!(body_rate(&q, &quaternion_rate(&q, &w)), w, epsilon = 1e-15);
    }

    #[test]
    fn rk4_of_the_rate_equation_converges_to_exact_solution() {
        // integrating q̇ = ½ q (0, ω) numerically reproduces q * exp(½ ω t)
        let q0 = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let w = Vector3::new(0.5, -0.3, 0.8);
        let (dt, n) = (0.01, 500);
        let mut q = q0.into_inner();
        let f = |q: &Quaternion<f64>| q * Quaternion::from_imag(w) * 0.5;
        for _ in 0..n {
            let k1 = f(&q);
            let k2 = f(&(q + k1 * (dt / 2.0)));
            let k3 = f(&(q + k2 * (dt / 2.0)));
            let k4 = f(&(q + k3 * dt));
            q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        }
        let exact = integrate_body_rate(&q0, &w, dt * n as f64);
        assert_relative_eq!(q, exact.into_inner(), epsilon = 1e-9);
        // a body-frame rate about body x keeps the body x axis fixed in the reference frame
        let wx = Vector3::new(0.7, 0.0, 0.0);
        let q1 = integrate_body_rate(&q0, &wx, 3.0);
        assert_relative_eq!(q1 * Vector3::x(), q0 * Vector3::x(), epsilon = 1e-14);
    }
}
