//! Per-time ensemble sums of a campaign, in integers so that they merge exactly.

use crate::RunError;
use crate::output::RunOutput;
use smsnav_msgs::{EST_FLAG_INCONSISTENT, EST_FLAG_UPDATED};
use smsnav_nav::usque::{Z_975, chi2_quantile};

/// Factor from the filter's units to the reported ones for error state `i` (GRP → deg for
/// attitude with `rad_per_grp`, m → mm, rad/s → deg/s).
pub fn unit_factor(i: usize, rad_per_grp: f64) -> f64 {
    match (i % 12) / 3 {
        0 => rad_per_grp.to_degrees(),
        1 | 3 => 1e3,
        _ => 1f64.to_degrees(),
    }
}

/// Fixed-point scale of [`Ensemble`]'s sums: integer sums do not depend on the order in which
/// runs or shards are added, so merged shards equal one big campaign bit for bit.
const SCALE: f64 = (1u64 << 60) as f64;

/// Values beyond this are clamped before the fixed-point conversion (a diverged run's NEES can
/// be huge). One clamped value is 2^60 · 1e15 ≈ 1.15e33, so an i128 sum (max ≈ 1.7e38) holds
/// at least ≈ 147 000 runs of clamped values; the sums are checked, and a sum that would
/// overflow is an error, not a wrapped figure.
const CLAMP: f64 = 1e15;

/// Adds `b` to `a`, noting an overflow in `overflow` (`a` then stays as it was).
fn acc(a: &mut i128, b: i128, overflow: &mut bool) {
    match a.checked_add(b) {
        Some(v) => *a = v,
        None => *overflow = true,
    }
}

fn overflowed() -> RunError {
    RunError::Nav("an ensemble sum would overflow its 128-bit fixed point".into())
}

fn fixed(x: f64) -> i128 {
    (x.clamp(-CLAMP, CLAMP) * SCALE).round() as i128
}

fn float(x: i128) -> f64 {
    x as f64 / SCALE
}

/// Dimension of the error state (NEES degrees of freedom per run).
pub const DIM: usize = 24;

/// Per estimate time, sums over the runs of the 24 error states (the filter's coordinates:
/// GRP for attitude), their squares, the filter's variances, the count inside ±3σ, the NEES,
/// the NIS with its degrees of freedom, and the runs flagged inconsistent.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Ensemble {
    /// Estimate times, ns (the union over the runs; every run publishes at the same times
    /// unless its filter discarded a step).
    pub t_ns: Vec<u64>,
    /// Runs added per time.
    pub n: Vec<u64>,
    sum_e: Vec<[i128; DIM]>,
    sum_e2: Vec<[i128; DIM]>,
    sum_var: Vec<[i128; DIM]>,
    inside: Vec<[u64; DIM]>,
    sum_nees: Vec<i128>,
    n_nees: Vec<u64>,
    sum_nees_bodies: Vec<[i128; 2]>,
    n_nees_bodies: Vec<u64>,
    sum_nis: Vec<i128>,
    nis_dof: Vec<u64>,
    n_nis: Vec<u64>,
    inconsistent: Vec<u64>,
}

/// An [`Ensemble`]'s statistics at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct EnsembleStep {
    /// Time, ns.
    pub t_ns: u64,
    /// Runs.
    pub n: u64,
    /// Mean error per error state.
    pub mean: [f64; DIM],
    /// Ensemble standard deviation (about the mean) per error state.
    pub ensemble_sigma: [f64; DIM],
    /// Root mean filter variance per error state.
    pub filter_sigma: [f64; DIM],
    /// Share of runs inside their ±3σ per error state.
    pub inside_3sigma: [f64; DIM],
    /// Average NEES over the runs (NaN where no run had a positive definite covariance).
    pub nees: f64,
    /// 95 % band of the average NEES: χ²(24 n) / n quantiles.
    pub nees_band: [f64; 2],
    /// Average NEES of each body's 12 error states alone (base, EE): an excess of `nees` over
    /// their sum is in the bodies' cross-correlation.
    pub nees_bodies: [f64; 2],
    /// 95 % band of one body's average NEES: χ²(12 n) / n quantiles.
    pub nees_body_band: [f64; 2],
    /// Average NIS over the runs updated at this time (NaN where none was).
    pub nis: f64,
    /// 95 % band of the average NIS: χ²(Σ dof) / runs quantiles.
    pub nis_band: [f64; 2],
    /// Runs updated at this time.
    pub nis_runs: u64,
    /// Mean degrees of freedom of those updates.
    pub nis_dof: f64,
    /// Runs flagged inconsistent (the filter's divergence alarm) at this time.
    pub inconsistent: u64,
}

impl EnsembleStep {
    /// Whether the average NEES lies inside its band.
    pub fn nees_inside(&self) -> bool {
        self.nees >= self.nees_band[0] && self.nees <= self.nees_band[1]
    }

    /// Whether the average NIS lies inside its band (`None` without updates).
    pub fn nis_inside(&self) -> Option<bool> {
        (self.nis_runs > 0).then(|| self.nis >= self.nis_band[0] && self.nis <= self.nis_band[1])
    }
}

/// The 95 % band of the mean of `n` χ² samples with `dof` degrees of freedom in all.
fn band(dof: f64, n: f64) -> [f64; 2] {
    if dof <= 0.0 || n <= 0.0 {
        return [f64::NAN, f64::NAN];
    }
    [
        chi2_quantile(dof, -Z_975) / n,
        chi2_quantile(dof, Z_975) / n,
    ]
}

impl Ensemble {
    fn resize(&mut self, t_ns: Vec<u64>) {
        let k = t_ns.len();
        self.t_ns = t_ns;
        self.n = vec![0; k];
        self.sum_e = vec![[0; DIM]; k];
        self.sum_e2 = vec![[0; DIM]; k];
        self.sum_var = vec![[0; DIM]; k];
        self.inside = vec![[0; DIM]; k];
        self.sum_nees = vec![0; k];
        self.n_nees = vec![0; k];
        self.sum_nees_bodies = vec![[0; 2]; k];
        self.n_nees_bodies = vec![0; k];
        self.sum_nis = vec![0; k];
        self.nis_dof = vec![0; k];
        self.n_nis = vec![0; k];
        self.inconsistent = vec![0; k];
    }

    /// Adds one run's rows (errors from `grp`, the scenario's attitude parametrization).
    pub fn add(&mut self, out: &RunOutput, grp: &smsnav_geometry::Grp) -> Result<(), RunError> {
        if self.t_ns.is_empty() {
            self.resize(out.rows.iter().map(|r| r.t_ns).collect());
        }
        if out.rows.len() != self.t_ns.len()
            || out.rows.iter().zip(&self.t_ns).any(|(r, t)| r.t_ns != *t)
        {
            return Err(RunError::Nav(
                "a run's estimate times differ from the ensemble's".into(),
            ));
        }
        let mut over = false;
        for (j, r) in out.rows.iter().enumerate() {
            let e = crate::summary::error_state(r, grp);
            self.n[j] += 1;
            for (i, (e, s3)) in e.iter().zip(&r.sigma3).enumerate() {
                let sigma = s3 / 3.0;
                acc(&mut self.sum_e[j][i], fixed(*e), &mut over);
                acc(&mut self.sum_e2[j][i], fixed(e * e), &mut over);
                acc(&mut self.sum_var[j][i], fixed(sigma * sigma), &mut over);
                self.inside[j][i] += u64::from(e.abs() <= *s3);
            }
            if let Some(nees) = out.nees.get(j).filter(|x| x.is_finite()) {
                acc(&mut self.sum_nees[j], fixed(*nees), &mut over);
                self.n_nees[j] += 1;
            }
            if let Some(b) = out
                .nees_bodies
                .get(j)
                .filter(|b| b.iter().all(|x| x.is_finite()))
            {
                for (s, x) in self.sum_nees_bodies[j].iter_mut().zip(b) {
                    acc(s, fixed(*x), &mut over);
                }
                self.n_nees_bodies[j] += 1;
            }
            if r.flags & EST_FLAG_UPDATED != 0 && r.n_measurements > 0 {
                acc(&mut self.sum_nis[j], fixed(r.nis), &mut over);
                self.nis_dof[j] += u64::from(r.n_measurements);
                self.n_nis[j] += 1;
            }
            self.inconsistent[j] += u64::from(r.flags & EST_FLAG_INCONSISTENT != 0);
        }
        if over {
            return Err(overflowed());
        }
        Ok(())
    }

    /// Adds another ensemble (a shard, or one run). Times missing from either (a run whose
    /// filter discarded a non-finite step publishes nothing at that time) count only the runs
    /// that have them; the union of times and the integer sums do not depend on the order.
    pub fn merge(&mut self, other: &Ensemble) -> Result<(), RunError> {
        if other.t_ns.is_empty() {
            return Ok(());
        }
        if self.t_ns != other.t_ns {
            let mut times: Vec<u64> = self.t_ns.iter().chain(&other.t_ns).copied().collect();
            times.sort_unstable();
            times.dedup();
            let mine = std::mem::take(self);
            self.resize(times);
            self.add_steps(&mine);
        }
        if self.add_steps(other) {
            return Err(overflowed());
        }
        Ok(())
    }

    /// Adds every step of `other` to the step of the same time here (which must exist);
    /// returns whether a sum would have overflowed.
    fn add_steps(&mut self, other: &Ensemble) -> bool {
        let mut over = false;
        for (k, t) in other.t_ns.iter().enumerate() {
            let Ok(j) = self.t_ns.binary_search(t) else {
                unreachable!("merge builds the union of the times first")
            };
            self.n[j] += other.n[k];
            for i in 0..DIM {
                acc(&mut self.sum_e[j][i], other.sum_e[k][i], &mut over);
                acc(&mut self.sum_e2[j][i], other.sum_e2[k][i], &mut over);
                acc(&mut self.sum_var[j][i], other.sum_var[k][i], &mut over);
                self.inside[j][i] += other.inside[k][i];
            }
            acc(&mut self.sum_nees[j], other.sum_nees[k], &mut over);
            self.n_nees[j] += other.n_nees[k];
            for b in 0..2 {
                acc(
                    &mut self.sum_nees_bodies[j][b],
                    other.sum_nees_bodies[k][b],
                    &mut over,
                );
            }
            self.n_nees_bodies[j] += other.n_nees_bodies[k];
            acc(&mut self.sum_nis[j], other.sum_nis[k], &mut over);
            self.nis_dof[j] += other.nis_dof[k];
            self.n_nis[j] += other.n_nis[k];
            self.inconsistent[j] += other.inconsistent[k];
        }
        over
    }

    /// The statistics per time.
    pub fn steps(&self) -> Vec<EnsembleStep> {
        (0..self.t_ns.len())
            .map(|j| {
                let n = self.n[j].max(1) as f64;
                let mean: [f64; DIM] = std::array::from_fn(|i| float(self.sum_e[j][i]) / n);
                let n_nees = self.n_nees[j] as f64;
                let n_bodies = self.n_nees_bodies[j] as f64;
                let n_nis = self.n_nis[j] as f64;
                EnsembleStep {
                    t_ns: self.t_ns[j],
                    n: self.n[j],
                    mean,
                    ensemble_sigma: std::array::from_fn(|i| {
                        (float(self.sum_e2[j][i]) / n - mean[i] * mean[i])
                            .max(0.0)
                            .sqrt()
                    }),
                    filter_sigma: std::array::from_fn(|i| (float(self.sum_var[j][i]) / n).sqrt()),
                    inside_3sigma: std::array::from_fn(|i| self.inside[j][i] as f64 / n),
                    nees: float(self.sum_nees[j]) / n_nees,
                    nees_band: band(DIM as f64 * n_nees, n_nees),
                    nees_bodies: std::array::from_fn(|b| {
                        float(self.sum_nees_bodies[j][b]) / n_bodies
                    }),
                    nees_body_band: band(DIM as f64 / 2.0 * n_bodies, n_bodies),
                    nis: float(self.sum_nis[j]) / n_nis,
                    nis_band: band(self.nis_dof[j] as f64, n_nis),
                    nis_runs: self.n_nis[j],
                    nis_dof: self.nis_dof[j] as f64 / n_nis.max(1.0),
                    inconsistent: self.inconsistent[j],
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published bands: n = 24 over 900 runs [23.55, 24.46], over 50 [22.12, 25.96].
    #[test]
    fn nees_bands_match_the_published_ones() {
        let b900 = band(24.0 * 900.0, 900.0);
        let b50 = band(24.0 * 50.0, 50.0);
        for (b, want) in [(b900, [23.55, 24.46]), (b50, [22.12, 25.96])] {
            assert!((b[0] - want[0]).abs() < 0.01, "{b:?} vs {want:?}");
            assert!((b[1] - want[1]).abs() < 0.01, "{b:?} vs {want:?}");
        }
    }

    /// Setup: a 24-state covariance whose EE block is the base's plus a small independent
    /// part ε (the EE nearly the base's output), and an error whose EE part leaves the base's
    /// by `d`. Expected: each body's NEES is that of its own block alone; without the
    /// cross-covariance the whole is their sum, with it the whole carries `dᵀ d / ε` the
    /// blocks do not see.
    #[test]
    fn a_body_s_nees_is_its_block_s_and_the_cross_correlation_is_the_rest() {
        use crate::output::{nees, nees_bodies};
        use nalgebra::{SMatrix, SVector};
        let a = SMatrix::<f64, 12, 12>::from_fn(|i, j| {
            if i == j {
                1.0 + 0.1 * i as f64
            } else {
                0.05 / (1.0 + (i + j) as f64)
            }
        });
        let eps = 1e-4;
        let e_base = SVector::<f64, 12>::from_fn(|i, _| 0.3 * (i as f64 + 1.0).sin());
        let d = SVector::<f64, 12>::from_fn(|i, _| 0.03 * (i as f64 + 0.5).cos());
        let mut e = [0.0; 24];
        e[..12].copy_from_slice(e_base.as_slice());
        e[12..].copy_from_slice((e_base + d).as_slice());
        let ee_block = a + SMatrix::<f64, 12, 12>::identity() * eps;
        let mut p = smsnav_nav::usque::Mat24::zeros();
        p.fixed_view_mut::<12, 12>(0, 0).copy_from(&a);
        p.fixed_view_mut::<12, 12>(12, 12).copy_from(&ee_block);
        let own =
            |m: &SMatrix<f64, 12, 12>, v: &SVector<f64, 12>| v.dot(&m.cholesky().unwrap().solve(v));
        let want = [own(&a, &e_base), own(&ee_block, &(e_base + d))];
        let [b, ee] = nees_bodies(&e, &p);
        assert!((b - want[0]).abs() < 1e-9 * want[0], "{b} vs {}", want[0]);
        assert!((ee - want[1]).abs() < 1e-9 * want[1], "{ee} vs {}", want[1]);
        let whole = nees(&e, &p);
        assert!(
            (whole - b - ee).abs() < 1e-9 * whole,
            "{whole} vs {b} + {ee}"
        );
        // the EE is the base's output: the blocks stay, the whole sees d against ε
        p.fixed_view_mut::<12, 12>(0, 12).copy_from(&a);
        p.fixed_view_mut::<12, 12>(12, 0).copy_from(&a);
        assert_eq!(nees_bodies(&e, &p), [b, ee]);
        let whole = nees(&e, &p);
        let cross = d.dot(&d) / eps;
        assert!(
            (whole - (want[0] + cross)).abs() < 1e-6 * whole,
            "{whole} vs {} + {cross}",
            want[0]
        );
        assert!(whole > 10.0 * (b + ee), "{whole} vs {b} + {ee}");
    }

    /// An ensemble of one run at `times`, each step's first error and NEES set to `x`.
    fn one_run(times: &[u64], x: f64) -> Ensemble {
        let mut e = Ensemble::default();
        e.resize(times.to_vec());
        for j in 0..times.len() {
            e.n[j] = 1;
            e.sum_e[j][0] = fixed(x);
            e.sum_nees[j] = fixed(x);
            e.n_nees[j] = 1;
        }
        e
    }

    /// Clamped NEES sums overflow after ≈ 147 000 runs: merging past that is an error (before:
    /// release builds wrapped silently to a negative sum).
    #[test]
    fn a_sum_that_would_overflow_is_an_error() {
        let mut big = one_run(&[0, 10], CLAMP);
        let per_run = fixed(CLAMP);
        big.sum_nees[0] = i128::MAX - per_run / 2;
        let err = big.merge(&one_run(&[0, 10], CLAMP));
        assert!(err.is_err(), "{:?}", big.sum_nees);
        let mut fine = one_run(&[0, 10], CLAMP);
        for _ in 0..100 {
            fine.merge(&one_run(&[0, 10], CLAMP)).unwrap();
        }
        assert_eq!(fine.sum_nees[0], 101 * per_run);
    }

    /// A run that misses a time (a discarded filter step) merges into the union of the
    /// times, counted only where it has rows, and the result does not depend on the order.
    #[test]
    fn runs_with_missing_times_merge_into_the_union_in_any_order() {
        let a = one_run(&[0, 10, 20, 30], 1.0);
        let b = one_run(&[0, 20, 30], 3.0);
        let c = one_run(&[0, 10, 20, 30, 40], 5.0);
        let mut abc = Ensemble::default();
        for e in [&a, &b, &c] {
            abc.merge(e).unwrap();
        }
        let mut cba = Ensemble::default();
        for e in [&c, &b, &a] {
            cba.merge(e).unwrap();
        }
        assert_eq!(abc, cba);
        assert_eq!(abc.t_ns, vec![0, 10, 20, 30, 40]);
        assert_eq!(abc.n, vec![3, 2, 3, 3, 1]);
        let steps = abc.steps();
        assert!(
            (steps[1].mean[0] - 3.0).abs() < 1e-12,
            "{}",
            steps[1].mean[0]
        );
        assert!((steps[2].mean[0] - 3.0).abs() < 1e-12);
        assert!((steps[4].nees - 5.0).abs() < 1e-12);
    }
}
