//! The target's orbit as the filter knows it: the LVLH frame (rotation, ω, ω̇) and the target's
//! inertial state on a fixed time grid, propagated once from the scenario's orbital elements
//! with the scenario's gravity model (the target's orbit is known, as in the paper). Every time
//! the filter evaluates its dynamics at lies on this grid (half the integration step), so a
//! restarted estimator sees exactly the same frames.

use crate::NavError;
use nalgebra::{Matrix3, Vector3};
use smsnav_orbit::{Environment, Gravity, LvlhFrame, TargetOrbit};

/// One grid point.
#[derive(Debug, Clone, Copy)]
pub struct FrameAt {
    /// LVLH frame and its motion.
    pub frame: LvlhFrame,
    /// Target inertial position, m.
    pub r_target: Vector3<f64>,
}

/// LVLH frames on the grid `k × step_ns`, k = 0 … duration / step.
#[derive(Debug, Clone)]
pub struct OrbitTable {
    step_ns: u64,
    frames: Vec<FrameAt>,
    gravity: Gravity,
}

impl OrbitTable {
    /// Propagates the scenario's target orbit (RK4 at `step_ns`) over `duration_ns`.
    pub fn new(
        scenario: &smsnav_config::Scenario,
        step_ns: u64,
        duration_ns: u64,
    ) -> Result<OrbitTable, NavError> {
        let env = Environment::from_scenario(scenario);
        let mut orbit = TargetOrbit::new(env.gravity, env.r0_inertial_m, env.v0_inertial_m_s);
        let n = duration_ns / step_ns + 1;
        let dt = step_ns as f64 * 1e-9;
        let mut frames = Vec::with_capacity(n as usize);
        for k in 0..n {
            if k > 0 {
                orbit.step(dt);
            }
            let frame = orbit
                .frame()
                .map_err(|e| NavError::Model(format!("target orbit: {e}")))?;
            frames.push(FrameAt {
                frame,
                r_target: orbit.r(),
            });
        }
        Ok(OrbitTable {
            step_ns,
            frames,
            gravity: env.gravity,
        })
    }

    /// The gravity model.
    pub fn gravity(&self) -> &Gravity {
        &self.gravity
    }

    /// The frame at `t_ns` (a grid time within the run).
    pub fn at(&self, t_ns: u64) -> Result<&FrameAt, NavError> {
        if !t_ns.is_multiple_of(self.step_ns) {
            return Err(NavError::MissingInput(format!(
                "orbit frame at {t_ns} ns is off the {} ns grid",
                self.step_ns
            )));
        }
        self.frames
            .get((t_ns / self.step_ns) as usize)
            .ok_or_else(|| {
                NavError::MissingInput(format!("orbit frame at {t_ns} ns is past the run"))
            })
    }

    /// Tidal tensor of the point-mass field at the target, LVLH axes, 1/s²:
    /// `∂Δg/∂ρ = μ/R³ (3 r̂ r̂ᵀ − I)` with `r̂ = −ẑ` (nadir is +z). The shift of every point's
    /// acceleration when the whole chaser moves by δρ (to first order).
    pub fn tidal_lvlh(&self, at: &FrameAt) -> Matrix3<f64> {
        let r = at.r_target.norm();
        let k = self.gravity.mu_m3_s2 / (r * r * r);
        Matrix3::from_diagonal(&Vector3::new(-k, -k, 2.0 * k))
    }
}
