//! A campaign's outputs: `runs.csv`, `stats.csv`, `manifest.json` and `report.md` (tables and
//! a consistency verdict). The figures are computed once here ([`Figures`]) and reused by the
//! recording and the plots.

use super::{CampaignPart, EnsembleStep, RunRecord, write_part_bin};
use crate::RunError;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// The eight 3-vector quantities of the error state, in `msgs::error_state` order, with the
/// unit they are reported in.
pub const QUANTITIES: [(&str, &str); 8] = [
    ("base attitude", "deg"),
    ("base position", "mm"),
    ("base rate", "deg/s"),
    ("base velocity", "mm/s"),
    ("EE attitude", "deg"),
    ("EE position", "mm"),
    ("EE rate", "deg/s"),
    ("EE velocity", "mm/s"),
];

/// Column names of the error states (`base_att_x`, …).
pub fn state_names() -> Vec<String> {
    let mut v = Vec::new();
    for b in ["base", "ee"] {
        for q in ["att", "pos", "rate", "vel"] {
            for a in ["x", "y", "z"] {
                v.push(format!("{b}_{q}_{a}"));
            }
        }
    }
    v
}

pub use smsnav_evaluation::ensemble::unit_factor;

/// Time before which the filter is converging (consistency figures are taken after it; half
/// the run if that is shorter), s.
pub const SETTLE_S: f64 = 60.0;

/// Window of the steady-state figures at the end of the run (the whole run if shorter), s.
pub const WINDOW_S: f64 = 200.0;

/// A stretch where most runs are outside their ±3σ on one component at once.
#[derive(Debug, Clone, PartialEq)]
pub struct Stretch {
    /// Error state.
    pub state: usize,
    /// Start and end, s.
    pub t_s: [f64; 2],
    /// Smallest share inside ±3σ in it.
    pub min_inside: f64,
}

/// The campaign's headline figures.
#[derive(Debug, Clone)]
pub struct Figures {
    /// Settling time used, s ([`SETTLE_S`]).
    pub settle_s: f64,
    /// End window used, s ([`WINDOW_S`]).
    pub window_s: f64,
    /// Runs ok, diverged, failed.
    pub counts: [usize; 3],
    /// Ensemble RMS (√(mean² + σ²), norm over the axes) of base position (mm), base attitude
    /// (deg), EE position, EE attitude at the first estimate.
    pub rms_start: [f64; 4],
    /// The same, averaged over the last 200 s.
    pub rms_end: [f64; 4],
    /// The same, largest over the run.
    pub rms_peak: [f64; 4],
    /// Share of the steps after [`SETTLE_S`] with the average NEES inside its 95 % band.
    pub nees_inside: f64,
    /// Share of all steps with the average NEES inside its band.
    pub nees_inside_all: f64,
    /// Mean of the average NEES after [`SETTLE_S`].
    pub nees_mean: f64,
    /// Its course: over each third of the run after [`SETTLE_S`], the mean of the average
    /// NEES of all 24 states and of each body's 12 alone (what the whole holds beyond the two
    /// is the bodies' cross-correlation).
    pub nees_course: Vec<NeesWindow>,
    /// Share of update steps after [`SETTLE_S`] with the average NIS inside its band.
    pub nis_inside: f64,
    /// Mean of the average NIS over the mean degrees of freedom after [`SETTLE_S`].
    pub nis_over_dof: f64,
    /// Per quantity: median over the steps after [`SETTLE_S`] of ensemble σ / mean filter σ
    /// (the axes' ratios pooled).
    pub sigma_ratio: [f64; 8],
    /// Per quantity: share of runs inside ±3σ, averaged over the steps after [`SETTLE_S`] and
    /// the axes.
    pub inside_3sigma: [f64; 8],
    /// Per quantity, its part of the average NEES without correlations, averaged over the
    /// steps after [`SETTLE_S`]: Σ over its axes of (ensemble mean / filter σ)², the error
    /// common to the runs (0 for a consistent filter) …
    pub nees_bias: [f64; 8],
    /// … and Σ of (ensemble σ / filter σ)², the spread (3 for a consistent filter).
    pub nees_spread: [f64; 8],
    /// Most runs flagged inconsistent at one time.
    pub max_inconsistent: u64,
    /// Stretches of at least 1 s where under half the runs are inside ±3σ on a component.
    pub stretches: Vec<Stretch>,
}

/// The average NEES over a stretch of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct NeesWindow {
    /// Start and end of the stretch, s.
    pub span_s: [f64; 2],
    /// Mean of the average NEES of all 24 states, and its band's mean.
    pub all: (f64, [f64; 2]),
    /// The same for each body's 12 states alone (base, EE), and one body's band's mean.
    pub bodies: ([f64; 2], [f64; 2]),
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v
        .filter(|x| x.is_finite())
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn t_s(st: &EnsembleStep) -> f64 {
    st.t_ns as f64 * 1e-9
}

impl Figures {
    /// From a part's records and per-time statistics (`rad_per_grp`: the attitude units).
    pub fn new(part: &CampaignPart, steps: &[EnsembleStep], rad_per_grp: f64) -> Figures {
        let count = |s: &str| part.records.iter().filter(|r| r.status == s).count();
        let norm_rms = |st: &EnsembleStep, i0: usize| {
            let k = unit_factor(i0, rad_per_grp);
            (i0..i0 + 3)
                .map(|i| st.mean[i].powi(2) + st.ensemble_sigma[i].powi(2))
                .sum::<f64>()
                .sqrt()
                * k
        };
        let blocks = [3, 0, 15, 12];
        let t_end = steps.last().map(t_s).unwrap_or(0.0);
        let settle_s = SETTLE_S.min(t_end / 2.0);
        let window_s = WINDOW_S.min(t_end);
        let end: Vec<&EnsembleStep> = steps
            .iter()
            .filter(|s| t_s(s) >= t_end - window_s)
            .collect();
        let late: Vec<&EnsembleStep> = steps.iter().filter(|s| t_s(s) >= settle_s).collect();
        let share = |v: &mut dyn Iterator<Item = bool>| {
            let (a, n) = v.fold((0usize, 0usize), |(a, n), b| (a + usize::from(b), n + 1));
            a as f64 / n.max(1) as f64
        };
        let mut stretches = Vec::new();
        for i in 0..24 {
            // (start, end, fewest inside) of the stretch being followed
            let mut open: Option<(f64, f64, f64)> = None;
            let mut close = |o: (f64, f64, f64)| {
                if o.1 - o.0 >= 1.0 {
                    stretches.push(Stretch {
                        state: i,
                        t_s: [o.0, o.1],
                        min_inside: o.2,
                    });
                }
            };
            for st in steps {
                let x = st.inside_3sigma[i];
                open = match open {
                    _ if x >= 0.5 => {
                        open.map(&mut close);
                        None
                    }
                    None => Some((t_s(st), t_s(st), x)),
                    Some((a, _, m)) => Some((a, t_s(st), m.min(x))),
                };
            }
            open.map(&mut close);
        }
        Figures {
            settle_s,
            window_s,
            counts: [count("ok"), count("diverged"), count("failed")],
            rms_start: blocks.map(|i0| steps.first().map(|s| norm_rms(s, i0)).unwrap_or(f64::NAN)),
            rms_end: blocks.map(|i0| mean(end.iter().map(|s| norm_rms(s, i0)))),
            rms_peak: blocks.map(|i0| {
                steps
                    .iter()
                    .map(|s| norm_rms(s, i0))
                    .fold(f64::NAN, f64::max)
            }),
            nees_inside: share(&mut late.iter().map(|s| s.nees_inside())),
            nees_inside_all: share(&mut steps.iter().map(|s| s.nees_inside())),
            nees_mean: mean(late.iter().map(|s| s.nees)),
            nees_course: (0..3)
                .map(|k| {
                    let span = (t_end - settle_s) / 3.0;
                    let span_s = [settle_s + k as f64 * span, settle_s + (k + 1) as f64 * span];
                    let w: Vec<&&EnsembleStep> = late
                        .iter()
                        .filter(|s| t_s(s) >= span_s[0] && (t_s(s) < span_s[1] || k == 2))
                        .collect();
                    let m = |f: &dyn Fn(&EnsembleStep) -> f64| mean(w.iter().map(|s| f(s)));
                    NeesWindow {
                        span_s,
                        all: (
                            m(&|s| s.nees),
                            [m(&|s| s.nees_band[0]), m(&|s| s.nees_band[1])],
                        ),
                        bodies: (
                            [m(&|s| s.nees_bodies[0]), m(&|s| s.nees_bodies[1])],
                            [m(&|s| s.nees_body_band[0]), m(&|s| s.nees_body_band[1])],
                        ),
                    }
                })
                .collect(),
            nis_inside: share(&mut late.iter().filter_map(|s| s.nis_inside())),
            nis_over_dof: mean(
                late.iter()
                    .filter(|s| s.nis_runs > 0)
                    .map(|s| s.nis / s.nis_dof),
            ),
            sigma_ratio: std::array::from_fn(|q| {
                median(
                    late.iter()
                        .flat_map(|s| {
                            (3 * q..3 * q + 3).map(|i| s.ensemble_sigma[i] / s.filter_sigma[i])
                        })
                        .collect(),
                )
            }),
            inside_3sigma: std::array::from_fn(|q| {
                mean(
                    late.iter()
                        .flat_map(|s| (3 * q..3 * q + 3).map(|i| s.inside_3sigma[i])),
                )
            }),
            nees_bias: std::array::from_fn(|q| {
                mean(late.iter().map(|s| {
                    (3 * q..3 * q + 3)
                        .map(|i| (s.mean[i] / s.filter_sigma[i]).powi(2))
                        .sum::<f64>()
                }))
            }),
            nees_spread: std::array::from_fn(|q| {
                mean(late.iter().map(|s| {
                    (3 * q..3 * q + 3)
                        .map(|i| (s.ensemble_sigma[i] / s.filter_sigma[i]).powi(2))
                        .sum::<f64>()
                }))
            }),
            max_inconsistent: steps.iter().map(|s| s.inconsistent).max().unwrap_or(0),
            stretches,
        }
    }
}

/// The closed loop's section of the report (runs with control figures only): capture rate,
/// capture times, the true EE's error at capture, the base's impulse.
fn closed_loop_section(t: &mut String, records: &[RunRecord]) {
    let runs: Vec<&crate::summary::ControlFigures> =
        records.iter().filter_map(|r| r.control.as_ref()).collect();
    if runs.is_empty() {
        return;
    }
    let captured: Vec<&&crate::summary::ControlFigures> =
        runs.iter().filter(|c| c.captured_s.is_some()).collect();
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            f64::NAN
        } else {
            v[((v.len() - 1) as f64 * p).round() as usize]
        }
    };
    let col = |f: &dyn Fn(&crate::summary::ControlFigures) -> Option<f64>| -> Vec<f64> {
        runs.iter()
            .filter_map(|c| f(c))
            .filter(|x| x.is_finite())
            .collect()
    };
    let mut times = col(&|c| c.captured_s);
    let mut pos = col(&|c| c.truth_at_capture.map(|e| e[0]));
    let mut att = col(&|c| c.truth_at_capture.map(|e| e[1]));
    let mut imp = col(&|c| Some(c.base_impulse[0]));
    let within = runs
        .iter()
        .filter(|c| {
            c.truth_at_capture
                .is_some_and(|e| e[0] <= 10.0 && e[1] <= 1.0)
        })
        .count();
    let held = runs.iter().filter(|c| c.hold_s > 0.0).count();
    let _ = writeln!(t, "## Closed loop\n");
    let _ = writeln!(
        t,
        "Capture declared in {} of {} runs; the true EE within 1 cm and 1° of the grasp pose at capture in {within} ({:.1} %); {held} runs held at some time.\n",
        captured.len(),
        runs.len(),
        100.0 * within as f64 / runs.len() as f64
    );
    let _ = writeln!(
        t,
        "| quantity | median | 95 % | max |\n|---|---|---|---|\n| capture time, s | {:.2} | {:.2} | {:.2} |\n| true EE position error at capture, mm | {:.2} | {:.2} | {:.2} |\n| true EE attitude error at capture, deg | {:.3} | {:.3} | {:.3} |\n| base ∫\\|F\\|dt, N·s | {:.1} | {:.1} | {:.1} |\n",
        pct(&mut times, 0.5),
        pct(&mut times, 0.95),
        pct(&mut times, 1.0),
        pct(&mut pos, 0.5),
        pct(&mut pos, 0.95),
        pct(&mut pos, 1.0),
        pct(&mut att, 0.5),
        pct(&mut att, 0.95),
        pct(&mut att, 1.0),
        pct(&mut imp, 0.5),
        pct(&mut imp, 0.95),
        pct(&mut imp, 1.0),
    );
    let failed: Vec<&RunRecord> = records
        .iter()
        .filter(|r| r.control.as_ref().is_some_and(|c| c.captured_s.is_none()))
        .collect();
    if !failed.is_empty() {
        let _ = writeln!(
            t,
            "| run without capture | true EE at the end (mm, deg) | hold, s | status |\n|---|---|---|---|"
        );
        for r in failed.iter().take(20) {
            let c = r.control.as_ref().expect("filtered");
            let _ = writeln!(
                t,
                "| {} | {:.1}, {:.2} | {:.1} | {} |",
                r.index, c.truth_at_end[0], c.truth_at_end[1], c.hold_s, r.status
            );
        }
        let _ = writeln!(t);
    }
}

/// Writes `runs.csv`: one row per run (status, reason, dispersions applied, figures).
pub fn write_runs_csv(path: &Path, records: &[RunRecord]) -> Result<(), RunError> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let names = state_names();
    writeln!(
        w,
        "index,seed,status,base_rms_mm,base_rms_deg,ee_rms_mm,ee_rms_deg,kin_ee_rms_mm,kin_ee_rms_deg,inside_3sigma_min,mean_nis,mean_nees,mean_nees_end,inconsistent_estimates,reacquisitions,spin_rate_deg_s,calibration_seed,{},captured_s,capture_pos_mm,capture_att_deg,end_pos_mm,end_att_deg,base_impulse_n_s,hold_s,reason",
        names
            .iter()
            .map(|n| format!("init_{n}"))
            .collect::<Vec<_>>()
            .join(",")
    )?;
    for r in records {
        let (spin, cal, init) = match &r.applied {
            Some(a) => (
                a.spin_rate_deg_s.to_string(),
                a.calibration_seed.to_string(),
                a.initial_offset.map(|x| format!("{x:e}")).join(","),
            ),
            None => (String::new(), String::new(), vec![""; 24].join(",")),
        };
        let control = match &r.control {
            None => ",,,,,,".to_string(),
            Some(c) => {
                let at = c.truth_at_capture.unwrap_or([f64::NAN; 4]);
                format!(
                    "{},{},{},{},{},{},{}",
                    c.captured_s.map_or(String::new(), |t| t.to_string()),
                    at[0],
                    at[1],
                    c.truth_at_end[0],
                    c.truth_at_end[1],
                    c.base_impulse[0],
                    c.hold_s
                )
            }
        };
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{spin},{cal},{init},{control},{}",
            r.index,
            r.seed,
            r.status,
            r.rms[0],
            r.rms[1],
            r.rms[2],
            r.rms[3],
            r.kinematic_rms[0],
            r.kinematic_rms[1],
            r.inside_3sigma_min,
            r.mean_nis,
            r.mean_nees,
            r.mean_nees_end,
            r.inconsistent_estimates,
            r.reacquisitions,
            r.error.as_deref().unwrap_or("").replace(',', ";")
        )?;
    }
    w.flush()?;
    Ok(())
}

/// Writes `stats.csv`: per estimate time the runs, average NEES and NIS with their 95 %
/// bands, runs flagged inconsistent, and per error state (filter units: GRP, m, rad/s, m/s)
/// the ensemble mean, ensemble σ, mean filter σ and share inside ±3σ.
pub fn write_stats_csv(path: &Path, steps: &[EnsembleStep]) -> Result<(), RunError> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut head: Vec<String> = [
        "t_s",
        "runs",
        "nees",
        "nees_lo",
        "nees_hi",
        "nees_base",
        "nees_ee",
        "nees_body_lo",
        "nees_body_hi",
        "nis",
        "nis_lo",
        "nis_hi",
        "nis_runs",
        "nis_dof",
        "inconsistent",
    ]
    .map(String::from)
    .to_vec();
    let names = state_names();
    for q in ["mean", "ens_sigma", "filter_sigma", "inside3"] {
        head.extend(names.iter().map(|n| format!("{q}_{n}")));
    }
    writeln!(w, "{}", head.join(","))?;
    for st in steps {
        let mut row = vec![
            format!("{}", t_s(st)),
            st.n.to_string(),
            format!("{:e}", st.nees),
            format!("{:e}", st.nees_band[0]),
            format!("{:e}", st.nees_band[1]),
            format!("{:e}", st.nees_bodies[0]),
            format!("{:e}", st.nees_bodies[1]),
            format!("{:e}", st.nees_body_band[0]),
            format!("{:e}", st.nees_body_band[1]),
            format!("{:e}", st.nis),
            format!("{:e}", st.nis_band[0]),
            format!("{:e}", st.nis_band[1]),
            st.nis_runs.to_string(),
            format!("{:e}", st.nis_dof),
            st.inconsistent.to_string(),
        ];
        for v in [
            &st.mean,
            &st.ensemble_sigma,
            &st.filter_sigma,
            &st.inside_3sigma,
        ] {
            row.extend(v.iter().map(|x| format!("{x:e}")));
        }
        writeln!(w, "{}", row.join(","))?;
    }
    w.flush()?;
    Ok(())
}

/// Writes `manifest.json`: the campaign, the shard, counts per status, every run's status.
pub fn write_manifest(path: &Path, part: &CampaignPart) -> Result<(), RunError> {
    let count = |s: &str| part.records.iter().filter(|r| r.status == s).count();
    let s = &part.spec;
    let manifest = serde_json::json!({
        // radians per GRP unit: the attitude errors of stats.csv are in GRP
        "rad_per_grp": s.rad_per_grp()?,
        "scenario": s.scenario_path.display().to_string(),
        "scenario_hash": format!("{:016x}", s.scenario_hash),
        "campaign_seed": s.campaign_seed,
        "runs_total": s.runs_total,
        "variant": format!("{:?}", s.variant).to_lowercase(),
        "dispersions": s.dispersions,
        "shard": format!("{}/{}", part.shard.0, part.shard.1),
        "runs_here": part.records.len(),
        "missing": part.missing().len(),
        "ok": count("ok"),
        "diverged": count("diverged"),
        "failed": count("failed"),
        "runs": part.records.iter().map(|r| serde_json::json!({
            "index": r.index, "seed": r.seed, "status": r.status, "reason": r.error,
        })).collect::<Vec<_>>(),
    });
    std::fs::write(
        path,
        serde_json::to_string_pretty(&manifest).map_err(|e| RunError::Nav(e.to_string()))?,
    )?;
    Ok(())
}

/// Writes everything but the report and the recording: `part.bin`, `runs.csv`, `stats.csv`,
/// `manifest.json`.
pub fn write_part(dir: &Path, part: &CampaignPart) -> Result<(), RunError> {
    write_part_bin(dir, part)?;
    write_runs_csv(&dir.join("runs.csv"), &part.records)?;
    write_stats_csv(&dir.join("stats.csv"), &part.ensemble.steps())?;
    write_manifest(&dir.join("manifest.json"), part)
}

/// The band a consistent filter's ensemble σ / filter σ lies in, per quantity (issue 22's
/// acceptance: 0.8–1.25; the campaign report judged [0.5, 1.5] before 2026-12-18).
pub const SIGMA_RATIO_BAND: (f64, f64) = (0.8, 1.25);

/// Steady-state accuracy of one campaign: mean over its converged runs of the last-200 s RMS.
fn steady_rows(part: &CampaignPart) -> Vec<(String, [f64; 4], usize)> {
    let ok: Vec<&RunRecord> = part.records.iter().filter(|r| r.status == "ok").collect();
    let name = format!("{:?}", part.spec.variant).to_uppercase();
    let avg = |f: &dyn Fn(&RunRecord) -> f64| mean(ok.iter().map(|r| f(r)));
    let mut rows = vec![(
        name,
        [
            avg(&|r| r.rms[0]),
            avg(&|r| r.rms[1]),
            avg(&|r| r.rms[2]),
            avg(&|r| r.rms[3]),
        ],
        ok.len(),
    )];
    // a model truth's EE is a filter state of its own, not the FK of its joints: no
    // kinematic reconstruction to compare with
    if part.spec.variant == smsnav_config::FilterVariant::Usque
        && !part.spec.dispersions.model_truth
    {
        rows.push((
            "kinematic reconstruction (estimated base + nominal FK of the encoders)".into(),
            [
                f64::NAN,
                f64::NAN,
                avg(&|r| r.kinematic_rms[0]),
                avg(&|r| r.kinematic_rms[1]),
            ],
            ok.len(),
        ));
    }
    rows
}

fn fmt(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

/// How far above the information limit (b) the campaign's end errors may lie (issue 22's
/// efficiency target).
pub const END_OVER_LIMIT: f64 = 1.3;

/// The markdown report of a whole campaign, with `compare` (other campaigns of the same
/// scenario, e.g. the UKF) in the steady-state table and `limit` (the end window's RMS of
/// bound (b) — base position mm, base attitude deg, EE position mm, EE attitude deg — along
/// the nominal truth). Returns the text and whether every acceptance check passed.
pub fn report_markdown(
    part: &CampaignPart,
    compare: &[CampaignPart],
    rad_per_grp: f64,
    limit: Option<[f64; 4]>,
) -> (String, bool) {
    let steps = part.ensemble.steps();
    let f = Figures::new(part, &steps, rad_per_grp);
    let s = &part.spec;
    let mut t = String::new();
    let _ = writeln!(t, "# Monte-Carlo campaign report\n");
    let _ = writeln!(
        t,
        "Scenario `{}` (hash {:016x}), campaign seed {}, {} runs, filter {:?}; dispersions: initial state (`[filter.initial_sigma]`), measurement noise{}{}; truth {}.\n",
        s.scenario_path.display(),
        s.scenario_hash,
        s.campaign_seed,
        s.runs_total,
        s.variant,
        if s.dispersions.spin_rate_sigma_deg_s > 0.0 {
            format!(
                ", target spin rate (1σ {} deg/s)",
                s.dispersions.spin_rate_sigma_deg_s
            )
        } else {
            String::new()
        },
        if s.dispersions.calibration {
            ", arm calibration errors"
        } else {
            ""
        },
        match (s.dispersions.model_truth, s.dispersions.shares_truth()) {
            (true, _) =>
                "**the filter's own model** (nominal rigid arm, white accelerations of the filter's PSDs drawn per run, nominal camera mounts: the design-model check, in which the filter's model is exact)",
            (false, true) => "simulated once and shared",
            (false, false) => "simulated per run",
        }
    );
    let _ = writeln!(t, "## Runs\n");
    let _ = writeln!(
        t,
        "{} ok, {} diverged (an inconsistency alarm, or a NEES over the last window averaging more than {:.0}), {} failed; at most {} runs flagged inconsistent at one time.\n",
        f.counts[0],
        f.counts[1],
        super::DIVERGED_NEES,
        f.counts[2],
        f.max_inconsistent
    );
    let bad: Vec<&RunRecord> = part.records.iter().filter(|r| r.status != "ok").collect();
    if !bad.is_empty() {
        let _ = writeln!(t, "| run | seed | status | why |\n|---|---|---|---|");
        for r in bad.iter().take(50) {
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} |",
                r.index,
                r.seed,
                r.status,
                r.error.as_deref().unwrap_or("")
            );
        }
        if bad.len() > 50 {
            let _ = writeln!(t, "\n({} more in runs.csv)", bad.len() - 50);
        }
        let _ = writeln!(t);
    }
    let reacq: Vec<&RunRecord> = part
        .records
        .iter()
        .filter(|r| r.reacquisitions > 0)
        .collect();
    let _ = writeln!(
        t,
        "{} runs re-acquired a camera locked out by the gate ({} re-acquisitions in all).\n",
        reacq.len(),
        reacq.iter().map(|r| r.reacquisitions).sum::<u64>()
    );
    let mut by_nees: Vec<&RunRecord> = part
        .records
        .iter()
        .filter(|r| r.mean_nees.is_finite())
        .collect();
    by_nees.sort_by(|a, b| {
        b.mean_nees
            .total_cmp(&a.mean_nees)
            .then(a.index.cmp(&b.index))
    });
    if !by_nees.is_empty() {
        let _ = writeln!(
            t,
            "Runs with the largest mean NEES after {:.0} s (where a heavy tail of the average NEES shows):\n\n| run | status | mean NEES | last {:.0} s | base (mm, deg) | EE (mm, deg) | re-acquisitions |\n|---|---|---|---|---|---|---|",
            f.settle_s, f.window_s
        );
        for r in by_nees.iter().take(5) {
            let _ = writeln!(
                t,
                "| {} | {} | {:.1} | {:.1} | {:.2}, {:.4} | {:.2}, {:.4} | {} |",
                r.index,
                r.status,
                r.mean_nees,
                r.mean_nees_end,
                r.rms[0],
                r.rms[1],
                r.rms[2],
                r.rms[3],
                r.reacquisitions
            );
        }
        let _ = writeln!(t);
    }
    closed_loop_section(&mut t, &part.records);
    let _ = writeln!(t, "## Errors from start to end\n");
    let _ = writeln!(
        t,
        "Ensemble RMS (√(mean² + σ²) over the runs, norm over the axes): at the first estimate, at its largest, and averaged over the last {:.0} s.\n",
        f.window_s
    );
    let _ = writeln!(
        t,
        "The limit is the information limit with the arm's calibration unknown (`smsnav bound`, bound (b): the truth's robot, zero process noise, the arm's calibration parameters unknown constants with their prior{}) along the scenario's nominal truth, RMS over the same window: below it no start can drop further, so the end value is judged against it.\n",
        if s.calibration == smsnav_config::CalibrationMode::None {
            ""
        } else {
            "; for a calibrated filter that of its own structure, the EE the base's kinematic output"
        }
    );
    let _ = writeln!(
        t,
        "| | start | peak | last {:.0} s | drop from start | from peak | limit (b) | end / limit |\n|---|---|---|---|---|---|---|---|",
        f.window_s
    );
    for (i, name) in [
        "base position (mm)",
        "base attitude (deg)",
        "EE position (mm)",
        "EE attitude (deg)",
    ]
    .iter()
    .enumerate()
    {
        let l = limit.map_or(f64::NAN, |l| l[i]);
        let _ = writeln!(
            t,
            "| {name} | {} | {} | {} | {}× | {}× | {} | {} |",
            fmt(f.rms_start[i], 3),
            fmt(f.rms_peak[i], 3),
            fmt(f.rms_end[i], 3),
            fmt(f.rms_start[i] / f.rms_end[i], 1),
            fmt(f.rms_peak[i] / f.rms_end[i], 1),
            fmt(l, 3),
            fmt(f.rms_end[i] / l, 2)
        );
    }
    let _ = writeln!(t, "\n## Steady-state accuracy\n");
    let _ = writeln!(
        t,
        "Mean over the converged runs of each run's RMS over the last {:.0} s.\n",
        f.window_s
    );
    let _ = writeln!(
        t,
        "| estimator | runs | base position (mm) | base attitude (deg) | EE position (mm) | EE attitude (deg) |\n|---|---|---|---|---|---|"
    );
    for p in std::iter::once(part).chain(compare) {
        for (name, v, n) in steady_rows(p) {
            let _ = writeln!(
                t,
                "| {name} | {n} | {} | {} | {} | {} |",
                fmt(v[0], 2),
                fmt(v[1], 4),
                fmt(v[2], 2),
                fmt(v[3], 4)
            );
        }
    }
    let _ = writeln!(t, "\n## Consistency (after {:.0} s)\n", f.settle_s);
    let _ = writeln!(
        t,
        "- average NEES (24 states, GRP for attitude): mean {}; inside its χ² 95 % band on {:.1} % of the steps ({:.1} % over the whole run);",
        fmt(f.nees_mean, 2),
        100.0 * f.nees_inside,
        100.0 * f.nees_inside_all
    );
    let _ = writeln!(
        t,
        "- its course, and each body's 12 states alone (what the whole holds beyond the two is the bodies' cross-correlation):\n\n| stretch | all 24 (band) | base 12 | EE 12 (one body's band) |\n|---|---|---|---|"
    );
    for w in &f.nees_course {
        let _ = writeln!(
            t,
            "| {:.0}–{:.0} s | {} ({}–{}) | {} | {} ({}–{}) |",
            w.span_s[0],
            w.span_s[1],
            fmt(w.all.0, 2),
            fmt(w.all.1[0], 2),
            fmt(w.all.1[1], 2),
            fmt(w.bodies.0[0], 2),
            fmt(w.bodies.0[1], 2),
            fmt(w.bodies.1[0], 2),
            fmt(w.bodies.1[1], 2)
        );
    }
    let _ = writeln!(t);
    let _ = writeln!(
        t,
        "- average NIS: {} × its degrees of freedom on average; inside its band on {:.1} % of the update steps;",
        fmt(f.nis_over_dof, 3),
        100.0 * f.nis_inside
    );
    let _ = writeln!(
        t,
        "\nPer quantity (its three axes): the median ensemble/filter σ ratio, the runs inside ±3σ, and its part of the average NEES without correlations, split into the error common to the runs, Σ(mean/σ)² (0 when consistent), and the spread, Σ(σ_ensemble/σ)² (3 when consistent).\n"
    );
    let _ = writeln!(
        t,
        "| quantity | ensemble σ / filter σ (median) | runs inside ±3σ | NEES part: common error | NEES part: spread |\n|---|---|---|---|---|"
    );
    for (q, (name, unit)) in QUANTITIES.iter().enumerate() {
        let _ = writeln!(
            t,
            "| {name} ({unit}) | {} | {:.1} % | {} | {} |",
            fmt(f.sigma_ratio[q], 2),
            100.0 * f.inside_3sigma[q],
            fmt(f.nees_bias[q], 2),
            fmt(f.nees_spread[q], 2)
        );
    }
    if !f.stretches.is_empty() {
        let names = state_names();
        let _ = writeln!(
            t,
            "\nStretches of ≥ 1 s where fewer than half the runs are inside ±3σ on a component (an error common to the runs that the filter's covariance does not cover):\n"
        );
        let _ = writeln!(
            t,
            "| component | from (s) | to (s) | fewest inside |\n|---|---|---|---|"
        );
        for st in f.stretches.iter().take(40) {
            let _ = writeln!(
                t,
                "| {} | {:.1} | {:.1} | {:.0} % |",
                names[st.state],
                st.t_s[0],
                st.t_s[1],
                100.0 * st.min_inside
            );
        }
    }
    let checks = [
        (
            f.counts[1] + f.counts[2] == 0,
            format!(
                "every run converged ({} not: listed above)",
                f.counts[1] + f.counts[2]
            ),
        ),
        (
            f.sigma_ratio
                .iter()
                .all(|r| (SIGMA_RATIO_BAND.0..=SIGMA_RATIO_BAND.1).contains(r)),
            format!(
                "the ensemble σ tracks the mean filter σ (median ratio per quantity in [{}, {}]; measured {}–{})",
                SIGMA_RATIO_BAND.0,
                SIGMA_RATIO_BAND.1,
                fmt(
                    f.sigma_ratio.iter().copied().fold(f64::INFINITY, f64::min),
                    2
                ),
                fmt(
                    f.sigma_ratio
                        .iter()
                        .copied()
                        .fold(f64::NEG_INFINITY, f64::max),
                    2
                )
            ),
        ),
        (
            f.nees_inside > 0.5,
            format!(
                "the average NEES is inside its χ² band for most of the run ({:.1} % of the steps after {:.0} s)",
                100.0 * f.nees_inside,
                f.settle_s
            ),
        ),
        match limit {
            Some(l) => (
                f.rms_end
                    .iter()
                    .zip(&l)
                    .all(|(e, l)| e / l <= END_OVER_LIMIT),
                format!(
                    "the end errors lie within {END_OVER_LIMIT}× the information limit with the calibration unknown (every pose quantity; measured {})",
                    f.rms_end
                        .iter()
                        .zip(&l)
                        .map(|(e, l)| format!("{}×", fmt(e / l, 2)))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ),
            None => (
                true,
                "the end errors against the information limit: not judged (a model truth, whose limit is not the plant's)".into(),
            ),
        },
    ];
    let _ = writeln!(t, "\n## Verdict\n");
    for (ok, text) in &checks {
        let _ = writeln!(t, "- {} {text}", if *ok { "PASS" } else { "FAIL" });
    }
    let all = checks.iter().all(|c| c.0);
    let _ = writeln!(
        t,
        "\n**{}**",
        if all {
            "Consistent: every check passed."
        } else {
            "Not every check passed (see above)."
        }
    );
    (t, all)
}
