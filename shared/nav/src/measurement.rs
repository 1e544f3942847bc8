//! The measurement model: pinhole projection (the sensors crate's camera model, nominal
//! intrinsics and mounts) of the target's known markers, at the target attitude of the frame's
//! time, into the base camera (from the base pose) and the EE camera (from the EE pose).
//!
//! A state that puts a marker at or behind a camera still predicts a finite pixel: the depth is
//! clamped to [`MIN_DEPTH_M`] and the pixel to ±[`MAX_PIXEL`], so a wild sigma point widens the
//! predicted covariance instead of poisoning it with NaN.

use crate::dynamics::NavModel;
use crate::state::NavState;
use nalgebra::{Isometry3, Point3, Vector2, Vector3};

/// Smallest depth used for a prediction, m.
pub const MIN_DEPTH_M: f64 = 0.05;
/// Largest predicted pixel coordinate magnitude, px.
pub const MAX_PIXEL: f64 = 1e6;

/// One feature to predict: camera index and marker id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FeatureId {
    /// 0 base camera, 1 EE camera.
    pub camera: u32,
    /// Marker id (known to the model).
    pub marker: u32,
}

impl NavModel {
    /// Pose `lvlh_from_cam` of camera `c` for the state `x`.
    pub fn camera_pose(&self, x: &NavState, c: usize) -> Isometry3<f64> {
        camera_pose_with(x, c, &self.cam_mounts[c])
    }

    /// Marker `id` in LVLH at `t_s` (`None`: unknown id).
    pub fn marker_lvlh(&self, id: u32, t_s: f64) -> Option<Vector3<f64>> {
        let p = self.markers.get(id as usize).copied().flatten()?;
        Some(self.target.q_lvlh_from_target(t_s) * p)
    }

    /// Whether the model knows feature `f`.
    pub fn knows(&self, f: &FeatureId) -> bool {
        (f.camera as usize) < 2
            && self
                .markers
                .get(f.marker as usize)
                .is_some_and(|m| m.is_some())
    }

    /// Predicted pixels of `features` (known ones, see [`NavModel::knows`]) seen from state `x`
    /// at `t_s`, written as `[u0, v0, u1, v1, …]` into `out`.
    pub fn predict(&self, x: &NavState, t_s: f64, features: &[FeatureId], out: &mut [f64]) {
        self.predict_with_mounts(x, &self.cam_mounts, t_s, features, out)
    }

    /// [`NavModel::predict`] with the camera mounts `mounts` (`body_from_cam`, base camera then
    /// EE camera) instead of the nominal ones.
    pub fn predict_with_mounts(
        &self,
        x: &NavState,
        mounts: &[Isometry3<f64>; 2],
        t_s: f64,
        features: &[FeatureId],
        out: &mut [f64],
    ) {
        let cams = [0, 1].map(|c| camera_pose_with(x, c, &mounts[c]).inverse());
        let q_target = self.target.q_lvlh_from_target(t_s);
        for (k, f) in features.iter().enumerate() {
            let c = f.camera as usize;
            let p_body = self.markers[f.marker as usize].unwrap_or_default();
            let mut p = cams[c] * Point3::from(q_target * p_body);
            p.z = p.z.max(MIN_DEPTH_M);
            let uv = self.intrinsics[c]
                .project(&p.coords)
                .unwrap_or(Vector2::new(self.intrinsics[c].cx, self.intrinsics[c].cy));
            out[2 * k] = clamp(uv.x);
            out[2 * k + 1] = clamp(uv.y);
        }
    }
}

/// Pose `lvlh_from_cam` of camera `c` of the state `x` on the mount `mount` (`body_from_cam`).
fn camera_pose_with(x: &NavState, c: usize, mount: &Isometry3<f64>) -> Isometry3<f64> {
    let body = if c == 0 { &x.base } else { &x.ee };
    Isometry3::from_parts(body.r_lvlh.into(), body.q_lvlh_from_body) * mount
}

/// A camera mount `nominal` (`body_from_cam`) moved by the error `e` of a calibrated filter's
/// mount parameters: `nominal ∘ (translation e[3..6], rotation vector e[0..3])`, camera axes
/// (the truth's convention, `plant::camera_mount_errors`).
pub fn mount_with_error(nominal: &Isometry3<f64>, e: &[f64]) -> Isometry3<f64> {
    nominal
        * Isometry3::from_parts(
            nalgebra::Translation3::new(e[3], e[4], e[5]),
            nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(e[0], e[1], e[2])),
        )
}

fn clamp(x: f64) -> f64 {
    if x.is_finite() {
        x.clamp(-MAX_PIXEL, MAX_PIXEL)
    } else {
        MAX_PIXEL
    }
}
