//! Sensor models: the cameras (projection, analytic Jacobian, visibility with reasons), pixel
//! noise and camera faults from counter-based streams, and the joint encoders. Pure library code:
//! the camera and encoder processes wire it to shared memory.

pub mod camera;
pub mod encoders;
pub mod noise;
pub mod rig;

pub use camera::{Capsule, Intrinsics, Rejection, Scene, TargetBox, arm_capsules, observe};
pub use encoders::{EncoderError, Encoders, Reading};
pub use noise::{CameraFault, CameraNoise, Detection, Frame};
pub use rig::{CameraRig, RigError, Truth};
