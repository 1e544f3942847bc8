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

/// A scenario of `configs/` and its robot (floating base), for the tests.
#[cfg(test)]
pub(crate) fn test_scenario(name: &str) -> (smsnav_config::Scenario, smsnav_multibody::Model) {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs")
        .join(name);
    let s = smsnav_config::Scenario::load(&p).unwrap();
    let robot =
        smsnav_multibody::Model::from_urdf_file(&s.urdf_path, smsnav_multibody::BaseKind::Floating)
            .unwrap();
    (s, robot)
}
