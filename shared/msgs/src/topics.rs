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
use iceoryx2::prelude::{IceoryxSend, ZeroCopySend};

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

/// A service: the payload that crosses it and its name and QoS, and the validation every
/// consumer runs on every sample. A fixed-size payload is a `Payload` with `Header = ()`; a
/// frame of items is `Payload = [Item]` with the frame's own `Header` (both carried in one
/// shared-memory sample, the header in iceoryx2's user header next to the transport's stamp).
pub trait Topic: 'static {
    /// The frame header of a slice topic, `()` for a fixed-size one.
    type Header: Debug + Copy + Default + ZeroCopySend + 'static;
    /// The payload: a `#[repr(C)]` struct, or `[Item]`.
    type Payload: Debug + IceoryxSend + ?Sized + 'static;
    /// Name and QoS.
    const SPEC: ServiceSpec;
    /// Most items one sample holds (1 for a fixed-size payload).
    const MAX_LEN: usize = 1;
    /// Structural validation of a received sample.
    fn validate(header: &Self::Header, payload: &Self::Payload) -> Result<(), ValidationError>;
    /// The sample's sequence header (order, time, end of run).
    fn seq_header<'a>(header: &'a Self::Header, payload: &'a Self::Payload) -> &'a Header;
}

/// A fixed-size topic: header `()`, the payload validates itself and carries its header.
macro_rules! fixed_topic {
    ($(#[$doc:meta])* $topic:ident, $payload:ty, $spec:expr) => {
        $(#[$doc])*
        pub struct $topic;
        impl Topic for $topic {
            type Header = ();
            type Payload = $payload;
            const SPEC: ServiceSpec = $spec;
            fn validate(_: &(), payload: &$payload) -> Result<(), ValidationError> {
                Validate::validate(payload)
            }
            fn seq_header<'a>(_: &'a (), payload: &'a $payload) -> &'a Header {
                payload.header()
            }
        }
    };
}

fixed_topic!(
    /// Truth state, 100 Hz, from `truth`.
    TruthTopic,
    TruthState,
    high_rate("smsnav/truth/state")
);

fixed_topic!(
    /// Commands (base wrench, joint torques, the drives' reference, the control mode), 100 Hz,
    /// from `controller`.
    CommandsTopic,
    Commands,
    high_rate("smsnav/control/commands")
);

fixed_topic!(
    /// Joint encoder readings, 100 Hz, from `encoders`.
    JointsTopic,
    JointReadings,
    high_rate("smsnav/encoders/joints")
);

/// Feature frames, 1 Hz, from `camera`.
pub struct FeaturesTopic;
impl Topic for FeaturesTopic {
    type Header = FeatureFrameHeader;
    type Payload = [Feature];
    const SPEC: ServiceSpec = low_rate("smsnav/camera/features");
    const MAX_LEN: usize = MAX_FEATURES;
    fn validate(header: &FeatureFrameHeader, items: &[Feature]) -> Result<(), ValidationError> {
        validate::validate_feature_frame(header, items)
    }
    fn seq_header<'a>(header: &'a FeatureFrameHeader, _: &'a [Feature]) -> &'a Header {
        header.header()
    }
}

/// Image frames, 1 Hz, one sample a frame time with every camera's image (the image chain).
/// Each sample is megabytes: two in flight a subscriber (the renderer sends no more,
/// `runtime::InFlight`), not the low-rate streams' 256; the history holds those two, so a
/// restarted extractor gets every frame its predecessor had not handled.
pub struct ImagesTopic;
impl Topic for ImagesTopic {
    type Header = ImageFrameHeader;
    type Payload = [u8];
    const SPEC: ServiceSpec = ServiceSpec {
        name: "smsnav/render/images",
        history: 2,
        subscriber_buffer: 2,
        max_publishers: 2,
        max_subscribers: 2,
        max_nodes: 8,
    };
    const MAX_LEN: usize = MAX_IMAGE_BYTES;
    fn validate(header: &ImageFrameHeader, bytes: &[u8]) -> Result<(), ValidationError> {
        validate::validate_image_frame(header, bytes)
    }
    fn seq_header<'a>(header: &'a ImageFrameHeader, _: &'a [u8]) -> &'a Header {
        &header.header
    }
}

/// Preview frames for the recording, 1 Hz, from `features`: each image it read as a JPEG.
/// Kilobytes a sample: the history and buffers cover truth's flow window (11 frames at 1 Hz),
/// so a logger behind by the window, or restarted, still gets every frame.
pub struct PreviewsTopic;
impl Topic for PreviewsTopic {
    type Header = PreviewHeader;
    type Payload = [u8];
    const SPEC: ServiceSpec = ServiceSpec {
        name: "smsnav/features/previews",
        history: 16,
        subscriber_buffer: 16,
        max_publishers: 2,
        max_subscribers: 2,
        max_nodes: 8,
    };
    const MAX_LEN: usize = MAX_PREVIEW_BYTES;
    fn validate(header: &PreviewHeader, bytes: &[u8]) -> Result<(), ValidationError> {
        validate::validate_preview(header, bytes)
    }
    fn seq_header<'a>(header: &'a PreviewHeader, _: &'a [u8]) -> &'a Header {
        &header.header
    }
}

fixed_topic!(
    /// State estimate and 3σ, from `estimator`.
    EstimateTopic,
    Estimate,
    high_rate("smsnav/estimator/estimate")
);

/// Per-feature innovations of each update, from `estimator`.
pub struct InnovationsTopic;
impl Topic for InnovationsTopic {
    type Header = InnovationHeader;
    type Payload = [Innovation];
    const SPEC: ServiceSpec = low_rate("smsnav/estimator/innovations");
    const MAX_LEN: usize = MAX_INNOVATIONS;
    fn validate(header: &InnovationHeader, items: &[Innovation]) -> Result<(), ValidationError> {
        validate::validate_innovations(header, items)
    }
    fn seq_header<'a>(header: &'a InnovationHeader, _: &'a [Innovation]) -> &'a Header {
        header.header()
    }
}

fixed_topic!(
    /// Estimator checkpoint; history 1 so a restarted estimator finds the latest.
    CheckpointTopic,
    EstimatorCheckpoint,
    ServiceSpec {
        name: "smsnav/estimator/checkpoint",
        history: 1,
        subscriber_buffer: 4,
        max_publishers: 2,
        max_subscribers: 4,
        max_nodes: 16,
    }
);

fixed_topic!(
    /// Heartbeats and progress of every process.
    HealthTopic,
    Health,
    ServiceSpec {
        name: "smsnav/health",
        history: 1,
        subscriber_buffer: 256,
        max_publishers: 16,
        max_subscribers: 8,
        max_nodes: 16,
    }
);

/// Every service spec, for listings and tests.
pub const ALL_SPECS: [ServiceSpec; 10] = [
    TruthTopic::SPEC,
    CommandsTopic::SPEC,
    JointsTopic::SPEC,
    FeaturesTopic::SPEC,
    ImagesTopic::SPEC,
    PreviewsTopic::SPEC,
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

    /// The previews cover truth's flow window at the default 1 Hz frame rate: a logger that
    /// far behind (or restarted within it) loses no preview.
    #[test]
    fn the_previews_outlast_the_flow_window() {
        let frames_in_window = FLOW_WINDOW_SAMPLES as usize / 100 + 2;
        assert!(PreviewsTopic::SPEC.subscriber_buffer >= frames_in_window);
        assert!(PreviewsTopic::SPEC.history >= frames_in_window);
    }
}
