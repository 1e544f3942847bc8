//! Covariance hygiene: symmetrization and eigenvalue clipping (counted and flagged by the
//! filter when used).

use nalgebra::DMatrix;

/// `(P + Pᵀ) / 2` in place.
pub(crate) fn symmetrize(p: &mut DMatrix<f64>) {
    let t = p.transpose();
    *p += t;
    *p *= 0.5;
}

/// Eigenvalue clipping: the nearest (in spectrum) symmetric matrix with eigenvalues ≥ a floor
/// relative to the largest. A non-finite matrix is returned as it is (clipping would turn a
/// NaN eigenvalue into the floor and hide it from the step's finite check).
pub(crate) fn repair(p: &DMatrix<f64>) -> DMatrix<f64> {
    if p.iter().any(|v| !v.is_finite()) {
        return p.clone();
    }
    let mut s = p.clone();
    symmetrize(&mut s);
    let eig = s.symmetric_eigen();
    let floor = eig.eigenvalues.amax().max(1e-300) * 1e-14;
    let d = DMatrix::from_diagonal(&eig.eigenvalues.map(|l| l.max(floor)));
    let mut r = &eig.eigenvectors * d * eig.eigenvectors.transpose();
    symmetrize(&mut r);
    r
}
