//! How good can a filter be: posterior Cramér–Rao bounds along the true trajectory
//! (Tichavský, Muravchik & Nehorai, IEEE TSP 46(5), 1998), in covariance form so that they hold
//! with zero process noise, and the bound of a perfect motion model (a constant pose offset of
//! each body, estimated from every frame).
//!
//! With additive Gaussian process noise `Q` and pixel noise `R`, linearized along the truth
//! (`F` the error-state transition over one frame interval, `H` the pixel Jacobian of the
//! features each camera actually saw), the bound is the Kalman filter's covariance along the
//! truth: `P⁻ = F P Fᵀ + Q`, `P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ` (Joseph form) with
//! `K = P⁻ Hᵀ (H P⁻ Hᵀ + R)⁻¹`, from the prior `P₀` updated with the first frame. This equals
//! the information recursion `J' = D22 − D21 (J + D11)⁻¹ D12` where that exists; unlike it, it
//! needs no `Q⁻¹` and holds at `Q = 0` (the information form broke there: "information
//! singular").
//!
//! A bound may carry unknown constant parameters `c` (the arm's calibration): the state is
//! augmented with them, `x' = f(x, c)` with `∂f/∂c` by central differences of the propagation
//! with models moved by ±ε along each parameter, their prior covariance in `P₀`, no process
//! noise on them. What the bound assumes is the caller's: the model whose dynamics propagate
//! the truth (the truth's own calibration for the information limit, the filter's nominal one
//! for the filter's own bound) and `Q` (zero for a limit, the filter's PSDs for the bound of its
//! assumed noise).
//!
//! [`batch_limit`] computes the zero-noise limit a second, independent way: the batch
//! information of the initial state, `J_k = P₀⁻¹ + Σ_{i ≤ k} Φ_iᵀ H_iᵀ R⁻¹ H_i Φ_i`, with the
//! transition `Φ_i = ∂x(t_i)/∂x(t₀)` from one long propagation of perturbed initial states (not
//! a product of one-frame `F`), and `P_k = Φ_k J_k⁻¹ Φ_kᵀ`.
//!
//! `F` and `H` come from central differences of the filter's own propagation and projection in
//! its error coordinates.
//!
//! [`kinematic_bounds`] does both for a calibrated filter's own structure (its chart: the
//! base's 12 error states and the calibration; the EE the kinematic output of base, encoders
//! and calibration), through the filter's linearization in those coordinates.

use crate::NavError;
use crate::dynamics::NavModel;
use crate::inputs::Inputs;
use crate::measurement::FeatureId;
use crate::state::{ErrorVec, NavState};
use crate::usque::{Filter, FilterConfig, Mat24, Psd, process_noise24};
use nalgebra::{DMatrix, DVector, SMatrix, Vector3};
use smsnav_msgs::error_state as es;
use std::sync::Arc;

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
    /// Each feature's pixel variances (u, v), px², where its source gave them (the image
    /// chain's extractor); zero, or the list empty: the scenario's `pixel_sigma_px`.
    pub variances: Vec<[f64; 2]>,
    /// Each feature's measured pixel (u, v), px, as the filter got it (for the efficient
    /// estimator's errors on the run's own draw, [`Realized`]); empty: not known.
    pub pixels: Vec<[f64; 2]>,
}

/// A bound at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundRow {
    /// Time, ns.
    pub t_ns: u64,
    /// Bound on the error state (after the frame's measurements), 24 × 24.
    pub p: Mat24,
    /// 1σ of each unknown parameter after the frame (empty without parameters).
    pub param_sigma: Vec<f64>,
}

/// The constant-pose-offset information at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetRow {
    /// Time, ns.
    pub t_ns: u64,
    /// Constant-offset information of base and EE from every frame so far.
    pub offset_info: [Mat6; 2],
    /// Information of this frame alone about each body's pose (its own camera).
    pub frame_info: [Mat6; 2],
}

/// Unknown constant parameters of a bound: the centre model moved by ±ε along each.
pub struct Parameters {
    /// Name of each parameter (for reports).
    pub names: Vec<String>,
    /// Prior 1σ of each.
    pub prior_sigma: Vec<f64>,
    /// Central-difference step of each.
    pub eps: Vec<f64>,
    /// Propagators with the model at `+ε` and `−ε` along each parameter.
    moved: Vec<[Filter; 2]>,
}

impl Parameters {
    /// The arm's calibration as unknown constants about `zero_offsets_rad`, `origin_offsets_m`
    /// (the linearization point: the truth's values), with prior σ `zero_sigma_rad` per joint
    /// and `origin_sigma_m` per axis: 7 zero offsets, then 21 joint-origin offsets (joint-major,
    /// x y z), as the truth draws them. `nominal` is the uncalibrated model; the bound's own
    /// propagator must be `nominal.calibrated(zero_offsets_rad, origin_offsets_m)`.
    pub fn calibration(
        cfg: &FilterConfig,
        nominal: &NavModel,
        zero_offsets_rad: &[f64],
        origin_offsets_m: &[Vector3<f64>],
        zero_sigma_rad: f64,
        origin_sigma_m: f64,
    ) -> Parameters {
        let n = nominal.n_joints();
        let centre_zero: Vec<f64> = (0..n)
            .map(|i| zero_offsets_rad.get(i).copied().unwrap_or(0.0))
            .collect();
        let centre_origin: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                origin_offsets_m
                    .get(i)
                    .copied()
                    .unwrap_or_else(Vector3::zeros)
            })
            .collect();
        let mut p = Parameters {
            names: Vec::new(),
            prior_sigma: Vec::new(),
            eps: Vec::new(),
            moved: Vec::new(),
        };
        let mut push = |name: String,
                        sigma: f64,
                        eps: f64,
                        zero: [Vec<f64>; 2],
                        origin: [Vec<Vector3<f64>>; 2]| {
            let [zp, zm] = zero;
            let [op, om] = origin;
            let moved = [(zp, op), (zm, om)].map(|(z, o)| {
                let m = Arc::new(nominal.calibrated(&z, &o));
                Filter::new(
                    cfg.clone(),
                    m,
                    0,
                    NavState {
                        base: crate::BodyMotion::identity(),
                        ee: crate::BodyMotion::identity(),
                    },
                    &Mat24::identity(),
                )
            });
            p.names.push(name);
            p.prior_sigma.push(sigma);
            p.eps.push(eps);
            p.moved.push(moved);
        };
        const EPS_RAD: f64 = 1e-6;
        const EPS_M: f64 = 1e-6;
        for i in 0..n {
            let mv = |s: f64| {
                let mut z = centre_zero.clone();
                z[i] += s * EPS_RAD;
                z
            };
            push(
                format!("zero_offset_{i}_rad"),
                zero_sigma_rad,
                EPS_RAD,
                [mv(1.0), mv(-1.0)],
                [centre_origin.clone(), centre_origin.clone()],
            );
        }
        for i in 0..n {
            for (a, axis) in ["x", "y", "z"].into_iter().enumerate() {
                let mv = |s: f64| {
                    let mut o = centre_origin.clone();
                    o[i][a] += s * EPS_M;
                    o
                };
                push(
                    format!("origin_offset_{i}_{axis}_m"),
                    origin_sigma_m,
                    EPS_M,
                    [centre_zero.clone(), centre_zero.clone()],
                    [mv(1.0), mv(-1.0)],
                );
            }
        }
        p
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// What a bound assumes: the propagator (its model and settings), the process noise (`None`:
/// zero) and the unknown constant parameters.
pub struct BoundSetup {
    /// Propagates the truth (its model is the bound's process model; its estimate is unused).
    pub propagator: Filter,
    /// Process-noise PSDs (`None`: no process noise, the information limit).
    pub psd: Option<Psd>,
    /// Unknown constant parameters.
    pub params: Option<Parameters>,
    /// Propagate each body's error on its own: the EE's dependence on the base state (its
    /// acceleration is computed from the base's state and the joints) is cut from `F`.
    pub independent_bodies: bool,
}

const EPS: f64 = 1e-6;

/// Pixel Jacobian (2m × 24) of `features` at `x`, central differences in error coordinates.
pub fn pixel_jacobian(filter: &Filter, x: &NavState, t_s: f64, f: &[FeatureId]) -> DMatrix<f64> {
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

/// The error-state transition (24 × 24) of `filter`'s propagation from `x` over
/// `[t0_ns, t1_ns]`, central differences; also returns the propagated `x`.
pub fn transition(
    filter: &mut Filter,
    x: &NavState,
    t0_ns: u64,
    t1_ns: u64,
    inputs: &Inputs,
) -> Result<(DMatrix<f64>, NavState), NavError> {
    let grp = filter.config().grp;
    let mut states = perturbed_states(x, &grp);
    filter.propagate_states(&mut states, t0_ns, t1_ns, inputs)?;
    Ok((columns(&states, &grp), states[0]))
}

/// `x` and `x ⊞ ±ε eᵢ` for every error state i (centre first, then + and − of each).
fn perturbed_states(x: &NavState, grp: &smsnav_geometry::Grp) -> Vec<NavState> {
    let mut states = Vec::with_capacity(49);
    states.push(*x);
    for i in 0..24 {
        for sign in [1.0, -1.0] {
            let mut e = ErrorVec::zeros();
            e[i] = sign * EPS;
            states.push(x.perturbed(grp, &e));
        }
    }
    states
}

/// The central-difference columns `(x₊ᵢ ⊟ x₀ − x₋ᵢ ⊟ x₀) / 2ε` of propagated perturbed states.
fn columns(states: &[NavState], grp: &smsnav_geometry::Grp) -> DMatrix<f64> {
    let centre = states[0];
    let mut f = DMatrix::zeros(24, 24);
    for i in 0..24 {
        let ep = states[1 + 2 * i].error_from(&centre, grp);
        let em = states[2 + 2 * i].error_from(&centre, grp);
        f.set_column(i, &((ep - em) / (2.0 * EPS)));
    }
    f
}

fn r_diag(filter: &Filter, fr: &TruthFrame) -> DVector<f64> {
    let sigma_px = filter.model().pixel_sigma_px;
    DVector::from_iterator(
        2 * fr.features.len(),
        fr.features
            .iter()
            .enumerate()
            .flat_map(|(k, id)| match fr.variances.get(k) {
                Some(v) if v[0] > 0.0 && v[1] > 0.0 => *v,
                _ => [sigma_px[id.camera as usize].powi(2); 2],
            }),
    )
}

fn to_dm(m: &Mat24) -> DMatrix<f64> {
    DMatrix::from_fn(24, 24, |i, j| m[(i, j)])
}

fn symmetrized(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// The Kalman measurement update in Joseph form: `P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ`,
/// `K = P Hᵀ (H P Hᵀ + R)⁻¹` (`r`: the diagonal of `R`). `None` when `H P Hᵀ + R` is not
/// positive definite.
pub fn joseph_update(p: &DMatrix<f64>, h: &DMatrix<f64>, r: &DVector<f64>) -> Option<DMatrix<f64>> {
    if h.nrows() == 0 {
        return Some(p.clone());
    }
    Some(joseph_with_gain(p, h, r, &kalman_gain(p, h, r)?))
}

/// [`joseph_update`] with its gain `k` given.
fn joseph_with_gain(
    p: &DMatrix<f64>,
    h: &DMatrix<f64>,
    r: &DVector<f64>,
    k: &DMatrix<f64>,
) -> DMatrix<f64> {
    let ikh = DMatrix::identity(p.nrows(), p.nrows()) - k * h;
    let kr = k * DMatrix::from_diagonal(r);
    symmetrized(&(&ikh * p * ikh.transpose() + kr * k.transpose()))
}

/// The Kalman gain `K = P Hᵀ (H P Hᵀ + R)⁻¹` (`r`: the diagonal of `R`); `None` when the
/// innovation covariance is not positive definite.
fn kalman_gain(p: &DMatrix<f64>, h: &DMatrix<f64>, r: &DVector<f64>) -> Option<DMatrix<f64>> {
    let ph = p * h.transpose();
    let mut s = h * &ph;
    for (i, ri) in r.iter().enumerate() {
        s[(i, i)] += ri;
    }
    let ch = symmetrized(&s).cholesky()?;
    Some(ch.solve(&ph.transpose()).transpose())
}

/// The bound of `setup` along `truth` (frames in time order, the first at the filter's start
/// time), with the run's `inputs` and the initial covariance `p0` of the 24 error states.
pub fn posterior_bound(
    setup: &mut BoundSetup,
    truth: &[TruthFrame],
    inputs: &Inputs,
    p0: &Mat24,
) -> Result<Vec<BoundRow>, NavError> {
    let grp = setup.propagator.config().grp;
    let m = setup.params.as_ref().map_or(0, |p| p.len());
    let n = 24 + m;
    let mut p = DMatrix::zeros(n, n);
    p.view_mut((0, 0), (24, 24)).copy_from(&to_dm(p0));
    if let Some(params) = &setup.params {
        for (k, s) in params.prior_sigma.iter().enumerate() {
            p[(24 + k, 24 + k)] = s * s;
        }
    }
    let mut rows = Vec::with_capacity(truth.len());
    for (k, fr) in truth.iter().enumerate() {
        if k > 0 {
            let prev = &truth[k - 1];
            let (f, centre) = transition(
                &mut setup.propagator,
                &prev.state,
                prev.t_ns,
                fr.t_ns,
                inputs,
            )?;
            let mut fa = DMatrix::identity(n, n);
            fa.view_mut((0, 0), (24, 24)).copy_from(&f);
            if setup.independent_bodies {
                fa.view_mut((12, 0), (12, 12)).fill(0.0);
                fa.view_mut((0, 12), (12, 12)).fill(0.0);
            }
            if let Some(params) = &mut setup.params {
                for (j, [plus, minus]) in params.moved.iter_mut().enumerate() {
                    let mut sp = [prev.state];
                    let mut sm = [prev.state];
                    plus.propagate_states(&mut sp, prev.t_ns, fr.t_ns, inputs)?;
                    minus.propagate_states(&mut sm, prev.t_ns, fr.t_ns, inputs)?;
                    let col = (sp[0].error_from(&centre, &grp) - sm[0].error_from(&centre, &grp))
                        / (2.0 * params.eps[j]);
                    for i in 0..24 {
                        fa[(i, 24 + j)] = col[i];
                    }
                }
            }
            p = &fa * &p * fa.transpose();
            if let Some(psd) = &setup.psd {
                let dt = (fr.t_ns - prev.t_ns) as f64 * 1e-9;
                let q = process_noise24(psd, dt, &grp);
                for i in 0..24 {
                    for j in 0..24 {
                        p[(i, j)] += q[(i, j)];
                    }
                }
            }
        }
        if !fr.features.is_empty() {
            let h24 = pixel_jacobian(
                &setup.propagator,
                &fr.state,
                fr.t_ns as f64 * 1e-9,
                &fr.features,
            );
            let mut h = DMatrix::zeros(h24.nrows(), n);
            h.view_mut((0, 0), (h24.nrows(), 24)).copy_from(&h24);
            p = joseph_update(&p, &h, &r_diag(&setup.propagator, fr))
                .ok_or_else(|| NavError::Model("innovation covariance not positive".into()))?;
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(NavError::Model(format!(
                "bound non-finite at {} ns",
                fr.t_ns
            )));
        }
        rows.push(BoundRow {
            t_ns: fr.t_ns,
            p: Mat24::from_fn(|a, c| p[(a, c)]),
            param_sigma: (24..n).map(|i| p[(i, i)].max(0.0).sqrt()).collect(),
        });
    }
    Ok(rows)
}

/// The zero-noise limit of `propagator`'s model along `truth` the batch way (module docs):
/// the information of the initial state from every frame so far, mapped to each frame by the
/// transition of one long propagation from the truth's first state. The same bound as
/// [`posterior_bound`] with `psd: None` and no parameters, computed independently.
pub fn batch_limit(
    propagator: &mut Filter,
    truth: &[TruthFrame],
    inputs: &Inputs,
    p0: &Mat24,
) -> Result<Vec<BoundRow>, NavError> {
    let grp = propagator.config().grp;
    let Some(first) = truth.first() else {
        return Ok(Vec::new());
    };
    let mut states = perturbed_states(&first.state, &grp);
    let mut j = to_dm(p0)
        .cholesky()
        .ok_or_else(|| NavError::Model("P0 not positive".into()))?
        .inverse();
    let mut rows = Vec::with_capacity(truth.len());
    let mut t = first.t_ns;
    for fr in truth {
        propagator.propagate_states(&mut states, t, fr.t_ns, inputs)?;
        t = fr.t_ns;
        let phi = columns(&states, &grp);
        if !fr.features.is_empty() {
            // `H` at the truth, as in the recursion, so that the two differ only in the
            // transition (along the model's trajectory from the truth's first state, 600 s of
            // open-loop drift from the truth, vs re-linearized at the truth every frame); with
            // `H` along the model's trajectory too they differ by up to 6 % (EE attitude)
            let h = pixel_jacobian(propagator, &fr.state, fr.t_ns as f64 * 1e-9, &fr.features);
            let hphi = h * &phi;
            let r_inv = r_diag(propagator, fr).map(|r| 1.0 / r);
            j += hphi.transpose() * DMatrix::from_diagonal(&r_inv) * &hphi;
        }
        let pk = mapped_inverse(&phi, &j)?;
        rows.push(BoundRow {
            t_ns: fr.t_ns,
            p: Mat24::from_fn(|a, c| pk[(a, c)]),
            param_sigma: Vec::new(),
        });
    }
    Ok(rows)
}

/// `Φ J⁻¹ Φᵀ` (the batch bound's covariance at a frame from the initial state's information
/// `J`), with `J` scaled to unit diagonal for the factorization.
fn mapped_inverse(phi: &DMatrix<f64>, j: &DMatrix<f64>) -> Result<DMatrix<f64>, NavError> {
    let jinv = scaled_inverse(j)?;
    Ok(symmetrized(&(phi * jinv * phi.transpose())))
}

/// `J⁻¹` of an information matrix, with `J` scaled to unit diagonal for the factorization.
fn scaled_inverse(j: &DMatrix<f64>) -> Result<DMatrix<f64>, NavError> {
    let n = j.nrows();
    let d = DVector::from_iterator(n, (0..n).map(|i| 1.0 / j[(i, i)].sqrt()));
    let js = DMatrix::from_fn(n, n, |a, b| d[a] * j[(a, b)] * d[b]);
    let inv = symmetrized(&js)
        .cholesky()
        .ok_or_else(|| NavError::Model("batch information singular".into()))?
        .inverse();
    Ok(DMatrix::from_fn(n, n, |a, b| d[a] * inv[(a, b)] * d[b]))
}

/// The three bounds of a run (module docs) and the constant-offset information.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bounds {
    /// (a) The information limit: the truth's own robot (its calibration known), zero process
    /// noise, the filter's initial prior.
    pub limit: Vec<BoundRow>,
    /// (a) computed the second, independent way ([`batch_limit`]).
    pub limit_batch: Vec<BoundRow>,
    /// (a) with each body's error propagated on its own (the EE's dependence on the base
    /// state cut): each body's initial pose and twist unknown, seen by its own camera only.
    pub independent: Vec<BoundRow>,
    /// (b) The limit of a filter that must learn its robot: as (a) with the arm's calibration
    /// unknown constants with their scenario prior (the 24 error states of the paper's filter
    /// plus 7 zero offsets and 21 joint-origin offsets).
    pub learn: Vec<BoundRow>,
    /// Names and prior 1σ of (b)'s parameters.
    pub learn_params: Vec<(String, f64)>,
    /// (c) The bound of the filter's assumed noise: its nominal model and its process-noise
    /// PSDs (what the filter believes; not a lower bound on the scenario's errors).
    pub filter_noise: Vec<BoundRow>,
    /// The constant-pose-offset information.
    pub offsets: Vec<OffsetRow>,
    /// A calibrated filter's own structure's bounds (its (b)); `None` for the paper's filter.
    pub kinematic: Option<KinematicBounds>,
}

/// The truth's calibration, as the bounds of [`all_bounds`] need it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueCalibration {
    /// Joint zero offsets, rad (joint order).
    pub zero_offsets_rad: Vec<f64>,
    /// Joint-origin offsets, m, parent axes.
    pub origin_offsets_m: Vec<Vector3<f64>>,
    /// Prior 1σ of a zero offset, rad.
    pub zero_sigma_rad: f64,
    /// Prior 1σ of a joint-origin offset per axis, m.
    pub origin_sigma_m: f64,
}

/// The bounds (a), (b), (c) of [`Bounds`] along `truth`. `filter` is the run's filter (its
/// nominal model, settings and PSDs; its estimate is unused), `cal` the truth's calibration.
pub fn all_bounds(
    filter: &Filter,
    cal: &TrueCalibration,
    truth: &[TruthFrame],
    inputs: &Inputs,
    p0: &Mat24,
) -> Result<Bounds, NavError> {
    // the paper structure's bounds: the 24 error states (a calibrated filter's own structure
    // has `kinematic_bounds`)
    let mut cfg = filter.config().clone();
    cfg.param_sigma.clear();
    cfg.calibration = smsnav_config::CalibrationMode::None;
    cfg.mount_states = false;
    let nominal = filter.model();
    let truth_model = Arc::new(nominal.calibrated(&cal.zero_offsets_rad, &cal.origin_offsets_m));
    let propagator =
        |m: &Arc<NavModel>| Filter::new(cfg.clone(), Arc::clone(m), 0, *filter.state(), p0);
    let mut limit = BoundSetup {
        propagator: propagator(&truth_model),
        psd: None,
        params: None,
        independent_bodies: false,
    };
    let mut independent = BoundSetup {
        propagator: propagator(&truth_model),
        psd: None,
        params: None,
        independent_bodies: true,
    };
    let params = Parameters::calibration(
        &cfg,
        nominal,
        &cal.zero_offsets_rad,
        &cal.origin_offsets_m,
        cal.zero_sigma_rad,
        cal.origin_sigma_m,
    );
    let learn_params = params
        .names
        .iter()
        .cloned()
        .zip(params.prior_sigma.iter().copied())
        .collect();
    let mut learn = BoundSetup {
        propagator: propagator(&truth_model),
        psd: None,
        params: Some(params),
        independent_bodies: false,
    };
    let mut noise = BoundSetup {
        propagator: propagator(nominal),
        psd: Some(cfg.psd),
        params: None,
        independent_bodies: false,
    };
    Ok(Bounds {
        limit: posterior_bound(&mut limit, truth, inputs, p0)?,
        limit_batch: batch_limit(&mut propagator(&truth_model), truth, inputs, p0)?,
        independent: posterior_bound(&mut independent, truth, inputs, p0)?,
        learn: posterior_bound(&mut learn, truth, inputs, p0)?,
        learn_params,
        filter_noise: posterior_bound(&mut noise, truth, inputs, p0)?,
        offsets: offset_bounds(filter, truth),
        kinematic: None,
    })
}

/// The bounds of a calibrated filter's own structure (the EE the kinematic output of base,
/// encoders and calibration: `usque::KinematicChart`), along the truth, with zero process noise
/// and the truth's robot (the centre's calibration is the truth's), each computed two ways
/// (the covariance recursion and the batch information of the initial state). What the
/// paper-structure bounds of [`Bounds`] cannot show: the encoders tie the EE's pose to the
/// base's, so the EE camera's information reaches the base and the other way round.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KinematicBounds {
    /// The calibration known: the base's initial pose and twist unknown (the filter's prior).
    pub known: Vec<BoundRow>,
    /// Same, the batch way.
    pub known_batch: Vec<BoundRow>,
    /// (b) for the calibrated filter: base and calibration unknown with the filter's prior.
    pub learn: Vec<BoundRow>,
    /// Same, the batch way.
    pub learn_batch: Vec<BoundRow>,
    /// As `learn` with the filter's own process noise (its chart's): the covariance the filter
    /// would carry with its model exact; not a lower bound (its noise is the filter's choice).
    pub filter_noise: Vec<BoundRow>,
    /// Prior 1σ of the parameters (the filter's: the arm's, then the camera mounts' if any).
    pub prior_sigma: Vec<f64>,
    /// Joints of the arm (its parameters come first, 4 per joint).
    pub n_joints: usize,
    /// The efficient estimator's errors on the run's own draw (every frame's measured pixels
    /// known), `None` otherwise.
    pub realized: Option<Realized>,
}

/// The errors, on one run's own draw, of the efficient estimator whose covariance the
/// [`KinematicBounds`] are: the minimum-variance estimator of the structure's linearization
/// at the truth (the truth's robot, zero process noise), fed that run's pixel noise (each
/// measured pixel minus the truth's projection of its marker) from the filter's own initial
/// error. Its errors are distributed as the bound says; on one draw they are what an efficient
/// filter makes of that draw (with the advantage, which no filter has, of linearizing at the
/// truth), so `filter RMS / realized RMS` is the filter's efficiency on the draw it was given,
/// free of the draw's luck that `RMS / bound` carries (on one draw a filter may come out
/// below it; over draws it cannot). Each is computed the
/// two ways of the bounds (the Kalman recursion of the error and the batch least-squares
/// estimate of the initial state mapped forward), per frame, in the 24 error states.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Realized {
    /// The calibration known: (frame time ns, error).
    pub known: Vec<(u64, ErrorVec)>,
    /// Same, the batch way.
    pub known_batch: Vec<(u64, ErrorVec)>,
    /// The calibration unknown (the filter's (b)).
    pub learn: Vec<(u64, ErrorVec)>,
    /// Its parameters' errors at each of those frames (estimate − truth, the filter's layout;
    /// their σ are `KinematicBounds::learn`'s `param_sigma`).
    pub learn_params: Vec<Vec<f64>>,
    /// Same, the batch way.
    pub learn_batch: Vec<(u64, ErrorVec)>,
    /// The estimator of `KinematicBounds::filter_noise` (the filter's own gains with its model
    /// exact): the filter's error on this draw less what its model mismatch adds.
    pub filter_noise: Vec<(u64, ErrorVec)>,
}

/// [`KinematicBounds`] of the calibrated `filter` (its settings, nominal model and initial
/// covariance; its initial estimate is the start of the realized errors) along `truth`, the
/// truth's calibration `true_params` (`arm` layout). The published rows are the 24 error
/// states' covariance `G P Gᵀ` (`G` the output Jacobian of `Filter::chart_output_jacobian`;
/// the joint rates' own noise, which moves no pose, left out) and the parameters' 1σ.
pub fn kinematic_bounds(
    filter: &Filter,
    true_params: &[f64],
    truth: &[TruthFrame],
    inputs: &Inputs,
) -> Result<KinematicBounds, NavError> {
    let n = filter.config().dim();
    let n_par = filter.config().param_sigma.len();
    if n_par == 0 || n != 12 + n_par || true_params.len() != n_par {
        return Err(NavError::Model(format!(
            "kinematic bounds need a calibrated filter and {n_par} true parameters (got {})",
            true_params.len()
        )));
    }
    let mut c = crate::state::Params::zeros();
    c.as_mut_slice()[..n_par].copy_from_slice(true_params);
    let centre = |fr: &TruthFrame| crate::state::FilterPoint { nav: fr.state, c };
    let mut prop = Filter::new(
        filter.config().clone(),
        Arc::clone(filter.model()),
        0,
        *filter.state(),
        &filter.covariance24(),
    );
    let p_learn = filter.filter_state().p.clone();
    let mut p_known = p_learn.clone();
    p_known.view_mut((12, 0), (n_par, n)).fill(0.0);
    p_known.view_mut((0, 12), (12, n_par)).fill(0.0);
    // the filter's initial error about the truth at the first frame (its estimate propagated
    // there if the first frame is later); with the calibration known, no calibration error
    let e_learn = match truth.first() {
        Some(first) if truth.iter().all(|fr| fr.pixels.len() == fr.features.len()) => {
            let mut x0 = [filter.filter_state().x];
            prop.propagate_points(&mut x0, filter.filter_state().t_ns, first.t_ns, inputs)?;
            Some(prop.chart_local(&x0[0], &centre(first)))
        }
        _ => None,
    };
    let e_known = e_learn.as_ref().map(|e| {
        let mut e = e.clone();
        e.rows_mut(12, n_par).fill(0.0);
        e
    });
    let (e_known, e_learn) = (e_known.as_ref(), e_learn.as_ref());
    let (known, r_known) =
        chart_recursion(&mut prop, &centre, &p_known, false, e_known, truth, inputs)?;
    let (known_batch, rb_known) =
        chart_batch(&mut prop, &centre, &p_known, 12, e_known, truth, inputs)?;
    let (learn, r_learn) =
        chart_recursion(&mut prop, &centre, &p_learn, false, e_learn, truth, inputs)?;
    let (learn_batch, rb_learn) =
        chart_batch(&mut prop, &centre, &p_learn, n, e_learn, truth, inputs)?;
    let (filter_noise, r_noise) =
        chart_recursion(&mut prop, &centre, &p_learn, true, e_learn, truth, inputs)?;
    let realized = match (r_known, rb_known, r_learn, rb_learn, r_noise) {
        (
            Some((known, _)),
            Some((known_batch, _)),
            Some((learn, learn_params)),
            Some((learn_batch, _)),
            Some((filter_noise, _)),
        ) => Some(Realized {
            known,
            known_batch,
            learn,
            learn_params,
            learn_batch,
            filter_noise,
        }),
        _ => None,
    };
    Ok(KinematicBounds {
        known,
        known_batch,
        learn,
        learn_batch,
        filter_noise,
        prior_sigma: filter.config().param_sigma.clone(),
        n_joints: filter.model().n_joints(),
        realized,
    })
}

/// A chart covariance `p` at frame `fr` as a bound row (module docs of [`kinematic_bounds`]),
/// and a chart error `m` as the 24 error states.
fn chart_row(
    prop: &Filter,
    x: &crate::state::FilterPoint,
    fr: &TruthFrame,
    p: &DMatrix<f64>,
    m: Option<&DVector<f64>>,
    inputs: &Inputs,
) -> Result<(BoundRow, Option<(u64, ErrorVec)>), NavError> {
    let g = prop.chart_output_jacobian(x, fr.t_ns, inputs)?;
    let p24 = symmetrized(&(&g * p * g.transpose()));
    if p24.iter().any(|v| !v.is_finite()) {
        return Err(NavError::Model(format!(
            "bound non-finite at {} ns",
            fr.t_ns
        )));
    }
    let e = m.map(|m| {
        let e = &g * m;
        (fr.t_ns, ErrorVec::from_fn(|a, _| e[a]))
    });
    Ok((
        BoundRow {
            t_ns: fr.t_ns,
            p: Mat24::from_fn(|a, b| p24[(a, b)]),
            param_sigma: (12..p.nrows()).map(|i| p[(i, i)].max(0.0).sqrt()).collect(),
        },
        e,
    ))
}

/// The pixel noise of frame `fr` as the filter met it: measured minus the projection at the
/// truth `x` (2m).
fn pixel_noise(
    prop: &Filter,
    x: &crate::state::FilterPoint,
    fr: &TruthFrame,
    inputs: &Inputs,
) -> Result<DVector<f64>, NavError> {
    let predicted = prop.chart_pixels(x, fr.t_ns, &fr.features, inputs)?;
    let measured = DVector::from_iterator(
        predicted.len(),
        fr.pixels.iter().flat_map(|uv| [uv[0], uv[1]]),
    );
    Ok(measured - predicted)
}

/// Rows of a bound, and where an initial error was given the realized errors and the
/// parameters' realized errors (chart coordinates past the base's 12) at each frame.
type RowsAndErrors = (Vec<BoundRow>, Option<(Vec<(u64, ErrorVec)>, Vec<Vec<f64>>)>);

/// The zero-noise covariance recursion ([`posterior_bound`]) in `prop`'s chart coordinates,
/// linearized at `centre` of every frame, from the prior `p0` (with the filter's process noise
/// added after each propagation if `with_process_noise`); with an initial error `e0`
/// also the Kalman recursion of the error, `m⁻ = F m`, `m⁺ = m⁻ + K (n − H m⁻)` with the
/// frame's pixel noise `n` ([`Realized`]).
fn chart_recursion(
    prop: &mut Filter,
    centre: &dyn Fn(&TruthFrame) -> crate::state::FilterPoint,
    p0: &DMatrix<f64>,
    with_process_noise: bool,
    e0: Option<&DVector<f64>>,
    truth: &[TruthFrame],
    inputs: &Inputs,
) -> Result<RowsAndErrors, NavError> {
    let mut p = p0.clone();
    let mut m = e0.cloned();
    let mut rows = Vec::with_capacity(truth.len());
    let mut errors = Vec::with_capacity(truth.len());
    let mut params = Vec::with_capacity(truth.len());
    for (k, fr) in truth.iter().enumerate() {
        if k > 0 {
            let prev = &truth[k - 1];
            let (f, _) = prop.chart_transition(&centre(prev), prev.t_ns, fr.t_ns, inputs)?;
            p = symmetrized(&(&f * &p * f.transpose()));
            if with_process_noise {
                let dt_s = (fr.t_ns - prev.t_ns) as f64 * 1e-9;
                p += prop.process_noise(dt_s, &fr.state);
            }
            m = m.map(|m| &f * m);
        }
        let x = centre(fr);
        if !fr.features.is_empty() {
            let h = prop.chart_pixel_jacobian(&x, fr.t_ns, &fr.features, inputs)?;
            let r = r_diag(prop, fr);
            let k = kalman_gain(&p, &h, &r)
                .ok_or_else(|| NavError::Model("innovation covariance not positive".into()))?;
            if let Some(mk) = m.as_mut() {
                let n = pixel_noise(prop, &x, fr, inputs)?;
                *mk += &k * (n - &h * &*mk);
            }
            p = joseph_with_gain(&p, &h, &r, &k);
        }
        let (row, e) = chart_row(prop, &x, fr, &p, m.as_ref(), inputs)?;
        rows.push(row);
        errors.extend(e);
        params.extend(m.as_ref().map(|m| m.as_slice()[12..].to_vec()));
    }
    Ok((rows, m.map(|_| (errors, params))))
}

/// The same limit the batch way ([`batch_limit`]): the information of the first `free` chart
/// coordinates at the first frame (the others known: zero prior), from every frame so far,
/// through the transition of one long propagation of perturbed points from the first centre;
/// with an initial error `e0` also the batch least-squares estimate of the initial state,
/// `θ = J⁻¹ (P₀⁻¹ e₀ + Σ (H Φ)ᵀ R⁻¹ n)`, mapped to each frame as `Φ θ` ([`Realized`]).
fn chart_batch(
    prop: &mut Filter,
    centre: &dyn Fn(&TruthFrame) -> crate::state::FilterPoint,
    p0: &DMatrix<f64>,
    free: usize,
    e0: Option<&DVector<f64>>,
    truth: &[TruthFrame],
    inputs: &Inputs,
) -> Result<RowsAndErrors, NavError> {
    let Some(first) = truth.first() else {
        return Ok((Vec::new(), e0.map(|_| (Vec::new(), Vec::new()))));
    };
    let mut points = prop.perturbed_points(&centre(first));
    let mut j = p0
        .view((0, 0), (free, free))
        .into_owned()
        .cholesky()
        .ok_or_else(|| NavError::Model("P0 not positive".into()))?
        .inverse();
    let mut b = e0.map(|e| &j * e.rows(0, free));
    let mut rows = Vec::with_capacity(truth.len());
    let mut errors = Vec::with_capacity(truth.len());
    let mut params = Vec::with_capacity(truth.len());
    let mut t = first.t_ns;
    for fr in truth {
        prop.propagate_points(&mut points, t, fr.t_ns, inputs)?;
        t = fr.t_ns;
        let phi = prop.chart_columns(&points).columns(0, free).into_owned();
        let x = centre(fr);
        if !fr.features.is_empty() {
            // `H` at the truth, as in the recursion (see `batch_limit`)
            let h = prop.chart_pixel_jacobian(&x, fr.t_ns, &fr.features, inputs)?;
            let hphi = h * &phi;
            let r_inv = DMatrix::from_diagonal(&r_diag(prop, fr).map(|r| 1.0 / r));
            if let Some(b) = b.as_mut() {
                *b += hphi.transpose() * &r_inv * pixel_noise(prop, &x, fr, inputs)?;
            }
            j += hphi.transpose() * r_inv * &hphi;
        }
        let jinv = scaled_inverse(&j)?;
        let pk = symmetrized(&(&phi * &jinv * phi.transpose()));
        let m = b.as_ref().map(|b| &phi * (&jinv * b));
        let (row, e) = chart_row(prop, &x, fr, &pk, m.as_ref(), inputs)?;
        rows.push(row);
        errors.extend(e);
        params.extend(m.as_ref().map(|m| m.as_slice()[12..].to_vec()));
    }
    Ok((rows, b.map(|_| (errors, params))))
}

/// The constant-pose-offset information along `truth`: per frame, what that frame's features
/// say about each body's pose (its own camera), and the sum over every frame so far.
pub fn offset_bounds(filter: &Filter, truth: &[TruthFrame]) -> Vec<OffsetRow> {
    let mut offset = [Mat6::zeros(); 2];
    truth
        .iter()
        .map(|fr| {
            let hrh = if fr.features.is_empty() {
                DMatrix::zeros(24, 24)
            } else {
                let h = pixel_jacobian(filter, &fr.state, fr.t_ns as f64 * 1e-9, &fr.features);
                let r_inv = r_diag(filter, fr).map(|r| 1.0 / r);
                h.transpose() * DMatrix::from_diagonal(&r_inv) * h
            };
            let frame_info = [0usize, 1].map(|b| body_block(&hrh, b));
            for (o, f) in offset.iter_mut().zip(&frame_info) {
                *o += f;
            }
            OffsetRow {
                t_ns: fr.t_ns,
                offset_info: offset,
                frame_info,
            }
        })
        .collect()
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

/// RMS over `rows` at or after `from_ns` of each body's `(√trace position m, √trace attitude
/// rad)`: `[[base pos, base att], [EE pos, EE att]]` (attitudes from the GRP units of `grp`).
pub fn window_rms(rows: &[BoundRow], from_ns: u64, grp: &smsnav_geometry::Grp) -> [[f64; 2]; 2] {
    let sel: Vec<&BoundRow> = rows.iter().filter(|r| r.t_ns >= from_ns).collect();
    let n = sel.len().max(1) as f64;
    [0usize, 1].map(|b| {
        let (mut p, mut a) = (0.0, 0.0);
        for r in &sel {
            let (x, y) = body_sigma(&r.p, b);
            p += x * x;
            a += y * y;
        }
        [(p / n).sqrt(), (a / n).sqrt() / grp.per_radian()]
    })
}

/// RMS over the errors at or after `from_ns` of each body's `(|position error| m, |attitude
/// error| rad)`: `[[base pos, base att], [EE pos, EE att]]`, as [`window_rms`] for bounds.
pub fn error_rms(
    errors: &[(u64, ErrorVec)],
    from_ns: u64,
    grp: &smsnav_geometry::Grp,
) -> [[f64; 2]; 2] {
    let sel: Vec<&ErrorVec> = errors
        .iter()
        .filter(|(t, _)| *t >= from_ns)
        .map(|(_, e)| e)
        .collect();
    let n = sel.len().max(1) as f64;
    [0usize, 1].map(|b| {
        let o = 12 * b;
        let sq = |at: usize| -> f64 {
            sel.iter()
                .map(|e| e.fixed_rows::<3>(at).norm_squared())
                .sum()
        };
        [
            (sq(o + es::BASE_POSITION) / n).sqrt(),
            (sq(o + es::BASE_ATTITUDE) / n).sqrt() / grp.per_radian(),
        ]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn inverse(m: &DMatrix<f64>) -> DMatrix<f64> {
        m.clone().cholesky().unwrap().inverse()
    }

    /// A fixed transition, noise and measurement of a 6-state linear-Gaussian problem.
    fn problem(n: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DVector<f64>) {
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
        (f, q, h, DVector::from_element(2, 0.25))
    }

    /// The Joseph-form covariance recursion equals the information recursion of Tichavský et
    /// al. (`J' = D22 − D21 (J + D11)⁻¹ D12`, which needs `Q⁻¹`) step by step where `Q > 0`.
    #[test]
    fn with_process_noise_the_covariance_form_equals_the_information_recursion() {
        let n = 6;
        let (f, q, h, r) = problem(n);
        let r_inv = DMatrix::from_diagonal(&r.map(|x| 1.0 / x));
        let hrh = h.transpose() * &r_inv * &h;
        let q_inv = inverse(&q);
        let mut p = DMatrix::identity(n, n);
        let mut j = inverse(&p);
        for _ in 0..20 {
            p = joseph_update(&(&f * &p * f.transpose() + &q), &h, &r).unwrap();
            let d11 = f.transpose() * &q_inv * &f;
            let d12 = -(f.transpose() * &q_inv);
            j = (&q_inv + &hrh) - d12.transpose() * inverse(&(&j + d11)) * &d12;
            assert_relative_eq!(inverse(&j), p.clone(), epsilon = 1e-10, max_relative = 1e-9);
        }
    }

    /// With zero process noise the recursion is the batch least-squares covariance: the
    /// initial state's information `P₀⁻¹ + Σ Φᵢᵀ Hᵢᵀ R⁻¹ Hᵢ Φᵢ` (Φᵢ = Fⁱ) mapped to step k,
    /// `Φ_k J⁻¹ Φ_kᵀ`, at every step (where the information form needs `Q⁻¹` and cannot run).
    #[test]
    fn without_process_noise_the_bound_is_the_batch_least_squares_covariance() {
        let n = 6;
        let (_, _, h, r) = problem(n);
        // a transition that neither grows nor shrinks much (a double integrator per pair with
        // a weak coupling), so the batch inverse stays well conditioned over 30 steps
        let f = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                1.0
            } else if j == i + 1 && i % 2 == 0 {
                0.1
            } else if j + 2 == i {
                0.01
            } else {
                0.0
            }
        });
        let r_inv = DMatrix::from_diagonal(&r.map(|x| 1.0 / x));
        let p0 = DMatrix::identity(n, n) * 4.0;
        let mut p = joseph_update(&p0, &h, &r).unwrap();
        let mut phi = DMatrix::identity(n, n);
        let mut j = inverse(&p0) + h.transpose() * &r_inv * &h;
        for _ in 0..30 {
            p = joseph_update(&(&f * &p * f.transpose()), &h, &r).unwrap();
            phi = &f * phi;
            j += phi.transpose() * h.transpose() * &r_inv * &h * &phi;
            let batch = &phi * inverse(&j) * phi.transpose();
            assert_relative_eq!(p.clone(), batch, epsilon = 1e-12, max_relative = 1e-8);
        }
    }
}
