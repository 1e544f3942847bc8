//! The pure per-sample steps of the pipeline processes, on the shared-memory payload types:
//! truth output → `TruthState` / `Commands`, `TruthState` → `JointReadings` (encoders),
//! `TruthState` → feature frame (cameras). The processes wrap these in IPC; the in-process
//! runners call the very same functions, so both see the same inputs, bit for bit (DESIGN
//! "Time, determinism and flow control"). No IPC here: payloads are plain `repr(C)` values.

pub mod digest;
pub mod images;
pub mod sensors;
pub mod truth;

pub use digest::{EstimateDigest, SensorDigest};
pub use sensors::{CameraStep, EncoderStep, StepError};

#[cfg(test)]
mod tests;
