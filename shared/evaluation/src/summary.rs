//! The figures of a run (`summary.json`): the same function serves `smsnav estimate` and the
//! logger.

use crate::output::{Row, RunOutput};
use serde::Serialize;
use smsnav_msgs::{
    EST_FLAG_COVARIANCE_REPAIRED, EST_FLAG_DEGRADED, EST_FLAG_INCONSISTENT, EST_FLAG_REACQUIRED,
    EST_FLAG_UPDATE_REFUSED, EST_FLAG_UPDATED,
};
use smsnav_nav::usque::{Z_975, chi2_quantile};
use std::fmt::Write as _;

/// Errors of one body over a window.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BodyFigures {
    /// RMS position error, mm.
    pub rms_position_mm: f64,
    /// RMS attitude error, deg.
    pub rms_attitude_deg: f64,
    /// Largest position error, mm.
    pub max_position_mm: f64,
    /// Largest attitude error, deg.
    pub max_attitude_deg: f64,
}

/// The run's figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// Window of the RMS figures, s (the last 200 s).
    pub window_s: [f64; 2],
    /// Base.
    pub base: BodyFigures,
    /// EE.
    pub ee: BodyFigures,
    /// EE pose from the estimated base and nominal kinematics of the encoders.
    pub kinematic_ee: BodyFigures,
    /// Kinematic-reconstruction RMS position error over the filter's.
    pub kinematic_over_filter_position: f64,
    /// Share of estimates after 60 s with each error component inside ±3σ (error-state order).
    pub inside_3sigma: Vec<f64>,
    /// Smallest of those shares.
    pub inside_3sigma_min: f64,
    /// Mean NIS over the updates.
    pub mean_nis: f64,
    /// Mean degrees of freedom of the updates.
    pub mean_nis_dof: f64,
    /// 95 % band of the mean NIS (χ² of the summed degrees of freedom over the updates).
    pub mean_nis_band: [f64; 2],
    /// Updates.
    pub updates: u64,
    /// Estimates published.
    pub estimates: u64,
    /// Features per frame, mean, per camera.
    pub mean_features: [f64; 2],
    /// Frames without any feature.
    pub frames_without_features: u64,
    /// Features refused by the filter (non-finite, unknown, gated), summed over the updates.
    pub rejected_features: u64,
    /// Failed filter steps (`None` where they are not known: the logger sees only what was
    /// published).
    pub failed_steps: Option<u64>,
    /// Joint readings with a joint held as a stuck encoder (`None` in the logger, as above).
    pub stuck_joint_readings: Option<u64>,
    /// Estimates whose flags report a covariance repair.
    pub covariance_repairs: u64,
    /// Estimates flagged inconsistent (NIS above its bound for too long).
    pub inconsistent_estimates: u64,
    /// Estimates flagged degraded (a camera without accepted features for several frames).
    pub degraded_estimates: u64,
    /// Updates that re-acquired a camera locked out by the gate.
    pub reacquisitions: u64,
    /// Updates refused (innovation covariance not positive definite).
    pub refused_updates: u64,
    /// What happened during the run (faults, restarts, flags), one line each; empty in-process.
    pub events: Vec<String>,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// Mean wall time of one filter cycle (1 s of propagation + update), ms.
    pub mean_cycle_ms: f64,
    /// Longest cycle, ms.
    pub max_cycle_ms: f64,
    /// The bounds (when computed).
    pub bound: Option<BoundFigures>,
    /// A calibrated filter's calibration against the truth's.
    pub calibration: Option<CalibrationFigures>,
    /// The closed loop's figures (`None` in open loop).
    pub control: Option<ControlFigures>,
    /// Mean of the normalized innovations (ν/√s per pixel axis) over every accepted feature.
    pub innovation_mean_normalized: f64,
    /// Their standard deviation (1 for a consistent filter).
    pub innovation_std_normalized: f64,
    /// Normalized autocorrelation at lags 1–10 (updates), averaged over the per-feature series
    /// (camera, marker, axis) with at least 50 samples (the paper's Fig. 7).
    pub innovation_autocorrelation: Vec<f64>,
}

/// A closed-loop run's figures, judged on the truth.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct ControlFigures {
    /// Time the controller declared capture on its estimate, s.
    pub captured_s: Option<f64>,
    /// The true EE against the grasp pose then: mm, deg, mm/s, deg/s.
    pub truth_at_capture: Option<[f64; 4]>,
    /// First time the true EE met the capture condition for the hold time, s.
    pub truth_captured_s: Option<f64>,
    /// The true EE against the grasp pose at the end of the run: mm, deg, mm/s, deg/s.
    pub truth_at_end: [f64; 4],
    /// RMS of the true EE's error against the approach goal over the final approach
    /// (stand-off going to zero): mm, deg.
    pub approach_rms: [f64; 2],
    /// Largest of them: mm, deg.
    pub approach_max: [f64; 2],
    /// ∫|F| dt of the base's commanded force, N·s; ∫|τ| dt of its torque, N·m·s.
    pub base_impulse: [f64; 2],
    /// Time in hold, s.
    pub hold_s: f64,
}

/// The figures of a closed-loop track.
pub fn control_figures(c: &crate::output::ControlTrack) -> ControlFigures {
    let si = |e: &[f64; 4]| [e[0] * 1e3, e[1].to_degrees(), e[2] * 1e3, e[3].to_degrees()];
    let [_, t1, t2] = c.grasp_times_s;
    let approach: Vec<&[f64; 2]> = c
        .rows
        .iter()
        .filter(|r| r.0 >= t1 && r.0 <= t2)
        .map(|r| &r.2)
        .collect();
    let rms = |k: usize| {
        (approach.iter().map(|e| e[k] * e[k]).sum::<f64>() / approach.len().max(1) as f64).sqrt()
    };
    let max = |k: usize| approach.iter().fold(0.0f64, |a, e| a.max(e[k]));
    ControlFigures {
        captured_s: c.captured_ns.map(|t| t as f64 * 1e-9),
        truth_at_capture: c.truth_at_capture.as_ref().map(si),
        truth_captured_s: c.truth_captured_ns.map(|t| t as f64 * 1e-9),
        truth_at_end: c.rows.last().map_or([f64::NAN; 4], |r| si(&r.3)),
        approach_rms: [rms(0) * 1e3, rms(1).to_degrees()],
        approach_max: [max(0) * 1e3, max(1).to_degrees()],
        base_impulse: c.base_impulse,
        hold_s: c.hold_samples as f64 * c.truth_period_s,
    }
}

/// Normalized innovations per (camera, marker, axis), in time order.
fn innovation_series(run: &RunOutput) -> std::collections::BTreeMap<(u32, u32, usize), Vec<f64>> {
    let mut m = std::collections::BTreeMap::new();
    for (_, items) in &run.innovations {
        for i in items.iter().filter(|i| i.accepted == 1) {
            for (axis, (nu, s)) in [(i.nu_px[0], i.s_px2[0]), (i.nu_px[1], i.s_px2[2])]
                .into_iter()
                .enumerate()
            {
                if s > 0.0 {
                    m.entry((i.camera, i.marker_id, axis))
                        .or_insert_with(Vec::new)
                        .push(nu / s.sqrt());
                }
            }
        }
    }
    m
}

/// (mean, std, autocorrelation at lags 1–10) of the normalized innovations.
pub fn innovation_whiteness(run: &RunOutput) -> (f64, f64, Vec<f64>) {
    let series = innovation_series(run);
    let all: Vec<f64> = series.values().flatten().copied().collect();
    let n = all.len().max(1) as f64;
    let mean = all.iter().sum::<f64>() / n;
    let std = (all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    let long: Vec<&Vec<f64>> = series.values().filter(|v| v.len() >= 50).collect();
    let rho = (1..=10)
        .map(|k| {
            let mut acc = 0.0;
            for v in &long {
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let d: Vec<f64> = v.iter().map(|x| x - m).collect();
                let den: f64 = d.iter().map(|x| x * x).sum();
                let num: f64 = d.windows(k + 1).map(|w| w[0] * w[k]).sum();
                acc += num / den.max(1e-300);
            }
            acc / long.len().max(1) as f64
        })
        .collect();
    (mean, std, rho)
}

/// A calibrated filter's calibration parameters against the truth's (`nav::arm` layout: the
/// zero offsets, then the joint-origin offsets).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CalibrationFigures {
    /// Per parameter, the share of updates after 60 s with its error inside ±3σ.
    pub inside_3sigma: Vec<f64>,
    /// Smallest of those shares.
    pub inside_3sigma_min: f64,
    /// At the end, per parameter, |error| / σ.
    pub end_error_over_sigma: Vec<f64>,
    /// At the end, per parameter, σ / prior σ.
    pub end_sigma_over_prior: Vec<f64>,
    /// Median of `end_sigma_over_prior` over the zero offsets, the origin offsets and the
    /// camera mounts (NaN without mount states).
    pub end_sigma_over_prior_median: [f64; 3],
    /// RMS error at the end over the truth's RMS (the error left of the calibration errors),
    /// zero offsets, origin offsets, camera mounts.
    pub end_rms_error_over_truth: [f64; 3],
}

/// Consistency counts start here (the convergence transient before it), ns.
const CONSISTENCY_FROM_NS: u64 = 60_000_000_000;

/// Per component `k < n`, the share of `frames` whose error is inside ±3σ (`at(frame, k)` =
/// (error, 1σ)); 0 without frames.
fn shares_inside_3sigma<T>(
    frames: &[T],
    n: usize,
    at: impl Fn(&T, usize) -> (f64, f64),
) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let ok = frames
                .iter()
                .filter(|f| {
                    let (e, sd) = at(f, k);
                    e.abs() <= 3.0 * sd
                })
                .count();
            ok as f64 / frames.len().max(1) as f64
        })
        .collect()
}

/// The calibration figures of a run's track.
pub fn calibration_figures(c: &crate::output::CalibrationTrack) -> Option<CalibrationFigures> {
    let (_, end, end_sd) = c.rows.last()?;
    let n = c.truth.len();
    // the arm's 4 per joint, then the camera mounts', if any
    let nj = c.n_joints;
    let na = 4 * nj;
    let after: Vec<_> = c
        .rows
        .iter()
        .filter(|r| r.0 >= CONSISTENCY_FROM_NS)
        .collect();
    let inside = shares_inside_3sigma(&after, n, |(_, x, sd), k| (x[k] - c.truth[k], sd[k]));
    let over_prior: Vec<f64> = (0..n).map(|k| end_sd[k] / c.prior_sigma[k]).collect();
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    // in units of each parameter's prior σ (the mounts mix radians and metres)
    let rms_ratio = |r: std::ops::Range<usize>| {
        let u = |k: usize| c.prior_sigma[k];
        let e: f64 = r
            .clone()
            .map(|k| ((end[k] - c.truth[k]) / u(k)).powi(2))
            .sum();
        let t: f64 = r.clone().map(|k| (c.truth[k] / u(k)).powi(2)).sum();
        if r.is_empty() {
            f64::NAN
        } else {
            (e / t.max(1e-300)).sqrt()
        }
    };
    Some(CalibrationFigures {
        inside_3sigma_min: inside.iter().copied().fold(1.0, f64::min),
        inside_3sigma: inside,
        end_error_over_sigma: (0..n)
            .map(|k| (end[k] - c.truth[k]).abs() / end_sd[k])
            .collect(),
        end_sigma_over_prior_median: [
            median(&over_prior[..nj]),
            median(&over_prior[nj..na]),
            median(&over_prior[na..]),
        ],
        end_sigma_over_prior: over_prior,
        end_rms_error_over_truth: [rms_ratio(0..nj), rms_ratio(nj..na), rms_ratio(na..n)],
    })
}

/// What the measurements allow, and how close the filter comes (RMS over the window of each
/// body's √trace of its position and attitude blocks; `nav::bound` for what each assumes).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BoundFigures {
    /// (a) The information limit (true robot, zero process noise): base (mm, deg).
    pub limit_base: [f64; 2],
    /// Same, EE.
    pub limit_ee: [f64; 2],
    /// (a) computed the batch way over the recursion: base position, base attitude, EE
    /// position, EE attitude (1 where the two computations agree).
    pub limit_batch_over_recursive: [f64; 4],
    /// (a) with each body on its own (the EE's dependence on the base cut): base (mm, deg).
    pub independent_base: [f64; 2],
    /// Same, EE.
    pub independent_ee: [f64; 2],
    /// (b) The limit of a filter that must learn the arm's calibration: base (mm, deg).
    pub learn_base: [f64; 2],
    /// Same, EE.
    pub learn_ee: [f64; 2],
    /// (c) The bound of the filter's assumed noise (its nominal model and PSDs; an estimator
    /// can beat it, it is no lower bound): base (mm, deg).
    pub filter_noise_base: [f64; 2],
    /// Same, EE.
    pub filter_noise_ee: [f64; 2],
    /// Filter RMS error / (b): base position, base attitude, EE position, EE attitude.
    pub efficiency: [f64; 4],
    /// Filter RMS error / (a), same order.
    pub efficiency_limit: [f64; 4],
    /// (b) at the end: the calibration parameters' σ over their prior σ, median over the zero
    /// offsets and over the joint-origin offsets, and the smallest of all.
    pub learn_param_sigma_over_prior: [f64; 3],
    /// Constant pose offset from the window's frames: base (mm, deg).
    pub offset_window_base: [f64; 2],
    /// Same, EE.
    pub offset_window_ee: [f64; 2],
    /// Constant pose offset from every frame: base (mm, deg).
    pub offset_run_base: [f64; 2],
    /// Same, EE.
    pub offset_run_ee: [f64; 2],
    /// One frame alone, median over frames with ≥ 3 markers: base (mm, deg).
    pub single_frame_base: [f64; 2],
    /// Same, EE.
    pub single_frame_ee: [f64; 2],
    /// A calibrated filter's own structure (`nav::bound::KinematicBounds`).
    pub kinematic: Option<KinematicFigures>,
}

/// The bounds of a calibrated filter's structure (the EE the base's kinematic output), RMS
/// over the window as in [`BoundFigures`].
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KinematicFigures {
    /// The calibration known: base (mm, deg).
    pub known_base: [f64; 2],
    /// Same, EE.
    pub known_ee: [f64; 2],
    /// (b) of the calibrated filter, calibration unknown with its prior: base (mm, deg).
    pub learn_base: [f64; 2],
    /// Same, EE.
    pub learn_ee: [f64; 2],
    /// As (b) with the filter's own process noise (not a lower bound): base (mm, deg).
    pub filter_noise_base: [f64; 2],
    /// Same, EE.
    pub filter_noise_ee: [f64; 2],
    /// Batch over recursion: known (base pos, base att, EE pos, EE att), then learn.
    pub batch_over_recursive: [f64; 8],
    /// Filter RMS error / (b): base position, base attitude, EE position, EE attitude.
    pub efficiency: [f64; 4],
    /// (b) at the end: σ over prior, median over zero offsets, over origin offsets, smallest
    /// of all (the camera mounts' included).
    pub param_sigma_over_prior: [f64; 3],
    /// The efficient estimator on this run's own draw (`nav::bound::Realized`), where the
    /// measured pixels were known.
    pub realized: Option<RealizedFigures>,
}

/// RMS over the window of the errors the efficient estimator of the calibrated structure makes
/// of the run's own pixel noise and initial error (`nav::bound::Realized`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RealizedFigures {
    /// The calibration known: base (mm, deg).
    pub known_base: [f64; 2],
    /// Same, EE.
    pub known_ee: [f64; 2],
    /// The calibration unknown (the estimator whose covariance is (b)): base (mm, deg).
    pub learn_base: [f64; 2],
    /// Same, EE.
    pub learn_ee: [f64; 2],
    /// Batch over recursion: known (base pos, base att, EE pos, EE att), then learn.
    pub batch_over_recursive: [f64; 8],
    /// Filter RMS error / the realized learn RMS (the filter's efficiency on its own draw):
    /// base position, base attitude, EE position, EE attitude.
    pub efficiency: [f64; 4],
    /// The realized learn RMS / (b): how lucky the draw was for an efficient estimator.
    pub draw_over_bound: [f64; 4],
    /// The filter's own gains with its model exact (its process noise, the truth's robot):
    /// base (mm, deg).
    pub filter_noise_base: [f64; 2],
    /// Same, EE.
    pub filter_noise_ee: [f64; 2],
    /// Filter RMS error / that: base position, base attitude, EE position, EE attitude.
    pub filter_over_filter_noise: [f64; 4],
    /// RMS of the filter's error minus that estimator's, frame by frame (what the filter's
    /// model mismatch and its linearization at its estimate add): base (mm, deg).
    pub mismatch_base: [f64; 2],
    /// Same, EE.
    pub mismatch_ee: [f64; 2],
    /// The efficient estimator's own consistency on this draw: the smallest share, over the 24
    /// error states, of its frames after 60 s with the error inside ±3σ of the bound (b) (a
    /// consistent filter can be no more inside on this draw).
    pub inside_3sigma_min: f64,
    /// The same for its calibration parameters (the smallest share over them).
    pub params_inside_3sigma_min: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bound_figures(
    run: &RunOutput,
    grp: &smsnav_geometry::Grp,
    window: [f64; 2],
    fb: &BodyFigures,
    fe: &BodyFigures,
) -> Option<BoundFigures> {
    use smsnav_nav::bound::{error_rms, pose_bound, window_rms};
    let b = run.bounds.as_ref()?;
    let from_ns = (window[0] * 1e9).round() as u64;
    let units = |rows| window_rms(rows, from_ns, grp).map(|[p, a]| [p * 1e3, a.to_degrees()]);
    let [limit_base, limit_ee] = units(&b.limit);
    let [batch_base, batch_ee] = units(&b.limit_batch);
    let [independent_base, independent_ee] = units(&b.independent);
    let [learn_base, learn_ee] = units(&b.learn);
    let [filter_noise_base, filter_noise_ee] = units(&b.filter_noise);
    let ratio = |base: &[f64; 2], ee: &[f64; 2]| {
        [
            fb.rms_position_mm / base[0],
            fb.rms_attitude_deg / base[1],
            fe.rms_position_mm / ee[0],
            fe.rms_attitude_deg / ee[1],
        ]
    };
    let g = grp.per_radian();
    let fmt =
        |x: Option<(f64, f64)>| x.map_or([f64::NAN; 2], |(p, a)| [p * 1e3, (a / g).to_degrees()]);
    let mut window_info = [smsnav_nav::bound::Mat6::zeros(); 2];
    for r in b.offsets.iter().filter(|r| r.t_ns >= from_ns) {
        for (w, f) in window_info.iter_mut().zip(&r.frame_info) {
            *w += f;
        }
    }
    let last = b.offsets.last()?;
    let single = |body: usize| {
        let mut v: Vec<(f64, f64)> = b
            .offsets
            .iter()
            .filter_map(|r| pose_bound(&r.frame_info[body]))
            .filter(|(p, _)| p.is_finite() && *p < 10.0)
            .collect();
        if v.is_empty() {
            return [f64::NAN; 2];
        }
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let m = v[v.len() / 2];
        [m.0 * 1e3, (m.1 / g).to_degrees()]
    };
    let ratios: Vec<(bool, f64)> = b.learn.last().map_or(Vec::new(), |r| {
        b.learn_params
            .iter()
            .zip(&r.param_sigma)
            .map(|((name, prior), s)| (name.starts_with("zero"), s / prior))
            .collect()
    });
    let pick = |zero: bool| median(ratios.iter().filter(|r| r.0 == zero).map(|r| r.1).collect());
    let kinematic = b.kinematic.as_ref().map(|k| {
        let [known_base, known_ee] = units(&k.known);
        let [kb_base, kb_ee] = units(&k.known_batch);
        let [learn_base, learn_ee] = units(&k.learn);
        let [lb_base, lb_ee] = units(&k.learn_batch);
        let [noise_base, noise_ee] = units(&k.filter_noise);
        let over = |a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]| {
            [a[0] / c[0], a[1] / c[1], b[0] / d[0], b[1] / d[1]]
        };
        let [k0, k1, k2, k3] = over(kb_base, kb_ee, known_base, known_ee);
        let [l0, l1, l2, l3] = over(lb_base, lb_ee, learn_base, learn_ee);
        let n_joints = k.n_joints;
        let last: Vec<f64> = k.learn.last().map_or(Vec::new(), |r| r.param_sigma.clone());
        let prior = &k.prior_sigma;
        let ratio_of = |i: usize| last[i] / prior[i];
        let part = |r: std::ops::Range<usize>| median(r.map(ratio_of).collect());
        let realized = k.realized.as_ref().map(|r| {
            let rms = |e| error_rms(e, from_ns, grp).map(|[p, a]| [p * 1e3, a.to_degrees()]);
            let [known_base, known_ee] = rms(&r.known);
            let [kb_base, kb_ee] = rms(&r.known_batch);
            let [rl_base, rl_ee] = rms(&r.learn);
            let [lb_base, lb_ee] = rms(&r.learn_batch);
            let [k0, k1, k2, k3] = over(kb_base, kb_ee, known_base, known_ee);
            let [l0, l1, l2, l3] = over(lb_base, lb_ee, rl_base, rl_ee);
            let [rn_base, rn_ee] = rms(&r.filter_noise);
            // the filter's error (estimate ⊖ truth, as the bound's) less that estimator's, at
            // the frames where both are known
            let filter_errors: std::collections::HashMap<u64, smsnav_nav::state::ErrorVec> = run
                .rows
                .iter()
                .map(|row| (row.t_ns, row.est.error_from(&row.truth, grp)))
                .collect();
            let diff: Vec<(u64, smsnav_nav::state::ErrorVec)> = r
                .filter_noise
                .iter()
                .filter_map(|(t, e)| filter_errors.get(t).map(|f| (*t, f - e)))
                .collect();
            let [mismatch_base, mismatch_ee] = rms(&diff);
            // frames after the transient: (24 errors, parameter errors, the bound's row)
            let after: Vec<_> = r
                .learn
                .iter()
                .zip(&r.learn_params)
                .zip(&k.learn)
                .filter(|(((t, _), _), _)| *t >= CONSISTENCY_FROM_NS)
                .map(|(((_, e), c), row)| (e, c, row))
                .collect();
            let min = |v: Vec<f64>| v.into_iter().fold(1.0, f64::min);
            let inside_3sigma_min = min(shares_inside_3sigma(&after, 24, |(e, _, row), i| {
                (e[i], row.p[(i, i)].max(0.0).sqrt())
            }));
            let params_inside_3sigma_min = min(shares_inside_3sigma(
                &after,
                k.prior_sigma.len(),
                |(_, c, row), i| (c[i], row.param_sigma[i]),
            ));
            RealizedFigures {
                inside_3sigma_min,
                params_inside_3sigma_min,
                mismatch_base,
                mismatch_ee,
                filter_noise_base: rn_base,
                filter_noise_ee: rn_ee,
                filter_over_filter_noise: ratio(&rn_base, &rn_ee),
                efficiency: ratio(&rl_base, &rl_ee),
                draw_over_bound: over(rl_base, rl_ee, learn_base, learn_ee),
                batch_over_recursive: [k0, k1, k2, k3, l0, l1, l2, l3],
                known_base,
                known_ee,
                learn_base: rl_base,
                learn_ee: rl_ee,
            }
        });
        KinematicFigures {
            realized,
            filter_noise_base: noise_base,
            filter_noise_ee: noise_ee,
            efficiency: ratio(&learn_base, &learn_ee),
            batch_over_recursive: [k0, k1, k2, k3, l0, l1, l2, l3],
            param_sigma_over_prior: if last.len() == prior.len() && !last.is_empty() {
                [
                    part(0..n_joints),
                    part(n_joints..4 * n_joints),
                    (0..last.len()).map(ratio_of).fold(f64::NAN, f64::min),
                ]
            } else {
                [f64::NAN; 3]
            },
            known_base,
            known_ee,
            learn_base,
            learn_ee,
        }
    });
    Some(BoundFigures {
        kinematic,
        efficiency: ratio(&learn_base, &learn_ee),
        efficiency_limit: ratio(&limit_base, &limit_ee),
        limit_batch_over_recursive: [
            batch_base[0] / limit_base[0],
            batch_base[1] / limit_base[1],
            batch_ee[0] / limit_ee[0],
            batch_ee[1] / limit_ee[1],
        ],
        learn_param_sigma_over_prior: [
            pick(true),
            pick(false),
            ratios.iter().map(|r| r.1).fold(f64::NAN, f64::min),
        ],
        limit_base,
        limit_ee,
        independent_base,
        independent_ee,
        learn_base,
        learn_ee,
        filter_noise_base,
        filter_noise_ee,
        offset_window_base: fmt(pose_bound(&window_info[0])),
        offset_window_ee: fmt(pose_bound(&window_info[1])),
        offset_run_base: fmt(pose_bound(&last.offset_info[0])),
        offset_run_ee: fmt(pose_bound(&last.offset_info[1])),
        single_frame_base: single(0),
        single_frame_ee: single(1),
    })
}

/// Position error (m) and attitude error (rad) of `est` against `truth` for one body.
pub fn body_errors(
    truth: &smsnav_nav::BodyMotion,
    est_r: &nalgebra::Vector3<f64>,
    est_q: &nalgebra::UnitQuaternion<f64>,
) -> (f64, f64) {
    (
        (truth.r_lvlh - est_r).norm(),
        est_q.angle_to(&truth.q_lvlh_from_body),
    )
}

fn figures(errs: &[(f64, f64)]) -> BodyFigures {
    let n = errs.len().max(1) as f64;
    let rms = |f: &dyn Fn(&(f64, f64)) -> f64| {
        (errs.iter().map(|e| f(e).powi(2)).sum::<f64>() / n).sqrt()
    };
    let max = |f: &dyn Fn(&(f64, f64)) -> f64| errs.iter().map(f).fold(0.0, f64::max);
    BodyFigures {
        rms_position_mm: rms(&|e| e.0) * 1e3,
        rms_attitude_deg: rms(&|e| e.1).to_degrees(),
        max_position_mm: max(&|e| e.0) * 1e3,
        max_attitude_deg: max(&|e| e.1).to_degrees(),
    }
}

/// The error state of the truth relative to the estimate (the filter's parametrization).
pub fn error_state(r: &Row, grp: &smsnav_geometry::Grp) -> [f64; 24] {
    let e = r.truth.error_from(&r.est, grp);
    std::array::from_fn(|i| e[i])
}

/// The figures of `run` (`grp`: the filter's GRP parameters, for the error components).
pub fn summarize(run: &RunOutput, grp: &smsnav_geometry::Grp) -> Summary {
    let t_end = run.duration_s;
    let window = [(t_end - 200.0).max(0.0), t_end];
    let in_window = |r: &&Row| r.t_ns as f64 * 1e-9 >= window[0];
    let rows: Vec<&Row> = run.rows.iter().filter(in_window).collect();
    let base: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            body_errors(
                &r.truth.base,
                &r.est.base.r_lvlh,
                &r.est.base.q_lvlh_from_body,
            )
        })
        .collect();
    let ee: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| body_errors(&r.truth.ee, &r.est.ee.r_lvlh, &r.est.ee.q_lvlh_from_body))
        .collect();
    let kin: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            body_errors(
                &r.truth.ee,
                &r.kin_ee.translation.vector,
                &r.kin_ee.rotation,
            )
        })
        .collect();
    let after: Vec<&Row> = run
        .rows
        .iter()
        .filter(|r| r.t_ns >= CONSISTENCY_FROM_NS)
        .collect();
    let mut inside = vec![0.0; 24];
    for r in &after {
        let e = error_state(r, grp);
        for (k, x) in e.iter().enumerate() {
            if x.abs() <= r.sigma3[k] {
                inside[k] += 1.0;
            }
        }
    }
    // no estimate after 60 s (a short run): the shares are undefined (NaN, null in JSON)
    let na = if after.is_empty() {
        f64::NAN
    } else {
        after.len() as f64
    };
    inside.iter_mut().for_each(|x| *x /= na);
    let updates: Vec<&Row> = run
        .rows
        .iter()
        .filter(|r| r.flags & EST_FLAG_UPDATED != 0 && r.n_measurements > 0)
        .collect();
    let nu = updates.len() as f64;
    let dof: f64 = updates.iter().map(|r| r.n_measurements as f64).sum();
    let mean_nis = updates.iter().map(|r| r.nis).sum::<f64>() / nu.max(1.0);
    let band = if dof > 0.0 {
        [
            chi2_quantile(dof, -Z_975) / nu,
            chi2_quantile(dof, Z_975) / nu,
        ]
    } else {
        [0.0, 0.0]
    };
    let frames = run.visible.len().max(1) as f64;
    let count_flag = |f: u32| run.rows.iter().filter(|r| r.flags & f != 0).count() as u64;
    let (fb, fe) = (figures(&base), figures(&ee));
    let fk = figures(&kin);
    let bound = bound_figures(run, grp, window, &fb, &fe);
    let (innovation_mean_normalized, innovation_std_normalized, innovation_autocorrelation) =
        innovation_whiteness(run);
    Summary {
        bound,
        calibration: run.calibration.as_ref().and_then(calibration_figures),
        control: run.control.as_ref().map(control_figures),
        innovation_mean_normalized,
        innovation_std_normalized,
        innovation_autocorrelation,
        window_s: window,
        kinematic_over_filter_position: fk.rms_position_mm / fe.rms_position_mm.max(1e-12),
        base: fb,
        ee: fe,
        kinematic_ee: fk,
        inside_3sigma_min: if after.is_empty() {
            f64::NAN
        } else {
            inside.iter().copied().fold(1.0, f64::min)
        },
        inside_3sigma: inside,
        mean_nis,
        mean_nis_dof: dof / nu.max(1.0),
        mean_nis_band: band,
        updates: updates.len() as u64,
        estimates: run.rows.len() as u64,
        mean_features: [0, 1]
            .map(|c| run.visible.iter().map(|v| v.1[c] as f64).sum::<f64>() / frames),
        frames_without_features: run.visible.iter().filter(|v| v.1 == [0, 0]).count() as u64,
        rejected_features: run.rows.iter().map(|r| u64::from(r.n_rejected)).sum(),
        failed_steps: run.counters.map(|c| c.steps_failed),
        stuck_joint_readings: run.counters.map(|c| c.joints_stuck),
        covariance_repairs: count_flag(EST_FLAG_COVARIANCE_REPAIRED),
        inconsistent_estimates: count_flag(EST_FLAG_INCONSISTENT),
        degraded_estimates: count_flag(EST_FLAG_DEGRADED),
        reacquisitions: count_flag(EST_FLAG_REACQUIRED),
        refused_updates: count_flag(EST_FLAG_UPDATE_REFUSED),
        events: run.control.as_ref().map_or_else(Vec::new, |c| {
            c.events
                .iter()
                .map(|e| format!("{:8.2} s  {}", e.t_ns as f64 * 1e-9, e.text))
                .collect()
        }),
        wall_s: run.wall_s,
        real_time_factor: run.duration_s / run.wall_s.max(1e-9),
        mean_cycle_ms: run.filter_wall_s / (run.cycles.max(1) as f64) * 1e3,
        max_cycle_ms: run.max_cycle_s * 1e3,
    }
}

/// The short text table written beside `summary.json` (and printed by `smsnav estimate`).
pub fn text_table(s: &Summary) -> String {
    let mut t = String::new();
    let w = s.window_s[1] - s.window_s[0];
    let _ = writeln!(
        t,
        "RMS over the last {w:.0} s      position (mm)   attitude (deg)"
    );
    for (name, b) in [
        ("base (filter)", &s.base),
        ("EE (filter)", &s.ee),
        ("EE (kinematic)", &s.kinematic_ee),
    ] {
        let _ = writeln!(
            t,
            "  {name:<26} {:>12.2}   {:>12.4}",
            b.rms_position_mm, b.rms_attitude_deg
        );
    }
    let _ = writeln!(
        t,
        "kinematic / filter EE position: {:.2}",
        s.kinematic_over_filter_position
    );
    let _ = writeln!(
        t,
        "inside ±3σ after 60 s: min {:.3} over the 24 components",
        s.inside_3sigma_min
    );
    if let Some(c) = &s.control {
        let f4 = |e: &[f64; 4]| {
            format!(
                "{:.1} mm, {:.2}°, {:.1} mm/s, {:.3}°/s",
                e[0], e[1], e[2], e[3]
            )
        };
        match (c.captured_s, &c.truth_at_capture) {
            (Some(t_c), Some(e)) => {
                let _ = writeln!(
                    t,
                    "closed loop: capture declared at {t_c:.2} s; the true EE then {} from the grasp pose",
                    f4(e)
                );
            }
            _ => {
                let _ = writeln!(
                    t,
                    "closed loop: NO capture; the true EE at the end {} from the grasp pose",
                    f4(&c.truth_at_end)
                );
            }
        }
        let truth_capture = c
            .truth_captured_s
            .map_or("never".to_string(), |t| format!("at {t:.2} s"));
        let _ = writeln!(
            t,
            "  truth's own capture condition met {truth_capture}; approach tracking RMS {:.2} mm {:.3}° (max {:.2} mm {:.3}°); base ∫|F|dt {:.2} N·s, ∫|τ|dt {:.2} N·m·s; {:.1} s in hold",
            c.approach_rms[0],
            c.approach_rms[1],
            c.approach_max[0],
            c.approach_max[1],
            c.base_impulse[0],
            c.base_impulse[1],
            c.hold_s
        );
    }
    if let Some(c) = &s.calibration {
        let _ = writeln!(
            t,
            "calibration: inside ±3σ after 60 s min {:.3} over {} parameters; at the end σ/prior median {:.2} (zero offsets), {:.2} (origin offsets), RMS error/truth {:.2}, {:.2}",
            c.inside_3sigma_min,
            c.inside_3sigma.len(),
            c.end_sigma_over_prior_median[0],
            c.end_sigma_over_prior_median[1],
            c.end_rms_error_over_truth[0],
            c.end_rms_error_over_truth[1]
        );
        if c.end_sigma_over_prior_median[2].is_finite() {
            let _ = writeln!(
                t,
                "  camera mounts: at the end σ/prior median {:.2}, RMS error/truth {:.2}",
                c.end_sigma_over_prior_median[2], c.end_rms_error_over_truth[2]
            );
        }
    }
    let _ = writeln!(
        t,
        "mean NIS {:.2} (dof {:.1}, 95 % band [{:.2}, {:.2}]) over {} updates; {} estimates",
        s.mean_nis, s.mean_nis_dof, s.mean_nis_band[0], s.mean_nis_band[1], s.updates, s.estimates
    );
    let _ = writeln!(
        t,
        "normalized innovations: mean {:.3}, std {:.3}, autocorrelation lags 1–10 within ±{:.3}",
        s.innovation_mean_normalized,
        s.innovation_std_normalized,
        s.innovation_autocorrelation
            .iter()
            .fold(0.0f64, |a, r| a.max(r.abs()))
    );
    let _ = writeln!(
        t,
        "markers per frame: base camera {:.1}, EE camera {:.1}; {} frames without any; {} features rejected",
        s.mean_features[0], s.mean_features[1], s.frames_without_features, s.rejected_features
    );
    let failed = s
        .failed_steps
        .map_or("not known".to_string(), |n| n.to_string());
    let _ = writeln!(
        t,
        "failed steps {failed}; covariance repairs {}; inconsistent estimates {}; degraded estimates {}; camera re-acquisitions {}; refused updates {}",
        s.covariance_repairs,
        s.inconsistent_estimates,
        s.degraded_estimates,
        s.reacquisitions,
        s.refused_updates
    );
    if let Some(b) = &s.bound {
        let _ = writeln!(
            t,
            "information limit (true robot, no process noise; RMS, same window): base {:.2} mm {:.4}°, EE {:.2} mm {:.4}° (batch computation / recursion: {:.3} {:.3} {:.3} {:.3})",
            b.limit_base[0],
            b.limit_base[1],
            b.limit_ee[0],
            b.limit_ee[1],
            b.limit_batch_over_recursive[0],
            b.limit_batch_over_recursive[1],
            b.limit_batch_over_recursive[2],
            b.limit_batch_over_recursive[3],
        );
        let _ = writeln!(
            t,
            "  each body on its own (the EE's dependence on the base state cut): base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°",
            b.independent_base[0], b.independent_base[1], b.independent_ee[0], b.independent_ee[1],
        );
        let _ = writeln!(
            t,
            "limit with the arm's calibration unknown: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; calibration σ / prior at the end: zero offsets {:.2}, origin offsets {:.2} (median), smallest {:.2}",
            b.learn_base[0],
            b.learn_base[1],
            b.learn_ee[0],
            b.learn_ee[1],
            b.learn_param_sigma_over_prior[0],
            b.learn_param_sigma_over_prior[1],
            b.learn_param_sigma_over_prior[2],
        );
        let _ = writeln!(
            t,
            "efficiency (RMS / that limit): base {:.2} {:.2}, EE {:.2} {:.2}; bound of the filter's assumed noise (not a lower bound): base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°",
            b.efficiency[0],
            b.efficiency[1],
            b.efficiency[2],
            b.efficiency[3],
            b.filter_noise_base[0],
            b.filter_noise_base[1],
            b.filter_noise_ee[0],
            b.filter_noise_ee[1],
        );
        if let Some(k) = &b.kinematic {
            let _ = writeln!(
                t,
                "the calibrated filter's structure (EE = base ∘ arm(encoders, calibration); no process noise): calibration known: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; calibration unknown (its (b)): base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; batch / recursion {:.3} {:.3} {:.3} {:.3}, {:.3} {:.3} {:.3} {:.3}",
                k.known_base[0],
                k.known_base[1],
                k.known_ee[0],
                k.known_ee[1],
                k.learn_base[0],
                k.learn_base[1],
                k.learn_ee[0],
                k.learn_ee[1],
                k.batch_over_recursive[0],
                k.batch_over_recursive[1],
                k.batch_over_recursive[2],
                k.batch_over_recursive[3],
                k.batch_over_recursive[4],
                k.batch_over_recursive[5],
                k.batch_over_recursive[6],
                k.batch_over_recursive[7],
            );
            let _ = writeln!(
                t,
                "  efficiency (RMS / its (b)): base {:.2} {:.2}, EE {:.2} {:.2}; calibration σ / prior at the end: zero offsets {:.2}, origin offsets {:.2} (median), smallest {:.2}",
                k.efficiency[0],
                k.efficiency[1],
                k.efficiency[2],
                k.efficiency[3],
                k.param_sigma_over_prior[0],
                k.param_sigma_over_prior[1],
                k.param_sigma_over_prior[2],
            );
            if let Some(r) = &k.realized {
                let _ = writeln!(
                    t,
                    "  the efficient estimator of that structure on this run's draw (its pixel noise and initial error; true robot, no process noise, linearized at the truth): calibration known: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; unknown: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}° ({:.2} {:.2} {:.2} {:.2} of (b): the draw's luck); batch / recursion {:.3} {:.3} {:.3} {:.3}, {:.3} {:.3} {:.3} {:.3}",
                    r.known_base[0],
                    r.known_base[1],
                    r.known_ee[0],
                    r.known_ee[1],
                    r.learn_base[0],
                    r.learn_base[1],
                    r.learn_ee[0],
                    r.learn_ee[1],
                    r.draw_over_bound[0],
                    r.draw_over_bound[1],
                    r.draw_over_bound[2],
                    r.draw_over_bound[3],
                    r.batch_over_recursive[0],
                    r.batch_over_recursive[1],
                    r.batch_over_recursive[2],
                    r.batch_over_recursive[3],
                    r.batch_over_recursive[4],
                    r.batch_over_recursive[5],
                    r.batch_over_recursive[6],
                    r.batch_over_recursive[7],
                );
                let _ = writeln!(
                    t,
                    "  efficiency on this draw (filter RMS / that estimator's, calibration unknown): base {:.2} {:.2}, EE {:.2} {:.2}; with the filter's own process noise and its model exact (bound {:.2} mm {:.4}°, {:.2} mm {:.4}°, not a lower bound) that draw gives base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°: the filter / it {:.2} {:.2} {:.2} {:.2}; the filter's error less its, frame by frame (the model mismatch's part): base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; the efficient estimator inside ±3σ of (b) after 60 s: min {:.3} over the 24 components, {:.3} over the calibration (what a consistent filter can reach on this draw)",
                    r.efficiency[0],
                    r.efficiency[1],
                    r.efficiency[2],
                    r.efficiency[3],
                    k.filter_noise_base[0],
                    k.filter_noise_base[1],
                    k.filter_noise_ee[0],
                    k.filter_noise_ee[1],
                    r.filter_noise_base[0],
                    r.filter_noise_base[1],
                    r.filter_noise_ee[0],
                    r.filter_noise_ee[1],
                    r.filter_over_filter_noise[0],
                    r.filter_over_filter_noise[1],
                    r.filter_over_filter_noise[2],
                    r.filter_over_filter_noise[3],
                    r.mismatch_base[0],
                    r.mismatch_base[1],
                    r.mismatch_ee[0],
                    r.mismatch_ee[1],
                    r.inside_3sigma_min,
                    r.params_inside_3sigma_min,
                );
            }
        }
        let _ = writeln!(
            t,
            "constant offset from the window's frames: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; from all frames: base {:.2} mm {:.4}°, EE {:.2} mm {:.4}°; one frame (median): base {:.0} mm, EE {:.0} mm",
            b.offset_window_base[0],
            b.offset_window_base[1],
            b.offset_window_ee[0],
            b.offset_window_ee[1],
            b.offset_run_base[0],
            b.offset_run_base[1],
            b.offset_run_ee[0],
            b.offset_run_ee[1],
            b.single_frame_base[0],
            b.single_frame_ee[0]
        );
    }
    if !s.events.is_empty() {
        let _ = writeln!(t, "events ({}):", s.events.len());
        for e in s.events.iter().take(40) {
            let _ = writeln!(t, "  {e}");
        }
        if s.events.len() > 40 {
            let _ = writeln!(t, "  … {} more in summary.json", s.events.len() - 40);
        }
    }
    let _ = write!(
        t,
        "wall {:.1} s ({:.0}× real time)",
        s.wall_s, s.real_time_factor
    );
    if s.max_cycle_ms > 0.0 {
        let _ = write!(
            t,
            ", filter cycle mean {:.3} ms, max {:.3} ms",
            s.mean_cycle_ms, s.max_cycle_ms
        );
    }
    let _ = writeln!(t);
    t
}
