//! Every service of the pipeline: name, payload type and QoS, defined once.
//!
//! Each publish–subscribe service `X` is paired with an event service `X/wake` that its
//! producers notify after each send, so consumers wait in a `WaitSet` instead of polling.
//!
//! Buffer sizes follow the flow-control rule of DESIGN.md: in as-fast-as-possible mode `truth`
//! runs at most [`FLOW_WINDOW_SAMPLES`] 100 Hz samples ahead of its slowest live consumer, so every
//! 100 Hz subscriber buffer holds the whole window with margin, and the history lets a restarted
//! consumer catch up on what it missed while it was down.

use crate::payloads::*;
use crate::validate::{self, Validate, ValidationError};
use core::fmt::Debug;
use iceoryx2::prelude::ZeroCopySend;

/// QoS of one publish–subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSpec {
    /// Service name (the run's isolation comes from the domain's prefix and root path).
    pub name: &'static str,
    /// Samples kept for late-joining and restarted subscribers, per publisher.
    pub history: usize,
    /// Capacity of each subscriber's receive buffer, samples.
    pub subscriber_buffer: usize,
    /// Publishers allowed at once (>1 lets a restarted producer overlap its dead predecessor).
    pub max_publishers: usize,
    /// Subscribers allowed at once.
    pub max_subscribers: usize,
    /// Nodes allowed to hold the service open at once.
    pub max_nodes: usize,
}

impl ServiceSpec {
    /// Name of the paired wake-up event service.
    pub fn event_name(&self) -> String {
        format!("{}/wake", self.name)
    }
}

/// Most 100 Hz samples a producer may run ahead of its slowest live consumer.
pub const FLOW_WINDOW_SAMPLES: u64 = 1024;
/// Most commands the controller may run ahead of the truth (open loop): with truth's window
/// behind it, the commands' history still covers what a restarted truth, estimator or logger
/// needs (`CONTROL_WINDOW + FLOW_WINDOW` + one truth snapshot interval within the history).
pub const CONTROL_WINDOW_SAMPLES: u64 = 512;
/// Truth samples between the truth's plant snapshots (a restarted truth resumes from one).
pub const TRUTH_SNAPSHOT_SAMPLES: u64 = 100;
const _: () = assert!(
    (CONTROL_WINDOW_SAMPLES + FLOW_WINDOW_SAMPLES + 2 * TRUTH_SNAPSHOT_SAMPLES) as usize
        <= HIGH_RATE_BUFFER
);
const HIGH_RATE_BUFFER: usize = 2048;
const _: () = assert!(FLOW_WINDOW_SAMPLES as usize * 2 <= HIGH_RATE_BUFFER);
/// Frames and innovations: the transport probe sends a frame every 10 truth samples, so a full
/// flow window is 103 of them; at the pipeline's 1 Hz it is 11 frames.
const LOW_RATE_BUFFER: usize = 256;
const _: () = assert!(FLOW_WINDOW_SAMPLES as usize / 10 * 2 <= LOW_RATE_BUFFER);

const fn high_rate(name: &'static str) -> ServiceSpec {
    ServiceSpec {
        name,
        history: HIGH_RATE_BUFFER,
        subscriber_buffer: HIGH_RATE_BUFFER,
        max_publishers: 2,
        max_subscribers: 8,
        max_nodes: 16,
    }
}

const fn low_rate(name: &'static str) -> ServiceSpec {
    ServiceSpec {
        name,
        history: LOW_RATE_BUFFER,
        subscriber_buffer: LOW_RATE_BUFFER,
        max_publishers: 2,
        max_subscribers: 8,
        max_nodes: 16,
    }
}

/// A service with a fixed-size payload.
pub trait FixedTopic: 'static {
    /// Payload type.
    type Payload: Debug + Copy + ZeroCopySend + Validate + 'static;
    /// Name and QoS.
    const SPEC: ServiceSpec;
}

/// A service with a user header and a slice of items.
pub trait SliceTopic: 'static {
    /// User header type.
    type Header: Debug + Copy + Default + ZeroCopySend + 'static;
    /// Slice item type.
    type Item: Debug + Copy + ZeroCopySend + 'static;
    /// Name and QoS.
    const SPEC: ServiceSpec;
    /// Most items one sample holds.
    const MAX_LEN: usize;
    /// Structural validation of a received sample.
    fn validate(header: &Self::Header, items: &[Self::Item]) -> Result<(), ValidationError>;
}

/// Truth state, 100 Hz, from `truth`.
pub struct TruthTopic;
impl FixedTopic for TruthTopic {
    type Payload = TruthState;
    const SPEC: ServiceSpec = high_rate("smsnav/truth/state");
}

/// Commands (base wrench, joint torques, the drives' reference, the control mode), 100 Hz,
/// from `controller`.
pub struct CommandsTopic;
impl FixedTopic for CommandsTopic {
    type Payload = Commands;
    const SPEC: ServiceSpec = high_rate("smsnav/control/commands");
}

/// Joint encoder readings, 100 Hz, from `encoders`.
pub struct JointsTopic;
impl FixedTopic for JointsTopic {
    type Payload = JointReadings;
    const SPEC: ServiceSpec = high_rate("smsnav/encoders/joints");
}

/// Feature frames, 1 Hz, from `camera`.
pub struct FeaturesTopic;
impl SliceTopic for FeaturesTopic {
    type Header = FeatureFrameHeader;
    type Item = Feature;
    const SPEC: ServiceSpec = low_rate("smsnav/camera/features");
    const MAX_LEN: usize = MAX_FEATURES;
    fn validate(header: &FeatureFrameHeader, items: &[Feature]) -> Result<(), ValidationError> {
        validate::validate_feature_frame(header, items)
    }
}

/// State estimate and 3σ, from `estimator`.
pub struct EstimateTopic;
impl FixedTopic for EstimateTopic {
    type Payload = Estimate;
    const SPEC: ServiceSpec = high_rate("smsnav/estimator/estimate");
}

/// Per-feature innovations of each update, from `estimator`.
pub struct InnovationsTopic;
impl SliceTopic for InnovationsTopic {
    type Header = InnovationHeader;
    type Item = Innovation;
    const SPEC: ServiceSpec = low_rate("smsnav/estimator/innovations");
    const MAX_LEN: usize = MAX_INNOVATIONS;
    fn validate(header: &InnovationHeader, items: &[Innovation]) -> Result<(), ValidationError> {
        validate::validate_innovations(header, items)
    }
}

/// Estimator checkpoint; history 1 so a restarted estimator finds the latest.
pub struct CheckpointTopic;
impl FixedTopic for CheckpointTopic {
    type Payload = EstimatorCheckpoint;
    const SPEC: ServiceSpec = ServiceSpec {
        name: "smsnav/estimator/checkpoint",
        history: 1,
        subscriber_buffer: 4,
        max_publishers: 2,
        max_subscribers: 4,
        max_nodes: 16,
    };
}

/// Heartbeats and progress of every process.
pub struct HealthTopic;
impl FixedTopic for HealthTopic {
    type Payload = Health;
    const SPEC: ServiceSpec = ServiceSpec {
        name: "smsnav/health",
        history: 1,
        subscriber_buffer: 256,
        max_publishers: 16,
        max_subscribers: 8,
        max_nodes: 16,
    };
}

/// Every service spec, for listings and tests.
pub const ALL_SPECS: [ServiceSpec; 8] = [
    TruthTopic::SPEC,
    CommandsTopic::SPEC,
    JointsTopic::SPEC,
    FeaturesTopic::SPEC,
    EstimateTopic::SPEC,
    InnovationsTopic::SPEC,
    CheckpointTopic::SPEC,
    HealthTopic::SPEC,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_are_unique_and_history_fits_the_buffer() {
        let mut names: Vec<&str> = ALL_SPECS.iter().map(|s| s.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), ALL_SPECS.len());
        for s in ALL_SPECS {
            // iceoryx2 refuses a history request larger than the subscriber buffer
            assert!(s.history <= s.subscriber_buffer, "{}", s.name);
            assert!(s.max_publishers >= 1 && s.max_subscribers >= 1);
            assert!(s.name.starts_with("smsnav/"));
        }
    }
}
