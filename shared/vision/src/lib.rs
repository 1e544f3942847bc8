//! Marker extraction from 8-bit camera images: the AprilTag 36h11 fiducials of
//! [`fiducials::Layout`] are found and decoded by `kornia-apriltag` (a pure-Rust port of
//! AprilTag 3), then each tag's black border is re-measured here to sub-pixel accuracy and the
//! box vertex it is printed against is located through the tag's homography, with a covariance.
//!
//! Written here because no detector does it: the edge refinement with a covariance (mid-level
//! crossings along each border edge's normal, a total-least-squares line per edge, the
//! homography from the four intersections, the vertex's covariance propagated from the lines'),
//! and the fusion of a marker's two or three tags with a consistency gate; and, with the
//! camera's pinhole given ([`Extractor::with_pinhole`]), a second pass ([`pose`]) that fits the
//! target's pose to the decoded tags and re-measures, at their predicted place, the tags whose
//! codes are too small to decode (identified by the target's geometry, and counted so). The detector reads
//! the caller's buffer in place (`Image::from_borrowed_host_readonly`): no copy of the image.

pub mod extract;
pub mod fiducials;
pub mod pose;

pub use extract::{Extraction, Extractor, Feature, TagVertex, VisionError};
pub use fiducials::{Layout, Tag};
pub use pose::Pinhole;
