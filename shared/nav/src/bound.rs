//! How good can the filter be: the posterior Cramér–Rao bound of its own model along the true
//! trajectory (Tichavský, Muravchik & Nehorai, IEEE TSP 46(5), 1998), and the bound of a perfect
//! motion model (a constant pose offset of each body, estimated from every frame).
//!
//! With additive Gaussian process noise `Q` and pixel noise `R`, linearized along the truth
//! (`F` the error-state transition over one frame interval, `H` the pixel Jacobian of the
//! features each camera actually saw), the information recursion is
//! `J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12` with `D11 = Fᵀ Q⁻¹ F`, `D12 = −Fᵀ Q⁻¹ = D21ᵀ`,
//! `D22 = Q⁻¹ + Hᵀ R⁻¹ H`, from `J_0 = P_0⁻¹ + H_0ᵀ R⁻¹ H_0`; the bound is `J⁻¹`. `F` and `H`
//! come from central differences of the filter's own propagation and projection in its error
//! coordinates.

use crate::NavError;
use crate::inputs::Inputs;
use crate::measurement::FeatureId;
use crate::state::{ErrorVec, NavState};
use crate::usque::{Filter, Mat24, process_noise24};
use nalgebra::{DMatrix, SMatrix};
use smsnav_msgs::error_state as es;

/// 6 × 6 information of one body's constant pose offset (δθ body axes, δr LVLH).
pub type Mat6 = SMatrix<f64, 6, 6>;

/// One frame of the true trajectory: time, true state, the features the cameras saw.
#[derive(Debug, Clone)]
pub struct TruthFrame {
    /// Time, ns.
    pub t_ns: u64,
    /// True state.
    pub state: NavState,
    /// Features reported in this frame.
    pub features: Vec<FeatureId>,
}

/// The bounds at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundRow {
    /// Time, ns.
    pub t_ns: u64,
    /// Posterior bound on the error state (after the frame's measurements).
    pub pcrb: Mat24,
    /// Constant-offset information of base and EE from every frame so far.
    pub offset_info: [Mat6; 2],
    /// Information of this frame alone about each body's pose (its own camera).
    pub frame_info: [Mat6; 2],
}

const EPS: f64 = 1e-6;

/// Pixel Jacobian (2m × 24) of `features` at `x`, central differences in error coordinates.
fn pixel_jacobian(filter: &Filter, x: &NavState, t_s: f64, f: &[FeatureId]) -> DMatrix<f64> {
    let grp = filter.config().grp;
    let m = 2 * f.len();
    let mut h = DMatrix::zeros(m, 24);
    let (mut yp, mut ym) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..24 {
        let mut e = ErrorVec::zeros();
        e[i] = EPS;
        filter
            .model()
            .predict(&x.perturbed(&grp, &e), t_s, f, &mut yp);
        filter
            .model()
            .predict(&x.perturbed(&grp, &(-e)), t_s, f, &mut ym);
        for r in 0..m {
            h[(r, i)] = (yp[r] - ym[r]) / (2.0 * EPS);
        }
    }
    h
}

fn inverse(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    m.clone().cholesky().map(|c| c.inverse())
}

/// The bounds along `truth` (frames in time order, the first at the filter's start time), with
/// the run's `inputs` and the initial covariance `p0`. `filter` provides the model, the noise
/// settings and a propagation workspace (its own estimate is not used).
pub fn posterior_bound(
    filter: &mut Filter,
    truth: &[TruthFrame],
    inputs: &Inputs,
    p0: &Mat24,
) -> Result<Vec<BoundRow>, NavError> {
    let grp = filter.config().grp;
    let psd = filter.config().psd;
    let sigma_px = filter.model().pixel_sigma_px;
    let r_inv = |f: &[FeatureId]| -> DMatrix<f64> {
        DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            2 * f.len(),
            f.iter()
                .flat_map(|id| [1.0 / sigma_px[id.camera as usize].powi(2); 2]),
        ))
    };
    let info = |filter: &Filter, fr: &TruthFrame| -> DMatrix<f64> {
        if fr.features.is_empty() {
            return DMatrix::zeros(24, 24);
        }
        let h = pixel_jacobian(filter, &fr.state, fr.t_ns as f64 * 1e-9, &fr.features);
        h.transpose() * r_inv(&fr.features) * h
    };
    let to_dm = |m: &Mat24| DMatrix::from_fn(24, 24, |i, j| m[(i, j)]);
    let mut j = inverse(&to_dm(p0)).ok_or_else(|| NavError::Model("P0 not positive".into()))?;
    let mut rows = Vec::with_capacity(truth.len());
    let mut offset = [Mat6::zeros(); 2];
    for (k, fr) in truth.iter().enumerate() {
        let hrh = info(filter, fr);
        if k == 0 {
            j += &hrh;
        } else {
            let prev = &truth[k - 1];
            // F: central differences of the propagation of the previous true state
            let mut states = Vec::with_capacity(49);
            states.push(prev.state);
            for i in 0..24 {
                for sign in [1.0, -1.0] {
                    let mut e = ErrorVec::zeros();
                    e[i] = sign * EPS;
                    states.push(prev.state.perturbed(&grp, &e));
                }
            }
            filter.propagate_states(&mut states, prev.t_ns, fr.t_ns, inputs)?;
            let centre = states[0];
            let mut f = DMatrix::zeros(24, 24);
            for i in 0..24 {
                let ep = states[1 + 2 * i].error_from(&centre, &grp);
                let em = states[2 + 2 * i].error_from(&centre, &grp);
                f.set_column(i, &((ep - em) / (2.0 * EPS)));
            }
            let dt = (fr.t_ns - prev.t_ns) as f64 * 1e-9;
            let q_inv = inverse(&to_dm(&process_noise24(&psd, dt)))
                .ok_or_else(|| NavError::Model("process noise not positive definite".into()))?;
            j = tichavsky_step(&j, &f, &q_inv, &hrh)
                .ok_or_else(|| NavError::Model("information not positive".into()))?;
        }
        let jsym = (&j + j.transpose()) * 0.5;
        let pcrb = inverse(&jsym).ok_or_else(|| NavError::Model("information singular".into()))?;
        let frame_info = [0usize, 1].map(|b| body_block(&hrh, b));
        for (o, f) in offset.iter_mut().zip(&frame_info) {
            *o += f;
        }
        rows.push(BoundRow {
            t_ns: fr.t_ns,
            pcrb: Mat24::from_fn(|a, c| pcrb[(a, c)]),
            offset_info: offset,
            frame_info,
        });
    }
    Ok(rows)
}

/// One step of the information recursion: `J' = D22 − D21 (J + D11)⁻¹ D12` with
/// `D11 = Fᵀ Q⁻¹ F`, `D12 = −Fᵀ Q⁻¹ = D21ᵀ`, `D22 = Q⁻¹ + Hᵀ R⁻¹ H` (`hrh`).
pub fn tichavsky_step(
    j: &DMatrix<f64>,
    f: &DMatrix<f64>,
    q_inv: &DMatrix<f64>,
    hrh: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let d11 = f.transpose() * q_inv * f;
    let d12 = -(f.transpose() * q_inv);
    let d22 = q_inv + hrh;
    let inner = inverse(&(j + d11))?;
    Some(&d22 - d12.transpose() * inner * &d12)
}

/// The pose block (attitude, position) of body `b` (0 base, 1 EE) of a 24 × 24 information.
fn body_block(m: &DMatrix<f64>, b: usize) -> Mat6 {
    let (a, p) = if b == 0 {
        (es::BASE_ATTITUDE, es::BASE_POSITION)
    } else {
        (es::EE_ATTITUDE, es::EE_POSITION)
    };
    let idx = [a, a + 1, a + 2, p, p + 1, p + 2];
    Mat6::from_fn(|i, j| m[(idx[i], idx[j])])
}

/// `(√trace of the position block, m; √trace of the attitude block, rad)` of the inverse of a
/// 6 × 6 pose information (`None`: singular, e.g. fewer than three markers). The attitude is
/// in GRP units, ≈ rad for `a = 1, f = 4`.
pub fn pose_bound(info: &Mat6) -> Option<(f64, f64)> {
    let inv = info.cholesky()?.inverse();
    let tr = |o: usize| (inv[(o, o)] + inv[(o + 1, o + 1)] + inv[(o + 2, o + 2)]).sqrt();
    Some((tr(3), tr(0)))
}

/// `(√trace position, √trace attitude)` of body `b` of a 24 × 24 covariance.
pub fn body_sigma(p: &Mat24, b: usize) -> (f64, f64) {
    let (a, r) = if b == 0 {
        (es::BASE_ATTITUDE, es::BASE_POSITION)
    } else {
        (es::EE_ATTITUDE, es::EE_POSITION)
    };
    let tr = |o: usize| (p[(o, o)] + p[(o + 1, o + 1)] + p[(o + 2, o + 2)]).sqrt();
    (tr(r), tr(a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// On a linear-Gaussian problem the posterior bound is the Kalman filter's covariance:
    /// the information recursion equals the Riccati recursion `P⁻ = F P Fᵀ + Q`,
    /// `P⁺ = (P⁻⁻¹ + Hᵀ R⁻¹ H)⁻¹` step by step.
    #[test]
    fn on_a_linear_gaussian_problem_the_bound_is_the_kalman_covariance() {
        let n = 6;
        let f = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                1.0
            } else if j == i + 1 {
                0.5
            } else {
                0.02 * (i as f64 - j as f64)
            }
        });
        let q = DMatrix::from_fn(
            n,
            n,
            |i, j| if i == j { 0.01 * (1.0 + i as f64) } else { 0.0 },
        );
        let h = DMatrix::from_fn(2, n, |i, j| ((i * 3 + j) as f64 * 0.7).sin());
        let r_inv = DMatrix::identity(2, 2) * 4.0;
        let hrh = h.transpose() * &r_inv * &h;
        let q_inv = inverse(&q).unwrap();
        let mut p = DMatrix::identity(n, n);
        let mut j = inverse(&p).unwrap();
        for _ in 0..20 {
            let pm = &f * &p * f.transpose() + &q;
            p = inverse(&(inverse(&pm).unwrap() + &hrh)).unwrap();
            j = tichavsky_step(&j, &f, &q_inv, &hrh).unwrap();
            assert_relative_eq!(
                inverse(&j).unwrap(),
                p.clone(),
                epsilon = 1e-10,
                max_relative = 1e-9
            );
        }
    }
}
