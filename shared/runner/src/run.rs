//! One in-process run: truth → sensors → estimator, evaluated against the truth of the same
//! simulation time.

use crate::RunError;
use crate::evaluate::Evaluator;
use crate::initial::initial_filter;
use smsnav_config::{FilterVariant, ProcessModel, Scenario};
pub use smsnav_evaluation::output::{
    CalibrationTrack, ControlTrack, Row, RunOutput, nees, nees_bodies, write_bound_csv,
    write_calibration_csv, write_control_csv, write_csv, write_innovations_csv,
};
use smsnav_msgs::{Commands, FLAG_END_OF_RUN, TruthState};
use smsnav_nav::estimator::Output;
use smsnav_nav::{Estimator, NavState};
use smsnav_pipeline::truth::TruthRun;
use smsnav_pipeline::{CameraStep, EncoderStep};
use smsnav_plant::Options;
use std::time::Instant;

/// Overrides of the scenario for one run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Filter variant (default: the scenario's).
    pub variant: Option<FilterVariant>,
    /// Process model (default: the scenario's).
    pub process_model: Option<ProcessModel>,
    /// The arm's calibration in the filter (default: the scenario's).
    pub calibration: Option<smsnav_config::CalibrationMode>,
    /// Index of the initial-error draw (0 for a single run).
    pub run_index: u64,
    /// Process-noise PSDs (base lin, base ang, EE lin, EE ang) instead of the scenario's.
    pub psd: Option<[f64; 4]>,
    /// Start with these attitude errors: the planned attitudes turned by these body-frame
    /// rotations (base, EE; rad) instead of the random draw's (positions, rates and velocities
    /// keep the run's random draw).
    pub initial_rotation: Option<[nalgebra::Vector3<f64>; 2]>,
    /// Compute the posterior bound along the truth as well.
    pub bound: bool,
    /// Seed of the truth's calibration errors when it is not the scenario's (a campaign that
    /// draws them per run).
    pub calibration_seed: Option<u64>,
}

/// The in-process closed loop: the truth and its flight software, the estimates fed back.
pub struct ClosedLoopTruth {
    truth: TruthRun,
    judge: smsnav_evaluation::control::ControlJudge,
    nav: bool,
}

impl ClosedLoopTruth {
    /// The truth of `truth_scenario` flown in closed loop; `nav`: carry the truth's navigation
    /// state (for the bound).
    pub fn new(truth_scenario: &Scenario, nav: bool) -> Result<ClosedLoopTruth, RunError> {
        let truth = TruthRun::new(truth_scenario, Options::default())
            .map_err(|e| RunError::Truth(e.to_string()))?;
        let judge = smsnav_evaluation::control::ControlJudge::new(truth_scenario)
            .ok_or_else(|| RunError::Truth("not a closed-loop scenario".into()))?;
        Ok(ClosedLoopTruth { truth, judge, nav })
    }

    /// The next truth sample, its commands computed by the controller from the estimates fed
    /// back so far.
    pub fn next_item(&mut self) -> Option<Result<TruthItem, RunError>> {
        let r = self.truth.next_sample()?;
        Some(match r {
            Err(e) => Err(RunError::Truth(e.to_string())),
            Ok((o, ts, cmd, _)) => {
                self.judge.on_truth(&ts);
                self.judge.on_commands(&cmd);
                Ok((ts, cmd, self.nav.then(|| truth_state(&o))))
            }
        })
    }

    /// Feeds one published estimate back to the controller.
    pub fn feed(&mut self, e: &smsnav_msgs::Estimate) {
        if let Ok(n) = smsnav_gnc::NavSample::from_estimate(e) {
            self.truth.observe(n);
        }
    }

    /// The track so far.
    pub fn track(&self) -> &ControlTrack {
        self.judge.track()
    }
}

/// The truth's calibration of `s` with the calibration seed `seed`, in `nav::arm` layout;
/// then, where `s`'s filter estimates them (`filter.camera_mount_states`), the truth's camera
/// mount errors (`usque::MOUNT_PARAMS` per camera: rotation vector, translation).
pub fn true_params(s: &Scenario, seed: u64) -> Vec<f64> {
    let mut ts = s.clone();
    ts.file.run.seed = seed;
    let cal = smsnav_plant::plant::calibration_draw(&ts, s.n_joints, true);
    let mut p = smsnav_nav::arm::join_params(&cal.zero_offsets_rad, &cal.origin_offsets_m);
    let f = &s.file.filter;
    if f.camera_mount_states && f.calibration != smsnav_config::CalibrationMode::None {
        for e in smsnav_plant::plant::camera_mount_errors(&ts) {
            p.extend(e.rotation.scaled_axis().iter());
            p.extend(e.translation.vector.iter());
        }
    }
    p
}

/// The truth's base and tool frames as a navigation state (what the evaluation compares with).
pub fn truth_state(o: &smsnav_plant::TruthOut) -> NavState {
    NavState {
        base: o.base,
        ee: o.ee,
    }
}

/// The scenario with the run's overrides applied.
pub fn with_options(scenario: &Scenario, o: &RunOptions) -> Scenario {
    let mut s = scenario.clone();
    if let Some(v) = o.variant {
        s.file.filter.variant = v;
    }
    if let Some(p) = o.process_model {
        s.file.filter.process_model = p;
    }
    if let Some(c) = o.calibration {
        s.file.filter.calibration = c;
    }
    if let Some([a, b, c, d]) = o.psd {
        // the override is the process noise of every filter variant
        s.file.filter.calibrated_process_noise = None;
        let q = &mut s.file.filter.process_noise;
        q.base_linear_accel_psd_m2_s3 = a;
        q.base_angular_accel_psd_rad2_s3 = b;
        q.ee_linear_accel_psd_m2_s3 = c;
        q.ee_angular_accel_psd_rad2_s3 = d;
    }
    s
}

/// One truth sample as a run consumes it: the published state and commands, and the truth as
/// a navigation state when the bound needs it.
pub type TruthItem = (TruthState, Commands, Option<NavState>);

/// Runs `scenario` in-process.
pub fn run(scenario: &Scenario, opts: &RunOptions) -> Result<RunOutput, RunError> {
    let wall0 = Instant::now();
    let s = with_options(scenario, opts);
    if s.file.control.mode == smsnav_config::ControlMode::ClosedLoop {
        return run_closed_loop(&s, &s, opts, wall0);
    }
    let mut truth =
        TruthRun::new(&s, Options::default()).map_err(|e| RunError::Truth(e.to_string()))?;
    let bound = opts.bound;
    let samples = std::iter::from_fn(move || {
        truth.next_sample().map(|r| {
            r.map(|(o, ts, cmd, _)| (ts, cmd, bound.then(|| truth_state(&o))))
                .map_err(|e| RunError::Truth(e.to_string()))
        })
    });
    run_on(&s, opts, samples, wall0)
}

/// The closed-loop run of `s` (overrides applied) on the truth of `truth_scenario` (`s` with
/// the truth's calibration seed): every estimate goes back to the flight software before the
/// next truth sample is computed, so the in-process loop is the pipeline's order.
pub fn run_closed_loop(
    s: &Scenario,
    truth_scenario: &Scenario,
    opts: &RunOptions,
    wall0: Instant,
) -> Result<RunOutput, RunError> {
    let truth = std::cell::RefCell::new(ClosedLoopTruth::new(truth_scenario, opts.bound)?);
    let samples = std::iter::from_fn(|| truth.borrow_mut().next_item());
    let mut out = run_with_feedback(s, opts, samples, wall0, &mut |e| truth.borrow_mut().feed(e))?;
    out.control = Some(truth.into_inner().track().clone());
    Ok(out)
}

/// The run of `s` (the overrides of `opts` already applied) on the truth `samples` (in order,
/// the last with the end-of-run flag): sensors, estimator, evaluation, and the bound if asked
/// (then every sample must carry its navigation state).
pub fn run_on(
    s: &Scenario,
    opts: &RunOptions,
    samples: impl Iterator<Item = Result<TruthItem, RunError>>,
    wall0: Instant,
) -> Result<RunOutput, RunError> {
    run_with_feedback(s, opts, samples, wall0, &mut |_| {})
}

/// [`run_on`] with every published estimate handed to `feedback` as it is published (before
/// the next truth sample is drawn).
pub fn run_with_feedback(
    s: &Scenario,
    opts: &RunOptions,
    samples: impl Iterator<Item = Result<TruthItem, RunError>>,
    wall0: Instant,
    feedback: &mut dyn FnMut(&smsnav_msgs::Estimate),
) -> Result<RunOutput, RunError> {
    let mut camera = CameraStep::new(s).map_err(|e| RunError::Sensors(e.to_string()))?;
    let mut encoders = EncoderStep::new(s);
    // the run's filter at its start (also the start of the bound's realized errors)
    let start_filter = || -> Result<smsnav_nav::Filter, RunError> {
        let filter = initial_filter(s, opts.run_index)?;
        let Some([rb, re]) = opts.initial_rotation else {
            return Ok(filter);
        };
        let planned = crate::initial::planned_initial_state(s)?;
        let mut x = *filter.state();
        x.base.q_lvlh_from_body =
            planned.base.q_lvlh_from_body * nalgebra::UnitQuaternion::from_scaled_axis(rb);
        x.ee.q_lvlh_from_body =
            planned.ee.q_lvlh_from_body * nalgebra::UnitQuaternion::from_scaled_axis(re);
        Ok(smsnav_nav::Filter::new(
            filter.config().clone(),
            filter.model().clone(),
            0,
            x,
            &filter.covariance24(),
        ))
    };
    let filter = start_filter()?;
    let p0 = filter.covariance24();
    let mut estimator = Estimator::new(filter);
    // the whole run's inputs and the truth at frame times, for the bound
    let mut all_inputs = smsnav_nav::inputs::Inputs::new(s.n_joints);
    let mut truth_frames = Vec::new();
    let mut evaluator = Evaluator::new(s)?;
    let mut out = RunOutput {
        rows: Vec::new(),
        innovations: Vec::new(),
        visible: Vec::new(),
        counters: None,
        wall_s: 0.0,
        filter_wall_s: 0.0,
        cycles: 0,
        max_cycle_s: 0.0,
        duration_s: s.duration_ns as f64 * 1e-9,
        bounds: None,
        nees: Vec::new(),
        nees_bodies: Vec::new(),
        control: None,
        images: None,
        calibration: (!estimator.filter().config().param_sigma.is_empty()).then(|| {
            CalibrationTrack {
                n_joints: s.n_joints,
                truth: true_params(s, opts.calibration_seed.unwrap_or(s.file.run.seed)),
                prior_sigma: estimator.filter().config().param_sigma.clone(),
                rows: Vec::new(),
            }
        }),
    };
    let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f)
        .map_err(|e| RunError::Nav(e.to_string()))?;
    // published covariances until their row (truth and encoders matched) is known
    let mut covariances = std::collections::VecDeque::new();
    let mut outputs = Vec::new();
    for sample in samples {
        let (ts, cmd, nav_truth) = sample?;
        let last = ts.header.flags & FLAG_END_OF_RUN != 0;
        let _ = estimator.on_commands(&cmd);
        if opts.bound {
            let _ = all_inputs.push_commands(&cmd);
        }
        if let Some(j) = encoders
            .on_truth(&ts, last)
            .map_err(|e| RunError::Sensors(e.to_string()))?
        {
            evaluator.on_joints(&j);
            let _ = estimator.on_joints(&j);
            if opts.bound {
                let _ = all_inputs.push_joints(&j);
            }
        }
        evaluator.on_truth(&ts);
        if let Some((h, f)) = camera
            .on_truth(&ts, last)
            .map_err(|e| RunError::Sensors(e.to_string()))?
        {
            let per = |c: u32| f.iter().filter(|x| x.camera == c).count() as u32;
            out.visible.push((h.header.t_sim_ns, [per(0), per(1)]));
            if opts.bound {
                let used: Vec<_> = f
                    .iter()
                    .filter(|x| x.check().is_ok())
                    .filter(|x| {
                        estimator
                            .filter()
                            .model()
                            .knows(&smsnav_nav::measurement::FeatureId {
                                camera: x.camera,
                                marker: x.marker_id,
                            })
                    })
                    .collect();
                truth_frames.push(smsnav_nav::bound::TruthFrame {
                    t_ns: h.header.t_sim_ns,
                    state: nav_truth.ok_or_else(|| {
                        RunError::Truth("the bound needs the truth's navigation state".into())
                    })?,
                    features: used
                        .iter()
                        .map(|x| smsnav_nav::measurement::FeatureId {
                            camera: x.camera,
                            marker: x.marker_id,
                        })
                        .collect(),
                    // the extractor's variances where it gives them (as the filter takes them)
                    variances: used.iter().map(|x| [x.cov_px2[0], x.cov_px2[2]]).collect(),
                    pixels: used.iter().map(|x| [x.u_px, x.v_px]).collect(),
                });
            }
            estimator.on_frame(&h, f);
        }
        let c0 = Instant::now();
        outputs.clear();
        estimator.poll(&mut outputs);
        let dt = c0.elapsed().as_secs_f64();
        if !outputs.is_empty() {
            out.cycles += 1;
            out.filter_wall_s += dt;
            out.max_cycle_s = out.max_cycle_s.max(dt);
        }
        for item in outputs.drain(..) {
            match item {
                Output::Estimate(e, p) => {
                    feedback(&e);
                    evaluator.on_estimate(&e);
                    if let Some(c) = out.calibration.as_mut()
                        && e.flags & smsnav_msgs::EST_FLAG_UPDATED != 0
                    {
                        c.rows
                            .push((p.t_ns, p.params.clone(), p.params_sigma.clone()));
                    }
                    covariances.push_back((p.t_ns, p.p));
                }
                Output::Innovations(h, items) => out.innovations.push((h.header.t_sim_ns, items)),
                Output::Checkpoint(_) => {}
            }
        }
        evaluator.ready(false, &mut out.rows)?;
        nees_of_new_rows(&mut out, &mut covariances, &grp);
    }
    evaluator.ready(true, &mut out.rows)?;
    nees_of_new_rows(&mut out, &mut covariances, &grp);
    out.counters = Some(estimator.counters);
    if opts.bound {
        // the paper structure's bounds with the paper filter's settings and noise (bound (c)
        // is that filter's assumed noise); a calibrated filter's own in `kinematic_bounds`
        let mut paper = s.clone();
        paper.file.filter.calibration = smsnav_config::CalibrationMode::None;
        paper.file.filter.camera_mount_states = false;
        let f = initial_filter(&paper, opts.run_index)?;
        let mut cs = s.clone();
        cs.file.run.seed = opts.calibration_seed.unwrap_or(s.file.run.seed);
        let cal = smsnav_plant::plant::calibration_draw(&cs, s.n_joints, true);
        let j = &s.file.joints;
        let cal = smsnav_nav::bound::TrueCalibration {
            zero_offsets_rad: cal.zero_offsets_rad,
            origin_offsets_m: cal.origin_offsets_m,
            zero_sigma_rad: j.zero_offset_sigma_deg.to_radians(),
            origin_sigma_m: j.link_length_sigma_m,
        };
        let nav_err = |e: smsnav_nav::NavError| RunError::Nav(e.to_string());
        let mut bounds = smsnav_nav::bound::all_bounds(&f, &cal, &truth_frames, &all_inputs, &p0)
            .map_err(nav_err)?;
        if let Some(c) = &out.calibration {
            bounds.kinematic = Some(
                smsnav_nav::bound::kinematic_bounds(
                    &start_filter()?,
                    &c.truth,
                    &truth_frames,
                    &all_inputs,
                )
                .map_err(nav_err)?,
            );
        }
        out.bounds = Some(bounds);
    }
    out.images = camera.image_audit().cloned();
    out.wall_s = wall0.elapsed().as_secs_f64();
    Ok(out)
}

/// The NEES of the rows added since the last call, from the covariances published with them.
fn nees_of_new_rows(
    out: &mut RunOutput,
    covariances: &mut std::collections::VecDeque<(u64, smsnav_nav::usque::Mat24)>,
    grp: &smsnav_geometry::Grp,
) {
    for r in &out.rows[out.nees.len()..] {
        while covariances.front().is_some_and(|(t, _)| *t < r.t_ns) {
            covariances.pop_front();
        }
        let (all, bodies) = match covariances.front() {
            Some((t, p)) if *t == r.t_ns => {
                let e = crate::summary::error_state(r, grp);
                (nees(&e, p), nees_bodies(&e, p))
            }
            _ => (f64::NAN, [f64::NAN; 2]),
        };
        out.nees.push(all);
        out.nees_bodies.push(bodies);
    }
}
