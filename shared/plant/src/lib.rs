//! The high-fidelity truth model of smsnav: the flexible-joint, fully relative plant under the
//! commands of the flight software (`smsnav-gnc`, whose guidance it starts on). Deliberately
//! richer than the filter's model (flexible geared joints, calibration errors, per-link
//! differential gravity with J2 and gravity gradient), so the filter is judged against a plant
//! it does not know exactly.

pub mod plant;

pub use plant::{DriveCommand, Options, Plant, PlantError, PlantSnapshot, TruthOut};
pub use smsnav_gnc::{Guidance, Reference, guidance, minjerk};

#[cfg(test)]
mod tests;
