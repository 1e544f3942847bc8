//! Spatial vector algebra (Featherstone, *Rigid Body Dynamics Algorithms*, ch. 2), angular part
//! first: motions `[ω; v]`, forces `[n; f]`, both in the coordinates of some frame and about its
//! origin.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A spatial motion vector `[ω; v]` (rad/s; m/s of the frame origin).
pub type Motion = Vector6<f64>;
/// A spatial force vector `[n; f]` (N·m about the frame origin; N).
pub type Force = Vector6<f64>;

#[inline]
pub(crate) fn ang(m: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(m[0], m[1], m[2])
}

#[inline]
pub(crate) fn lin(m: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(m[3], m[4], m[5])
}

#[inline]
pub(crate) fn join(a: &Vector3<f64>, l: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, l.x, l.y, l.z)
}

/// `a × b` for `a` a 3-vector: the skew matrix.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Motion cross product `v ×ₘ m`.
#[inline]
pub fn cross_motion(v: &Motion, m: &Motion) -> Motion {
    let (w, vl) = (ang(v), lin(v));
    let (mw, ml) = (ang(m), lin(m));
    join(&w.cross(&mw), &(w.cross(&ml) + vl.cross(&mw)))
}

/// Force cross product `v ×* f`.
#[inline]
pub fn cross_force(v: &Motion, f: &Force) -> Force {
    let (w, vl) = (ang(v), lin(v));
    let (n, fl) = (ang(f), lin(f));
    join(&(w.cross(&n) + vl.cross(&fl)), &w.cross(&fl))
}

/// Plücker transform `^B X_A` from frame A to frame B: `rot` = E takes A-coordinates to
/// B-coordinates, `trans` = r is B's origin in A-coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// E (A → B coordinates).
    pub rot: Matrix3<f64>,
    /// r (origin of B in A coordinates), m.
    pub trans: Vector3<f64>,
}

impl Transform {
    /// Identity.
    pub fn identity() -> Transform {
        Transform {
            rot: Matrix3::identity(),
            trans: Vector3::zeros(),
        }
    }

    /// `^B X_A` for a frame B placed in A by the isometry `a_from_b` (B's pose in A).
    pub fn from_placement(a_from_b: &nalgebra::Isometry3<f64>) -> Transform {
        Transform {
            rot: a_from_b
                .rotation
                .to_rotation_matrix()
                .into_inner()
                .transpose(),
            trans: a_from_b.translation.vector,
        }
    }

    /// Motion A → B: `[E ω; E (v − r × ω)]`.
    #[inline]
    pub fn apply_motion(&self, m: &Motion) -> Motion {
        let w = ang(m);
        join(
            &(self.rot * w),
            &(self.rot * (lin(m) - self.trans.cross(&w))),
        )
    }

    /// Motion B → A (the inverse): `[Eᵀ ω; Eᵀ v + r × Eᵀ ω]`.
    #[inline]
    pub fn inv_apply_motion(&self, m: &Motion) -> Motion {
        let w = self.rot.transpose() * ang(m);
        join(&w, &(self.rot.transpose() * lin(m) + self.trans.cross(&w)))
    }

    /// Force A → B: `[E (n − r × f); E f]`.
    #[inline]
    pub fn apply_force(&self, f: &Force) -> Force {
        let fl = lin(f);
        join(
            &(self.rot * (ang(f) - self.trans.cross(&fl))),
            &(self.rot * fl),
        )
    }

    /// Force B → A (`^A X_B^* = (^B X_A)ᵀ` on forces): `[Eᵀ n + r × Eᵀ f; Eᵀ f]`.
    #[inline]
    pub fn inv_apply_force(&self, f: &Force) -> Force {
        let fl = self.rot.transpose() * lin(f);
        join(
            &(self.rot.transpose() * ang(f) + self.trans.cross(&fl)),
            &fl,
        )
    }

    /// Composition `^C X_A = (^C X_B)(^B X_A)` with `self` = `^C X_B`.
    #[inline]
    pub fn compose(&self, b_from_a: &Transform) -> Transform {
        Transform {
            rot: self.rot * b_from_a.rot,
            trans: b_from_a.trans + b_from_a.rot.transpose() * self.trans,
        }
    }

    /// The 6×6 motion matrix.
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(-self.rot * skew(&self.trans)));
        x
    }

    /// `Xᵀ M X` for a symmetric 6×6 `M` given in B coordinates: the same inertia in A,
    /// symmetric by construction.
    #[inline]
    pub fn transform_inertia_to_a(&self, m: &Matrix6<f64>) -> Matrix6<f64> {
        // X = diag(E, E) [1 0; −r× 1]: rotate the blocks to A's axes, then shift the origin
        let e = &self.rot;
        let rot = |blk: Matrix3<f64>| e.tr_mul(&(blk * e));
        let mut rotated = Matrix6::zeros();
        for (r0, c0) in [(0, 0), (0, 3), (3, 3)] {
            let blk = rot(m.fixed_view::<3, 3>(r0, c0).into_owned());
            rotated.fixed_view_mut::<3, 3>(r0, c0).copy_from(&blk);
        }
        let b = rotated.fixed_view::<3, 3>(0, 3).transpose();
        rotated.fixed_view_mut::<3, 3>(3, 0).copy_from(&b);
        shift_inertia(&rotated, &self.trans)
    }

    /// `^B X_A` of a revolute joint about body axis `k` (0, 1, 2 = x, y, z) at the angle whose
    /// sine and cosine are `sn`, `cs`, following `self` (the tree placement): `X_J(q) ∘ self`,
    /// the rotation built by rows (no quaternion).
    #[inline]
    pub fn rotated_about_axis(&self, k: usize, sn: f64, cs: f64) -> Transform {
        // one copy per axis, so that every index is a constant (values stay in registers)
        match k {
            0 => self.rotated_about::<0>(sn, cs),
            1 => self.rotated_about::<1>(sn, cs),
            _ => self.rotated_about::<2>(sn, cs),
        }
    }

    #[inline(always)]
    fn rotated_about<const K: usize>(&self, sn: f64, cs: f64) -> Transform {
        let (i, j) = ((K + 1) % 3, (K + 2) % 3);
        let t = &self.rot;
        // E_J = R_k(q)ᵀ: row i = c eᵢ + s eⱼ, row j = −s eᵢ + c eⱼ, row k = e_k
        let mut rows = [
            t.row(0).into_owned(),
            t.row(1).into_owned(),
            t.row(2).into_owned(),
        ];
        rows[i] = t.row(i) * cs + t.row(j) * sn;
        rows[j] = t.row(j) * cs - t.row(i) * sn;
        Transform {
            rot: Matrix3::from_rows(&rows),
            trans: self.trans,
        }
    }
}

/// `Xᵀ M X` for a pure translation `X = [1 0; −r× 1]` (B's origin at `r` in A, same axes):
/// `[A − B r× + r× Bᵀ − r× D r×, B + r× D; ·, D]` for `M = [A B; Bᵀ D]` symmetric.
#[inline]
pub fn shift_inertia(m: &Matrix6<f64>, r: &Vector3<f64>) -> Matrix6<f64> {
    let mut out = Matrix6::zeros();
    add_shifted_inertia(m, r, &mut out);
    out
}

/// `out += Xᵀ M X` for the pure translation of [`shift_inertia`] (the articulated-body
/// algorithm's accumulation into the parent, without a temporary). Reads the upper triangle of
/// `M`'s diagonal blocks; adds a symmetric matrix.
#[inline]
pub fn add_shifted_inertia(m: &Matrix6<f64>, r: &Vector3<f64>, out: &mut Matrix6<f64>) {
    // P = r× D column by column, Q = r× Bᵀ (= −(B r×)ᵀ) column by column
    let mut p = Matrix3::zeros();
    let mut q = Matrix3::zeros();
    for c in 0..3 {
        let dc = Vector3::new(m[(3, c + 3)], m[(4, c + 3)], m[(5, c + 3)]);
        p.set_column(c, &r.cross(&dc));
        let bc = Vector3::new(m[(c, 3)], m[(c, 4)], m[(c, 5)]);
        q.set_column(c, &r.cross(&bc));
    }
    for c in 0..3 {
        for rr in 0..=c {
            // (r× D r×)[rr, c]: row rr of P times r× is (row rr of P) × r
            let prx = p[(rr, (c + 1) % 3)] * r[(c + 2) % 3] - p[(rr, (c + 2) % 3)] * r[(c + 1) % 3];
            let a = m[(rr, c)] + q[(rr, c)] + q[(c, rr)] - prx;
            out[(rr, c)] += a;
            if rr != c {
                out[(c, rr)] += a;
            }
            let dv = m[(rr + 3, c + 3)];
            out[(rr + 3, c + 3)] += dv;
            if rr != c {
                out[(c + 3, rr + 3)] += dv;
            }
        }
        for rr in 0..3 {
            let v = m[(rr, c + 3)] + p[(rr, c)];
            out[(rr, c + 3)] += v;
            out[(c + 3, rr)] += v;
        }
    }
}

/// `M ← R M Rᵀ` for `R = diag(R_k(q), R_k(q))`, a rotation by `q` (sine `sn`, cosine `cs`) about
/// coordinate axis `k`: a symmetric spatial inertia given in a joint's rotated (body) axes, now
/// in its unrotated (joint) axes. Only the rows and columns of the two other axes change; the
/// result is exactly symmetric.
#[inline]
pub fn rotate_inertia_about_axis(m: &mut Matrix6<f64>, k: usize, sn: f64, cs: f64) {
    // one copy per axis, so that every index below is a constant
    match k {
        0 => rotate_inertia_about::<0>(m, sn, cs),
        1 => rotate_inertia_about::<1>(m, sn, cs),
        _ => rotate_inertia_about::<2>(m, sn, cs),
    }
}

#[inline(always)]
fn rotate_inertia_about<const K: usize>(m: &mut Matrix6<f64>, sn: f64, cs: f64) {
    let (i, j) = ((K + 1) % 3, (K + 2) % 3);
    // rows: R M (row i ← c·row i − s·row j, row j ← s·row i + c·row j, in both halves)
    for off in [0, 3] {
        let (ri, rj) = (i + off, j + off);
        for c in 0..6 {
            let (mi, mj) = (m[(ri, c)], m[(rj, c)]);
            m[(ri, c)] = cs * mi - sn * mj;
            m[(rj, c)] = sn * mi + cs * mj;
        }
    }
    // columns: (R M) Rᵀ, the same combination on columns
    for off in [0, 3] {
        let (ci, cj) = (i + off, j + off);
        for r in 0..6 {
            let (ti, tj) = (m[(r, ci)], m[(r, cj)]);
            m[(r, ci)] = cs * ti - sn * tj;
            m[(r, cj)] = sn * ti + cs * tj;
        }
    }
    for c in 0..6 {
        for r in c + 1..6 {
            m[(r, c)] = m[(c, r)];
        }
    }
}

/// Solves `M x = b` for a symmetric positive-definite 6×6 `M` (its lower triangle read) by
/// Cholesky on the stack; `None` when `M` is not positive definite. The articulated-body
/// algorithm's base solve, once per call: nalgebra's `Cholesky` copies the matrix and the
/// right-hand side and cost twice as much here (plant benchmark).
#[inline]
pub fn solve_spd6(m: &Matrix6<f64>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    let mut l = [[0.0f64; 6]; 6];
    let mut inv_diag = [0.0f64; 6];
    for j in 0..6 {
        let lj = l[j];
        let d = m[(j, j)] - lj[..j].iter().map(|x| x * x).sum::<f64>();
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let inv = 1.0 / d.sqrt();
        inv_diag[j] = inv;
        for i in j + 1..6 {
            let s = m[(i, j)] - (0..j).map(|k| l[i][k] * lj[k]).sum::<f64>();
            l[i][j] = s * inv;
        }
    }
    let mut y = [0.0f64; 6];
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s * inv_diag[i];
    }
    let mut x = [0.0f64; 6];
    for i in (0..6).rev() {
        let mut s = y[i];
        for k in i + 1..6 {
            s -= l[k][i] * x[k];
        }
        x[i] = s * inv_diag[i];
    }
    Some(Vector6::from(x))
}

/// Spatial inertia of a rigid body about a frame's origin: mass m, first moment h = m c
/// (c = CoM in frame coordinates), rotational inertia about the origin I_o = I_c + m [c×][c×]ᵀ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialInertia {
    /// Mass, kg.
    pub mass: f64,
    /// First moment m·c, kg·m.
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin, kg·m².
    pub i_o: Matrix3<f64>,
}

impl SpatialInertia {
    /// Zero (massless).
    pub fn zero() -> SpatialInertia {
        SpatialInertia {
            mass: 0.0,
            h: Vector3::zeros(),
            i_o: Matrix3::zeros(),
        }
    }

    /// From mass, CoM and inertia about the CoM, all in the frame's coordinates.
    pub fn from_com(mass: f64, com: &Vector3<f64>, i_com: &Matrix3<f64>) -> SpatialInertia {
        let cx = skew(com);
        SpatialInertia {
            mass,
            h: com * mass,
            i_o: i_com + cx * cx.transpose() * mass,
        }
    }

    /// CoM in the frame's coordinates (origin when massless).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }

    /// Inertia about the CoM.
    pub fn i_com(&self) -> Matrix3<f64> {
        let c = self.com();
        let cx = skew(&c);
        self.i_o - cx * cx.transpose() * self.mass
    }

    /// `I v` (momentum of a body moving with twist `v`).
    #[inline]
    pub fn mul(&self, v: &Motion) -> Force {
        let (w, vl) = (ang(v), lin(v));
        join(
            &(self.i_o * w + self.h.cross(&vl)),
            &(vl * self.mass - self.h.cross(&w)),
        )
    }

    /// The 6×6 matrix `[I_o, h×; −h× (= h×ᵀ), m 1]`.
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        self.write_matrix(&mut m);
        m
    }

    /// [`SpatialInertia::to_matrix`] into `m` (no 6×6 temporary).
    #[inline]
    pub fn write_matrix(&self, m: &mut Matrix6<f64>) {
        let hx = skew(&self.h);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.i_o);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        m.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.mass));
    }

    /// The same body's inertia in frame A, for `self` given in B and `x` = `^B X_A`.
    pub fn expressed_in_a(&self, x: &Transform) -> SpatialInertia {
        // rotate to A's axes, then shift the origin from B's to A's (B's origin at r in A)
        let et = x.rot.transpose();
        let h_rot = et * self.h;
        let i_rot = et * self.i_o * x.rot;
        let r = x.trans;
        let rx = skew(&r);
        let hx = skew(&h_rot);
        // I_A = I_B' − r× h'× − (r× h'×)ᵀ... via parallel-axis on the first moment:
        // h_A = h' + m r;  I_oA = I' − rx·hx − hx·rx − m rx·rx  (with h' about B's origin)
        SpatialInertia {
            mass: self.mass,
            h: h_rot + r * self.mass,
            i_o: i_rot - rx * hx - hx * rx - rx * rx * self.mass,
        }
    }

    /// Sum of two inertias in the same frame.
    pub fn add(&self, o: &SpatialInertia) -> SpatialInertia {
        SpatialInertia {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            i_o: self.i_o + o.i_o,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn xf() -> Transform {
        Transform::from_placement(&Isometry3::from_parts(
            Translation3::new(0.3, -1.2, 0.7),
            UnitQuaternion::from_euler_angles(0.4, -0.2, 1.3),
        ))
    }

    #[test]
    fn transforms_agree_with_their_matrices_and_duality() {
        let x = xf();
        let m = Motion::new(0.1, -0.3, 0.2, 1.0, 0.5, -0.7);
        let f = Force::new(-0.4, 0.8, 0.1, 2.0, -1.0, 0.3);
        let xm = x.to_matrix();
        assert_relative_eq!(x.apply_motion(&m), xm * m, epsilon = 1e-14);
        assert_relative_eq!(x.inv_apply_motion(&x.apply_motion(&m)), m, epsilon = 1e-14);
        // force transform is the inverse transpose: X* = X⁻ᵀ
        let xf_ = xm.try_inverse().unwrap().transpose();
        assert_relative_eq!(x.apply_force(&f), xf_ * f, epsilon = 1e-13);
        assert_relative_eq!(x.inv_apply_force(&x.apply_force(&f)), f, epsilon = 1e-13);
        // power is invariant
        assert_relative_eq!(
            x.apply_motion(&m).dot(&x.apply_force(&f)),
            m.dot(&f),
            epsilon = 1e-13
        );
        // composition
        let y = Transform::from_placement(&Isometry3::from_parts(
            Translation3::new(-0.5, 0.1, 0.9),
            UnitQuaternion::from_euler_angles(-1.0, 0.3, 0.2),
        ));
        assert_relative_eq!(
            y.compose(&x).to_matrix(),
            y.to_matrix() * xm,
            epsilon = 1e-13
        );
    }

    #[test]
    fn a_joint_rotation_by_rows_is_the_quaternion_placement() {
        let tree = xf();
        for (k, axis) in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()]
            .iter()
            .enumerate()
        {
            for q in [0.0, 0.7, -2.9, 3.1] {
                let joint = Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(axis, q),
                );
                let want = Transform::from_placement(&joint).compose(&tree);
                let got = tree.rotated_about_axis(k, q.sin(), q.cos());
                assert_relative_eq!(got.rot, want.rot, epsilon = 1e-15);
                assert_relative_eq!(got.trans, want.trans, epsilon = 1e-15);
            }
        }
    }

    #[test]
    fn inertia_transforms_match_the_dense_formulas() {
        let x = xf();
        let i = SpatialInertia::from_com(
            3.0,
            &Vector3::new(0.1, -0.2, 0.3),
            &Matrix3::new(0.5, 0.01, -0.02, 0.01, 0.4, 0.03, -0.02, 0.03, 0.3),
        );
        let dense = x.to_matrix().transpose() * i.to_matrix() * x.to_matrix();
        assert_relative_eq!(
            x.transform_inertia_to_a(&i.to_matrix()),
            dense,
            epsilon = 1e-12
        );
        assert_relative_eq!(i.expressed_in_a(&x).to_matrix(), dense, epsilon = 1e-12);
        // the joint path of the articulated-body algorithm: a plane rotation about a body
        // axis, then a translation-only placement, against the dense Xᵀ M X
        let m = i.to_matrix();
        for (k, axis) in [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()]
            .iter()
            .enumerate()
        {
            let q: f64 = 0.83;
            let joint = Transform::from_placement(&Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(axis, q),
            ));
            let jm = joint.to_matrix();
            let mut rotated = m;
            rotate_inertia_about_axis(&mut rotated, k, q.sin(), q.cos());
            assert_relative_eq!(rotated, jm.transpose() * m * jm, epsilon = 1e-12);
            let r = Vector3::new(0.2, -0.6, 1.1);
            let shift = Transform {
                rot: Matrix3::identity(),
                trans: r,
            }
            .to_matrix();
            assert_relative_eq!(
                shift_inertia(&rotated, &r),
                shift.transpose() * rotated * shift,
                epsilon = 1e-12
            );
        }
        let v = Motion::new(0.3, 0.1, -0.2, 0.5, -0.4, 0.9);
        assert_relative_eq!(i.mul(&v), i.to_matrix() * v, epsilon = 1e-14);
        assert_relative_eq!(
            i.i_com(),
            Matrix3::new(0.5, 0.01, -0.02, 0.01, 0.4, 0.03, -0.02, 0.03, 0.3),
            epsilon = 1e-14
        );
        // the 6×6 SPD solve against nalgebra's Cholesky, and a refusal of an indefinite matrix
        let b = Vector6::new(0.3, -1.0, 2.0, 0.1, 0.5, -0.7);
        let want = i.to_matrix().cholesky().unwrap().solve(&b);
        assert_relative_eq!(
            solve_spd6(&i.to_matrix(), &b).unwrap(),
            want,
            epsilon = 1e-12
        );
        assert!(solve_spd6(&(-i.to_matrix()), &b).is_none());
        // cross products: v×* = −(v×)ᵀ
        let m = Motion::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        let mut vx = Matrix6::zeros();
        for k in 0..6 {
            let e = Motion::from_fn(|r, _| if r == k { 1.0 } else { 0.0 });
            vx.set_column(k, &cross_motion(&v, &e));
        }
        assert_relative_eq!(cross_motion(&v, &m), vx * m, epsilon = 1e-14);
        assert_relative_eq!(cross_force(&v, &m), -vx.transpose() * m, epsilon = 1e-14);
    }
}
