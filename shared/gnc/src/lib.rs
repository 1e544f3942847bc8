//! Flight software's guidance: the nominal plan of the base and the end-effector (minimum-jerk
//! profiles, camera pointing, the redundancy-resolving inverse kinematics). Pure library, no
//! truth: the truth plant flies it (`plant`), and the estimator starts from its planned state
//! (`nav::initial`), so neither needs the other.

pub mod guidance;
pub mod minjerk;

pub use guidance::{Guidance, GuidanceError, Reference};
