//! The filter's error chart: how a state is moved by an error vector (`⊞`), how the error of
//! one state relative to another is read (`⊟`), and the conversion of its covariance to and
//! from the 24 error states of `msgs::error_state`. USQUE's GRP chart (the paper's filter), the
//! plain UKF's additive quaternion components (the textbook filter it is compared with) and the
//! calibrated filter's chart (base and constant parameters, the EE a kinematic output: `arm`)
//! are its implementations; the filter's cycle is written once over the trait.

use super::Mat24;
use crate::state::{BodyMotion, ErrorVec, FilterPoint, NavState};
use nalgebra::{DMatrix, Quaternion, SMatrix, UnitQuaternion, Vector3};
use smsnav_config::FilterVariant;
use smsnav_geometry::Grp;

/// An error chart of the navigation state.
pub trait ErrorChart: Send + Sync {
    /// Dimension of the chart's error vector.
    fn dim(&self) -> usize;
    /// `x ⊞ e`.
    fn retract(&self, x: &FilterPoint, e: &[f64]) -> FilterPoint;
    /// `x ⊟ reference`, written into `out` (`dim()` values).
    fn local(&self, x: &FilterPoint, reference: &FilterPoint, out: &mut [f64]);
    /// A covariance of the 24 error states at `x` in the chart's coordinates (the states the
    /// chart has: the base's block alone for the calibrated chart, zero for the parameters).
    fn cov_from_error(&self, x: &NavState, p24: &Mat24) -> DMatrix<f64>;
    /// A covariance `p` in the chart's coordinates at `x` as one of the 24 error states
    /// (`None` for a chart without EE states: the filter maps them through the arm).
    fn cov_to_error(&self, x: &NavState, p: &DMatrix<f64>) -> Option<Mat24>;
    /// The chart's coordinates of the body camera `c` observes (the base for camera 0, the
    /// EE for camera 1; the base for both where the EE is the base's kinematic output).
    fn camera_block(&self, c: usize) -> std::ops::Range<usize>;
}

/// The chart of a filter variant (`n_params` > 0: the calibrated chart, USQUE only).
pub fn chart_of(variant: FilterVariant, grp: Grp, n_params: usize) -> Box<dyn ErrorChart> {
    match (variant, n_params) {
        (FilterVariant::Usque, 0) => Box::new(GrpChart { grp }),
        (FilterVariant::Usque, n_params) => Box::new(KinematicChart { grp, n_params }),
        (FilterVariant::Ukf, _) => Box::new(QuaternionChart { grp }),
    }
}

/// USQUE: the 24 error states themselves, attitude as the GRP of the body-frame error
/// `q̂⁻¹ q` (multiplicative: a sigma point's attitude is `q̂ δq(δp)`).
pub struct GrpChart {
    /// GRP parameters.
    pub grp: Grp,
}

impl ErrorChart for GrpChart {
    fn dim(&self) -> usize {
        24
    }

    fn retract(&self, x: &FilterPoint, e: &[f64]) -> FilterPoint {
        FilterPoint {
            nav: x.nav.perturbed(&self.grp, &ErrorVec::from_column_slice(e)),
            c: x.c,
        }
    }

    fn local(&self, x: &FilterPoint, reference: &FilterPoint, out: &mut [f64]) {
        out.copy_from_slice(x.nav.error_from(&reference.nav, &self.grp).as_slice())
    }

    fn cov_from_error(&self, _x: &NavState, p24: &Mat24) -> DMatrix<f64> {
        DMatrix::from_fn(24, 24, |i, j| p24[(i, j)])
    }

    fn cov_to_error(&self, _x: &NavState, p: &DMatrix<f64>) -> Option<Mat24> {
        Some(Mat24::from_fn(|i, j| p[(i, j)]))
    }

    fn camera_block(&self, c: usize) -> std::ops::Range<usize> {
        12 * c..12 * (c + 1)
    }
}

/// The calibrated filter's chart: the base's 12 error states (as USQUE's), then `n_params`
/// additive constant parameters; the EE has no coordinates (it is the kinematic output of
/// base, joints and parameters, filled in by the filter where it is needed).
pub struct KinematicChart {
    /// GRP parameters.
    pub grp: Grp,
    /// Number of parameters.
    pub n_params: usize,
}

impl ErrorChart for KinematicChart {
    fn dim(&self) -> usize {
        12 + self.n_params
    }

    fn retract(&self, x: &FilterPoint, e: &[f64]) -> FilterPoint {
        let mut y = *x;
        y.nav.base = crate::state::perturbed(&x.nav.base, &self.grp, &e[..12]);
        for k in 0..self.n_params {
            y.c[k] += e[12 + k];
        }
        y
    }

    fn local(&self, x: &FilterPoint, reference: &FilterPoint, out: &mut [f64]) {
        crate::state::error_from(&x.nav.base, &reference.nav.base, &self.grp, &mut out[..12]);
        for k in 0..self.n_params {
            out[12 + k] = x.c[k] - reference.c[k];
        }
    }

    fn cov_from_error(&self, _x: &NavState, p24: &Mat24) -> DMatrix<f64> {
        let n = self.dim();
        DMatrix::from_fn(
            n,
            n,
            |i, j| if i < 12 && j < 12 { p24[(i, j)] } else { 0.0 },
        )
    }

    fn cov_to_error(&self, _x: &NavState, _p: &DMatrix<f64>) -> Option<Mat24> {
        None
    }

    fn camera_block(&self, _c: usize) -> std::ops::Range<usize> {
        0..12
    }
}

/// The plain UKF: per body the quaternion's four components, position, rate and velocity as
/// 13 additive components (26 in all), averaged and updated as vectors and normalized. Its
/// covariance maps to the 24 error states through `δq = Ξ δθ` (`grp` gives the error states'
/// attitude units).
pub struct QuaternionChart {
    /// GRP parameters of the 24 error states it reports in.
    pub grp: Grp,
}

impl ErrorChart for QuaternionChart {
    fn dim(&self) -> usize {
        26
    }

    fn retract(&self, x: &FilterPoint, e: &[f64]) -> FilterPoint {
        FilterPoint {
            nav: ukf_retract(&x.nav, e),
            c: x.c,
        }
    }

    fn local(&self, x: &FilterPoint, reference: &FilterPoint, out: &mut [f64]) {
        ukf_local(&x.nav, &reference.nav, out)
    }

    fn cov_from_error(&self, x: &NavState, p24: &Mat24) -> DMatrix<f64> {
        ukf_cov_from_error(x, p24, &self.grp)
    }

    fn cov_to_error(&self, x: &NavState, p: &DMatrix<f64>) -> Option<Mat24> {
        Some(ukf_error_cov(x, p, &self.grp))
    }

    fn camera_block(&self, c: usize) -> std::ops::Range<usize> {
        13 * c..13 * (c + 1)
    }
}

fn ukf_body_components(b: &BodyMotion, reference_q: &UnitQuaternion<f64>) -> [f64; 13] {
    let mut q = b.q_lvlh_from_body.coords;
    if q.dot(&reference_q.coords) < 0.0 {
        q = -q;
    }
    let mut c = [0.0; 13];
    c[..4].copy_from_slice(q.as_slice());
    c[4..7].copy_from_slice(b.r_lvlh.as_slice());
    c[7..10].copy_from_slice(b.omega_body.as_slice());
    c[10..13].copy_from_slice(b.v_lvlh.as_slice());
    c
}

fn ukf_local(x: &NavState, reference: &NavState, out: &mut [f64]) {
    for (k, (b, r)) in [(&x.base, &reference.base), (&x.ee, &reference.ee)]
        .into_iter()
        .enumerate()
    {
        let cb = ukf_body_components(b, &r.q_lvlh_from_body);
        let cr = ukf_body_components(r, &r.q_lvlh_from_body);
        for i in 0..13 {
            out[13 * k + i] = cb[i] - cr[i];
        }
    }
}

fn ukf_retract(x: &NavState, e: &[f64]) -> NavState {
    let body = |b: &BodyMotion, e: &[f64]| {
        let q = Quaternion::new(
            b.q_lvlh_from_body.w + e[3],
            b.q_lvlh_from_body.i + e[0],
            b.q_lvlh_from_body.j + e[1],
            b.q_lvlh_from_body.k + e[2],
        );
        BodyMotion {
            q_lvlh_from_body: UnitQuaternion::new_normalize(q),
            r_lvlh: b.r_lvlh + Vector3::new(e[4], e[5], e[6]),
            omega_body: b.omega_body + Vector3::new(e[7], e[8], e[9]),
            v_lvlh: b.v_lvlh + Vector3::new(e[10], e[11], e[12]),
        }
    };
    NavState {
        base: body(&x.base, &e[..13]),
        ee: body(&x.ee, &e[13..26]),
    }
}

/// `Ξ(q)`: `δq = Ξ δθ` for a small body-frame rotation δθ (`q δq(δθ)` to first order), 4 × 3
/// in xyzw order.
fn xi(q: &UnitQuaternion<f64>) -> SMatrix<f64, 4, 3> {
    let mut m = SMatrix::<f64, 4, 3>::zeros();
    for k in 0..3 {
        let mut e = Vector3::zeros();
        e[k] = 0.5;
        let d = q.into_inner() * Quaternion::from_imag(e);
        m.set_column(k, &d.coords);
    }
    m
}

/// Map between the 24 error states and the UKF's 26 components: `T` (26 × 24) with
/// `δc = T δe` (attitude `δq = Ξ δθ`, `δθ = δp / grp.per_radian()` for small angles).
fn ukf_map(x: &NavState, grp: &Grp) -> DMatrix<f64> {
    let mut t = DMatrix::<f64>::zeros(26, 24);
    for (k, b) in [&x.base, &x.ee].into_iter().enumerate() {
        let (r0, c0) = (13 * k, 12 * k);
        let x = xi(&b.q_lvlh_from_body) / grp.per_radian();
        for i in 0..4 {
            for j in 0..3 {
                t[(r0 + i, c0 + j)] = x[(i, j)];
            }
        }
        for i in 0..9 {
            t[(r0 + 4 + i, c0 + 3 + i)] = 1.0;
        }
    }
    t
}

pub(crate) fn ukf_cov_from_error(x: &NavState, p24: &Mat24, grp: &Grp) -> DMatrix<f64> {
    let t = ukf_map(x, grp);
    let p = DMatrix::from_fn(24, 24, |i, j| p24[(i, j)]);
    let mut c = &t * p * t.transpose();
    // a small variance along each quaternion's own direction keeps P positive definite
    for (k, b) in [&x.base, &x.ee].into_iter().enumerate() {
        for i in 0..4 {
            for j in 0..4 {
                c[(13 * k + i, 13 * k + j)] +=
                    1e-12 * b.q_lvlh_from_body.coords[i] * b.q_lvlh_from_body.coords[j];
            }
        }
    }
    c
}

pub(crate) fn ukf_error_cov(x: &NavState, p: &DMatrix<f64>, grp: &Grp) -> Mat24 {
    // δe = T⁺ δc with T⁺ = (TᵀT)⁻¹Tᵀ (ΞᵀΞ = I/4)
    let t = ukf_map(x, grp);
    let tt = t.transpose();
    let ata = &tt * &t;
    let pinv = ata
        .try_inverse()
        .unwrap_or_else(|| DMatrix::identity(24, 24))
        * tt;
    let e = &pinv * p * pinv.transpose();
    Mat24::from_fn(|i, j| e[(i, j)])
}
