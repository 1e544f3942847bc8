//! The immutable robot model: a kinematic tree of rigid bodies, each (but the root) attached to
//! its parent by a one-degree-of-freedom joint.
//!
//! # From URDF
//!
//! * Revolute, continuous (unbounded revolute) and prismatic joints become bodies; fixed joints
//!   are merged: the child's inertia is added to its parent and the child link becomes a named
//!   [`Frame`] on the parent, so massless or massive fixed links change nothing about the dynamics.
//! * A body's frame is its URDF link frame (the joint frame). Its inertia is the URDF `<inertial>`
//!   (origin xyz/rpy, mass, inertia about the CoM in the inertial frame) re-expressed about the
//!   link frame origin in link axes.
//! * Trees may branch anywhere, including at the root. Bodies are stored depth-first from the root
//!   (children in URDF joint order), so every parent precedes its children; algorithms index by
//!   the stored parent, never by `i − 1` (the SPART issue #5 bug).
//! * Joint `k` (0-based, the generalized coordinate index after the base) belongs to body `k + 1`.

use crate::spatial::{SpatialInertia, Transform};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// How the root body is attached to the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaseKind {
    /// Free-floating (6 DOF): generalized velocity `u = [ω_b; v_b; q̇]`, see the crate docs.
    Floating,
    /// Fixed to the world at the base pose: `u = q̇`.
    Fixed,
}

/// One-DOF joint types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis`, rad.
    Revolute,
    /// Translation along `axis`, m.
    Prismatic,
}

/// A joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Type.
    pub kind: JointKind,
    /// Unit axis in the joint (child link) frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower and upper limits (rad or m); infinite for continuous joints.
    pub limits: (f64, f64),
    /// Zero offset (rad or m): the joint moves the child by `q + offset` from its placement, so
    /// a calibration turns the joint's zero without touching the tree (zero from the URDF).
    pub offset: f64,
}

/// A rigid body of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// URDF link name.
    pub name: String,
    /// Parent body index (`None` for the root).
    pub parent: Option<usize>,
    /// The joint to the parent (`None` for the root).
    pub joint: Option<Joint>,
    /// Pose of the joint frame in the parent body frame at zero joint position.
    pub parent_from_joint: Isometry3<f64>,
    /// `^joint X_parent` of that placement (precomputed).
    pub x_tree: Transform,
    /// Inertia about the body frame origin, body axes (merged fixed children included).
    pub inertia: SpatialInertia,
}

/// A named frame rigidly attached to a body (every URDF link, including merged ones).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Name (URDF link name).
    pub name: String,
    /// Body it is attached to.
    pub body: usize,
    /// Pose of the frame in the body frame.
    pub body_from_frame: Isometry3<f64>,
}

/// Errors building a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The URDF could not be read or parsed.
    #[error("URDF: {0}")]
    Urdf(String),
    /// Something the model does not support.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// An inconsistent tree.
    #[error("invalid tree: {0}")]
    InvalidTree(String),
    /// A physically impossible inertia.
    #[error("link {link}: {reason}")]
    InvalidInertia {
        /// Link.
        link: String,
        /// Why.
        reason: String,
    },
}

/// The immutable model.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Bodies, depth-first from the root (index 0).
    pub bodies: Vec<Body>,
    /// Named frames.
    pub frames: Vec<Frame>,
    /// Base kind.
    pub base: BaseKind,
    /// Uniform gravity in world axes, m/s² (zero for free-floating spacecraft: orbital gravity
    /// enters as external wrenches).
    pub gravity_world: Vector3<f64>,
    /// Armature per joint (joint order), kg·m² or kg: an inertia acting on the joint coordinate
    /// alone, `J_m N²` for a geared motor's rotor (Featherstone §9.3; Pinocchio's
    /// `model.armature`). Zero from the URDF.
    pub armature: Vec<f64>,
    children: Vec<Vec<usize>>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz.0[0], p.xyz.0[1], p.xyz.0[2]),
        UnitQuaternion::from_euler_angles(p.rpy.0[0], p.rpy.0[1], p.rpy.0[2]),
    )
}

fn link_inertia(link: &urdf_rs::Link) -> Result<SpatialInertia, ModelError> {
    let inr = &link.inertial;
    let m = inr.mass.value;
    let i = &inr.inertia;
    let i_c = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let bad = |reason: String| ModelError::InvalidInertia {
        link: link.name.clone(),
        reason,
    };
    if !(m.is_finite() && m >= 0.0) {
        return Err(bad(format!("mass {m} kg is not finite and non-negative")));
    }
    if m > 0.0 {
        let eig = i_c.symmetric_eigenvalues();
        if eig.iter().any(|e| *e < -1e-12 * eig.amax().max(1e-300)) {
            return Err(bad(format!(
                "inertia is not positive semi-definite (eigenvalues {eig:?})"
            )));
        }
    }
    let p = pose(&inr.origin);
    let r = p.rotation.to_rotation_matrix().into_inner();
    Ok(SpatialInertia::from_com(
        m,
        &p.translation.vector,
        &(r * i_c * r.transpose()),
    ))
}

impl Model {
    /// Per joint (joint order), its parent body and its axis in the parent's axes: where a
    /// drive's stator sits and the axis its rotor spins about (unchanged by
    /// [`Model::with_joint_offsets`], which turns and moves the joint only along and beside it).
    pub fn joint_axes_in_parents(&self) -> Vec<(usize, Vector3<f64>)> {
        self.bodies[1..]
            .iter()
            .map(|body| {
                let p = body.parent.expect("non-root bodies have a parent");
                let axis = body
                    .joint
                    .as_ref()
                    .expect("non-root bodies have a joint")
                    .axis;
                (p, body.parent_from_joint.rotation * axis.into_inner())
            })
            .collect()
    }

    /// This model with joint calibration offsets: joint `i` (joint order) has its zero turned
    /// by `zero_offsets_rad[i]` about its own axis ([`Joint::offset`]) and its origin moved by
    /// `origin_offsets_m[i]` (parent body axes): the child at `(t + δp, R) · Rot(axis, δ + q)`,
    /// the rotation staying a rotation about the joint axis in the tree. Reading the same
    /// joint coordinates, the offset model is the calibrated robot (the truth's robot, or a
    /// filter's estimate of it). Missing entries count as zero.
    pub fn with_joint_offsets(
        &self,
        zero_offsets_rad: &[f64],
        origin_offsets_m: &[Vector3<f64>],
    ) -> Model {
        let mut m = self.clone();
        for (i, b) in m.bodies.iter_mut().skip(1).enumerate() {
            let (dz, dp) = (
                zero_offsets_rad.get(i).copied().unwrap_or(0.0),
                origin_offsets_m
                    .get(i)
                    .copied()
                    .unwrap_or_else(Vector3::zeros),
            );
            let Some(joint) = b.joint.as_mut() else {
                continue;
            };
            joint.offset += dz;
            b.parent_from_joint.translation.vector += dp;
            b.x_tree = Transform::from_placement(&b.parent_from_joint);
        }
        m
    }

    /// Loads a URDF file.
    pub fn from_urdf_file(path: &std::path::Path, base: BaseKind) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_file(path)
            .map_err(|e| ModelError::Urdf(format!("{}: {e}", path.display())))?;
        Model::from_urdf(&robot, base)
    }

    /// Parses URDF text.
    pub fn from_urdf_str(text: &str, base: BaseKind) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Urdf(e.to_string()))?;
        Model::from_urdf(&robot, base)
    }

    /// Builds the model of a parsed URDF.
    pub fn from_urdf(robot: &urdf_rs::Robot, base: BaseKind) -> Result<Model, ModelError> {
        let links: BTreeMap<&str, &urdf_rs::Link> =
            robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let mut child_joints: BTreeMap<&str, Vec<&urdf_rs::Joint>> = BTreeMap::new();
        let mut is_child = BTreeMap::new();
        for j in &robot.joints {
            for name in [&j.parent.link, &j.child.link] {
                if !links.contains_key(name.as_str()) {
                    return Err(ModelError::InvalidTree(format!(
                        "joint {} names unknown link {name}",
                        j.name
                    )));
                }
            }
            if is_child.insert(j.child.link.as_str(), &j.name).is_some() {
                return Err(ModelError::InvalidTree(format!(
                    "link {} has two parent joints",
                    j.child.link
                )));
            }
            child_joints
                .entry(j.parent.link.as_str())
                .or_default()
                .push(j);
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !is_child.contains_key(n))
            .collect();
        let [root] = roots.as_slice() else {
            return Err(ModelError::InvalidTree(format!(
                "expected one root link, found {roots:?}"
            )));
        };
        let mut model = Model {
            bodies: vec![Body {
                name: root.to_string(),
                parent: None,
                joint: None,
                parent_from_joint: Isometry3::identity(),
                x_tree: Transform::identity(),
                inertia: link_inertia(links[root])?,
            }],
            frames: vec![Frame {
                name: root.to_string(),
                body: 0,
                body_from_frame: Isometry3::identity(),
            }],
            base,
            gravity_world: Vector3::zeros(),
            armature: Vec::new(),
            children: vec![Vec::new()],
        };
        // depth-first: (link name, body it belongs to, pose of the link frame in that body)
        let mut stack: Vec<(&str, usize, Isometry3<f64>)> = vec![(root, 0, Isometry3::identity())];
        let mut visited = 1usize;
        while let Some((link, body, body_from_link)) = stack.pop() {
            let joints = child_joints.get(link).cloned().unwrap_or_default();
            // push in reverse so children are visited in URDF order
            for j in joints.iter().rev() {
                let child = links[j.child.link.as_str()];
                visited += 1;
                let placement = body_from_link * pose(&j.origin);
                let kind = match j.joint_type {
                    urdf_rs::JointType::Fixed => None,
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                        Some(JointKind::Revolute)
                    }
                    urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
                    ref other => {
                        return Err(ModelError::Unsupported(format!(
                            "joint {} of type {other:?}",
                            j.name
                        )));
                    }
                };
                let inertia = link_inertia(child)?;
                match kind {
                    None => {
                        // merge into `body`: inertia expressed in the body frame, link becomes a frame
                        let x = Transform::from_placement(&placement);
                        model.bodies[body].inertia =
                            model.bodies[body].inertia.add(&inertia.expressed_in_a(&x));
                        model.frames.push(Frame {
                            name: child.name.clone(),
                            body,
                            body_from_frame: placement,
                        });
                        stack.push((child.name.as_str(), body, placement));
                    }
                    Some(kind) => {
                        let axis = Vector3::from(j.axis.xyz.0);
                        let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| {
                            ModelError::InvalidTree(format!("joint {} has a zero axis", j.name))
                        })?;
                        let limits = match j.joint_type {
                            urdf_rs::JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                            _ => (j.limit.lower, j.limit.upper),
                        };
                        let index = model.bodies.len();
                        model.bodies.push(Body {
                            name: child.name.clone(),
                            parent: Some(body),
                            joint: Some(Joint {
                                name: j.name.clone(),
                                kind,
                                axis,
                                limits,
                                offset: 0.0,
                            }),
                            parent_from_joint: placement,
                            x_tree: Transform::from_placement(&placement),
                            inertia,
                        });
                        model.children.push(Vec::new());
                        model.children[body].push(index);
                        model.frames.push(Frame {
                            name: child.name.clone(),
                            body: index,
                            body_from_frame: Isometry3::identity(),
                        });
                        stack.push((child.name.as_str(), index, Isometry3::identity()));
                    }
                }
            }
        }
        if visited != robot.links.len() {
            return Err(ModelError::InvalidTree(format!(
                "{} of {} links are reachable from the root {root} (a cycle or a disconnected link)",
                visited,
                robot.links.len()
            )));
        }
        model.reorder_depth_first();
        Ok(model)
    }

    /// The pop order above is depth-first already for chains; for trees it visits the last pushed
    /// branch first. Renumber bodies so that a parent always precedes its children and each
    /// subtree is contiguous (children in URDF order).
    fn reorder_depth_first(&mut self) {
        let mut order = Vec::with_capacity(self.bodies.len());
        let mut stack = vec![0usize];
        while let Some(b) = stack.pop() {
            order.push(b);
            for c in self.children[b].iter().rev() {
                stack.push(*c);
            }
        }
        let mut new_index = vec![0usize; order.len()];
        for (new, old) in order.iter().enumerate() {
            new_index[*old] = new;
        }
        let mut bodies: Vec<Body> = order.iter().map(|o| self.bodies[*o].clone()).collect();
        for b in &mut bodies {
            b.parent = b.parent.map(|p| new_index[p]);
        }
        let mut children = vec![Vec::new(); bodies.len()];
        for (i, b) in bodies.iter().enumerate() {
            if let Some(p) = b.parent {
                children[p].push(i);
            }
        }
        for f in &mut self.frames {
            f.body = new_index[f.body];
        }
        self.bodies = bodies;
        self.children = children;
    }

    /// Armature of joint `j` (0 when none is set).
    pub fn armature_of(&self, j: usize) -> f64 {
        self.armature.get(j).copied().unwrap_or(0.0)
    }

    /// Number of joints (actuated DOF).
    pub fn n_joints(&self) -> usize {
        self.bodies.len() - 1
    }

    /// Dimension of the generalized velocity: `6 + n_joints` floating, `n_joints` fixed.
    pub fn nv(&self) -> usize {
        self.n_joints() + self.base_dof()
    }

    /// 6 for a floating base, 0 for a fixed one.
    pub fn base_dof(&self) -> usize {
        match self.base {
            BaseKind::Floating => 6,
            BaseKind::Fixed => 0,
        }
    }

    /// Children of body `i`.
    pub fn children(&self, i: usize) -> &[usize] {
        &self.children[i]
    }

    /// Index of the frame named `name`.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }

    /// Joint names in generalized-coordinate order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.bodies
            .iter()
            .skip(1)
            .filter_map(|b| b.joint.as_ref().map(|j| j.name.as_str()))
            .collect()
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.mass).sum()
    }

    /// Builds a model directly (for generated robots in tests and tools). `bodies[0]` is the root;
    /// every other body's parent must precede it.
    pub fn from_bodies(bodies: Vec<Body>, base: BaseKind) -> Result<Model, ModelError> {
        let mut children = vec![Vec::new(); bodies.len()];
        for (i, b) in bodies.iter().enumerate().skip(1) {
            match b.parent {
                Some(p) if p < i => children[p].push(i),
                _ => {
                    return Err(ModelError::InvalidTree(format!(
                        "body {i}: parent must precede it"
                    )));
                }
            }
            if b.joint.is_none() {
                return Err(ModelError::InvalidTree(format!("body {i} has no joint")));
            }
        }
        let frames = bodies
            .iter()
            .enumerate()
            .map(|(i, b)| Frame {
                name: b.name.clone(),
                body: i,
                body_from_frame: Isometry3::identity(),
            })
            .collect();
        let mut m = Model {
            bodies,
            frames,
            base,
            gravity_world: Vector3::zeros(),
            armature: Vec::new(),
            children,
        };
        m.reorder_depth_first();
        Ok(m)
    }
}
