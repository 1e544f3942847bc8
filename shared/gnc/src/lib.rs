//! Flight software: guidance (the nominal plan of the base and the end-effector: minimum-jerk
//! profiles, camera pointing, the redundancy-resolving inverse kinematics), control (the
//! commands of every control period, open loop from the plan or closed on the published
//! estimates, with hold) and the grasp (the handle on the target, the capture condition). Pure
//! library, no truth: the truth plant applies its commands, the estimator starts from its
//! planned state (`nav::initial`), and neither needs the other.

pub mod body;
pub mod capture;
pub mod control;
pub mod gravity;
pub mod guidance;
pub mod minjerk;

pub use capture::{BodyMotion, CaptureErrors, CaptureMonitor, Grasp};
pub use control::{ControlError, ControlEvent, Controller, DriveCommand, Ephemeris, NavSample};
pub use guidance::{Guidance, GuidanceError, Posture, Reference};
