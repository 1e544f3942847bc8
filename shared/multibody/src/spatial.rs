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

    /// `Xᵀ M X` for a symmetric 6×6 `M` given in B coordinates: the same inertia in A.
    #[inline]
    pub fn transform_inertia_to_a(&self, m: &Matrix6<f64>) -> Matrix6<f64> {
        // Blocked form of Xᵀ M X with X = [E 0; −E r× E]: avoids the dense 6×6 products.
        let e = &self.rot;
        let et = e.transpose();
        let rx = skew(&self.trans);
        let a = m.fixed_view::<3, 3>(0, 0);
        let b = m.fixed_view::<3, 3>(0, 3);
        let d = m.fixed_view::<3, 3>(3, 3);
        // in rotated coordinates
        let a1 = et * a * e;
        let b1 = et * b * e;
        let d1 = et * d * e;
        // translate: X' = [I 0; −r× I]: Xᵀ M X = [A + r×B' ᵀ... ] expanded
        let b1t = b1.transpose();
        let new_b = b1 + rx * d1;
        let new_a = a1 + rx * b1t - b1 * rx - rx * d1 * rx;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&new_a);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&new_b);
        out.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&new_b.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&d1);
        out
    }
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
        let hx = skew(&self.h);
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.i_o);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        m.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.mass));
        m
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
        let v = Motion::new(0.3, 0.1, -0.2, 0.5, -0.4, 0.9);
        assert_relative_eq!(i.mul(&v), i.to_matrix() * v, epsilon = 1e-14);
        assert_relative_eq!(
            i.i_com(),
            Matrix3::new(0.5, 0.01, -0.02, 0.01, 0.4, 0.03, -0.02, 0.03, 0.3),
            epsilon = 1e-14
        );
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
