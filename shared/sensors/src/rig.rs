//! The scenario's two cameras as one rig: what both see at a truth sample, with noise and
//! faults — the whole camera model in one call (in-process runs and the camera process).

use crate::camera::{Capsule, Intrinsics, Rejection, Scene, TargetBox, arm_capsules, observe};
use crate::noise::{CameraNoise, Frame, camera_faults};
use nalgebra::{Isometry3, UnitQuaternion, Vector2, Vector3};
use smsnav_multibody::{BaseKind, Model, ModelError, Workspace};

/// What the rig needs from the truth at one sample (LVLH).
#[derive(Debug, Clone, Copy)]
pub struct Truth<'a> {
    /// Camera poses `lvlh_from_cam`: base, EE.
    pub cameras: &'a [Isometry3<f64>; 2],
    /// Base pose `lvlh_from_base` (for the arm's occlusion).
    pub base: &'a Isometry3<f64>,
    /// Link angles, rad.
    pub q_link: &'a [f64],
    /// Target attitude `lvlh_from_target`.
    pub target: &'a UnitQuaternion<f64>,
    /// Unit vector towards the Sun.
    pub sun_dir: &'a Vector3<f64>,
    /// Target in the Earth's shadow.
    pub in_shadow: bool,
}

/// Both cameras of a scenario.
pub struct CameraRig {
    intrinsics: [Intrinsics; 2],
    margins_px: [f64; 2],
    occlusion: [bool; 2],
    noise: [CameraNoise; 2],
    target_box: TargetBox,
    markers: Vec<(u32, Vector3<f64>)>,
    ids: Vec<u32>,
    periods_ns: [u64; 2],
    model: Model,
    ws: Workspace,
    link_radius_m: f64,
    joints: usize,
    capsules: Vec<Capsule>,
}

/// Why the rig cannot use a truth sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigError {
    /// The sample's joint count is not the scenario's (the arm's occlusion needs every joint).
    #[error("truth sample has {got} joint angles, the scenario's arm has {expected}")]
    JointCount {
        /// Joints in the sample.
        got: usize,
        /// Joints of the scenario's URDF.
        expected: usize,
    },
}

impl CameraRig {
    /// The rig of `scenario` (arm links as capsules of `chaser.link_radius_m` for occlusion).
    pub fn new(scenario: &smsnav_config::Scenario) -> Result<CameraRig, ModelError> {
        let f = &scenario.file;
        let cams = [&f.sensors.cameras.base, &f.sensors.cameras.ee];
        let model = Model::from_urdf_file(&scenario.urdf_path, BaseKind::Floating)?;
        Ok(CameraRig {
            intrinsics: cams.map(Intrinsics::from_config),
            margins_px: cams.map(|c| c.image_margin_px),
            occlusion: cams.map(|c| c.occlusion_by_arm),
            noise: [0, 1].map(|i| CameraNoise {
                seed: f.run.seed,
                camera: i as u32,
                sigma_px: cams[i].pixel_sigma_px,
                faults: camera_faults(&f.faults, i),
            }),
            target_box: TargetBox {
                half_size_m: Vector3::from(f.target.size_m) / 2.0,
            },
            markers: f
                .target
                .markers
                .iter()
                .map(|m| (m.id, Vector3::from(m.position_body_m)))
                .collect(),
            ids: f.target.markers.iter().map(|m| m.id).collect(),
            periods_ns: scenario.camera_period_ns,
            ws: Workspace::new(&model),
            joints: model.n_joints(),
            model,
            link_radius_m: f.chaser.link_radius_m,
            capsules: Vec::new(),
        })
    }

    /// Whether `t_ns` is a frame time of camera `c` (0 base, 1 EE).
    pub fn is_frame_time(&self, c: usize, t_ns: u64) -> bool {
        t_ns.is_multiple_of(self.periods_ns[c])
    }

    /// How many frame times (of either camera) lie in `[0, t_ns)`: the index of a frame at
    /// `t_ns`, a function of time alone (so a restarted camera process numbers its frames as
    /// the one it replaces did).
    pub fn frames_before(&self, t_ns: u64) -> u64 {
        let [a, b] = self.periods_ns;
        let n = |p: u64| t_ns.div_ceil(p);
        let lcm = a / gcd(a, b) * b;
        n(a) + n(b) - n(lcm)
    }

    /// The frames both cameras take at `t_ns`: `Some` for a camera whose frame time it is, its
    /// noise keyed by its own frame index `t_ns / period` (so cameras at different rates never
    /// share draws).
    pub fn frames(&mut self, t_ns: u64, truth: &Truth) -> Result<[Option<Frame>; 2], RigError> {
        if !self.prepare(t_ns, truth)? {
            return Ok([None, None]);
        }
        Ok([0, 1].map(|c| {
            if !self.is_frame_time(c, t_ns) {
                return None;
            }
            let ideal = self.ideal(c, &self.scene(c, truth));
            Some(self.noise[c].frame(self.frame_index(c, t_ns), t_ns, &ideal, &self.ids))
        }))
    }

    /// Readies a truth sample's views (the arm's capsules); `false` when it is no camera's
    /// frame time.
    pub fn prepare(&mut self, t_ns: u64, truth: &Truth) -> Result<bool, RigError> {
        if truth.q_link.len() != self.joints {
            return Err(RigError::JointCount {
                got: truth.q_link.len(),
                expected: self.joints,
            });
        }
        if !(0..2).any(|c| self.is_frame_time(c, t_ns)) {
            return Ok(false);
        }
        self.capsules = arm_capsules(
            &self.model,
            &mut self.ws,
            truth.base,
            truth.q_link,
            self.link_radius_m,
        );
        Ok(true)
    }

    /// Camera `c`'s scene at the prepared sample.
    pub fn scene<'a>(&'a self, c: usize, truth: &'a Truth) -> Scene<'a> {
        Scene {
            camera: &truth.cameras[c],
            target: truth.target,
            target_box: &self.target_box,
            sun_dir: truth.sun_dir,
            in_shadow: truth.in_shadow,
            occluders: if self.occlusion[c] {
                &self.capsules
            } else {
                &[]
            },
        }
    }

    /// Each marker's exact image in camera `c`, or why the camera model does not report it.
    pub fn ideal(&self, c: usize, scene: &Scene) -> Vec<(u32, Result<Vector2<f64>, Rejection>)> {
        self.markers
            .iter()
            .map(|(id, p)| {
                (
                    *id,
                    observe(&self.intrinsics[c], self.margins_px[c], scene, p),
                )
            })
            .collect()
    }

    /// Camera `c`'s frame index at `t_ns` (its noise and image streams' key).
    pub fn frame_index(&self, c: usize, t_ns: u64) -> u64 {
        t_ns / self.periods_ns[c]
    }

    /// Camera `c`'s noise and faults.
    pub fn noise(&self, c: usize) -> &CameraNoise {
        &self.noise[c]
    }

    /// The target's marker ids.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// Camera `c`'s intrinsics and border margin, px.
    pub fn intrinsics(&self, c: usize) -> (&Intrinsics, f64) {
        (&self.intrinsics[c], self.margins_px[c])
    }
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a.max(1)
}
