//! The Rerun layout of a run: the only crate that depends on `rerun` (invariant 4).
//!
//! A [`Recorder`] turns the pipeline's samples (the shared-memory payload types) and the
//! evaluated estimates (`runner::Row`) into one recording: the 3D scene in LVLH, one 2D view per
//! camera, time series of errors with their ±3σ envelopes, innovations, NIS and visible markers,
//! and text events, on the `sim_time` timeline (ns since scenario start). Bulk series are
//! buffered and sent as columns ([`Recorder::flush`]), few entities with multi-value scalars, so
//! a 600 s run stays small and the viewer fast. [`blueprint`] is the layout the viewer opens on.
//!
//! Entity tree (all under the recording):
//!
//! | entity | what |
//! |---|---|
//! | `/world` | LVLH (x along-track, y −orbit normal, z nadir: `FRD`) |
//! | `/world/target`, `…/box`, `…/markers` | target attitude, its box and corner markers |
//! | `/world/truth/{base,ee}`, `/world/est/{base,ee}` | true and estimated frames (axes) |
//! | `/world/trajectory/{truth_base,truth_ee,est_base,est_ee}` | trajectories so far (1 Hz points) |
//! | `/world/cameras/{base,ee}` | camera pose + pinhole; `measured`, `predicted`, `gated` pixels under it |
//! | `/world/sun` | Sun direction from the target |
//! | `/errors/{base,ee}/{position,attitude,velocity,rate}` | [x, y, z, +3σ x, y, z, −3σ x, y, z] (mm, deg, mm/s, deg/s; LVLH for position and velocity, body axes for attitude and rate) |
//! | `/norms/{base,ee}/{…}` | [‖error‖, 3σ of the norm] (EE position and attitude: + kinematic reconstruction) |
//! | `/nis` | [NIS, 2.5 %, 97.5 % χ² quantiles of the update's degrees of freedom] |
//! | `/innovations/{base,ee}/m<id>` | [ν_u, ν_v] px per marker |
//! | `/markers/visible` | [base camera, EE camera] features per frame (the paper's Fig. 5) |
//! | `/commands/base_wrench`, `/commands/joint_torque`, `/joints/angle` | inputs, 10 Hz |
//! | `/events` | text log: faults, gated features, covariance repairs, divergence, restarts |

pub mod campaign;
pub mod journal;
pub mod session;

use rerun::StoreKind;
use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextLogView,
    TimeSeriesView, Vertical,
};
use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::{
    Arrows3D, Boxes3D, EncodedImage, LineStrips3D, MediaType, Pinhole, Points2D, Points3D,
    Quaternion, RecordingStream, RecordingStreamBuilder, Scalars, SeriesLines, SeriesPoints,
    TextLog, TimeColumn, Transform3D, TransformAxes3D, ViewCoordinates,
};
use smsnav_evaluation::Row;
use smsnav_msgs::{
    Commands, Feature, FeatureFrameHeader, Innovation, InnovationHeader, JointReadings, N_CAMERAS,
    PreviewHeader, TruthState,
};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::time::Duration;

/// The timeline every sample is logged on: simulation time since scenario start.
pub const TIMELINE: &str = "sim_time";
/// Camera names (entity path components), in camera index order.
pub const CAMERAS: [&str; N_CAMERAS] = ["base", "ee"];
/// Names of the views of [`blueprint`] (the tests check the recording carries them).
pub const VIEW_NAMES: [&str; 14] = [
    "3D scene (LVLH)",
    "base camera",
    "EE camera",
    "base position error (mm)",
    "base attitude error (deg)",
    "EE position error (mm)",
    "EE attitude error (deg)",
    "base velocity error (mm/s)",
    "base rate error (deg/s)",
    "EE velocity error (mm/s)",
    "EE rate error (deg/s)",
    "NIS",
    "visible markers",
    "events",
];

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The recording stream could not be created or written.
    #[error("rerun: {0}")]
    Rerun(String),
    /// The scenario cannot be drawn.
    #[error("scenario: {0}")]
    Scenario(String),
}

pub(crate) fn rr<E: std::fmt::Display>(e: E) -> RecordingError {
    RecordingError::Rerun(e.to_string())
}

/// One camera as the viewer draws it.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Image size, px.
    pub resolution_px: [u32; 2],
    /// Focal lengths and principal point, px.
    pub fx_px: f64,
    /// See `fx_px`.
    pub fy_px: f64,
    /// See `fx_px`.
    pub cx_px: f64,
    /// See `fx_px`.
    pub cy_px: f64,
}

/// What the recording needs of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInfo {
    /// Target box size, m.
    pub target_size_m: [f64; 3],
    /// Markers: id and position in the target body frame, m.
    pub markers: Vec<(u32, [f64; 3])>,
    /// Cameras in index order.
    pub cameras: [CameraInfo; N_CAMERAS],
    /// The filter's GRP parameters (attitude errors are plotted in degrees).
    pub grp: smsnav_geometry::Grp,
    /// rad per GRP unit at small angles: `2 (a + 1) / f`.
    pub rad_per_grp: f64,
    /// Where the 3D view opens.
    pub eye: Eye,
}

/// Where the 3D view's eye opens and the point it looks at, LVLH (the view's `/world`), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eye {
    /// The eye.
    pub position_m: [f64; 3],
    /// The point it looks at (and orbits about).
    pub look_target_m: [f64; 3],
}

impl Eye {
    /// Both bodies in view over the whole approach, the target not a speck: looking at the
    /// middle of the line from the target (the LVLH origin) to the chaser's farthest point,
    /// from beside that line and above it (zenith is −z), 0.65 of that range away. The
    /// viewer's own default frames the bounding box of everything logged, the target at one
    /// end of it.
    pub fn framing(chaser_start_m: [f64; 3], chaser_end_m: [f64; 3]) -> Eye {
        type Vector3 = nalgebra::Vector3<f64>;
        let (a, b) = (Vector3::from(chaser_start_m), Vector3::from(chaser_end_m));
        let p = if a.norm() >= b.norm() { a } else { b };
        let range = p.norm().max(1.0);
        let u = if p.norm() > 1e-9 {
            p / p.norm()
        } else {
            Vector3::x()
        };
        // "above": zenith square to the line (or along-track when the chaser comes from above)
        let square = |a: Vector3| a - u * a.dot(&u);
        let mut above = square(-Vector3::z());
        if above.norm() < 0.3 {
            above = square(Vector3::x());
        }
        let above = above.normalize();
        let side = u.cross(&above);
        let look = p * 0.5;
        let eye = look + (side * 0.62 + above * 0.2) * range;
        Eye {
            position_m: eye.into(),
            look_target_m: look.into(),
        }
    }
}

impl SceneInfo {
    /// From a validated scenario.
    pub fn from_scenario(s: &smsnav_config::Scenario) -> Result<SceneInfo, RecordingError> {
        let f = &s.file;
        let cam = |c: &smsnav_config::schema::Camera| CameraInfo {
            resolution_px: c.resolution_px,
            fx_px: c.fx_px,
            fy_px: c.fy_px,
            cx_px: c.cx_px,
            cy_px: c.cy_px,
        };
        let grp = smsnav_geometry::Grp::new(f.filter.grp_a, f.filter.grp_f)
            .map_err(|e| RecordingError::Scenario(e.to_string()))?;
        Ok(SceneInfo {
            target_size_m: f.target.size_m,
            markers: f
                .target
                .markers
                .iter()
                .map(|m| (m.id, m.position_body_m))
                .collect(),
            cameras: [cam(&f.sensors.cameras.base), cam(&f.sensors.cameras.ee)],
            grp,
            rad_per_grp: 2.0 * (f.filter.grp_a + 1.0) / f.filter.grp_f,
            eye: Eye::framing(f.trajectory.base.start_lvlh_m, f.trajectory.base.end_lvlh_m),
        })
    }
}

fn series_view(name: &str, origin: &str) -> ContainerLike {
    TimeSeriesView::new(name).with_origin(origin).into()
}

/// The layout the viewer opens on: 3D scene and both camera views on the left; error plots
/// with their envelopes, velocities, consistency (NIS, innovations, visible markers) and events
/// in tabs on the right.
pub fn blueprint() -> Blueprint {
    let v = VIEW_NAMES;
    let scene = Vertical::new([
        Spatial3DView::new(v[0]).with_origin("/world").into(),
        Horizontal::new([
            Spatial2DView::new(v[1])
                .with_origin("/world/cameras/base")
                .into(),
            Spatial2DView::new(v[2])
                .with_origin("/world/cameras/ee")
                .into(),
        ])
        .into(),
    ])
    // the camera views hold the images: they get the larger share
    .with_row_shares([0.45, 0.55]);
    let errors = Vertical::new([
        series_view(v[3], "/errors/base/position"),
        series_view(v[4], "/errors/base/attitude"),
        series_view(v[5], "/errors/ee/position"),
        series_view(v[6], "/errors/ee/attitude"),
    ])
    .with_name("pose errors ±3σ");
    let rates = Vertical::new([
        series_view(v[7], "/errors/base/velocity"),
        series_view(v[8], "/errors/base/rate"),
        series_view(v[9], "/errors/ee/velocity"),
        series_view(v[10], "/errors/ee/rate"),
    ])
    .with_name("velocity errors ±3σ");
    let consistency = Vertical::new([
        series_view(v[11], "/nis"),
        series_view("base camera innovations (px)", "/innovations/base"),
        series_view("EE camera innovations (px)", "/innovations/ee"),
        series_view(v[12], "/markers"),
    ])
    .with_name("consistency");
    let norms = Vertical::new([
        series_view("base position ‖error‖ (mm)", "/norms/base/position"),
        series_view("base attitude ‖error‖ (deg)", "/norms/base/attitude"),
        series_view(
            "EE position ‖error‖ vs kinematic (mm)",
            "/norms/ee/position",
        ),
        series_view(
            "EE attitude ‖error‖ vs kinematic (deg)",
            "/norms/ee/attitude",
        ),
    ])
    .with_name("error norms");
    let inputs = Vertical::new([
        series_view("base wrench (N m, N)", "/commands/base_wrench"),
        series_view("joint torques (N m)", "/commands/joint_torque"),
        series_view("joint angles (deg)", "/joints/angle"),
    ])
    .with_name("inputs");
    let events = TextLogView::new(v[13]).with_origin("/events");
    Blueprint::new(Horizontal::new([
        scene.into(),
        Tabs::new([
            errors.into(),
            norms.into(),
            rates.into(),
            consistency.into(),
            inputs.into(),
            events.into(),
        ])
        .into(),
    ]))
    .with_auto_views(false)
}

/// Opens a recording file with the run's recording id (segments of one run share it, so the
/// viewer merges them) and the default blueprint, its 3D view opening on `eye`.
pub fn open(path: &Path, recording_id: &str, eye: &Eye) -> Result<RecordingStream, RecordingError> {
    let rec = RecordingStreamBuilder::new("smsnav")
        .recording_id(recording_id)
        .send_properties(true)
        .enabled(true)
        .save(path)
        .map_err(rr)?;
    let (msgs, activation) = blueprint_messages(&blueprint(), VIEW_NAMES[0], eye)?;
    rec.send_blueprint(msgs, activation);
    Ok(rec)
}

/// `bp` as the messages of its blueprint store, with the eye of its 3D view `view_name` set,
/// and the command that activates it (as the default too). Rerun 0.36's Rust blueprint API has
/// no setter for a 3D view's eye (`EyeControls3D`, Python's `eye_controls`): the view's
/// blueprint entity is found in the messages the API writes, and the property logged beside it
/// (`view/<id>/EyeControls3D`) in the same store.
fn blueprint_messages(
    bp: &Blueprint,
    view_name: &str,
    eye: &Eye,
) -> Result<(Vec<rerun::log::LogMsg>, BlueprintActivationCommand), RecordingError> {
    use rerun::blueprint::components::ViewClass;
    use rerun::components::Name;
    use rerun::external::re_sdk_types::blueprint::archetypes::{EyeControls3D, ViewBlueprint};
    use rerun::log::{Chunk, LogMsg};
    let (mem, storage) = RecordingStreamBuilder::new("smsnav").memory().map_err(rr)?;
    bp.send(
        &mem,
        rerun::blueprint::BlueprintActivation {
            make_active: true,
            make_default: true,
        },
    )
    .map_err(rr)?;
    mem.flush_blocking().map_err(rr)?;
    let mut msgs = Vec::new();
    let mut activation = None;
    for m in storage.take() {
        match m {
            LogMsg::BlueprintActivationCommand(c) => activation = Some(c),
            m if m.store_id().kind() == StoreKind::Blueprint => msgs.push(m),
            _ => {} // the memory stream's own recording
        }
    }
    let activation = activation
        .ok_or_else(|| RecordingError::Rerun("the blueprint has no activation".into()))?;
    let class = ViewBlueprint::descriptor_class_identifier().component;
    let name = ViewBlueprint::descriptor_display_name().component;
    let mut view = None;
    for m in &msgs {
        let LogMsg::ArrowMsg(_, arrow) = m else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(arrow).map_err(rr)?;
        let is_3d = chunk
            .iter_component::<ViewClass>(class)
            .any(|c| c.as_slice().iter().any(|c| c.as_str() == "3D"));
        let named = chunk
            .iter_component::<Name>(name)
            .any(|n| n.as_slice().iter().any(|n| n.as_str() == view_name));
        if is_3d && named {
            view = Some(chunk.entity_path().clone());
        }
    }
    let view = view.ok_or_else(|| {
        RecordingError::Rerun(format!("the blueprint has no 3D view \"{view_name}\""))
    })?;
    let (prop, prop_storage) = RecordingStreamBuilder::new("smsnav")
        .recording_id(activation.blueprint_id.recording_id().clone())
        .blueprint()
        .memory()
        .map_err(rr)?;
    prop.set_time_sequence("blueprint", 0);
    prop.log(
        view.join(&"EyeControls3D".into()),
        &EyeControls3D::new()
            .with_position(f3(&eye.position_m))
            .with_look_target(f3(&eye.look_target_m)),
    )
    .map_err(rr)?;
    prop.flush_blocking().map_err(rr)?;
    msgs.extend(
        prop_storage
            .take()
            .into_iter()
            .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
    );
    Ok((msgs, activation))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Style {
    Lines,
    Points,
}

/// A buffered multi-value scalar series.
struct Series {
    width: usize,
    times_ns: Vec<i64>,
    values: Vec<f64>,
    styled: bool,
    names: Vec<String>,
    style: Style,
}

/// A buffered transform series.
#[derive(Default)]
struct TransformSeries {
    times_ns: Vec<i64>,
    translations: Vec<[f32; 3]>,
    rotations: Vec<[f32; 4]>,
}

/// A trajectory drawn as a line through 1 Hz points.
#[derive(Default)]
struct Trajectory {
    points: Vec<[f32; 3]>,
}

const COLOR_ERROR: [u8; 3] = [31, 119, 180];
const COLOR_SIGMA: [u8; 3] = [150, 150, 150];
const COLOR_KIN: [u8; 3] = [214, 39, 40];
const COLOR_TRUTH: [u8; 3] = [44, 160, 44];
const COLOR_EST: [u8; 3] = [255, 127, 14];
/// Scene decimation: transforms every 0.1 s of simulation, trajectory points every 1 s and
/// the trajectory lines redrawn every 5 s.
const SCENE_PERIOD_NS: u64 = 100_000_000;
const TRAJECTORY_POINT_NS: u64 = 1_000_000_000;
const TRAJECTORY_REDRAW_NS: u64 = 5_000_000_000;

fn t_ns_i64(t: u64) -> i64 {
    i64::try_from(t).unwrap_or(i64::MAX)
}

fn f3(v: &[f64; 3]) -> [f32; 3] {
    v.map(|x| x as f32)
}

/// The recording of one run (one segment file).
pub struct Recorder {
    rec: RecordingStream,
    info: SceneInfo,
    series: BTreeMap<String, Series>,
    transforms: BTreeMap<&'static str, TransformSeries>,
    trajectories: BTreeMap<&'static str, Trajectory>,
    last_redraw_ns: Option<u64>,
    /// Measured features of recent frames, for the predicted and gated overlays.
    frames: VecDeque<(u64, Vec<Feature>)>,
    /// The previews' binning per camera, once logged (the image's scale onto the camera).
    preview_binning: [u32; N_CAMERAS],
    /// Rows logged (estimates evaluated against the truth).
    pub rows: u64,
}

impl Recorder {
    /// Starts a segment: the static scene (view coordinates, target box and markers, camera
    /// intrinsics, series styles are logged lazily).
    pub fn new(rec: RecordingStream, info: SceneInfo) -> Result<Recorder, RecordingError> {
        rec.log_static("/world", &ViewCoordinates::FRD())
            .map_err(rr)?;
        let h = info.target_size_m.map(|x| (x / 2.0) as f32);
        rec.log_static(
            "/world/target/box",
            &Boxes3D::from_half_sizes([h]).with_colors([[120, 120, 140]]),
        )
        .map_err(rr)?;
        rec.log_static(
            "/world/target/markers",
            &Points3D::new(info.markers.iter().map(|(_, p)| f3(p)))
                .with_labels(info.markers.iter().map(|(id, _)| format!("m{id}")))
                // eight labels on a box seen from 20 m pile into one blot: on hover only
                .with_show_labels(false)
                .with_radii([0.04])
                .with_colors([[255, 215, 0]]),
        )
        .map_err(rr)?;
        for (name, c) in CAMERAS.iter().zip(&info.cameras) {
            let k = [
                [c.fx_px as f32, 0.0, 0.0],
                [0.0, c.fy_px as f32, 0.0],
                [c.cx_px as f32, c.cy_px as f32, 1.0],
            ];
            rec.log_static(
                format!("/world/cameras/{name}"),
                &Pinhole::new(k)
                    .with_resolution([c.resolution_px[0] as f32, c.resolution_px[1] as f32])
                    .with_image_plane_distance(0.5),
            )
            .map_err(rr)?;
        }
        for (path, len) in [
            ("/world/truth/base", 1.0),
            ("/world/truth/ee", 0.4),
            ("/world/est/base", 0.8),
            ("/world/est/ee", 0.3),
        ] {
            rec.log_static(path, &TransformAxes3D::new(len))
                .map_err(rr)?;
        }
        Ok(Recorder {
            rec,
            info,
            series: BTreeMap::new(),
            transforms: BTreeMap::new(),
            trajectories: BTreeMap::new(),
            last_redraw_ns: None,
            frames: VecDeque::new(),
            preview_binning: [0; N_CAMERAS],
            rows: 0,
        })
    }

    fn push(&mut self, path: &str, names: &[&str], style: Style, t_ns: u64, values: &[f64]) {
        let s = self
            .series
            .entry(path.to_string())
            .or_insert_with(|| Series {
                width: values.len(),
                times_ns: Vec::new(),
                values: Vec::new(),
                styled: false,
                names: names.iter().map(|n| n.to_string()).collect(),
                style,
            });
        if values.len() != s.width {
            return;
        }
        s.times_ns.push(t_ns_i64(t_ns));
        s.values.extend_from_slice(values);
    }

    fn push_transform(&mut self, path: &'static str, t_ns: u64, r: &[f64; 3], q_xyzw: &[f64; 4]) {
        let s = self.transforms.entry(path).or_default();
        s.times_ns.push(t_ns_i64(t_ns));
        s.translations.push(f3(r));
        s.rotations.push(q_xyzw.map(|x| x as f32));
    }

    fn trajectory_point(&mut self, name: &'static str, t_ns: u64, r: &[f64; 3]) {
        if t_ns.is_multiple_of(TRAJECTORY_POINT_NS) {
            self.trajectories
                .entry(name)
                .or_default()
                .points
                .push(f3(r));
        }
    }

    fn at(&self, t_ns: u64) {
        self.rec.set_time(TIMELINE, Duration::from_nanos(t_ns));
    }

    /// A truth sample: true frames, target attitude and cameras every 0.1 s, trajectories.
    pub fn truth(&mut self, ts: &TruthState) -> Result<(), RecordingError> {
        let t = ts.header.t_sim_ns;
        if !t.is_multiple_of(SCENE_PERIOD_NS) {
            return Ok(());
        }
        let b = &ts.base;
        let e = &ts.ee;
        self.push_transform(
            "/world/truth/base",
            t,
            &b.r_lvlh_m,
            &b.q_lvlh_from_body_xyzw,
        );
        self.push_transform("/world/truth/ee", t, &e.r_lvlh_m, &e.q_lvlh_from_body_xyzw);
        self.push_transform("/world/target", t, &[0.0; 3], &ts.q_lvlh_from_target_xyzw);
        self.push_transform(
            "/world/cameras/base",
            t,
            &ts.r_cam_lvlh_m[0],
            &ts.q_lvlh_from_cam_xyzw[0],
        );
        self.push_transform(
            "/world/cameras/ee",
            t,
            &ts.r_cam_lvlh_m[1],
            &ts.q_lvlh_from_cam_xyzw[1],
        );
        self.trajectory_point("truth_base", t, &b.r_lvlh_m);
        self.trajectory_point("truth_ee", t, &e.r_lvlh_m);
        if t.is_multiple_of(10 * TRAJECTORY_POINT_NS) {
            self.at(t);
            let s = ts.sun_dir_lvlh.map(|x| (3.0 * x) as f32);
            self.rec
                .log(
                    "/world/sun",
                    &Arrows3D::from_vectors([s])
                        .with_colors([[255, 200, 0]])
                        .with_labels([if ts.in_shadow != 0 {
                            "Sun (eclipse)"
                        } else {
                            "Sun"
                        }]),
                )
                .map_err(rr)?;
        }
        if self
            .last_redraw_ns
            .is_none_or(|l| t >= l + TRAJECTORY_REDRAW_NS)
        {
            self.last_redraw_ns = Some(t);
            self.at(t);
            for (name, tr) in &self.trajectories {
                let color = if name.starts_with("truth") {
                    COLOR_TRUTH
                } else {
                    COLOR_EST
                };
                self.rec
                    .log(
                        format!("/world/trajectory/{name}"),
                        &LineStrips3D::new([tr.points.clone()]).with_colors([color]),
                    )
                    .map_err(rr)?;
            }
        }
        Ok(())
    }

    /// A commands sample (every 0.1 s).
    pub fn commands(&mut self, c: &Commands) {
        let t = c.header.t_sim_ns;
        if !t.is_multiple_of(SCENE_PERIOD_NS) {
            return;
        }
        let w: Vec<f64> = c
            .torque_base_body_nm
            .iter()
            .chain(&c.force_base_body_n)
            .copied()
            .collect();
        self.push(
            "/commands/base_wrench",
            &["τx", "τy", "τz", "Fx", "Fy", "Fz"],
            Style::Lines,
            t,
            &w,
        );
        let n = (c.n_joints as usize).min(c.tau_joint_nm.len());
        let names: Vec<String> = (1..=n).map(|j| format!("joint {j}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        self.push(
            "/commands/joint_torque",
            &names,
            Style::Lines,
            t,
            &c.tau_joint_nm[..n],
        );
        // the controller's mode (0 open loop, 1 closed loop, 2 hold) and its mission clock
        self.push(
            "/commands/control",
            &["mode", "mission clock lag s"],
            Style::Lines,
            t,
            &[c.mode as f64, t as f64 * 1e-9 - c.mission_time_s],
        );
    }

    /// An encoder reading (every 0.1 s).
    pub fn joints(&mut self, j: &JointReadings) {
        let t = j.header.t_sim_ns;
        if !t.is_multiple_of(SCENE_PERIOD_NS) {
            return;
        }
        let n = (j.n_joints as usize).min(j.q_link_rad.len());
        let deg: Vec<f64> = j.q_link_rad[..n].iter().map(|x| x.to_degrees()).collect();
        let names: Vec<String> = (1..=n).map(|k| format!("joint {k}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        self.push("/joints/angle", &names, Style::Lines, t, &deg);
    }

    /// A feature frame: measured pixels in the camera views, visible markers per camera.
    pub fn frame(
        &mut self,
        h: &FeatureFrameHeader,
        features: &[Feature],
    ) -> Result<(), RecordingError> {
        let t = h.header.t_sim_ns;
        let mut count = [0.0; N_CAMERAS];
        self.at(t);
        for (c, name) in CAMERAS.iter().enumerate() {
            let mine: Vec<&Feature> = features
                .iter()
                .filter(|f| f.camera as usize == c && f.u_px.is_finite() && f.v_px.is_finite())
                .collect();
            count[c] = features.iter().filter(|f| f.camera as usize == c).count() as f64;
            self.rec
                .log(
                    format!("/world/cameras/{name}/measured"),
                    &Points2D::new(mine.iter().map(|f| [f.u_px as f32, f.v_px as f32]))
                        .with_labels(mine.iter().map(|f| format!("m{}", f.marker_id)))
                        // corners tens of pixels apart in a view a few hundred wide: the
                        // labels on hover, only the gated features' shown
                        .with_show_labels(false)
                        .with_radii([6.0])
                        .with_colors([COLOR_TRUTH]),
                )
                .map_err(rr)?;
        }
        self.push(
            "/markers/visible",
            &["base camera", "EE camera"],
            Style::Lines,
            t,
            &count,
        );
        Ok(())
    }

    /// A preview frame (the image chain): each camera's image, as the binned JPEG file the
    /// extractor made of what it read, scaled back onto the camera's pixels under that camera
    /// view's detections.
    pub fn preview(&mut self, h: &PreviewHeader, jpeg: &[u8]) -> Result<(), RecordingError> {
        self.at(h.header.t_sim_ns);
        for (c, name) in CAMERAS.iter().enumerate() {
            let r = h.jpeg_range(c);
            if r.is_empty() {
                continue;
            }
            if self.preview_binning[c] != h.binning[c] {
                self.preview_binning[c] = h.binning[c];
                self.rec
                    .log_static(
                        format!("/world/cameras/{name}/image"),
                        &Transform3D::from_scale(h.binning[c] as f32),
                    )
                    .map_err(rr)?;
            }
            self.rec
                .log(
                    format!("/world/cameras/{name}/image"),
                    &EncodedImage::from_file_contents(jpeg[r].to_vec())
                        .with_media_type(MediaType::JPEG),
                )
                .map_err(rr)?;
        }
        Ok(())
    }

    /// Keeps a frame's measured pixels for the overlays of its update (also frames a
    /// restarted logger does not log again).
    pub fn remember_frame(&mut self, t_ns: u64, features: &[Feature]) {
        self.frames.push_back((t_ns, features.to_vec()));
        while self.frames.len() > 8 {
            self.frames.pop_front();
        }
    }

    /// An estimate evaluated against the truth: its frames in the scene, errors and ±3σ
    /// envelopes, NIS.
    pub fn row(&mut self, r: &Row) {
        let t = r.t_ns;
        for (path, traj, b) in [
            ("/world/est/base", "est_base", &r.est.base),
            ("/world/est/ee", "est_ee", &r.est.ee),
        ] {
            let p: [f64; 3] = b.r_lvlh.into();
            let q = b.q_lvlh_from_body.coords;
            self.push_transform(path, t, &p, &[q[0], q[1], q[2], q[3]]);
            self.trajectory_point(traj, t, &p);
        }
        let e = smsnav_evaluation::summary::error_state(r, &self.info.grp);
        let deg = self.info.rad_per_grp.to_degrees();
        let quantities = [
            ("position", smsnav_msgs::error_state::BASE_POSITION, 1e3),
            ("attitude", smsnav_msgs::error_state::BASE_ATTITUDE, deg),
            ("velocity", smsnav_msgs::error_state::BASE_VELOCITY, 1e3),
            (
                "rate",
                smsnav_msgs::error_state::BASE_RATE,
                1f64.to_degrees(),
            ),
        ];
        let kin = smsnav_evaluation::summary::body_errors(
            &r.truth.ee,
            &r.kin_ee.translation.vector,
            &r.kin_ee.rotation,
        );
        for (b, body) in ["base", "ee"].into_iter().enumerate() {
            for (q, off, k) in quantities {
                let i0 = off + b * smsnav_msgs::error_state::EE_ATTITUDE;
                let x: [f64; 3] = std::array::from_fn(|a| e[i0 + a] * k);
                let s: [f64; 3] = std::array::from_fn(|a| r.sigma3[i0 + a] * k);
                let v = [x[0], x[1], x[2], s[0], s[1], s[2], -s[0], -s[1], -s[2]];
                self.push(
                    &format!("/errors/{body}/{q}"),
                    &[
                        "x", "y", "z", "+3σ x", "+3σ y", "+3σ z", "−3σ x", "−3σ y", "−3σ z",
                    ],
                    Style::Lines,
                    t,
                    &v,
                );
                let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
                let s3 = s.iter().map(|v| v * v).sum::<f64>().sqrt();
                let path = format!("/norms/{body}/{q}");
                match (body, q) {
                    ("ee", "position") => self.push(
                        &path,
                        &["‖error‖", "3σ", "kinematic ‖error‖"],
                        Style::Lines,
                        t,
                        &[norm, s3, kin.0 * 1e3],
                    ),
                    ("ee", "attitude") => self.push(
                        &path,
                        &["‖error‖", "3σ", "kinematic ‖error‖"],
                        Style::Lines,
                        t,
                        &[norm, s3, kin.1.to_degrees()],
                    ),
                    _ => self.push(&path, &["‖error‖", "3σ"], Style::Lines, t, &[norm, s3]),
                }
            }
        }
        if r.flags & smsnav_msgs::EST_FLAG_UPDATED != 0 && r.n_measurements > 0 {
            use smsnav_nav::usque::{Z_975, chi2_quantile};
            let n = f64::from(r.n_measurements);
            self.push(
                "/nis",
                &["NIS", "2.5 %", "97.5 %"],
                Style::Lines,
                t,
                &[r.nis, chi2_quantile(n, -Z_975), chi2_quantile(n, Z_975)],
            );
        }
        self.rows += 1;
    }

    /// An update's innovations: predicted and gated pixels in the camera views, innovations
    /// per marker.
    pub fn innovations(
        &mut self,
        h: &InnovationHeader,
        items: &[Innovation],
    ) -> Result<(), RecordingError> {
        let t = h.header.t_sim_ns;
        let frame = self
            .frames
            .iter()
            .find(|(tf, _)| *tf == t)
            .map(|(_, f)| f.clone())
            .unwrap_or_default();
        self.at(t);
        for (c, name) in CAMERAS.iter().enumerate() {
            let mut predicted = Vec::new();
            let mut gated = Vec::new();
            for i in items.iter().filter(|i| i.camera as usize == c) {
                let Some(f) = frame
                    .iter()
                    .find(|f| f.camera == i.camera && f.marker_id == i.marker_id)
                else {
                    continue;
                };
                let p = [(f.u_px - i.nu_px[0]) as f32, (f.v_px - i.nu_px[1]) as f32];
                if i.accepted == 1 {
                    predicted.push(p);
                } else if f.u_px.is_finite() && f.v_px.is_finite() {
                    gated.push(([f.u_px as f32, f.v_px as f32], i.marker_id));
                }
            }
            self.rec
                .log(
                    format!("/world/cameras/{name}/predicted"),
                    &Points2D::new(predicted)
                        .with_radii([3.0])
                        .with_colors([COLOR_EST]),
                )
                .map_err(rr)?;
            self.rec
                .log(
                    format!("/world/cameras/{name}/gated"),
                    &Points2D::new(gated.iter().map(|g| g.0))
                        .with_labels(gated.iter().map(|g| format!("gated m{}", g.1)))
                        .with_radii([12.0])
                        .with_colors([COLOR_KIN]),
                )
                .map_err(rr)?;
        }
        for i in items.iter().filter(|i| i.accepted == 1) {
            let cam = CAMERAS.get(i.camera as usize).copied().unwrap_or("unknown");
            self.push(
                &format!("/innovations/{cam}/m{}", i.marker_id),
                &["ν_u", "ν_v"],
                Style::Points,
                t,
                &i.nu_px,
            );
        }
        Ok(())
    }

    /// A text event at simulation time `t_ns` (`level`: "INFO", "WARN", "ERROR").
    pub fn event(&mut self, t_ns: u64, level: &str, text: &str) -> Result<(), RecordingError> {
        self.at(t_ns);
        self.rec
            .log("/events", &TextLog::new(text).with_level(level))
            .map_err(rr)
    }

    /// Sends the buffered series and transforms as columns and waits until the file holds
    /// everything logged so far (a killed logger loses at most what came after).
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        for (path, s) in &mut self.series {
            if !s.styled {
                let names = s.names.clone();
                let colors: Vec<[u8; 3]> = match names.len() {
                    9 => {
                        let axes = [[214, 39, 40], [44, 160, 44], [31, 119, 180]];
                        let light = axes.map(|c| c.map(|x: u8| x / 2 + 110));
                        [axes, light, light].concat()
                    }
                    2 if s.style == Style::Lines => vec![COLOR_ERROR, COLOR_SIGMA],
                    3 if names[1].contains('σ') => vec![COLOR_ERROR, COLOR_SIGMA, COLOR_SIGMA],
                    3 if names[2].starts_with("kinematic") => {
                        vec![COLOR_ERROR, COLOR_SIGMA, COLOR_KIN]
                    }
                    _ => Vec::new(),
                };
                match s.style {
                    Style::Lines => {
                        let mut l = SeriesLines::new().with_names(names);
                        if !colors.is_empty() {
                            l = l.with_colors(colors);
                        }
                        self.rec.log_static(path.as_str(), &l).map_err(rr)?;
                    }
                    Style::Points => {
                        self.rec
                            .log_static(
                                path.as_str(),
                                &SeriesPoints::new()
                                    .with_names(names)
                                    .with_marker_sizes([2.0]),
                            )
                            .map_err(rr)?;
                    }
                }
                s.styled = true;
            }
            if s.times_ns.is_empty() {
                continue;
            }
            let n = s.times_ns.len();
            let times = TimeColumn::new_duration_nanos(TIMELINE, s.times_ns.drain(..));
            let cols = Scalars::new(s.values.drain(..))
                .columns(std::iter::repeat_n(s.width, n))
                .map_err(rr)?;
            self.rec
                .send_columns(path.as_str(), [times], cols)
                .map_err(rr)?;
        }
        for (path, s) in &mut self.transforms {
            if s.times_ns.is_empty() {
                continue;
            }
            let times = TimeColumn::new_duration_nanos(TIMELINE, s.times_ns.drain(..));
            let cols = Transform3D::update_fields()
                .with_many_translation(s.translations.drain(..))
                .with_many_quaternion(s.rotations.drain(..).map(Quaternion::from_xyzw))
                .columns_of_unit_batches()
                .map_err(rr)?;
            self.rec.send_columns(*path, [times], cols).map_err(rr)?;
        }
        self.rec.flush_blocking().map_err(rr)
    }

    /// Flushes and closes the segment (the footer is written when the stream drops).
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.flush()?;
        drop(self.rec);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// Angle between where the eye looks and `p`, deg.
    fn off_axis_deg(eye: &Eye, p: Vector3<f64>) -> f64 {
        let e = Vector3::from(eye.position_m);
        let look = Vector3::from(eye.look_target_m) - e;
        look.angle(&(p - e)).to_degrees()
    }

    #[test]
    fn the_eye_sees_the_target_and_the_chaser_from_beside_them() {
        // the default approach, one from straight above (the closed loop's), one along-track
        for (start, end) in [
            ([-19.0, 3.0, 5.0], [-11.5, 1.8, 3.0]),
            ([-1.0, 0.5, -16.0], [0.0, 0.0, -4.8]),
            ([-30.0, 0.0, 0.0], [-5.0, 0.0, 0.0]),
        ] {
            let eye = Eye::framing(start, end);
            let range = Vector3::from(start).norm().max(Vector3::from(end).norm());
            for p in [Vector3::zeros(), start.into(), end.into()] {
                // the default layout's 3D view spans ≈ ±54° across (measured on a screenshot)
                let a = off_axis_deg(&eye, p);
                assert!(
                    a < 50.0,
                    "{p:?} {a:.1}° off the view's axis for {start:?} → {end:?}"
                );
            }
            // nearer the target than the chaser is: the target is no speck
            let to_target = Vector3::from(eye.position_m).norm();
            assert!(to_target < range, "{to_target:.1} m from the target");
            assert!(eye.position_m.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn the_blueprint_carries_the_3d_view_s_eye_in_its_own_store() {
        use rerun::external::re_sdk_types::blueprint::archetypes::{EyeControls3D, ViewBlueprint};
        use rerun::log::{Chunk, LogMsg};
        let eye = Eye::framing([-19.0, 3.0, 5.0], [-11.5, 1.8, 3.0]);
        let (msgs, activation) = blueprint_messages(&blueprint(), VIEW_NAMES[0], &eye).unwrap();
        assert!(activation.make_active && activation.make_default);
        let mut views_3d = Vec::new();
        let mut eyes = Vec::new();
        for m in &msgs {
            assert_eq!(
                m.store_id(),
                &activation.blueprint_id,
                "one blueprint store"
            );
            let LogMsg::ArrowMsg(_, arrow) = m else {
                continue;
            };
            let chunk = Chunk::from_arrow_msg(arrow).unwrap();
            let class = ViewBlueprint::descriptor_class_identifier().component;
            if chunk
                .iter_component::<rerun::blueprint::components::ViewClass>(class)
                .any(|c| c.as_slice().iter().any(|c| c.as_str() == "3D"))
            {
                views_3d.push(chunk.entity_path().clone());
            }
            let target = EyeControls3D::descriptor_look_target().component;
            for t in chunk.iter_component::<rerun::components::Position3D>(target) {
                eyes.push((chunk.entity_path().clone(), t.as_slice()[0]));
            }
        }
        assert_eq!(views_3d.len(), 1);
        assert_eq!(eyes.len(), 1);
        let (path, look) = &eyes[0];
        assert_eq!(path, &views_3d[0].join(&"EyeControls3D".into()));
        assert_eq!(look.0.0, f3(&eye.look_target_m));
        // a view the blueprint does not have is an error, not a silent default
        assert!(blueprint_messages(&blueprint(), "no such view", &eye).is_err());
    }
}
