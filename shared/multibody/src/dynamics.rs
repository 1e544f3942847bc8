//! The algorithms, on a preallocated [`Workspace`]: forward kinematics and twists, point
//! Jacobians and their bias acceleration, recursive Newton–Euler inverse dynamics (base
//! acceleration given, or base left free), the composite-rigid-body inertia matrix, the
//! convective term and the articulated-body forward dynamics. Featherstone, *Rigid Body Dynamics
//! Algorithms* (2008): tables 5.1 (RNEA), 6.2 (CRBA), 7.1 and 9.6 (ABA, fixed and floating).
//!
//! All spatial quantities are in body coordinates about body origins; generalized forces are
//! `[n_b; f_b; τ]` (base wrench in base axes about the base origin, then joint torques/forces).
//! None of these calls allocates.

use crate::model::{BaseKind, JointKind, Model};
use crate::spatial::{
    Force, Motion, SpatialInertia, Transform, add_shifted_inertia, ang, cross_force, cross_motion,
    join, lin, rotate_inertia_about_axis, skew, solve_spd6,
};
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6,
};

/// Configuration and velocity of the whole system.
#[derive(Debug, Clone, Copy)]
pub struct State<'a> {
    /// Pose of the base (root body) frame in the world, `world_from_base`.
    pub base_pose: &'a Isometry3<f64>,
    /// Base twist `[ω_b; v_b]`: angular velocity and velocity of the base frame origin, both in
    /// base axes (rad/s, m/s). Ignored for a fixed base.
    pub base_twist: &'a Motion,
    /// Joint positions (rad or m), generalized-coordinate order.
    pub q: &'a [f64],
    /// Joint rates.
    pub qd: &'a [f64],
}

/// What a kinematics pass computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    /// World poses, `^iX_parent`, twists and velocity-product accelerations.
    Full,
    /// All but the world poses.
    Local,
    /// The world poses alone.
    Poses,
}

/// Scratch space for one model: every per-body array the algorithms need, allocated once.
/// Calls may pass that model or one of the same structure (the same tree, joint axes and
/// placement rotations: a calibration's `Model::with_joint_offsets`), which is what the
/// joint-axis fast paths read from the workspace.
#[derive(Debug, Clone)]
pub struct Workspace {
    x_up: Vec<Transform>,
    world_from_body: Vec<Isometry3<f64>>,
    s: Vec<Motion>,
    /// `Some(k)` where the motion subspace `S` is exactly the unit vector `e_k` (every URDF joint
    /// about or along a body axis): `S·x` and `Sᵀf` are then reads, not products.
    s_axis: Vec<Option<usize>>,
    /// Whether body `i`'s tree placement is a translation alone (its articulated inertia then
    /// moves to the parent by a plane rotation and a shift).
    shift_only: Vec<bool>,
    /// `(sin q, cos q)` of the revolute joints about a body axis, from the last kinematics.
    joint_sc: Vec<(f64, f64)>,
    v: Vec<Motion>,
    c: Vec<Motion>,
    a: Vec<Motion>,
    f: Vec<Force>,
    ia: Vec<Matrix6<f64>>,
    pa: Vec<Force>,
    u_col: Vec<Vector6<f64>>,
    d: Vec<f64>,
    uu: Vec<f64>,
    ic: Vec<SpatialInertia>,
    zero_qdd: Vec<f64>,
    floating: bool,
}

/// Errors of the algorithms.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DynamicsError {
    /// A slice of the wrong length.
    #[error("{what}: length {got}, expected {expected}")]
    Length {
        /// Argument.
        what: &'static str,
        /// Length given.
        got: usize,
        /// Length required.
        expected: usize,
    },
    /// A singular articulated inertia (a massless subtree on a joint).
    #[error("singular articulated inertia at body {0}")]
    Singular(usize),
}

fn check(what: &'static str, got: usize, expected: usize) -> Result<(), DynamicsError> {
    if got == expected {
        Ok(())
    } else {
        Err(DynamicsError::Length {
            what,
            got,
            expected,
        })
    }
}

impl Workspace {
    /// Allocates the workspace of `model`.
    pub fn new(model: &Model) -> Workspace {
        let n = model.bodies.len();
        Workspace {
            x_up: vec![Transform::identity(); n], // [0] unused: the root has no parent
            world_from_body: vec![Isometry3::identity(); n],
            s: (0..n)
                .map(|i| match &model.bodies[i].joint {
                    Some(j) => match j.kind {
                        JointKind::Revolute => join(&j.axis, &Vector3::zeros()),
                        JointKind::Prismatic => join(&Vector3::zeros(), &j.axis),
                    },
                    None => Motion::zeros(),
                })
                .collect(),
            s_axis: (0..n)
                .map(|i| {
                    let j = model.bodies[i].joint.as_ref()?;
                    let a = j.axis.into_inner();
                    let k = (0..3)
                        .find(|&k| a[k] == 1.0 && a[(k + 1) % 3] == 0.0 && a[(k + 2) % 3] == 0.0)?;
                    Some(match j.kind {
                        JointKind::Revolute => k,
                        JointKind::Prismatic => k + 3,
                    })
                })
                .collect(),
            shift_only: model
                .bodies
                .iter()
                .map(|b| b.x_tree.rot == Matrix3::identity())
                .collect(),
            joint_sc: vec![(0.0, 1.0); n],
            v: vec![Motion::zeros(); n],
            c: vec![Motion::zeros(); n],
            a: vec![Motion::zeros(); n],
            f: vec![Force::zeros(); n],
            ia: vec![Matrix6::zeros(); n],
            pa: vec![Force::zeros(); n],
            u_col: vec![Vector6::zeros(); n],
            d: vec![0.0; n],
            uu: vec![0.0; n],
            ic: vec![SpatialInertia::zero(); n],
            zero_qdd: vec![0.0; model.n_joints()],
            floating: model.base == BaseKind::Floating,
        }
    }

    /// Forward kinematics and twists: poses of all bodies, `^iX_parent`, body twists and
    /// velocity-product accelerations. Every other call runs this first.
    pub fn kinematics(&mut self, model: &Model, st: &State) -> Result<(), DynamicsError> {
        self.kinematics_impl(model, st, Pass::Full)
    }

    /// [`Workspace::kinematics`]'s world poses alone (the rates are not used): enough
    /// for poses and [`Workspace::point_jacobian`] (inverse kinematics), not for anything that
    /// reads twists or `^iX_parent`, which then see stale ones. The poses are the same bits.
    pub fn kinematics_poses(&mut self, model: &Model, st: &State) -> Result<(), DynamicsError> {
        self.kinematics_impl(model, st, Pass::Poses)
    }

    /// [`Workspace::kinematics`] without the world poses: enough for
    /// [`Workspace::aba_after_kinematics`] and body twists, not for anything that reads poses
    /// (Jacobians, momentum, gravity wrenches), which then see stale poses.
    pub fn kinematics_local(&mut self, model: &Model, st: &State) -> Result<(), DynamicsError> {
        self.kinematics_impl(model, st, Pass::Local)
    }

    fn kinematics_impl(
        &mut self,
        model: &Model,
        st: &State,
        pass: Pass,
    ) -> Result<(), DynamicsError> {
        let world = pass != Pass::Local;
        let n = model.n_joints();
        check("q", st.q.len(), n)?;
        check("qd", st.qd.len(), n)?;
        self.world_from_body[0] = *st.base_pose;
        self.v[0] = if self.floating {
            *st.base_twist
        } else {
            Motion::zeros()
        };
        self.c[0] = Motion::zeros();
        for i in 1..model.bodies.len() {
            let b = &model.bodies[i];
            let p = b
                .parent
                .expect("non-root bodies have a parent (Model invariant)");
            let j = b
                .joint
                .as_ref()
                .expect("non-root bodies have a joint (Model invariant)");
            let qi = st.q[i - 1] + j.offset;
            // one sine and cosine per joint, of the half angle: the joint's quaternion takes them
            // as they are, its rotation matrix their double-angle forms
            let (sh, ch) = match j.kind {
                JointKind::Revolute => (0.5 * qi).sin_cos(),
                JointKind::Prismatic => (0.0, 1.0),
            };
            let joint_from_body = || match j.kind {
                JointKind::Revolute => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::new_unchecked(nalgebra::Quaternion::from_parts(
                        ch,
                        j.axis.into_inner() * sh,
                    )),
                ),
                JointKind::Prismatic => Isometry3::from_parts(
                    Translation3::from(j.axis.into_inner() * qi),
                    UnitQuaternion::identity(),
                ),
            };
            if pass == Pass::Poses {
                self.world_from_body[i] =
                    self.world_from_body[p] * b.parent_from_joint * joint_from_body();
                continue;
            }
            self.x_up[i] = match self.s_axis[i] {
                Some(k) if k < 3 => {
                    let (sn, cs) = (2.0 * sh * ch, (ch - sh) * (ch + sh));
                    self.joint_sc[i] = (sn, cs);
                    b.x_tree.rotated_about_axis(k, sn, cs)
                }
                _ => Transform::from_placement(&joint_from_body()).compose(&b.x_tree),
            };
            if world {
                self.world_from_body[i] =
                    self.world_from_body[p] * b.parent_from_joint * joint_from_body();
            }
            let vj = self.s[i] * st.qd[i - 1];
            self.v[i] = self.x_up[i].apply_motion(&self.v[p]) + vj;
            self.c[i] = cross_motion(&self.v[i], &vj);
        }
        Ok(())
    }

    /// `Sᵢᵀ f`: the joint-axis component of a force on body `i`.
    #[inline]
    fn s_dot(&self, i: usize, f: &Force) -> f64 {
        match self.s_axis[i] {
            Some(k) => f[k],
            None => self.s[i].dot(f),
        }
    }

    /// Pose of body `i` in the world (after [`Workspace::kinematics`]).
    pub fn world_from_body(&self, i: usize) -> &Isometry3<f64> {
        &self.world_from_body[i]
    }

    /// Pose of a named frame (any URDF link, merged ones included) in the world.
    pub fn frame_pose(&self, model: &Model, frame: usize) -> Isometry3<f64> {
        let f = &model.frames[frame];
        self.world_from_body[f.body] * f.body_from_frame
    }

    /// Centre of mass of body `i` (with any merged fixed links) in world coordinates, m.
    pub fn body_com_world(&self, model: &Model, i: usize) -> Vector3<f64> {
        (self.world_from_body[i] * nalgebra::Point3::from(model.bodies[i].inertia.com())).coords
    }

    /// Twist of body `i`, body coordinates (after [`Workspace::kinematics`]).
    pub fn body_twist(&self, i: usize) -> &Motion {
        &self.v[i]
    }

    /// Uniform gravity as a spatial acceleration in base coordinates, `[0; R0ᵀ g]`.
    fn gravity_base(&self, model: &Model) -> Motion {
        if model.gravity_world == Vector3::zeros() {
            return Motion::zeros(); // free flight: orbital gravity comes as external wrenches
        }
        let g = self.world_from_body[0].rotation.inverse() * model.gravity_world;
        join(&Vector3::zeros(), &g)
    }

    /// Recursive Newton–Euler inverse dynamics with the base acceleration given: the generalized
    /// forces `tau_out = [n_b; f_b; τ]` (base wrench only for a floating base) that produce the
    /// base acceleration `base_acc` (derivative of the base twist, base coordinates; ignored for a
    /// fixed base) and joint accelerations `qdd`, with external wrenches `fext[i]` on body `i`
    /// (body coordinates, about the body origin; `&[]` for none) and uniform gravity.
    pub fn rnea(
        &mut self,
        model: &Model,
        st: &State,
        base_acc: &Motion,
        qdd: &[f64],
        fext: &[Force],
        tau_out: &mut [f64],
    ) -> Result<(), DynamicsError> {
        check("qdd", qdd.len(), model.n_joints())?;
        check("tau_out", tau_out.len(), model.nv())?;
        if !fext.is_empty() {
            check("fext", fext.len(), model.bodies.len())?;
        }
        self.kinematics(model, st)?;
        let a0 = if self.floating {
            *base_acc
        } else {
            Motion::zeros()
        };
        // gravity as a fictitious upward acceleration of the root (Featherstone §5.3)
        self.a[0] = a0 - self.gravity_base(model);
        let i0 = &model.bodies[0].inertia;
        self.f[0] = i0.mul(&self.a[0]) + cross_force(&self.v[0], &i0.mul(&self.v[0]));
        if !fext.is_empty() {
            self.f[0] -= fext[0];
        }
        for i in 1..model.bodies.len() {
            let p = model.bodies[i].parent.expect("Model invariant");
            let inertia = &model.bodies[i].inertia;
            self.a[i] = self.x_up[i].apply_motion(&self.a[p]) + self.s[i] * qdd[i - 1] + self.c[i];
            self.f[i] = inertia.mul(&self.a[i]) + cross_force(&self.v[i], &inertia.mul(&self.v[i]));
            if !fext.is_empty() {
                self.f[i] -= fext[i];
            }
        }
        let off = model.base_dof();
        for i in (1..model.bodies.len()).rev() {
            let p = model.bodies[i].parent.expect("Model invariant");
            tau_out[off + i - 1] =
                self.s_dot(i, &self.f[i]) + model.armature_of(i - 1) * qdd[i - 1];
            let fp = self.x_up[i].inv_apply_force(&self.f[i]);
            self.f[p] += fp;
        }
        if self.floating {
            tau_out[..6].copy_from_slice(self.f[0].as_slice());
        }
        Ok(())
    }

    /// Inverse dynamics of a flying base left free: given the wrench applied to the base
    /// (`base_wrench`, base coordinates about the base origin) and the joint accelerations,
    /// returns the base acceleration that results and writes the joint torques required
    /// (`tau_out = [the applied base wrench; τ]`). Floating base only.
    pub fn rnea_free_base(
        &mut self,
        model: &Model,
        st: &State,
        base_wrench: &Force,
        qdd: &[f64],
        fext: &[Force],
        tau_out: &mut [f64],
    ) -> Result<Motion, DynamicsError> {
        assert!(self.floating, "rnea_free_base needs a floating base");
        // ID is affine in the base acceleration: f0(a0) = f0(0) + Ic0 a0 = base_wrench.
        self.rnea(model, st, &Motion::zeros(), qdd, fext, tau_out)?;
        let f0_zero = Force::from_column_slice(&tau_out[..6]);
        self.composite_inertias(model);
        let ic0 = self.ic[0].to_matrix();
        let a0 = ic0
            .cholesky()
            .ok_or(DynamicsError::Singular(0))?
            .solve(&(base_wrench - f0_zero));
        self.rnea(model, st, &a0, qdd, fext, tau_out)?;
        Ok(a0)
    }

    /// Composite inertias (each body plus its subtree, body coordinates); needs kinematics.
    fn composite_inertias(&mut self, model: &Model) {
        for i in 0..model.bodies.len() {
            self.ic[i] = model.bodies[i].inertia;
        }
        for i in (1..model.bodies.len()).rev() {
            let p = model.bodies[i].parent.expect("Model invariant");
            let moved = self.ic[i].expressed_in_a(&self.x_up[i]);
            self.ic[p] = self.ic[p].add(&moved);
        }
    }

    /// Generalized inertia matrix `H` (nv × nv) by the composite-rigid-body algorithm.
    pub fn crba(
        &mut self,
        model: &Model,
        st: &State,
        h_out: &mut nalgebra::DMatrix<f64>,
    ) -> Result<(), DynamicsError> {
        let nv = model.nv();
        if h_out.shape() != (nv, nv) {
            return Err(DynamicsError::Length {
                what: "h_out rows",
                got: h_out.nrows(),
                expected: nv,
            });
        }
        self.kinematics(model, st)?;
        self.composite_inertias(model);
        h_out.fill(0.0);
        let off = model.base_dof();
        for i in 1..model.bodies.len() {
            let mut force = self.ic[i].mul(&self.s[i]);
            let gi = off + i - 1;
            h_out[(gi, gi)] = self.s_dot(i, &force) + model.armature_of(i - 1);
            let mut j = i;
            while let Some(p) = model.bodies[j].parent {
                force = self.x_up[j].inv_apply_force(&force);
                j = p;
                if j == 0 {
                    if self.floating {
                        for k in 0..6 {
                            h_out[(k, gi)] = force[k];
                            h_out[(gi, k)] = force[k];
                        }
                    }
                } else {
                    let gj = off + j - 1;
                    let hij = self.s_dot(j, &force);
                    h_out[(gi, gj)] = hij;
                    h_out[(gj, gi)] = hij;
                }
            }
        }
        if self.floating {
            h_out
                .fixed_view_mut::<6, 6>(0, 0)
                .copy_from(&self.ic[0].to_matrix());
        }
        Ok(())
    }

    /// Convective (Coriolis and centrifugal) plus gravity term `C·u + g`: the generalized forces
    /// at zero acceleration and no external wrench.
    pub fn bias_forces(
        &mut self,
        model: &Model,
        st: &State,
        out: &mut [f64],
    ) -> Result<(), DynamicsError> {
        let zeros = std::mem::take(&mut self.zero_qdd);
        let r = self.rnea(model, st, &Motion::zeros(), &zeros, &[], out);
        self.zero_qdd = zeros;
        r
    }

    /// Forward dynamics by the articulated-body algorithm: base acceleration (floating) and joint
    /// accelerations from generalized forces `tau = [n_b; f_b; τ]` (only `τ` for a fixed base) and
    /// external wrenches.
    pub fn aba(
        &mut self,
        model: &Model,
        st: &State,
        tau: &[f64],
        fext: &[Force],
        base_acc_out: &mut Motion,
        qdd_out: &mut [f64],
    ) -> Result<(), DynamicsError> {
        self.kinematics(model, st)?;
        self.aba_after_kinematics(model, tau, fext, base_acc_out, qdd_out)
    }

    /// [`Workspace::aba`] for a state whose [`Workspace::kinematics`] was just computed (callers
    /// that need the body poses first, e.g. to build gravity wrenches, avoid a second pass).
    pub fn aba_after_kinematics(
        &mut self,
        model: &Model,
        tau: &[f64],
        fext: &[Force],
        base_acc_out: &mut Motion,
        qdd_out: &mut [f64],
    ) -> Result<(), DynamicsError> {
        check("tau", tau.len(), model.nv())?;
        check("qdd_out", qdd_out.len(), model.n_joints())?;
        if !fext.is_empty() {
            check("fext", fext.len(), model.bodies.len())?;
        }
        let nb = model.bodies.len();
        let gravity_base = self.gravity_base(model);
        // every per-body array as a slice of the tree's length: indices below nb need no check
        let bodies = &model.bodies[..nb];
        let ia = &mut self.ia[..nb];
        let pa = &mut self.pa[..nb];
        let (v, c, a) = (&self.v[..nb], &self.c[..nb], &mut self.a[..nb]);
        let (s, s_axis) = (&self.s[..nb], &self.s_axis[..nb]);
        let (x_up, joint_sc) = (&self.x_up[..nb], &self.joint_sc[..nb]);
        let shift_only = &self.shift_only[..nb];
        let (u_col, dd, uus) = (&mut self.u_col[..nb], &mut self.d[..nb], &mut self.uu[..nb]);
        let off = model.base_dof();
        let tau_j = &tau[off..off + nb - 1];
        let qdd_out = &mut qdd_out[..nb - 1];
        let s_dot = |i: usize, f: &Force| match s_axis[i] {
            Some(k) => f[k],
            None => s[i].dot(f),
        };
        for i in 0..nb {
            let inertia = &bodies[i].inertia;
            inertia.write_matrix(&mut ia[i]);
            pa[i] = cross_force(&v[i], &inertia.mul(&v[i]));
            if !fext.is_empty() {
                pa[i] -= fext[i];
            }
        }
        for i in (1..nb).rev() {
            let p = bodies[i].parent.expect("Model invariant");
            let u = match s_axis[i] {
                Some(k) => ia[i].column(k).into_owned(),
                None => ia[i] * s[i],
            };
            let d = s_dot(i, &u) + model.armature_of(i - 1);
            if d.is_nan() || d.abs() <= 1e-300 {
                return Err(DynamicsError::Singular(i));
            }
            let uu = tau_j[i - 1] - s_dot(i, &pa[i]);
            u_col[i] = u;
            dd[i] = d;
            uus[i] = uu;
            // Iᵃ − U Uᵀ/D in place (Iᵃ of body i is not needed after this), exactly symmetric
            let ud = u / d;
            let ia_i = &mut ia[i];
            for cc in 0..6 {
                for r in 0..=cc {
                    let val = ia_i[(r, cc)] - u[r] * ud[cc];
                    ia_i[(r, cc)] = val;
                    ia_i[(cc, r)] = val;
                }
            }
            let pa_i = pa[i] + *ia_i * c[i] + u * (uu / d);
            // to the parent: Xᵀ Iᵃ X with X = X_J(q) X_tree; for a joint about a body axis on a
            // translation-only placement (most URDF joints), two plane rotations and a shift
            let (before, from_i) = ia.split_at_mut(i);
            let (ia_i, ia_p) = (&mut from_i[0], &mut before[p]);
            match s_axis[i] {
                Some(k) if k < 3 && shift_only[i] => {
                    let (sn, cs) = joint_sc[i];
                    rotate_inertia_about_axis(ia_i, k, sn, cs);
                    add_shifted_inertia(ia_i, &bodies[i].x_tree.trans, ia_p);
                }
                _ => *ia_p += x_up[i].transform_inertia_to_a(ia_i),
            }
            pa[p] += x_up[i].inv_apply_force(&pa_i);
        }
        let a0 = if self.floating {
            let wrench = Force::from_column_slice(&tau[..6]);
            solve_spd6(&ia[0], &(wrench - pa[0])).ok_or(DynamicsError::Singular(0))?
        } else {
            -gravity_base
        };
        a[0] = a0;
        for i in 1..nb {
            let p = bodies[i].parent.expect("Model invariant");
            let ai = x_up[i].apply_motion(&a[p]) + c[i];
            let qdd = (uus[i] - u_col[i].dot(&ai)) / dd[i];
            qdd_out[i - 1] = qdd;
            a[i] = ai + s[i] * qdd;
        }
        // Uniform gravity moves a free system as a whole: add it to the base afterwards.
        *base_acc_out = if self.floating {
            a0 + gravity_base
        } else {
            Motion::zeros()
        };
        Ok(())
    }

    /// Geometric Jacobian of a point fixed on body `body` (at `point_body`, body coordinates):
    /// `[ω_body; ṗ] = J u` in **world** axes (rad/s, m/s), 6 × nv. For a floating base the
    /// first six columns are the paper's `J0` (base part), the rest `Jm`. Needs kinematics.
    pub fn point_jacobian(
        &self,
        model: &Model,
        body: usize,
        point_body: &Vector3<f64>,
        out: &mut Matrix6xX<f64>,
    ) {
        assert_eq!(out.ncols(), model.nv(), "Jacobian columns");
        out.fill(0.0);
        let pw = self.world_from_body[body] * nalgebra::Point3::from(*point_body);
        let off = model.base_dof();
        let mut j = body;
        while j != 0 {
            let iso = &self.world_from_body[j];
            let s = &self.s[j];
            let aw = iso.rotation * ang(s);
            let lw = iso.rotation * lin(s);
            let col = join(&aw, &(lw + aw.cross(&(pw.coords - iso.translation.vector))));
            out.set_column(off + j - 1, &col);
            j = model.bodies[j].parent.expect("Model invariant");
        }
        if self.floating {
            let r0 = self.world_from_body[0]
                .rotation
                .to_rotation_matrix()
                .into_inner();
            let d = pw.coords - self.world_from_body[0].translation.vector;
            out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r0);
            out.fixed_view_mut::<3, 3>(3, 3).copy_from(&r0);
            out.fixed_view_mut::<3, 3>(3, 0)
                .copy_from(&(-skew(&d) * r0));
        }
    }

    /// Bias acceleration `J̇ u` of the same point: `[ω̇; p̈]` in world axes at zero generalized
    /// acceleration (no gravity). Needs kinematics.
    pub fn point_bias_acceleration(
        &mut self,
        model: &Model,
        body: usize,
        point_body: &Vector3<f64>,
    ) -> Motion {
        self.a[0] = Motion::zeros();
        // only the path to `body` matters, but a full pass is O(n) and allocation-free
        for i in 1..model.bodies.len() {
            let p = model.bodies[i].parent.expect("Model invariant");
            self.a[i] = self.x_up[i].apply_motion(&self.a[p]) + self.c[i];
        }
        let (a, v) = (&self.a[body], &self.v[body]);
        let (w, vo) = (ang(v), lin(v));
        let alpha = ang(a);
        let acc_origin = lin(a) + w.cross(&vo);
        let acc_point = acc_origin + alpha.cross(point_body) + w.cross(&w.cross(point_body));
        let rot = self.world_from_body[body].rotation;
        join(&(rot * alpha), &(rot * acc_point))
    }

    /// Body Jacobian of body `k`: its twist in its own coordinates `v_k = J_k u`, 6 × nv.
    /// Needs kinematics.
    pub fn body_jacobian(&self, model: &Model, k: usize, out: &mut Matrix6xX<f64>) {
        assert_eq!(out.ncols(), model.nv(), "Jacobian columns");
        out.fill(0.0);
        let off = model.base_dof();
        let mut x = Transform::identity(); // ^k X_j
        let mut j = k;
        while j != 0 {
            out.set_column(off + j - 1, &x.apply_motion(&self.s[j]));
            x = x.compose(&self.x_up[j]);
            j = model.bodies[j].parent.expect("Model invariant");
        }
        if self.floating {
            out.fixed_view_mut::<6, 6>(0, 0).copy_from(&x.to_matrix());
        }
    }

    /// Linear momentum (kg·m/s) and angular momentum about the world origin (kg·m²/s), world axes.
    /// Needs kinematics.
    pub fn momentum(&self, model: &Model) -> (Vector3<f64>, Vector3<f64>) {
        let mut h = Force::zeros();
        for i in 0..model.bodies.len() {
            let hi = model.bodies[i].inertia.mul(&self.v[i]);
            h += Transform::from_placement(&self.world_from_body[i]).inv_apply_force(&hi);
        }
        (lin(&h), ang(&h))
    }

    /// Kinetic energy, J. Needs kinematics.
    pub fn kinetic_energy(&self, model: &Model) -> f64 {
        (0..model.bodies.len())
            .map(|i| 0.5 * self.v[i].dot(&model.bodies[i].inertia.mul(&self.v[i])))
            .sum()
    }

    /// System centre of mass, world coordinates, m. Needs kinematics.
    pub fn center_of_mass(&self, model: &Model) -> Vector3<f64> {
        let mut s = Vector3::zeros();
        for (i, b) in model.bodies.iter().enumerate() {
            s += (self.world_from_body[i] * nalgebra::Point3::from(b.inertia.com())).coords
                * b.inertia.mass;
        }
        s / model.total_mass()
    }
}

/// Velocity and force conventions of other tools, for cross-checks.
pub mod conventions {
    use super::*;

    /// Ours → Pinocchio FreeFlyer: `[v_b; ω_b]` (linear first, same local frame). The same swap
    /// maps accelerations and base wrenches `[f; n]`.
    pub fn to_pinocchio(m: &Vector6<f64>) -> Vector6<f64> {
        Vector6::new(m[3], m[4], m[5], m[0], m[1], m[2])
    }

    /// Pinocchio FreeFlyer → ours.
    pub fn from_pinocchio(m: &Vector6<f64>) -> Vector6<f64> {
        to_pinocchio(m)
    }

    /// Ours → SPART: `u0 = [ω_b (base axes); ṙ_com (world axes)]`, `ṙ_com = R0 (v_b + ω_b × c)`
    /// with `c` the base link's CoM in base coordinates.
    pub fn to_spart_velocity(
        base_pose: &Isometry3<f64>,
        base_com: &Vector3<f64>,
        u0: &Motion,
    ) -> Vector6<f64> {
        let (w, v) = (ang(u0), lin(u0));
        join(&w, &(base_pose.rotation * (v + w.cross(base_com))))
    }

    /// SPART → ours.
    pub fn from_spart_velocity(
        base_pose: &Isometry3<f64>,
        base_com: &Vector3<f64>,
        u0: &Vector6<f64>,
    ) -> Motion {
        let w = ang(u0);
        let v_com_body = base_pose.rotation.inverse() * lin(u0);
        join(&w, &(v_com_body - w.cross(base_com)))
    }

    /// Ours → SPART base wrench: `τ0 = [n about the CoM, base axes; f, world axes]`.
    pub fn to_spart_wrench(
        base_pose: &Isometry3<f64>,
        base_com: &Vector3<f64>,
        w: &Force,
    ) -> Vector6<f64> {
        let (n, f) = (ang(w), lin(w));
        join(&(n - base_com.cross(&f)), &(base_pose.rotation * f))
    }

    /// A force `force_world` acting at world point `point_world` plus a pure torque
    /// `torque_world`, as a wrench on body `i` in body coordinates about its origin.
    pub fn world_wrench_on_body(
        body_pose: &Isometry3<f64>,
        torque_world: &Vector3<f64>,
        force_world: &Vector3<f64>,
        point_world: &Vector3<f64>,
    ) -> Force {
        let rinv = body_pose.rotation.inverse();
        let f = rinv * force_world;
        let arm = rinv * (point_world - body_pose.translation.vector);
        join(&(rinv * torque_world + arm.cross(&f)), &f)
    }
}
