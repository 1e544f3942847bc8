//! The high-fidelity truth model of smsnav: control and the flexible-joint, fully relative
//! plant, flying the guidance of `smsnav-gnc` (re-exported here). Deliberately richer than the filter's model (flexible geared joints,
//! calibration errors, per-link differential gravity with J2 and gravity gradient), so the filter
//! is judged against a plant it does not know exactly.

pub mod plant;

pub use plant::{Options, Plant, PlantError, TruthOut};
pub use smsnav_gnc::{Guidance, Reference, guidance, minjerk};

#[cfg(test)]
mod tests;
