//! Monte-Carlo campaigns: every run a pure function of (scenario text, campaign seed, run
//! index), the truth simulated once and shared when nothing disperses it, per-time ensemble
//! sums that merge exactly, shards, resumption and single-run re-execution.
//!
//! The runs' seeds derive from the scenario without the filter's process-noise tables and
//! without its comments and layout ([`draw_hash`]): two campaigns whose scenarios differ only
//! there draw the same truths, noise and initial errors run for run, so that a change of the
//! filter's noise model is judged on the same draws (common random numbers), not on new ones.
//!
//! Why the truth can be shared: the scenario seed's streams are separate
//! (`config::random::Stream`): calibration errors are drawn by the plant alone, pixel noise and
//! camera faults by the camera rig, encoder noise by the encoders, the initial error by
//! [`crate::initial`] (indexed by run). A run's scenario differs from the campaign's only in its
//! seed, which the truth (already simulated with the campaign's) never sees. A spin-rate or
//! calibration dispersion changes the truth: then every run simulates its own.

pub use smsnav_evaluation::ensemble;
pub mod report;

pub use ensemble::{Ensemble, EnsembleStep};

use crate::RunError;
use crate::run::{RunOptions, RunOutput, TruthItem, run_on, truth_state};
use rand_distr::{Distribution, StandardNormal};
use smsnav_config::random::{Stream, stream};
use smsnav_config::{CalibrationMode, FilterVariant, Scenario};
use smsnav_msgs::{Commands, TruthState};
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::Options;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// The truth of a scenario, simulated once: every published sample with its commands.
pub struct SharedTruth {
    samples: Vec<(TruthState, Commands)>,
}

impl SharedTruth {
    /// Simulates `scenario`'s truth (its seed's calibration errors) over the whole run.
    pub fn simulate(scenario: &Scenario) -> Result<SharedTruth, RunError> {
        let samples = truth_items(scenario, false)
            .map(|r| r.map(|(ts, cmd, _)| (ts, cmd)))
            .collect::<Result<_, _>>()?;
        Ok(SharedTruth { samples })
    }

    /// The samples, in order.
    pub fn samples(&self) -> &[(TruthState, Commands)] {
        &self.samples
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    fn items(&self) -> impl Iterator<Item = Result<TruthItem, RunError>> + '_ {
        items_of(&self.samples)
    }
}

fn items_of(
    samples: &[(TruthState, Commands)],
) -> impl Iterator<Item = Result<TruthItem, RunError>> + '_ {
    samples.iter().map(|(t, c)| Ok((*t, *c, None)))
}

/// The truth of `scenario` as a stream of samples (with the navigation state if `nav`).
fn truth_items(
    scenario: &Scenario,
    nav: bool,
) -> Box<dyn Iterator<Item = Result<TruthItem, RunError>> + '_> {
    match TruthRun::new(scenario, Options::default()) {
        Err(e) => Box::new(std::iter::once(Err(RunError::Truth(e.to_string())))),
        Ok(mut truth) => Box::new(std::iter::from_fn(move || {
            truth.next_sample().map(|r| {
                r.map(|(o, ts, cmd, _)| (ts, cmd, nav.then(|| truth_state(&o))))
                    .map_err(|e| RunError::Truth(e.to_string()))
            })
        })),
    }
}

/// SplitMix64's finalizer: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of run `index` of a campaign: a pure function of the scenario's [`draw_hash`],
/// the campaign seed and the index.
pub fn run_seed(scenario_hash: u64, campaign_seed: u64, index: u64) -> u64 {
    mix(mix(mix(scenario_hash) ^ campaign_seed.wrapping_add(0x9e37_79b9_7f4a_7c15)) ^ index)
}

/// The hash the runs' seeds derive from ([`run_seed`]): FNV-1a of the scenario's parsed
/// TOML, re-serialized in key order, without `[filter.process_noise]` and
/// `[filter.calibrated_process_noise]` (the filter's noise model, which draws nothing).
pub fn draw_hash(scenario_toml: &str) -> Result<u64, RunError> {
    let mut table: toml::Table = scenario_toml
        .parse()
        .map_err(|e| RunError::Nav(format!("scenario TOML: {e}")))?;
    if let Some(toml::Value::Table(filter)) = table.get_mut("filter") {
        filter.remove("process_noise");
        filter.remove("calibrated_process_noise");
    }
    let canonical =
        toml::to_string(&table).map_err(|e| RunError::Nav(format!("scenario TOML: {e}")))?;
    Ok(fnv1a(canonical.as_bytes()))
}

/// FNV-1a of `bytes` (the scenario text's integrity check, and [`draw_hash`]).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// What a campaign disperses besides the filter's initial state and the measurement noise
/// (both always redrawn per run).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dispersions {
    /// 1σ of the target's spin rate, deg/s (0: the scenario's rate for every run). The run's
    /// rate is the scenario's for truth and filter alike: the filter knows the target's
    /// motion, as in the paper; the dispersion varies the geometry the cameras see.
    pub spin_rate_sigma_deg_s: f64,
    /// Draw the arm's calibration errors per run (from the run's seed) instead of once from
    /// the scenario's seed. The filter keeps the nominal URDF either way.
    pub calibration: bool,
    /// Replace the plant's base and EE by the filter's own process model driven by white
    /// accelerations of the filter's PSDs, drawn per run (`crate::model_truth`): the
    /// design-model campaign, in which the NEES must sit in its band.
    pub model_truth: bool,
}

impl Dispersions {
    /// Whether every run has the same truth (then it is simulated once and shared).
    pub fn shares_truth(&self) -> bool {
        self.spin_rate_sigma_deg_s == 0.0 && !self.calibration
    }
}

/// Everything a campaign's runs depend on besides their index.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CampaignSpec {
    /// The scenario file's path when the campaign was made (relative paths inside it, the
    /// URDF's, resolve against it).
    pub scenario_path: PathBuf,
    /// The scenario file's text.
    pub scenario_toml: String,
    /// FNV-1a of the text.
    pub scenario_hash: u64,
    /// Campaign seed.
    pub campaign_seed: u64,
    /// Runs of the whole campaign.
    pub runs_total: u64,
    /// Filter variant.
    pub variant: FilterVariant,
    /// The arm's calibration in the filter.
    pub calibration: CalibrationMode,
    /// Dispersions beyond the initial state and the noise.
    pub dispersions: Dispersions,
}

impl CampaignSpec {
    /// A campaign of `runs_total` runs of the scenario at `path` (read here).
    pub fn new(
        path: &Path,
        campaign_seed: u64,
        runs_total: u64,
        variant: Option<FilterVariant>,
        calibration: Option<CalibrationMode>,
        dispersions: Dispersions,
    ) -> Result<CampaignSpec, RunError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RunError::Nav(format!("{}: {e}", path.display())))?;
        let scenario =
            Scenario::from_toml(&text, path).map_err(|e| RunError::Nav(e.to_string()))?;
        if !(dispersions.spin_rate_sigma_deg_s.is_finite()
            && (0.0..=10.0).contains(&dispersions.spin_rate_sigma_deg_s))
        {
            return Err(RunError::Nav(format!(
                "spin-rate dispersion = {} deg/s: allowed [0, 10]",
                dispersions.spin_rate_sigma_deg_s
            )));
        }
        Ok(CampaignSpec {
            scenario_path: std::path::absolute(path)?,
            scenario_hash: fnv1a(text.as_bytes()),
            scenario_toml: text,
            campaign_seed,
            runs_total,
            variant: variant.unwrap_or(scenario.file.filter.variant),
            calibration: calibration.unwrap_or(scenario.file.filter.calibration),
            dispersions,
        })
    }

    /// Radians per GRP unit of the scenario's filter (the attitude unit of the error states).
    pub fn rad_per_grp(&self) -> Result<f64, RunError> {
        let f = Scenario::from_toml(&self.scenario_toml, &self.scenario_path)
            .map_err(|e| RunError::Nav(e.to_string()))?
            .file
            .filter;
        Ok(2.0 * (f.grp_a + 1.0) / f.grp_f)
    }
}

/// The dispersions a run actually got (recorded per run; [`Campaign::scenario_of`] is the
/// only place they are drawn).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Applied {
    /// The filter's initial state relative to the planned one, in the filter's error
    /// coordinates (GRP for attitude; the `msgs::error_state` order).
    pub initial_offset: [f64; 24],
    /// Target spin rate, deg/s.
    pub spin_rate_deg_s: f64,
    /// Seed of the calibration errors of the truth robot.
    pub calibration_seed: u64,
}

/// A run whose NEES averages more than this over the last window has not converged: its
/// errors are, on average, about 3σ in every one of the 24 states (10 × the dimension).
pub const DIVERGED_NEES: f64 = 240.0;

/// What one run of a campaign gave.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    /// Run index.
    pub index: u64,
    /// Its seed ([`run_seed`]).
    pub seed: u64,
    /// `ok`, `diverged` (the filter's inconsistency alarm was raised, or the NEES over the last
    /// window averages more than [`DIVERGED_NEES`]) or `failed` (with `error`).
    pub status: String,
    /// Why it failed, or when it diverged.
    pub error: Option<String>,
    /// The dispersions applied.
    pub applied: Option<Applied>,
    /// Last-200 s RMS (position mm, attitude deg): base, then EE.
    pub rms: [f64; 4],
    /// Last-200 s RMS of the kinematic reconstruction of the EE (mm, deg).
    pub kinematic_rms: [f64; 2],
    /// Smallest share inside ±3σ over the 24 components after 60 s.
    pub inside_3sigma_min: f64,
    /// Mean NIS over the updates.
    pub mean_nis: f64,
    /// Mean NEES over the estimates after [`report::SETTLE_S`] (half the run if shorter).
    pub mean_nees: f64,
    /// Mean NEES over the last [`report::WINDOW_S`] (the whole run if shorter).
    pub mean_nees_end: f64,
    /// Estimates flagged inconsistent.
    pub inconsistent_estimates: u64,
    /// Updates that re-acquired a camera locked out by the gate.
    pub reacquisitions: u64,
    /// A closed-loop run's capture and control figures.
    pub control: Option<crate::summary::ControlFigures>,
}

/// A campaign or a shard of one: the runs it holds and their ensemble.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CampaignPart {
    /// The campaign.
    pub spec: CampaignSpec,
    /// The shard (k, n) this part was made for ((0, 1): the whole campaign).
    pub shard: (u64, u64),
    /// The runs held, by index.
    pub records: Vec<RunRecord>,
    /// Their ensemble (runs that failed are not in it).
    pub ensemble: Ensemble,
}

impl CampaignPart {
    /// An empty part of shard `shard`.
    pub fn empty(spec: CampaignSpec, shard: (u64, u64)) -> CampaignPart {
        CampaignPart {
            spec,
            shard,
            records: Vec::new(),
            ensemble: Ensemble::default(),
        }
    }

    /// The shard's run indices not yet held.
    pub fn missing(&self) -> Vec<u64> {
        let have: std::collections::BTreeSet<u64> = self.records.iter().map(|r| r.index).collect();
        shard_indices(self.spec.runs_total, self.shard.0, self.shard.1)
            .into_iter()
            .filter(|k| !have.contains(k))
            .collect()
    }

    /// Whether it holds every run of the whole campaign.
    pub fn is_whole(&self) -> bool {
        self.records.len() as u64 == self.spec.runs_total && self.missing().is_empty()
    }
}

/// The run indices of shard `k` of `n` (`k < n`): every `n`-th from `k`.
pub fn shard_indices(runs: u64, k: u64, n: u64) -> Vec<u64> {
    (k..runs).step_by(n.max(1) as usize).collect()
}

/// A campaign ready to run: its scenario (with the variant applied), the shared truth when
/// nothing disperses it, and the planned initial state the initial offsets are measured from.
pub struct Campaign {
    /// The definition.
    pub spec: CampaignSpec,
    scenario: Scenario,
    truth: Option<SharedTruth>,
    grp: smsnav_geometry::Grp,
    /// [`draw_hash`] of the scenario.
    draws: u64,
}

impl Campaign {
    /// Parses the scenario and, when the truth is shared, simulates it.
    pub fn new(spec: CampaignSpec) -> Result<Campaign, RunError> {
        let found = fnv1a(spec.scenario_toml.as_bytes());
        if found != spec.scenario_hash {
            return Err(RunError::Nav(format!(
                "scenario text hash {found:016x} differs from the campaign's {:016x}",
                spec.scenario_hash
            )));
        }
        let mut scenario = Scenario::from_toml(&spec.scenario_toml, &spec.scenario_path)
            .map_err(|e| RunError::Nav(e.to_string()))?;
        scenario.file.filter.variant = spec.variant;
        scenario.file.filter.calibration = spec.calibration;
        let grp = smsnav_geometry::Grp::new(scenario.file.filter.grp_a, scenario.file.filter.grp_f)
            .map_err(|e| RunError::Nav(e.to_string()))?;
        // a closed loop's truth depends on each run's estimates: never shared
        let closed = scenario.file.control.mode == smsnav_config::ControlMode::ClosedLoop;
        let truth = if spec.dispersions.shares_truth() && !closed {
            Some(SharedTruth::simulate(&scenario)?)
        } else {
            None
        };
        Ok(Campaign {
            draws: draw_hash(&spec.scenario_toml)?,
            spec,
            scenario,
            truth,
            grp,
        })
    }

    /// Whether the truth is simulated once and shared.
    pub fn shares_truth(&self) -> bool {
        self.truth.is_some()
    }

    /// Run `index`'s scenario and the dispersions applied in it: the run's seed (noise, initial
    /// draw), its spin rate and its calibration seed.
    pub fn scenario_of(&self, index: u64) -> Result<(Scenario, Applied), RunError> {
        let d = &self.spec.dispersions;
        let seed = run_seed(self.draws, self.spec.campaign_seed, index);
        let mut s = self.scenario.clone();
        s.file.run.seed = seed;
        if d.spin_rate_sigma_deg_s > 0.0 {
            let z: f64 = StandardNormal.sample(&mut stream(seed, Stream::Dispersion, 0));
            s.file.target.spin_rate_deg_s += d.spin_rate_sigma_deg_s * z;
        }
        let planned = crate::initial::planned_initial_state(&s)?;
        let x0 = crate::initial::dispersed(&s, &planned, index);
        let off = x0.error_from(&planned, &self.grp);
        let applied = Applied {
            initial_offset: std::array::from_fn(|i| off[i]),
            spin_rate_deg_s: s.file.target.spin_rate_deg_s,
            calibration_seed: if d.calibration {
                seed
            } else {
                self.scenario.file.run.seed
            },
        };
        Ok((s, applied))
    }

    /// Executes run `index`.
    pub fn execute(&self, index: u64) -> Result<(RunOutput, Applied), RunError> {
        let (s, applied) = self.scenario_of(index)?;
        let opts = RunOptions {
            run_index: index,
            calibration_seed: Some(applied.calibration_seed),
            ..RunOptions::default()
        };
        let wall0 = Instant::now();
        // the truth of this run: its spin rate, its calibration seed
        let mut ts = s.clone();
        ts.file.run.seed = applied.calibration_seed;
        if s.file.control.mode == smsnav_config::ControlMode::ClosedLoop {
            if self.spec.dispersions.model_truth {
                return Err(RunError::Truth(
                    "a model-truth campaign replaces a recorded truth: no closed loop".into(),
                ));
            }
            let out = crate::run::run_closed_loop(&s, &ts, &opts, wall0)?;
            return Ok((out, applied));
        }
        let out = match (&self.truth, self.spec.dispersions.model_truth) {
            (Some(t), false) => run_on(&s, &opts, t.items(), wall0)?,
            (None, false) => run_on(&s, &opts, truth_items(&ts, false), wall0)?,
            (shared, true) => {
                let own;
                let plant = match shared {
                    Some(t) => &t.samples,
                    None => {
                        own = SharedTruth::simulate(&ts)?;
                        &own.samples
                    }
                };
                let model = crate::model_truth::replace(&s, plant)?;
                run_on(&s, &opts, items_of(&model), wall0)?
            }
        };
        Ok((out, applied))
    }

    /// Executes run `index` and folds it: its record and its ensemble (empty if it failed).
    pub fn run_record(&self, index: u64) -> (RunRecord, Ensemble, Option<RunOutput>) {
        let seed = run_seed(self.draws, self.spec.campaign_seed, index);
        let mut ens = Ensemble::default();
        let failed = |error: String, applied| RunRecord {
            index,
            seed,
            status: "failed".into(),
            error: Some(error),
            applied,
            rms: [f64::NAN; 4],
            kinematic_rms: [f64::NAN; 2],
            inside_3sigma_min: f64::NAN,
            mean_nis: f64::NAN,
            mean_nees: f64::NAN,
            mean_nees_end: f64::NAN,
            inconsistent_estimates: 0,
            reacquisitions: 0,
            control: None,
        };
        let (out, applied) = match self.execute(index) {
            Ok(x) => x,
            Err(e) => {
                let applied = self.scenario_of(index).ok().map(|x| x.1);
                return (failed(e.to_string(), applied), ens, None);
            }
        };
        if let Err(e) = ens.add(&out, &self.grp) {
            return (
                failed(e.to_string(), Some(applied)),
                Ensemble::default(),
                None,
            );
        }
        let sm = crate::summary::summarize(&out, &self.grp);
        let first_alarm = out
            .rows
            .iter()
            .find(|r| r.flags & smsnav_msgs::EST_FLAG_INCONSISTENT != 0)
            .map(|r| r.t_ns as f64 * 1e-9);
        let mean_nees_from = |t0_s: f64| {
            let t0_ns = (t0_s * 1e9) as u64;
            let v: Vec<f64> = out
                .rows
                .iter()
                .zip(&out.nees)
                .filter(|(r, n)| r.t_ns >= t0_ns && n.is_finite())
                .map(|(_, n)| *n)
                .collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        let mean_nees = mean_nees_from(report::SETTLE_S.min(out.duration_s / 2.0));
        let mean_nees_end = mean_nees_from((out.duration_s - report::WINDOW_S).max(0.0));
        let reason = match first_alarm {
            Some(t) => Some(format!(
                "inconsistency alarm from {t:.1} s ({} estimates flagged)",
                sm.inconsistent_estimates
            )),
            None if mean_nees_end.is_nan() || mean_nees_end > DIVERGED_NEES => Some(format!(
                "the estimate left its covariance: NEES over the last {:.0} s averages {mean_nees_end:.0} (> {DIVERGED_NEES:.0}); last-window RMS EE {:.0} mm, {:.2} deg",
                report::WINDOW_S.min(out.duration_s),
                sm.ee.rms_position_mm,
                sm.ee.rms_attitude_deg
            )),
            None => None,
        };
        let rec = RunRecord {
            index,
            seed,
            status: if reason.is_some() { "diverged" } else { "ok" }.into(),
            error: reason,
            applied: Some(applied),
            rms: [
                sm.base.rms_position_mm,
                sm.base.rms_attitude_deg,
                sm.ee.rms_position_mm,
                sm.ee.rms_attitude_deg,
            ],
            kinematic_rms: [
                sm.kinematic_ee.rms_position_mm,
                sm.kinematic_ee.rms_attitude_deg,
            ],
            inside_3sigma_min: sm.inside_3sigma_min,
            mean_nis: sm.mean_nis,
            mean_nees,
            mean_nees_end,
            inconsistent_estimates: sm.inconsistent_estimates,
            control: sm.control.clone(),
            reacquisitions: sm.reacquisitions,
        };
        (rec, ens, Some(out))
    }

    /// Runs `part`'s missing runs (the first `limit` of them, in index order, if given) in
    /// parallel, folding each into it as it finishes (never every run's ensemble in memory at
    /// once; the integer sums make the result independent of the order). `checkpoint` is
    /// called with the part every `every` runs (a resumable campaign writes it); `done` after
    /// each run.
    pub fn complete(
        &self,
        part: CampaignPart,
        limit: Option<usize>,
        every: usize,
        checkpoint: impl Fn(&CampaignPart) -> Result<(), RunError> + Sync,
        done: impl Fn() + Sync,
    ) -> Result<CampaignPart, RunError> {
        use rayon::prelude::*;
        if part.spec != self.spec {
            return Err(RunError::Nav("the part belongs to another campaign".into()));
        }
        let mut missing = part.missing();
        missing.truncate(limit.unwrap_or(usize::MAX));
        let acc = Mutex::new(part);
        missing.par_iter().try_for_each(|&k| {
            let (rec, ens, _) = self.run_record(k);
            let mut p = acc
                .lock()
                .map_err(|_| RunError::Nav("a run panicked".into()))?;
            p.ensemble.merge(&ens)?;
            p.records.push(rec);
            p.records.sort_by_key(|r| r.index);
            if every > 0 && p.records.len() % every == 0 {
                checkpoint(&p)?;
            }
            done();
            Ok::<_, RunError>(())
        })?;
        acc.into_inner()
            .map_err(|_| RunError::Nav("a run panicked".into()))
    }
}

/// Combines shards of one campaign into what one run of all their indices gives.
pub fn merge_parts(parts: &[CampaignPart]) -> Result<CampaignPart, RunError> {
    let first = parts
        .first()
        .ok_or_else(|| RunError::Nav("nothing to merge".into()))?;
    let mut all = CampaignPart::empty(first.spec.clone(), (0, 1));
    for p in parts {
        if p.spec != first.spec {
            return Err(RunError::Nav(
                "shards of different campaigns (scenario, seed, run count, variant or dispersions differ)"
                    .into(),
            ));
        }
        all.ensemble.merge(&p.ensemble)?;
        all.records.extend(p.records.iter().cloned());
    }
    all.records.sort_by_key(|r| r.index);
    if all.records.windows(2).any(|w| w[0].index == w[1].index) {
        return Err(RunError::Nav("a run is in more than one shard".into()));
    }
    Ok(all)
}

/// Writes `part.bin` (bincode 2; what `merge`, `resume` and `rerun` read) atomically: a
/// campaign killed while writing keeps its previous part.
pub fn write_part_bin(dir: &Path, part: &CampaignPart) -> Result<(), RunError> {
    std::fs::create_dir_all(dir)?;
    let bin = bincode::serde::encode_to_vec(part, bincode::config::standard())
        .map_err(|e| RunError::Nav(format!("encoding part.bin: {e}")))?;
    let tmp = dir.join("part.bin.tmp");
    std::fs::write(&tmp, bin)?;
    std::fs::rename(tmp, dir.join("part.bin"))?;
    Ok(())
}

/// Reads the `part.bin` in `dir`.
pub fn read_part(dir: &Path) -> Result<CampaignPart, RunError> {
    let path = dir.join("part.bin");
    let bytes =
        std::fs::read(&path).map_err(|e| RunError::Nav(format!("{}: {e}", path.display())))?;
    bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
        .map(|(p, _)| p)
        .map_err(|e| RunError::Nav(format!("{}: {e}", path.display())))
}

/// Whether two records or parts are equal bit for bit (NaN fields included, which `==` never
/// finds equal).
pub fn same_bits<T: serde::Serialize>(a: &T, b: &T) -> bool {
    let enc = |r: &T| bincode::serde::encode_to_vec(r, bincode::config::standard()).ok();
    enc(a).is_some() && enc(a) == enc(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use smsnav_nav::usque::{Z_975, chi2_quantile};

    fn spec(duration_s: f64, runs: u64, dispersions: Dispersions) -> CampaignSpec {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
        let text = std::fs::read_to_string(&path).unwrap().replacen(
            "duration_s = 600.0",
            &format!("duration_s = {duration_s:.1}"),
            1,
        );
        CampaignSpec {
            scenario_path: path,
            scenario_hash: fnv1a(text.as_bytes()),
            scenario_toml: text,
            campaign_seed: 7,
            runs_total: runs,
            variant: FilterVariant::Usque,
            calibration: CalibrationMode::None,
            dispersions,
        }
    }

    /// Setup: the default scenario's text; the same with a comment added and both process-noise
    /// tables changed; the same with the pixel noise changed instead. Expected: the first two
    /// draw alike (equal draw hashes: every run's seed the same), the third does not, and
    /// neither does another campaign seed.
    #[test]
    fn the_filter_s_noise_model_and_comments_leave_the_draws_alone() {
        let text = spec(12.0, 1, Dispersions::default()).scenario_toml;
        let retuned = format!("# a note\n{text}")
            .replacen(
                "base_linear_accel_psd_m2_s3 = 3.0e-14",
                "base_linear_accel_psd_m2_s3 = 6.0e-14",
                1,
            )
            .replacen(
                "base_linear_accel_psd_m2_s3 = 1.5e-17",
                "base_linear_accel_psd_m2_s3 = 1.5e-16",
                1,
            );
        let noisier = text.replacen("pixel_sigma_px = 1.0", "pixel_sigma_px = 1.5", 1);
        for edited in [
            "base_linear_accel_psd_m2_s3 = 3.0e-14",
            "base_linear_accel_psd_m2_s3 = 1.5e-17",
            "pixel_sigma_px = 1.0",
        ] {
            assert!(text.contains(edited), "{edited}");
        }
        let h = draw_hash(&text).unwrap();
        assert_eq!(draw_hash(&retuned).unwrap(), h);
        assert_ne!(draw_hash(&noisier).unwrap(), h);
        assert_ne!(fnv1a(retuned.as_bytes()), fnv1a(text.as_bytes()));
        assert_ne!(run_seed(h, 7, 3), run_seed(h, 8, 3));
        assert_ne!(run_seed(h, 7, 3), run_seed(h, 7, 4));
    }

    /// A run on the shared truth is the run with its own truth, row for row (the shortcut
    /// changes nothing); runs of other seeds and indices differ; the
    /// ensemble of four runs equals, exactly, the merge of two shards made in another order;
    /// and a campaign resumed from a part holding some runs equals the one run whole.
    #[test]
    fn shared_truth_runs_equal_full_runs_and_parts_merge_and_resume_exactly() {
        let c = Campaign::new(spec(12.0, 4, Dispersions::default())).unwrap();
        assert!(c.shares_truth());
        // the same run with its truth simulated on its own (the path of dispersed campaigns,
        // which the dispersion test ties to `crate::run`)
        let mut alone = Campaign::new(c.spec.clone()).unwrap();
        alone.truth = None;
        let (own, _) = alone.execute(2).unwrap();
        let (shared, _) = c.execute(2).unwrap();
        assert!(shared.rows == own.rows, "sharing the truth changed run 2");
        assert_eq!(shared.nees.len(), shared.rows.len());
        assert!(shared.nees.iter().all(|x| x.is_finite() && *x > 0.0));

        let whole = c
            .complete(
                CampaignPart::empty(c.spec.clone(), (0, 1)),
                None,
                0,
                |_| Ok(()),
                || {},
            )
            .unwrap();
        assert!(whole.is_whole());
        assert_eq!(whole.records.len(), 4);
        assert!(
            whole.records.iter().all(|r| r.status == "ok"),
            "{:?}",
            whole.records
        );
        let starts: Vec<_> = (0..4)
            .map(|k| c.scenario_of(k).unwrap().1.initial_offset)
            .collect();
        assert!(starts.windows(2).all(|w| w[0] != w[1]));

        let shards: Vec<CampaignPart> = [(1, 2), (0, 2)]
            .into_iter()
            .map(|sh| {
                c.complete(
                    CampaignPart::empty(c.spec.clone(), sh),
                    None,
                    0,
                    |_| Ok(()),
                    || {},
                )
                .unwrap()
            })
            .collect();
        let merged = merge_parts(&shards).unwrap();
        assert!(
            same_bits(&merged, &whole),
            "merged shards differ from the whole"
        );

        // a part interrupted after run 3, resumed
        let mut partial = CampaignPart::empty(c.spec.clone(), (0, 1));
        let (rec, ens, _) = c.run_record(3);
        partial.records.push(rec);
        partial.ensemble.merge(&ens).unwrap();
        assert_eq!(partial.missing(), vec![0, 1, 2]);
        let checkpoints = std::sync::atomic::AtomicUsize::new(0);
        let resumed = c
            .complete(
                partial,
                None,
                1,
                |_| {
                    checkpoints.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    Ok(())
                },
                || {},
            )
            .unwrap();
        assert!(
            same_bits(&resumed, &whole),
            "the resumed campaign differs from the whole"
        );
        assert_eq!(checkpoints.into_inner(), 3);

        let steps = whole.ensemble.steps();
        assert_eq!(steps.len(), shared.rows.len());
        assert!(steps.iter().all(|st| st.n == 4));
        assert!(
            steps[0].ensemble_sigma.iter().all(|v| *v > 0.0),
            "{:?}",
            steps[0]
        );
        // each step's NEES is the mean of the four runs' own NEES at that time, its band that
        // of χ²(24·4)/4
        let runs: Vec<RunOutput> = (0..4).map(|k| c.execute(k).unwrap().0).collect();
        let want_band = [
            chi2_quantile(96.0, -Z_975) / 4.0,
            chi2_quantile(96.0, Z_975) / 4.0,
        ];
        let body_band = [
            chi2_quantile(48.0, -Z_975) / 4.0,
            chi2_quantile(48.0, Z_975) / 4.0,
        ];
        for (j, st) in steps.iter().enumerate() {
            let mean = runs.iter().map(|r| r.nees[j]).sum::<f64>() / 4.0;
            assert!(
                (st.nees - mean).abs() <= 1e-9 * mean,
                "step {j}: {} vs {mean}",
                st.nees
            );
            assert_eq!(st.nees_band, want_band);
            // and each body's, of its 12 states alone
            for b in 0..2 {
                let mean = runs.iter().map(|r| r.nees_bodies[j][b]).sum::<f64>() / 4.0;
                assert!(
                    (st.nees_bodies[b] - mean).abs() <= 1e-9 * mean,
                    "step {j}, body {b}: {} vs {mean}",
                    st.nees_bodies[b]
                );
            }
            for k in 0..2 {
                assert!(
                    (st.nees_body_band[k] - body_band[k]).abs() <= 1e-12 * body_band[k],
                    "{:?} vs {body_band:?}",
                    st.nees_body_band
                );
            }
        }
        assert!(
            steps
                .iter()
                .any(|st| st.nis_runs == 4 && st.nis_band[0] < st.nis_band[1])
        );
    }

    /// The dispersions recorded per run are the ones the filter and the truth got: the first
    /// estimate is the planned state moved by the recorded initial offset (the true base
    /// starts on the plan), the draws have the configured size, and the run made again from
    /// the recorded values alone (seed, spin rate, calibration seed) equals the campaign's run
    /// bit for bit, while the nominal spin rate gives another run.
    #[test]
    fn recorded_dispersions_reach_the_filter_and_the_truth() {
        let d = Dispersions {
            spin_rate_sigma_deg_s: 0.5,
            calibration: true,
            model_truth: false,
        };
        let c = Campaign::new(spec(6.0, 3, d)).unwrap();
        assert!(!c.shares_truth());
        let nominal_spin = c.scenario.file.target.spin_rate_deg_s;
        let sigma = crate::initial::initial_sigma(&c.scenario);
        let mut spins = Vec::new();
        for k in 0..3 {
            let (rec, _, out) = c.run_record(k);
            let out = out.unwrap();
            let a = rec.applied.clone().unwrap();
            let e0 = out.rows[0].est.error_from(&out.rows[0].truth, &c.grp);
            for i in 0..12 {
                assert!(
                    (e0[i] - a.initial_offset[i]).abs() < 1e-6 * sigma[i],
                    "run {k}, base state {i}: first estimate {} vs recorded {}",
                    e0[i],
                    a.initial_offset[i]
                );
            }
            for (i, (x, s)) in a.initial_offset.iter().zip(&sigma).enumerate() {
                assert!(
                    *x != 0.0 && x.abs() < 6.0 * s,
                    "run {k}, state {i}: {x} vs σ {s}"
                );
            }
            assert_eq!(a.calibration_seed, rec.seed);
            assert!((a.spin_rate_deg_s - nominal_spin).abs() < 3.0);
            spins.push(a.spin_rate_deg_s);
            let mut s = c.scenario.clone();
            s.file.run.seed = rec.seed;
            s.file.target.spin_rate_deg_s = a.spin_rate_deg_s;
            let opts = RunOptions {
                run_index: k,
                ..RunOptions::default()
            };
            let again = crate::run(&s, &opts).unwrap();
            assert!(
                again.rows == out.rows,
                "run {k} not made again from its record"
            );
            s.file.target.spin_rate_deg_s = nominal_spin;
            let nominal = crate::run(&s, &opts).unwrap();
            assert!(
                nominal.rows != out.rows,
                "run {k}: the spin dispersion changed nothing"
            );
        }
        assert!(spins.iter().all(|x| *x != nominal_spin));
        assert!(spins.windows(2).all(|w| w[0] != w[1]));
    }
}
