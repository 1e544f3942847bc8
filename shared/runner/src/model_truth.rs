//! The filter's own model as the truth: the design-model check of the filter's mechanization.
//!
//! A filter is consistent (NEES in its χ² band) only against a truth its model describes. The
//! plant's truth is not such a truth: flexible geared joints, calibration errors and a common
//! realization of both in every run of a campaign. Here the base and the EE instead follow the
//! filter's process model (eq. 3: the nominal rigid arm under the published commands and the
//! encoder readings the filter gets, the same orbit) from the planned initial state, driven by
//! white accelerations of the filter's own PSDs, drawn per run (stream `ProcessNoise`); the
//! cameras sit on the nominal mounts. The target, the Sun, the arm's joints (the base camera's
//! occlusion), the encoders and the commands stay the plant's. Against this truth the only
//! approximations left are the filter's own (unscented transform, GRP, RK4 step, gate), so its
//! NEES must sit in its band; a miss there is a filter bug, not a model mismatch.
//!
//! The model is integrated by RK4 at [`MODEL_TRUTH_STEP_NS`] (a tenth of the default filter
//! step, so the filter's own step error stays in the check), and the noise of each step is the
//! exact discretization of the white accelerations over it (`usque::process_noise24`), added
//! with `⊞` (GRP for attitude, as the filter's error states). Truth samples between grid points
//! are interpolated (nothing but the encoders reads them, and the encoders read the plant's
//! motors); camera frames and estimates must fall on the grid.

use crate::RunError;
use crate::initial::planned_initial_state;
use nalgebra::SVector;
use rand_distr::{Distribution, StandardNormal};
use smsnav_config::Scenario;
use smsnav_config::random::{Stream, stream};
use smsnav_geometry::quat_to_xyzw;
use smsnav_msgs::{Commands, TruthState};
use smsnav_nav::dynamics::NavModel;
use smsnav_nav::inputs::Inputs;
use smsnav_nav::usque::{FilterConfig, Mat24, process_noise24};
use smsnav_nav::{BodyMotion, Filter, NavState};
use smsnav_pipeline::EncoderStep;
use std::sync::Arc;

/// RK4 step of the model truth, ns (50 ms).
pub const MODEL_TRUTH_STEP_NS: u64 = 50_000_000;

/// The model-truth trajectory of run `s` (its seed draws the process noise and, through the
/// encoders, the joint readings) on the grid `k · MODEL_TRUTH_STEP_NS` over the plant's samples.
pub fn trajectory(
    s: &Scenario,
    samples: &[(TruthState, Commands)],
) -> Result<Vec<NavState>, RunError> {
    Ok(propagated(s, samples)?.0)
}

/// [`trajectory`] and the model it was propagated in.
fn propagated(
    s: &Scenario,
    samples: &[(TruthState, Commands)],
) -> Result<(Vec<NavState>, Arc<NavModel>), RunError> {
    let nav = |e: &dyn std::fmt::Display| RunError::Nav(format!("model truth: {e}"));
    let step = MODEL_TRUTH_STEP_NS;
    let on_grid = |what: &str, p: u64| {
        if p == 0 || p.is_multiple_of(step) {
            Ok(())
        } else {
            Err(RunError::Nav(format!(
                "model truth: {what} = {p} ns is not a multiple of its {step} ns step"
            )))
        }
    };
    on_grid("camera period (base)", s.camera_period_ns[0])?;
    on_grid("camera period (EE)", s.camera_period_ns[1])?;
    on_grid("filter output period", s.filter_output_period_ns)?;
    on_grid("filter step", s.filter_step_ns)?;
    // the filter's inputs exactly as it gets them
    let mut inputs = Inputs::new(s.n_joints);
    let mut encoders = EncoderStep::new(s);
    for (k, (ts, cmd)) in samples.iter().enumerate() {
        inputs.push_commands(cmd).map_err(|e| nav(&e))?;
        if let Some(j) = encoders
            .on_truth(ts, k + 1 == samples.len())
            .map_err(|e| RunError::Sensors(e.to_string()))?
        {
            inputs.push_joints(&j).map_err(|e| nav(&e))?;
        }
    }
    let end_ns = samples.last().map_or(0, |(t, _)| t.header.t_sim_ns);
    let mut ms = s.clone();
    ms.filter_step_ns = step;
    let cfg = FilterConfig::from_scenario(&ms).map_err(|e| nav(&e))?;
    let model = Arc::new(NavModel::new(&ms, step / 2).map_err(|e| nav(&e))?);
    let x0 = planned_initial_state(s)?;
    let q = process_noise24(&cfg.psd, step as f64 * 1e-9, &cfg.grp);
    let grp = cfg.grp;
    let mut filter = Filter::new(cfg, Arc::clone(&model), 0, x0, &Mat24::zeros());
    let mut rng = stream(s.file.run.seed, Stream::ProcessNoise, 0);
    let mut x = [x0];
    let mut out = vec![x0];
    let mut t = 0;
    while t + step <= end_ns {
        filter
            .propagate_states(&mut x, t, t + step, &inputs)
            .map_err(|e| nav(&e))?;
        x[0] = x[0].perturbed(&grp, &white_acceleration_draw(&q, &mut rng));
        t += step;
        out.push(x[0]);
    }
    Ok((out, model))
}

/// A draw of the error state with covariance `q` (the 2 × 2 blocks per axis of
/// `process_noise24`: attitude–rate and position–velocity; a zero PSD draws zeros).
fn white_acceleration_draw(q: &Mat24, rng: &mut impl rand::Rng) -> SVector<f64, 24> {
    use smsnav_msgs::error_state as es;
    let mut e = SVector::<f64, 24>::zeros();
    for (a, b) in [
        (es::BASE_ATTITUDE, es::BASE_RATE),
        (es::BASE_POSITION, es::BASE_VELOCITY),
        (es::EE_ATTITUDE, es::EE_RATE),
        (es::EE_POSITION, es::EE_VELOCITY),
    ] {
        for k in 0..3 {
            let (i, j) = (a + k, b + k);
            let (z1, z2): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
            if q[(i, i)] > 0.0 {
                // lower Cholesky factor of [[q_ii, q_ij], [q_ij, q_jj]]
                let l11 = q[(i, i)].sqrt();
                let l21 = q[(i, j)] / l11;
                let l22 = (q[(j, j)] - l21 * l21).max(0.0).sqrt();
                e[i] = l11 * z1;
                e[j] = l21 * z1 + l22 * z2;
            }
        }
    }
    e
}

/// `a` and `b` blended at `s ∈ [0, 1]` (linear, attitude by normalized linear interpolation).
fn blend(a: &NavState, b: &NavState, s: f64) -> NavState {
    let body = |a: &BodyMotion, b: &BodyMotion| BodyMotion {
        q_lvlh_from_body: a.q_lvlh_from_body.nlerp(&b.q_lvlh_from_body, s),
        r_lvlh: a.r_lvlh.lerp(&b.r_lvlh, s),
        omega_body: a.omega_body.lerp(&b.omega_body, s),
        v_lvlh: a.v_lvlh.lerp(&b.v_lvlh, s),
    };
    NavState {
        base: body(&a.base, &b.base),
        ee: body(&a.ee, &b.ee),
    }
}

/// The plant's `samples` with base, EE and camera poses replaced by the model truth of run `s`.
pub fn replace(
    s: &Scenario,
    samples: &[(TruthState, Commands)],
) -> Result<Vec<(TruthState, Commands)>, RunError> {
    // the camera mounts of the model the trajectory was propagated in
    let (traj, model) = propagated(s, samples)?;
    let mut out = Vec::with_capacity(samples.len());
    for (ts, cmd) in samples {
        let t = ts.header.t_sim_ns;
        let k = (t / MODEL_TRUTH_STEP_NS) as usize;
        let x = match traj.get(k + 1) {
            Some(next) => blend(
                &traj[k],
                next,
                (t % MODEL_TRUTH_STEP_NS) as f64 / MODEL_TRUTH_STEP_NS as f64,
            ),
            None => traj[k.min(traj.len() - 1)],
        };
        let mut m = *ts;
        m.base = smsnav_nav::body_to_msg(&x.base);
        m.ee = smsnav_nav::body_to_msg(&x.ee);
        for c in 0..2 {
            let p = model.camera_pose(&x, c);
            m.r_cam_lvlh_m[c] = p.translation.vector.into();
            m.q_lvlh_from_cam_xyzw[c] = quat_to_xyzw(&p.rotation);
        }
        out.push((m, *cmd));
    }
    Ok(out)
}
