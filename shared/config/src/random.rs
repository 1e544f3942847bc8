//! Seeded, counter-based random streams (DESIGN "Time, determinism and flow control"): every
//! draw comes from a ChaCha stream keyed by (scenario seed, stream, index), so a restarted
//! process and an in-process run draw exactly the same numbers, in any order.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// What a stream is for; its code keeps streams of different purposes apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Calibration errors of the truth robot.
    Calibration = 1,
    /// Pixel noise and camera faults (index: camera, frame, marker).
    Camera = 2,
    /// Encoder noise.
    Encoders = 3,
    /// Initial errors of the filter (index: Monte-Carlo run).
    FilterInit = 4,
    /// Scenario dispersions of a Monte-Carlo run (target spin rate; index: run).
    Dispersion = 5,
    /// White accelerations of a model truth (`runner::model_truth`; index 0, drawn in order).
    ProcessNoise = 6,
    /// Camera mount errors of the truth (index: camera).
    CameraMount = 7,
    /// Photon and read noise of rendered images (index: camera, frame).
    Image = 8,
}

/// The generator of `stream` at `index` for the scenario `seed`.
pub fn stream(seed: u64, stream: Stream, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // 64-bit stream id: purpose in the top byte, index below (ChaCha8 supports 2^64 streams)
    rng.set_stream(((stream as u64) << 56) ^ index);
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::RngCore;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a = stream(7, Stream::Camera, 3).next_u64();
        assert_eq!(a, stream(7, Stream::Camera, 3).next_u64());
        assert_ne!(a, stream(7, Stream::Camera, 4).next_u64());
        assert_ne!(a, stream(7, Stream::Encoders, 3).next_u64());
        assert_ne!(a, stream(8, Stream::Camera, 3).next_u64());
    }
}
