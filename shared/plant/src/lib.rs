//! The high-fidelity truth model of smsnav: guidance, control and the flexible-joint,
//! fully relative plant. Deliberately richer than the filter's model (flexible geared joints,
//! calibration errors, per-link differential gravity with J2 and gravity gradient), so the filter
//! is judged against a plant it does not know exactly.

pub mod guidance;
pub mod minjerk;
pub mod plant;

pub use guidance::{Guidance, Reference};
pub use plant::{Options, Plant, PlantError, TruthOut};

#[cfg(test)]
mod tests;
