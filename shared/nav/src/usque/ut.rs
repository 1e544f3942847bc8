//! The scaled unscented transform: weights, sigma-point offsets, weighted moments of
//! sigma points in chart coordinates and of their predicted measurements.

use super::repair::symmetrize;
use nalgebra::{DMatrix, DVector};

/// Weights of the scaled unscented transform (2n + 1 points).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// (n + λ): the sigma points sit at ±√(n + λ) standard deviations.
    pub scale: f64,
    /// Mean weight of the centre point.
    pub wm0: f64,
    /// Covariance weight of the centre point.
    pub wc0: f64,
    /// Weight of every other point.
    pub wi: f64,
}

impl Weights {
    /// Weights for dimension `n` and UT parameters α, β, κ.
    pub fn new(n: usize, alpha: f64, beta: f64, kappa: f64) -> Weights {
        let n = n as f64;
        let lambda = alpha * alpha * (n + kappa) - n;
        let scale = n + lambda;
        Weights {
            scale,
            wm0: lambda / scale,
            wc0: lambda / scale + (1.0 - alpha * alpha + beta),
            wi: 0.5 / scale,
        }
    }

    pub(crate) fn m(&self, i: usize) -> f64 {
        if i == 0 { self.wm0 } else { self.wi }
    }

    pub(crate) fn c(&self, i: usize) -> f64 {
        if i == 0 { self.wc0 } else { self.wi }
    }
}

/// Weighted mean and covariance (plus `q_add`) of the columns of `errs` (one per sigma point,
/// centre first): steps 4–5 of the cycle.
pub fn weighted_moments(
    errs: &DMatrix<f64>,
    w: &Weights,
    q_add: &DMatrix<f64>,
) -> (DVector<f64>, DMatrix<f64>) {
    let mut mean = DVector::<f64>::zeros(errs.nrows());
    for i in 0..errs.ncols() {
        mean.axpy(w.m(i), &errs.column(i), 1.0);
    }
    let mut p = q_add.clone();
    for i in 0..errs.ncols() {
        let d = errs.column(i) - &mean;
        p.ger(w.c(i), &d, &d, 1.0);
    }
    symmetrize(&mut p);
    (mean, p)
}

/// The sigma-point offsets `±cols(L)`, `L` the lower Cholesky factor of `scale · p` (step 1);
/// `None` when `p` is not positive definite.
pub fn sigma_offsets(p: &DMatrix<f64>, scale: f64) -> Option<DMatrix<f64>> {
    p.clone().cholesky().map(|c| c.l() * scale.sqrt())
}

/// The weighted mean `ȳ` of the predictions `y` (columns) of sigma points `errs` (columns,
/// mean `e_mean`), their covariance `P_yy` and the cross-covariance `P_xy` (no noise added).
pub(crate) fn measurement_moments(
    errs: &DMatrix<f64>,
    e_mean: &DVector<f64>,
    y: &DMatrix<f64>,
    w: &Weights,
) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (errs.nrows(), y.nrows());
    let mut y_mean = DVector::<f64>::zeros(m);
    for i in 0..y.ncols() {
        y_mean.axpy(w.m(i), &y.column(i), 1.0);
    }
    let mut p_yy = DMatrix::<f64>::zeros(m, m);
    let mut p_xy = DMatrix::<f64>::zeros(n, m);
    for i in 0..y.ncols() {
        let dy = y.column(i) - &y_mean;
        let dx = errs.column(i) - e_mean;
        p_yy.ger(w.c(i), &dy, &dy, 1.0);
        p_xy.ger(w.c(i), &dx, &dy, 1.0);
    }
    (y_mean, p_yy, p_xy)
}

/// Sigma points in chart coordinates: `centre` and `centre ± cols(l)` as columns (centre
/// first, then the + and the − offsets, as [`Filter::sigma_points`] orders its states).
pub fn chart_points(centre: &DVector<f64>, l: &DMatrix<f64>) -> DMatrix<f64> {
    let n = l.ncols();
    let mut e = DMatrix::<f64>::zeros(centre.len(), 2 * n + 1);
    e.column_mut(0).copy_from(centre);
    for k in 0..n {
        e.column_mut(1 + k).copy_from(&(centre + l.column(k)));
        e.column_mut(1 + n + k).copy_from(&(centre - l.column(k)));
    }
    e
}
