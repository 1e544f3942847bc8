//! The filter's initial estimate: the *planned* initial state (the guidance reference at t = 0:
//! the base where the mission plan puts it, the EE where the nominal arm would place it) moved
//! by seeded draws of the scenario's `[filter.initial_sigma]`, with the matching covariance.
//! Nothing of the truth: the true base starts on the plan, the true EE off it by the arm's
//! calibration errors (≈ 6 mm), which the initial covariance covers.

use crate::NavError;
use crate::dynamics::NavModel;
use crate::usque::{FilterConfig, Mat24};
use crate::{BodyMotion, Filter, NavState};
use nalgebra::{UnitQuaternion, Vector3};
use rand_distr::{Distribution, StandardNormal};
use smsnav_config::Scenario;
use smsnav_config::random::{Stream, stream};
use smsnav_gnc::Guidance;
use smsnav_multibody::{BaseKind, Model};
use std::sync::Arc;

/// The planned state at `t_s` (guidance reference; rates by central differences over ±5 ms).
pub fn planned_state(guidance: &Guidance, t_s: f64) -> NavState {
    let pose = |t: f64| {
        let b = guidance.base(t);
        let base = b.motion.pose();
        (b, base * guidance.base_from_tool(t))
    };
    let h = 5e-3;
    let (b, ee) = pose(t_s);
    let (_, ee_p) = pose(t_s + h);
    let (_, ee_m) = pose(t_s - h);
    let w_ee = (ee_m.rotation.inverse() * ee_p.rotation).scaled_axis() / (2.0 * h);
    NavState {
        base: b.motion,
        ee: BodyMotion {
            q_lvlh_from_body: ee.rotation,
            r_lvlh: ee.translation.vector,
            omega_body: w_ee,
            v_lvlh: (ee_p.translation.vector - ee_m.translation.vector) / (2.0 * h),
        },
    }
}

/// The planned initial state of `scenario`.
pub fn planned_initial_state(scenario: &Scenario) -> Result<NavState, NavError> {
    let robot = Model::from_urdf_file(&scenario.urdf_path, BaseKind::Floating)
        .map_err(|e| NavError::Model(e.to_string()))?;
    let guidance = Guidance::new(scenario, &robot).map_err(|e| NavError::Model(e.to_string()))?;
    Ok(planned_state(&guidance, 0.0))
}

/// 1σ of the initial error states (GRP units for attitude).
pub fn initial_sigma(scenario: &Scenario) -> [f64; 24] {
    let f = &scenario.file.filter;
    let s = &f.initial_sigma;
    let att = s.attitude_deg.to_radians() * f.grp_f / (2.0 * (f.grp_a + 1.0));
    let block = [
        att,
        att,
        att,
        s.position_m,
        s.position_m,
        s.position_m,
        s.rate_deg_s.to_radians(),
        s.rate_deg_s.to_radians(),
        s.rate_deg_s.to_radians(),
        s.velocity_m_s,
        s.velocity_m_s,
        s.velocity_m_s,
    ];
    std::array::from_fn(|i| block[i % 12])
}

/// `center` moved by a draw of the initial dispersion (stream `FilterInit`, `index`: the
/// Monte-Carlo run; 0 for a single run). Attitudes: a body-frame rotation of N(0, σ²) per axis.
pub fn dispersed(scenario: &Scenario, center: &NavState, index: u64) -> NavState {
    let s = &scenario.file.filter.initial_sigma;
    let mut rng = stream(scenario.file.run.seed, Stream::FilterInit, index);
    let mut v3 = |sigma: f64| {
        let mut d = || -> f64 { StandardNormal.sample(&mut rng) };
        Vector3::new(d(), d(), d()) * sigma
    };
    let mut body = |b: &BodyMotion| BodyMotion {
        q_lvlh_from_body: b.q_lvlh_from_body
            * UnitQuaternion::from_scaled_axis(v3(s.attitude_deg.to_radians())),
        r_lvlh: b.r_lvlh + v3(s.position_m),
        omega_body: b.omega_body + v3(s.rate_deg_s.to_radians()),
        v_lvlh: b.v_lvlh + v3(s.velocity_m_s),
    };
    let base = body(&center.base);
    let ee = body(&center.ee);
    NavState { base, ee }
}

/// The filter every run starts with: the dispersed planned state (run `index`) at t = 0 with
/// the initial covariance.
pub fn initial_filter(scenario: &Scenario, index: u64) -> Result<Filter, NavError> {
    let cfg = FilterConfig::from_scenario(scenario)?;
    let model = NavModel::new(scenario, cfg.step_ns / 2)?;
    let x0 = dispersed(scenario, &planned_initial_state(scenario)?, index);
    let sigma = initial_sigma(scenario);
    let p0 = Mat24::from_diagonal(&nalgebra::SVector::<f64, 24>::from_fn(|i, _| {
        sigma[i] * sigma[i]
    }));
    Ok(Filter::new(cfg, Arc::new(model), 0, x0, &p0))
}
