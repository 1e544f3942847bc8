//! Navigation: the UnScented QUaternion Estimator of the base and the end-effector (Crassidis &
//! Markley 2003; the paper's "Filtering technique"), its process model (the paper's eq. (3): the
//! nominal rigid manipulator dynamics with the commands as inputs) and its measurement model
//! (pinhole projection of the target's markers into both cameras). Pure library: no IPC, no
//! truth. The estimator process and the in-process runner feed it the same payloads.
//!
//! Frames and conventions: everything relative to the target's LVLH frame (`orbit::lvlh`);
//! quaternions `q_lvlh_from_body` (Hamilton, `geometry`); angular rates relative to LVLH in body
//! axes; error states in `msgs::error_state` order, attitude errors as GRPs of the body-frame
//! error `δq = q̂⁻¹ q` (right multiplication, see `geometry`).

pub mod arm;
pub mod bound;
pub mod dynamics;
pub mod estimator;
pub mod frames;
pub mod initial;
pub mod inputs;
pub mod measurement;
pub mod state;
pub mod usque;

pub use estimator::{Estimator, Output};
pub use state::{BodyMotion, NavState, body_from_msg, body_to_msg};
pub use usque::{Filter, FilterError, Published, StepReport};

/// Errors of the navigation library.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NavError {
    /// The scenario's robot or frames cannot be used.
    #[error("navigation model: {0}")]
    Model(String),
    /// Inputs needed for a propagation are missing.
    #[error("missing input: {0}")]
    MissingInput(String),
    /// The dynamics failed (singular articulated inertia).
    #[error("dynamics: {0}")]
    Dynamics(String),
}
