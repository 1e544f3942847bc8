//! The measurement update: the unscented update with its per-feature χ²₂ gate, the
//! posterior-linearized pass, and the re-acquisition of a camera locked out by the gate.

use super::repair::symmetrize;
use super::ut::{Weights, measurement_moments};
use crate::measurement::FeatureId;
use nalgebra::{DMatrix, DVector};
use smsnav_msgs::DEGRADED_AFTER_FRAMES;

/// Largest growth of a body's covariance block on re-acquiring a locked-out camera (σ × 100).
pub const MAX_LOCKOUT_INFLATION: f64 = 1e4;

/// Features of one camera in a frame needed to re-acquire it: three markers fix a pose up to
/// a few discrete solutions (one or two admit a continuum, and an update that inflated the
/// covariance would lock onto a wrong pose that fits them: measured with a 30° initial error).
pub const REACQUIRE_MIN_FEATURES: usize = 3;

/// The update of the prior (mean 0 in its chart, covariance `prior_p`) with the measurement
/// linearized statistically over sigma points `errs` (columns, centre first; chart
/// coordinates) drawn around `dx` with covariance `p`, their predictions `y`: slope
/// `A = Ψᵀ p⁻¹`, residual `Ω = Φ − A p Aᵀ`, then `S = A P⁻ Aᵀ + Ω + R`, `K = P⁻ Aᵀ S⁻¹`, and
/// the correction `K (z − ȳ + A dx)` with `P⁻ − K S Kᵀ` and the NIS `νᵀ S⁻¹ ν` of that
/// innovation (one pass of the posterior linearization filter; with `dx = 0, p = P⁻` it is the
/// unscented update). States from `n_updated` on are consider parameters (Schmidt): their rows
/// of the gain are zero and their own covariance block stays (see [`schmidt`]). `None` when
/// `p` or `S` is not positive definite.
#[allow(clippy::too_many_arguments)]
pub fn linearized_update(
    errs: &DMatrix<f64>,
    y: &DMatrix<f64>,
    w: &Weights,
    p: &DMatrix<f64>,
    prior_p: &DMatrix<f64>,
    dx: &DVector<f64>,
    z: &[f64],
    r: &[f64],
    n_updated: usize,
) -> Option<(DVector<f64>, DMatrix<f64>, f64)> {
    let m = y.nrows();
    let mut e_mean = DVector::<f64>::zeros(errs.nrows());
    for i in 0..errs.ncols() {
        e_mean.axpy(w.m(i), &errs.column(i), 1.0);
    }
    let (y_mean, phi, psi) = measurement_moments(errs, &e_mean, y, w);
    // Aᵀ = p⁻¹ Ψ
    let at = p.clone().cholesky()?.solve(&psi);
    let a = at.transpose();
    let mut s = &a * (prior_p - p) * &at + phi;
    for (i, ri) in r.iter().enumerate() {
        s[(i, i)] += ri;
    }
    symmetrize(&mut s);
    let ch = s.clone().cholesky()?;
    let kt = ch.solve(&(prior_p * &at).transpose());
    let k = kt.transpose();
    let nu = DVector::from_fn(m, |i, _| z[i] - y_mean[i]) + &a * dx;
    let nis = nu.dot(&ch.solve(&nu));
    let (dx, p_next) = schmidt(&k, &s, &nu, prior_p, n_updated);
    Some((dx, p_next, nis))
}

/// The correction and covariance of the gain `K = P_xy S⁻¹` applied to the innovation `ν`,
/// states from `n_updated` on kept as consider parameters (Schmidt–Kalman): with their gain
/// rows zeroed, `K' = D K`, the covariance of any gain `P⁻ − K' P_xyᵀ − P_xy K'ᵀ + K' S K'ᵀ`
/// is `P⁻ − K S Kᵀ` except on the consider block, which keeps `P⁻` (`n_updated` = all: the
/// Kalman update).
pub fn schmidt(
    k: &DMatrix<f64>,
    s: &DMatrix<f64>,
    nu: &DVector<f64>,
    p_minus: &DMatrix<f64>,
    n_updated: usize,
) -> (DVector<f64>, DMatrix<f64>) {
    let mut m = k * s * k.transpose();
    let n = m.nrows();
    for i in n_updated..n {
        for j in n_updated..n {
            m[(i, j)] = 0.0;
        }
    }
    let mut dx = k * nu;
    for i in n_updated..n {
        dx[i] = 0.0;
    }
    (dx, p_minus - m)
}

/// What the unscented measurement update gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// State correction `K ν` (`None`: no accepted measurement, or `P_vv` not positive).
    pub dx: Option<DVector<f64>>,
    /// `P⁺` (equal to `P⁻` without an update).
    pub p_plus: DMatrix<f64>,
    /// NIS of the accepted measurements.
    pub nis: f64,
    /// Scalar measurements used.
    pub n_measurements: u32,
    /// Predicted measurement (sigma-point mean).
    pub y_mean: DVector<f64>,
    /// Per 2-D feature: `[s_uu, s_uv, s_vv]` of `P_vv`.
    pub s_px2: Vec<[f64; 3]>,
    /// Per feature: the χ²₂ gate statistic.
    pub d2: Vec<f64>,
    /// Per feature: passed the gate and entered the update.
    pub accepted: Vec<bool>,
    /// Features that passed the gate but were not applied: the innovation covariance of the
    /// accepted ones was not positive definite (0: the update ran, or nothing passed).
    pub refused: u32,
}

/// The χ²₂ statistic `νᵀ S⁻¹ ν` of one 2-D feature, `S = [s_uu, s_uv, s_vv]`; infinite when
/// `S` is not positive definite.
fn feature_d2([a, b, c]: [f64; 3], [nu, nv]: [f64; 2]) -> f64 {
    let det = a * c - b * b;
    if det > 0.0 {
        (c * nu * nu - 2.0 * b * nu * nv + a * nv * nv) / det
    } else {
        f64::INFINITY
    }
}

/// Steps 6–7: the unscented update with measurements in 2-D features (`z` and the rows of `y`
/// pair up as `[u0, v0, u1, v1, …]`), per-feature gate `gate` (0: off), measurement noise
/// variances `r` (one per scalar); states from `n_updated` on are consider parameters
/// ([`schmidt`]).
#[allow(clippy::too_many_arguments)]
pub fn unscented_update(
    errs: &DMatrix<f64>,
    mean: &DVector<f64>,
    p_minus: &DMatrix<f64>,
    y: &DMatrix<f64>,
    r: &[f64],
    z: &[f64],
    w: &Weights,
    gate: f64,
    n_updated: usize,
) -> Update {
    let (n, m) = (errs.nrows(), y.nrows());
    let (y_mean, mut p_yy, p_xy) = measurement_moments(errs, mean, y, w);
    for (k, rk) in r.iter().enumerate() {
        p_yy[(k, k)] += rk;
    }
    let nu = DVector::from_column_slice(z) - &y_mean;
    let nf = m / 2;
    let (mut s_px2, mut d2s, mut accepted) = (Vec::new(), Vec::new(), Vec::new());
    let mut rows = Vec::with_capacity(m);
    for k in 0..nf {
        let (a, b, c) = (
            p_yy[(2 * k, 2 * k)],
            p_yy[(2 * k, 2 * k + 1)],
            p_yy[(2 * k + 1, 2 * k + 1)],
        );
        let d2 = feature_d2([a, b, c], [nu[2 * k], nu[2 * k + 1]]);
        let ok = d2.is_finite() && (gate == 0.0 || d2 <= gate);
        if ok {
            rows.push(2 * k);
            rows.push(2 * k + 1);
        }
        s_px2.push([a, b, c]);
        d2s.push(d2);
        accepted.push(ok);
    }
    let mut out = Update {
        dx: None,
        p_plus: p_minus.clone(),
        nis: 0.0,
        n_measurements: 0,
        y_mean,
        s_px2,
        d2: d2s,
        accepted,
        refused: 0,
    };
    if rows.is_empty() {
        return out;
    }
    let ma = rows.len();
    let pvv = DMatrix::from_fn(ma, ma, |i, j| p_yy[(rows[i], rows[j])]);
    let pxy = DMatrix::from_fn(n, ma, |i, j| p_xy[(i, rows[j])]);
    let nu_a = DVector::from_fn(ma, |i, _| nu[rows[i]]);
    let Some(ch) = pvv.clone().cholesky() else {
        out.refused = (ma / 2) as u32;
        out.accepted.iter_mut().for_each(|a| *a = false);
        return out;
    };
    // K = P_xy P_vv⁻¹ through Kᵀ = P_vv⁻¹ P_xyᵀ (Cholesky solves, no inverse)
    let kt = ch.solve(&pxy.transpose());
    let k = kt.transpose();
    out.nis = nu_a.dot(&ch.solve(&nu_a));
    out.n_measurements = ma as u32;
    let (dx, p_plus) = schmidt(&k, &pvv, &nu_a, p_minus, n_updated);
    out.p_plus = p_plus;
    out.dx = Some(dx);
    out
}

/// Gating lockout: a camera that has given no accepted feature for
/// [`DEGRADED_AFTER_FRAMES`] updates and whose every feature of this frame (at least
/// [`REACQUIRE_MIN_FEATURES`]) fails the gate is not seeing outliers (those are single
/// features, at random frames): the prediction of
/// the body it observes is over-confident, and per-feature gating would keep the
/// correcting measurements out for good. Per locked-out camera, the factor `s` by which its
/// body's block of `P⁻` (pose, rates and their correlations) must grow for the frame's
/// features of that camera to be consistent on average: `Σ νₖᵀ (s Mₖ + Rₖ)⁻¹ νₖ = 2K` over its
/// K features, `Mₖ` the state part of feature k's innovation covariance (a fading factor of
/// the strong-tracking filters, applied only on lockout). 0 for a camera that is not locked
/// out.
pub fn lockout_inflation(
    gate_chi2: f64,
    starved: &[u32; 2],
    ids: &[FeatureId],
    u: &Update,
    r: &[f64],
    z: &[f64],
) -> [f64; 2] {
    let mut out = [0.0; 2];
    // a refused update cleared `accepted` without gating anything: no lockout to read
    if gate_chi2 == 0.0 || u.refused > 0 {
        return out;
    }
    for (c, s_out) in out.iter_mut().enumerate() {
        let feats: Vec<usize> = (0..ids.len())
            .filter(|k| ids[*k].camera as usize == c)
            .collect();
        if starved[c] < DEGRADED_AFTER_FRAMES
            || feats.len() < REACQUIRE_MIN_FEATURES
            || feats.iter().any(|k| u.accepted[*k])
        {
            continue;
        }
        let d2 = |s: f64| -> f64 {
            feats
                .iter()
                .map(|&k| {
                    let [a, b, cc] = u.s_px2[k];
                    let (ru, rv) = (r[2 * k], r[2 * k + 1]);
                    let (a, b, cc) = (s * (a - ru) + ru, s * b, s * (cc - rv) + rv);
                    let nu = [
                        z[2 * k] - u.y_mean[2 * k],
                        z[2 * k + 1] - u.y_mean[2 * k + 1],
                    ];
                    feature_d2([a, b, cc], nu)
                })
                .sum()
        };
        let target = 2.0 * feats.len() as f64;
        let (mut lo, mut hi) = (0.0f64, MAX_LOCKOUT_INFLATION.ln());
        if d2(MAX_LOCKOUT_INFLATION) > target {
            lo = hi;
        } else {
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if d2(mid.exp()) > target {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
        }
        *s_out = hi.max(lo).exp().max(1.0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The Schmidt update against its definition: with every state updated it is the Kalman
    /// update; with the last two as consider parameters, the correction of those is zero,
    /// their covariance block is the prior's, and the whole covariance is the general one of
    /// the suboptimal gain `K' = D K`, `P⁻ − K' P_xyᵀ − P_xy K'ᵀ + K' S K'ᵀ`, which lies above
    /// the Kalman one (positive semidefinite difference).
    #[test]
    fn the_schmidt_update_is_the_update_of_its_zeroed_gain() {
        let n = 5;
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 5 + j * 3) as f64 * 0.41).sin());
        let p = &a * a.transpose() + DMatrix::identity(n, n) * 0.3;
        let h = DMatrix::from_fn(2, n, |i, j| ((i + 2 * j) as f64 * 0.7).cos());
        let s = &h * &p * h.transpose() + DMatrix::identity(2, 2) * 0.2;
        let pxy = &p * h.transpose();
        let k = &pxy * s.clone().try_inverse().unwrap();
        let nu = DVector::from_column_slice(&[0.3, -0.5]);
        let (dx, pk) = schmidt(&k, &s, &nu, &p, n);
        assert_relative_eq!(dx, &k * &nu, epsilon = 1e-14);
        assert_relative_eq!(pk, &p - &k * &s * k.transpose(), epsilon = 1e-14);
        let (dx, ps) = schmidt(&k, &s, &nu, &p, 3);
        let mut kz = k.clone();
        kz.row_mut(3).fill(0.0);
        kz.row_mut(4).fill(0.0);
        assert_eq!((dx[3], dx[4]), (0.0, 0.0));
        assert_relative_eq!(dx, &kz * &nu, epsilon = 1e-14);
        let general =
            &p - &kz * pxy.transpose() - &pxy * kz.transpose() + &kz * &s * kz.transpose();
        assert_relative_eq!(ps, general, epsilon = 1e-12);
        assert_relative_eq!(
            ps.view((3, 3), (2, 2)),
            p.view((3, 3), (2, 2)),
            epsilon = 1e-15
        );
        let gap = (&ps - &pk).symmetric_eigenvalues();
        assert!(gap.iter().all(|e| *e > -1e-12), "{gap}");
    }
}
