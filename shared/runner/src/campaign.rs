//! Monte-Carlo campaigns, the core the campaign tool (issue 13) builds on: the truth simulated
//! once and shared by every run, per-run seeds, and per-time ensemble sums that merge exactly.
//!
//! Why the truth can be shared: the scenario seed's streams are separate
//! (`config::random::Stream`): calibration errors are drawn by the plant alone, pixel noise and
//! camera faults by the camera rig, encoder noise by the encoders, the initial error by
//! [`crate::initial`] (indexed by run). A run's scenario differs from the campaign's only in its
//! seed, which the truth (already simulated with the campaign's) never sees.

use crate::RunError;
use crate::run::{RunOptions, RunOutput, TruthItem, run_on};
use smsnav_config::Scenario;
use smsnav_msgs::{Commands, TruthState};
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::Options;
use std::time::Instant;

/// The truth of a scenario, simulated once: every published sample with its commands.
pub struct SharedTruth {
    samples: Vec<(TruthState, Commands)>,
}

impl SharedTruth {
    /// Simulates `scenario`'s truth (its seed's calibration errors) over the whole run.
    pub fn simulate(scenario: &Scenario) -> Result<SharedTruth, RunError> {
        let mut truth = TruthRun::new(scenario, Options::default())
            .map_err(|e| RunError::Truth(e.to_string()))?;
        let mut samples = Vec::new();
        while let Some(s) = truth.next_sample() {
            let (_, ts, cmd) = s.map_err(|e| RunError::Truth(e.to_string()))?;
            samples.push((ts, cmd));
        }
        Ok(SharedTruth { samples })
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
        self.samples.iter().map(|(t, c)| Ok((*t, *c, None)))
    }
}

/// SplitMix64's finalizer: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of run `index` of a campaign: a pure function of the scenario's hash, the
/// campaign seed and the index.
pub fn run_seed(scenario_hash: u64, campaign_seed: u64, index: u64) -> u64 {
    mix(mix(mix(scenario_hash) ^ campaign_seed.wrapping_add(0x9e37_79b9_7f4a_7c15)) ^ index)
}

/// Run `index` of the campaign on `truth` (simulated from `scenario`): the scenario with
/// `seed` (new measurement noise, new initial draw `index`), the same truth.
pub fn run_shared(
    scenario: &Scenario,
    truth: &SharedTruth,
    seed: u64,
    index: u64,
) -> Result<RunOutput, RunError> {
    let mut s = scenario.clone();
    s.file.run.seed = seed;
    let opts = RunOptions {
        run_index: index,
        ..RunOptions::default()
    };
    run_on(&s, &opts, truth.items(), Instant::now())
}

/// Fixed-point scale of [`Ensemble`]'s sums: integer sums do not depend on the order in which
/// runs or shards are added, so merged shards equal one big campaign bit for bit.
const SCALE: f64 = (1u64 << 60) as f64;

fn fixed(x: f64) -> i128 {
    (x * SCALE).round() as i128
}

/// Per estimate time, sums over the runs of the 24 error states (the filter's coordinates:
/// GRP for attitude), their squares, the filter's variances, and the count inside ±3σ.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Ensemble {
    /// Estimate times, ns (every run publishes at the same times).
    pub t_ns: Vec<u64>,
    /// Runs added per time.
    pub n: Vec<u64>,
    sum_e: Vec<[i128; 24]>,
    sum_e2: Vec<[i128; 24]>,
    sum_var: Vec<[i128; 24]>,
    inside: Vec<[u64; 24]>,
}

/// An [`Ensemble`]'s statistics at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct EnsembleStep {
    /// Time, ns.
    pub t_ns: u64,
    /// Runs.
    pub n: u64,
    /// Mean error per error state.
    pub mean: [f64; 24],
    /// Ensemble standard deviation (about the mean) per error state.
    pub ensemble_sigma: [f64; 24],
    /// Root mean filter variance per error state.
    pub filter_sigma: [f64; 24],
    /// Share of runs inside their ±3σ per error state.
    pub inside_3sigma: [f64; 24],
}

impl Ensemble {
    /// Adds one run's rows (errors from `grp`, the scenario's attitude parametrization).
    pub fn add(&mut self, out: &RunOutput, grp: &smsnav_geometry::Grp) -> Result<(), RunError> {
        if self.t_ns.is_empty() {
            let k = out.rows.len();
            self.t_ns = out.rows.iter().map(|r| r.t_ns).collect();
            self.n = vec![0; k];
            self.sum_e = vec![[0; 24]; k];
            self.sum_e2 = vec![[0; 24]; k];
            self.sum_var = vec![[0; 24]; k];
            self.inside = vec![[0; 24]; k];
        }
        if out.rows.len() != self.t_ns.len()
            || out.rows.iter().zip(&self.t_ns).any(|(r, t)| r.t_ns != *t)
        {
            return Err(RunError::Nav(
                "a run's estimate times differ from the ensemble's".into(),
            ));
        }
        for (j, r) in out.rows.iter().enumerate() {
            let e = crate::summary::error_state(r, grp);
            self.n[j] += 1;
            for (i, (e, s3)) in e.iter().zip(&r.sigma3).enumerate() {
                let sigma = s3 / 3.0;
                self.sum_e[j][i] += fixed(*e);
                self.sum_e2[j][i] += fixed(e * e);
                self.sum_var[j][i] += fixed(sigma * sigma);
                self.inside[j][i] += u64::from(e.abs() <= *s3);
            }
        }
        Ok(())
    }

    /// Adds another ensemble of the same times (a shard).
    pub fn merge(&mut self, other: &Ensemble) -> Result<(), RunError> {
        if self.t_ns.is_empty() {
            *self = other.clone();
            return Ok(());
        }
        if other.t_ns.is_empty() {
            return Ok(());
        }
        if other.t_ns != self.t_ns {
            return Err(RunError::Nav("merging ensembles of different times".into()));
        }
        for j in 0..self.t_ns.len() {
            self.n[j] += other.n[j];
            for i in 0..24 {
                self.sum_e[j][i] += other.sum_e[j][i];
                self.sum_e2[j][i] += other.sum_e2[j][i];
                self.sum_var[j][i] += other.sum_var[j][i];
                self.inside[j][i] += other.inside[j][i];
            }
        }
        Ok(())
    }

    /// The statistics per time.
    pub fn steps(&self) -> Vec<EnsembleStep> {
        (0..self.t_ns.len())
            .map(|j| {
                let n = self.n[j].max(1) as f64;
                let f = |x: i128| x as f64 / SCALE;
                let mean: [f64; 24] = std::array::from_fn(|i| f(self.sum_e[j][i]) / n);
                EnsembleStep {
                    t_ns: self.t_ns[j],
                    n: self.n[j],
                    mean,
                    ensemble_sigma: std::array::from_fn(|i| {
                        (f(self.sum_e2[j][i]) / n - mean[i] * mean[i])
                            .max(0.0)
                            .sqrt()
                    }),
                    filter_sigma: std::array::from_fn(|i| (f(self.sum_var[j][i]) / n).sqrt()),
                    inside_3sigma: std::array::from_fn(|i| self.inside[j][i] as f64 / n),
                }
            })
            .collect()
    }
}

/// What one run of a campaign gave.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    /// Run index.
    pub index: u64,
    /// Its seed ([`run_seed`]).
    pub seed: u64,
    /// `ok`, `diverged` (an inconsistency alarm was raised) or `failed` (with `error`).
    pub status: String,
    /// Why it failed.
    pub error: Option<String>,
    /// Last-200 s RMS (position mm, attitude deg): base, then EE.
    pub rms: [f64; 4],
    /// Smallest share inside ±3σ over the 24 components after 60 s.
    pub inside_3sigma_min: f64,
    /// Mean NIS.
    pub mean_nis: f64,
}

/// A campaign or a shard of one: the runs it holds and their ensemble.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CampaignPart {
    /// Hash of the scenario text.
    pub scenario_hash: u64,
    /// Campaign seed.
    pub campaign_seed: u64,
    /// Runs of the whole campaign.
    pub runs_total: u64,
    /// The runs held, by index.
    pub records: Vec<RunRecord>,
    /// Their ensemble (runs that failed are not in it).
    pub ensemble: Ensemble,
}

/// FNV-1a of `bytes` (the scenario's hash in [`run_seed`]).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The run indices of shard `k` of `n` (`k < n`): every `n`-th from `k`.
pub fn shard_indices(runs: u64, k: u64, n: u64) -> Vec<u64> {
    (k..runs).step_by(n.max(1) as usize).collect()
}

/// Runs `indices` of the campaign (each a pure function of the scenario hash, the campaign
/// seed and its index) on the shared `truth`, in parallel; `done` is called after each run.
pub fn run_part(
    scenario: &Scenario,
    truth: &SharedTruth,
    scenario_hash: u64,
    campaign_seed: u64,
    runs_total: u64,
    indices: &[u64],
    done: impl Fn() + Sync,
) -> Result<CampaignPart, RunError> {
    use rayon::prelude::*;
    let grp = smsnav_geometry::Grp::new(scenario.file.filter.grp_a, scenario.file.filter.grp_f)
        .map_err(|e| RunError::Nav(e.to_string()))?;
    let (mut records, ensemble) = indices
        .par_iter()
        .map(|&k| {
            let seed = run_seed(scenario_hash, campaign_seed, k);
            let mut ens = Ensemble::default();
            let rec = match run_shared(scenario, truth, seed, k) {
                Ok(out) => {
                    let sm = crate::summary::summarize(&out, &grp);
                    let added = ens.add(&out, &grp);
                    RunRecord {
                        index: k,
                        seed,
                        status: match (&added, sm.inconsistent_estimates) {
                            (Err(_), _) => "failed",
                            (Ok(()), 0) => "ok",
                            _ => "diverged",
                        }
                        .into(),
                        error: added.err().map(|e| e.to_string()),
                        rms: [
                            sm.base.rms_position_mm,
                            sm.base.rms_attitude_deg,
                            sm.ee.rms_position_mm,
                            sm.ee.rms_attitude_deg,
                        ],
                        inside_3sigma_min: sm.inside_3sigma_min,
                        mean_nis: sm.mean_nis,
                    }
                }
                Err(e) => RunRecord {
                    index: k,
                    seed,
                    status: "failed".into(),
                    error: Some(e.to_string()),
                    rms: [f64::NAN; 4],
                    inside_3sigma_min: f64::NAN,
                    mean_nis: f64::NAN,
                },
            };
            done();
            (rec, ens)
        })
        // folded as they come (never every run's ensemble in memory at once); the integer
        // sums make the result independent of how rayon splits and orders the work
        .try_fold(
            || (Vec::new(), Ensemble::default()),
            |(mut recs, mut acc), (rec, ens)| {
                acc.merge(&ens)?;
                recs.push(rec);
                Ok::<_, RunError>((recs, acc))
            },
        )
        .try_reduce(
            || (Vec::new(), Ensemble::default()),
            |(mut ra, mut ea), (rb, eb)| {
                ea.merge(&eb)?;
                ra.extend(rb);
                Ok((ra, ea))
            },
        )?;
    records.sort_by_key(|r| r.index);
    Ok(CampaignPart {
        scenario_hash,
        campaign_seed,
        runs_total,
        records,
        ensemble,
    })
}

/// Combines shards of one campaign into what one run of all their indices gives.
pub fn merge_parts(parts: &[CampaignPart]) -> Result<CampaignPart, RunError> {
    let first = parts
        .first()
        .ok_or_else(|| RunError::Nav("nothing to merge".into()))?;
    let mut all = CampaignPart {
        records: Vec::new(),
        ensemble: Ensemble::default(),
        ..first.clone()
    };
    for p in parts {
        if (p.scenario_hash, p.campaign_seed, p.runs_total)
            != (first.scenario_hash, first.campaign_seed, first.runs_total)
        {
            return Err(RunError::Nav(
                "shards of different campaigns (scenario, seed or run count differ)".into(),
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

/// Writes a part: `part.bin` (bincode 2, what `merge` reads), `runs.csv` (one row per run),
/// `stats.csv` (per estimate time: runs, and per error state the ensemble mean, ensemble σ,
/// mean filter σ and share inside ±3σ) and `manifest.json` (counts per status).
pub fn write_part(dir: &std::path::Path, part: &CampaignPart) -> Result<(), RunError> {
    use std::io::Write;
    std::fs::create_dir_all(dir)?;
    let bin = bincode::serde::encode_to_vec(part, bincode::config::standard())
        .map_err(|e| RunError::Nav(format!("encoding part.bin: {e}")))?;
    std::fs::write(dir.join("part.bin"), bin)?;
    let mut runs = std::io::BufWriter::new(std::fs::File::create(dir.join("runs.csv"))?);
    writeln!(
        runs,
        "index,seed,status,base_rms_mm,base_rms_deg,ee_rms_mm,ee_rms_deg,inside_3sigma_min,mean_nis,error"
    )?;
    for r in &part.records {
        writeln!(
            runs,
            "{},{},{},{},{},{},{},{},{},{}",
            r.index,
            r.seed,
            r.status,
            r.rms[0],
            r.rms[1],
            r.rms[2],
            r.rms[3],
            r.inside_3sigma_min,
            r.mean_nis,
            r.error.as_deref().unwrap_or("").replace(',', ";")
        )?;
    }
    let mut st = std::io::BufWriter::new(std::fs::File::create(dir.join("stats.csv"))?);
    let mut head = vec!["t_s".to_string(), "runs".to_string()];
    for q in ["mean", "ens_sigma", "filter_sigma", "inside3"] {
        head.extend((0..24).map(|i| format!("{q}_{i}")));
    }
    writeln!(st, "{}", head.join(","))?;
    for step in part.ensemble.steps() {
        let mut row = vec![format!("{}", step.t_ns as f64 * 1e-9), step.n.to_string()];
        for v in [
            &step.mean,
            &step.ensemble_sigma,
            &step.filter_sigma,
            &step.inside_3sigma,
        ] {
            row.extend(v.iter().map(|x| format!("{x:e}")));
        }
        writeln!(st, "{}", row.join(","))?;
    }
    let count = |s: &str| part.records.iter().filter(|r| r.status == s).count();
    let manifest = serde_json::json!({
        "scenario_hash": format!("{:016x}", part.scenario_hash),
        "campaign_seed": part.campaign_seed,
        "runs_total": part.runs_total,
        "runs_here": part.records.len(),
        "ok": count("ok"),
        "diverged": count("diverged"),
        "failed": count("failed"),
        "runs": part.records.iter().map(|r| serde_json::json!({"index": r.index, "status": r.status})).collect::<Vec<_>>(),
    });
    std::fs::write(
        dir.join("manifest.json"),
        serde_json::to_string_pretty(&manifest).map_err(|e| RunError::Nav(e.to_string()))?,
    )?;
    Ok(())
}

/// Reads a part written by [`write_part`].
pub fn read_part(dir: &std::path::Path) -> Result<CampaignPart, RunError> {
    let bytes = std::fs::read(dir.join("part.bin"))?;
    bincode::serde::decode_from_slice(&bytes, bincode::config::standard())
        .map(|(p, _)| p)
        .map_err(|e| RunError::Nav(format!("{}: {e}", dir.join("part.bin").display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(duration_s: f64) -> Scenario {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
        let text = std::fs::read_to_string(&path).unwrap().replacen(
            "duration_s = 600.0",
            &format!("duration_s = {duration_s:.1}"),
            1,
        );
        Scenario::from_toml(&text, &path).unwrap()
    }

    /// A run on the shared truth is the in-process run of the same seed and index, row for
    /// row (the shortcut changes nothing); runs of other seeds and indices differ (the
    /// dispersions and the noise reach the filter); and the ensemble of four runs equals,
    /// exactly, the merge of two shards added in another order.
    #[test]
    fn shared_truth_runs_equal_full_runs_and_shards_merge_exactly() {
        let s = scenario(12.0);
        let grp = smsnav_geometry::Grp::new(s.file.filter.grp_a, s.file.filter.grp_f).unwrap();
        let truth = SharedTruth::simulate(&s).unwrap();
        assert_eq!(truth.len() as u64, s.duration_ns / s.truth_period_ns + 1);
        let full = crate::run(
            &s,
            &RunOptions {
                run_index: 2,
                ..RunOptions::default()
            },
        )
        .unwrap();
        let shared = run_shared(&s, &truth, s.file.run.seed, 2).unwrap();
        assert_eq!(shared.rows, full.rows);

        let seeds: Vec<u64> = (0..4).map(|k| run_seed(0xabc, 7, k)).collect();
        let runs: Vec<RunOutput> = (0..4)
            .map(|k| run_shared(&s, &truth, seeds[k as usize], k).unwrap())
            .collect();
        assert!(seeds.windows(2).all(|w| w[0] != w[1]));
        for k in 1..4 {
            assert_ne!(
                runs[0].rows[0].est, runs[k].rows[0].est,
                "run {k}: same start"
            );
        }
        let mut whole = Ensemble::default();
        for r in &runs {
            whole.add(r, &grp).unwrap();
        }
        let (mut a, mut b) = (Ensemble::default(), Ensemble::default());
        a.add(&runs[1], &grp).unwrap();
        a.add(&runs[0], &grp).unwrap();
        b.add(&runs[3], &grp).unwrap();
        b.add(&runs[2], &grp).unwrap();
        let mut merged = b.clone();
        merged.merge(&a).unwrap();
        assert_eq!(merged, whole);
        let steps = whole.steps();
        assert_eq!(steps.len(), runs[0].rows.len());
        assert!(steps.iter().all(|st| st.n == 4));
        // the ensemble's spread is there from the start (the initial draws differ)
        assert!(
            steps[0].ensemble_sigma.iter().all(|v| *v > 0.0),
            "{:?}",
            steps[0]
        );
    }
}
