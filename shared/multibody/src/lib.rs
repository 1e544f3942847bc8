//! Multibody dynamics of a free-floating (or fixed-base) space manipulator: the SPART-equivalent
//! core of both the truth simulation and the filter's process model.
//!
//! * [`Model`]: immutable, from URDF ([`model`] documents how links, joints, fixed joints and
//!   inertial frames map to bodies).
//! * [`Workspace`]: preallocated scratch space; every algorithm is a method on it and writes into
//!   caller-provided outputs, so none allocates.
//!
//! # Conventions
//!
//! * Spatial vectors angular first (`[ω; v]`, `[n; f]`), in body coordinates about the body frame
//!   origin (Featherstone).
//! * **Base velocity** (floating base): `u0 = [ω_b; v_b]`, the angular velocity of the base and the
//!   velocity of the base *frame origin*, both in **base axes**. This is Pinocchio's FreeFlyer
//!   "local" velocity with the halves swapped ([`dynamics::conventions::to_pinocchio`]); SPART's
//!   `[ω_b (base axes); ṙ_com (inertial axes)]` is [`dynamics::conventions::to_spart_velocity`].
//!   `u̇0` is the derivative of these body-axis components (the spatial acceleration in base
//!   coordinates), so `ṗ0 = R0 v_b`, `Ṙ0 = R0 [ω_b×]` integrate the base pose.
//! * Generalized velocity `u = [u0; q̇]`, generalized force `τ = [n_b; f_b; τ_joints]` (base
//!   wrench in base axes about the base origin); for a fixed base just the joint parts.
//! * External wrenches: per body, body coordinates, about the body origin
//!   ([`dynamics::conventions::world_wrench_on_body`] converts a world force at a point).
//! * Equations of motion: `H(q) u̇ + C(q, u) u + g(q) = τ + Σ J_kᵀ w_k`.

pub mod dynamics;
pub mod model;
pub mod spatial;

pub use dynamics::{DynamicsError, State, Workspace};
pub use model::{BaseKind, Body, Frame, Joint, JointKind, Model, ModelError};
pub use spatial::{Force, Motion, SpatialInertia, Transform};

#[cfg(test)]
mod tests;
