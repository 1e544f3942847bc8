//! The shared-memory contract of smsnav: every payload that crosses a process boundary, every
//! service name and QoS ([`Topic`]) and their validation. The only crate that names services
//! (DESIGN invariant 1); the transport that opens them is `smsnav-runtime`'s.
//!
//! Rules kept by every payload (CONVENTIONS, "Shared-memory payloads"):
//! * `#[repr(C)]`, [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend), an explicit versioned type
//!   name (`smsnav::<Name>/v<N>`), a compile-time size/alignment assertion;
//! * no `bool`, enum, `String` or `Vec`: codes are `u32` read through `TryFrom`, so a corrupt byte
//!   is an error and never undefined behaviour;
//! * every payload implements [`Validate`]; a consumer validates before it trusts a sample.
//!
//! Quaternions are stored scalar-last `[x, y, z, w]` (Hamilton, `q_<to>_from_<from>`);
//! `smsnav-geometry` converts them. Times are integer nanoseconds since scenario start.

pub mod payloads;
pub mod topics;
pub mod validate;

pub use payloads::*;
pub use topics::{ServiceSpec, Topic};
pub use validate::{FeatureDefect, Validate, ValidationError};
