//! `smsnav dynamics`: the multibody library behind a JSON interface, for oracles (Pinocchio) and
//! other tools. Thin: parsing and printing only; every number comes from `smsnav-multibody`.

use anyhow::{Context as _, anyhow, bail};
use nalgebra::{
    DMatrix, Isometry3, Matrix6xX, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6,
};
use serde::{Deserialize, Serialize};
use smsnav_multibody::{BaseKind, Force, Model, State, Workspace};
use smsnav_runtime::ProcessError;
use std::io::Read;
use std::path::PathBuf;

/// Conventions of the JSON interface (shown in --help).
pub const CONVENTIONS: &str = "\
Input (stdin or --input): {\"states\": [STATE...], \"jacobians\": [{\"frame\": NAME}...]}
  STATE = {
    \"base_position_m\": [x, y, z],          base frame origin in the world
    \"base_quaternion_xyzw\": [x, y, z, w],  world_from_base (Hamilton, scalar last)
    \"base_twist\": [wx, wy, wz, vx, vy, vz], angular velocity and velocity of the base frame
                                             origin, both in BASE axes (rad/s, m/s)
    \"q\": [...], \"qd\": [...],             joints, in the order of \"joint_names\" (depth-first)
    \"tau\": [...],                          generalized forces for FD: [n_b (3), f_b (3), joints]
                                             (base wrench in base axes about the base origin)
    \"base_acc\": [6], \"qdd\": [...],       accelerations for ID (optional; default zero)
    \"fext\": [{\"body\": LINK, \"wrench\": [nx, ny, nz, fx, fy, fz]}]  optional; body frame
                                             coordinates, about the body frame origin
  }
  For --base fixed the base pose places the fixed root in the world (gravity acts in world
  axes), the base twist and base_acc are ignored, and tau has only the joint entries.
Output: {\"joint_names\": [...], \"nv\": N, \"results\": [{
    \"fd\": {\"base_acc\": [6], \"qdd\": [...]},   base_acc = d/dt of base_twist (base axes)
    \"id\": {\"tau\": [...]},                     generalized forces for base_acc, qdd, fext
    \"h\": [[...]...],                            generalized inertia matrix, row-major
    \"bias\": [...],                              C(q,u)u (+ gravity), no fext
    \"jacobians\": [{\"frame\": NAME, \"j\": 6 rows of N, \"jdot_u\": [6]}]
       [angular; linear] velocity of the frame ORIGIN in WORLD axes = j·u, u = [base_twist; qd];
       jdot_u is the bias acceleration of that point at zero generalized acceleration
  }]}
Pinocchio's FreeFlyer uses [linear; angular] halves in the same local frame: swap the halves of
base_twist, base_acc and the base wrench. Gravity is zero unless --gravity is given (orbital
gravity enters as fext). A base quaternion must have a norm within [0.5, 2]: it is normalized,
and a zero or non-finite one is refused (exit 2).";

#[derive(clap::Args)]
#[command(after_long_help = CONVENTIONS)]
pub struct DynamicsArgs {
    /// URDF file of the robot.
    #[arg(long)]
    pub urdf: PathBuf,
    /// floating (6-DOF free base) or fixed.
    #[arg(long, default_value = "floating", value_parser = ["floating", "fixed"])]
    pub base: String,
    /// Read the states from this file instead of stdin.
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Uniform gravity in world axes, m/s², as gx,gy,gz (default 0: free-floating spacecraft).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub gravity: Option<Vec<f64>>,
    /// Armature per joint (reflected rotor inertia J_m N²), kg·m², as a1,a2,… in joint order.
    #[arg(long, value_delimiter = ',')]
    pub armature: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    states: Vec<StateIn>,
    #[serde(default)]
    jacobians: Vec<JacobianRequest>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JacobianRequest {
    frame: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateIn {
    #[serde(default)]
    base_position_m: [f64; 3],
    #[serde(default = "identity_xyzw")]
    base_quaternion_xyzw: [f64; 4],
    #[serde(default)]
    base_twist: [f64; 6],
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    #[serde(default)]
    base_acc: [f64; 6],
    #[serde(default)]
    qdd: Option<Vec<f64>>,
    #[serde(default)]
    fext: Vec<ExternalWrench>,
}

fn identity_xyzw() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExternalWrench {
    body: String,
    wrench: [f64; 6],
}

#[derive(Serialize)]
struct Output {
    joint_names: Vec<String>,
    nv: usize,
    results: Vec<StateOut>,
}

#[derive(Serialize)]
struct StateOut {
    fd: Fd,
    id: Id,
    h: Vec<Vec<f64>>,
    bias: Vec<f64>,
    jacobians: Vec<JacobianOut>,
}

#[derive(Serialize)]
struct Fd {
    base_acc: [f64; 6],
    qdd: Vec<f64>,
}

#[derive(Serialize)]
struct Id {
    tau: Vec<f64>,
}

#[derive(Serialize)]
struct JacobianOut {
    frame: String,
    j: Vec<Vec<f64>>,
    jdot_u: [f64; 6],
}

pub fn run(a: &DynamicsArgs) -> Result<(), ProcessError> {
    let base = if a.base == "fixed" {
        BaseKind::Fixed
    } else {
        BaseKind::Floating
    };
    let mut model =
        Model::from_urdf_file(&a.urdf, base).map_err(|e| ProcessError::BadInput(e.to_string()))?;
    if let Some(g) = &a.gravity {
        if g.len() != 3 || g.iter().any(|x| !x.is_finite() || x.abs() > 1e3) {
            return Err(ProcessError::BadInput(format!(
                "--gravity = {g:?}: allowed three finite components within ±1000 m/s²"
            )));
        }
        model.gravity_world = Vector3::new(g[0], g[1], g[2]);
    }
    if let Some(a) = &a.armature {
        if a.len() != model.n_joints() || a.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(ProcessError::BadInput(format!(
                "--armature = {a:?}: allowed {} finite values >= 0 (one per joint)",
                model.n_joints()
            )));
        }
        model.armature = a.clone();
    }
    let mut text = String::new();
    match &a.input {
        Some(p) => {
            text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?
        }
        None => {
            std::io::stdin()
                .read_to_string(&mut text)
                .context("reading stdin")?;
        }
    }
    let input: Input = serde_json::from_str(&text)
        .map_err(|e| ProcessError::BadInput(format!("input JSON: {e}")))?;
    let out = evaluate(&model, &input).map_err(|e| ProcessError::BadInput(format!("{e:#}")))?;
    println!("{}", serde_json::to_string(&out).context("serializing")?);
    Ok(())
}

fn evaluate(model: &Model, input: &Input) -> anyhow::Result<Output> {
    let (n, nv) = (model.n_joints(), model.nv());
    let mut ws = Workspace::new(model);
    let frames: Vec<(String, usize, Vector3<f64>)> = input
        .jacobians
        .iter()
        .map(|r| {
            let k = model
                .frame_index(&r.frame)
                .ok_or_else(|| anyhow!("jacobians: unknown frame {:?}", r.frame))?;
            let f = &model.frames[k];
            Ok((
                r.frame.clone(),
                f.body,
                f.body_from_frame.translation.vector,
            ))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut results = Vec::with_capacity(input.states.len());
    for (i, s) in input.states.iter().enumerate() {
        let ctx = |what: &str| format!("states[{i}].{what}");
        for (what, len, want) in [
            ("q", s.q.len(), n),
            ("qd", s.qd.len(), n),
            ("tau", s.tau.len(), nv),
        ] {
            if len != want {
                bail!("{}: length {len}, expected {want}", ctx(what));
            }
        }
        let [x, y, z, w] = s.base_quaternion_xyzw;
        let norm = (x * x + y * y + z * z + w * w).sqrt();
        if !(0.5..=2.0).contains(&norm) {
            bail!(
                "{} = {:?}: norm {norm}, allowed [0.5, 2] (normalized before use)",
                ctx("base_quaternion_xyzw"),
                s.base_quaternion_xyzw
            );
        }
        let pose = Isometry3::from_parts(
            Translation3::from(Vector3::from(s.base_position_m)),
            UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)),
        );
        let twist = Vector6::from(s.base_twist);
        let st = State {
            base_pose: &pose,
            base_twist: &twist,
            q: &s.q,
            qd: &s.qd,
        };
        let mut fext = vec![
            Force::zeros();
            if s.fext.is_empty() {
                0
            } else {
                model.bodies.len()
            }
        ];
        for e in &s.fext {
            let b = model
                .bodies
                .iter()
                .position(|b| b.name == e.body)
                .ok_or_else(|| {
                    anyhow!(
                        "{}: {:?} is not a body (fixed links are merged into their parent)",
                        ctx("fext"),
                        e.body
                    )
                })?;
            fext[b] += Force::from(e.wrench);
        }
        let (mut a0, mut qdd) = (Vector6::zeros(), vec![0.0; n]);
        ws.aba(model, &st, &s.tau, &fext, &mut a0, &mut qdd)?;
        let id_qdd = s.qdd.clone().unwrap_or_else(|| vec![0.0; n]);
        if id_qdd.len() != n {
            bail!("{}: length {}, expected {n}", ctx("qdd"), id_qdd.len());
        }
        let mut tau_id = vec![0.0; nv];
        ws.rnea(
            model,
            &st,
            &Vector6::from(s.base_acc),
            &id_qdd,
            &fext,
            &mut tau_id,
        )?;
        let mut h = DMatrix::zeros(nv, nv);
        ws.crba(model, &st, &mut h)?;
        let mut bias = vec![0.0; nv];
        ws.bias_forces(model, &st, &mut bias)?;
        ws.kinematics(model, &st)?;
        let mut jacobians = Vec::with_capacity(frames.len());
        let mut j = Matrix6xX::zeros(nv);
        for (name, body, point) in &frames {
            ws.point_jacobian(model, *body, point, &mut j);
            let jdot_u = ws.point_bias_acceleration(model, *body, point);
            jacobians.push(JacobianOut {
                frame: name.clone(),
                j: (0..6).map(|r| j.row(r).iter().copied().collect()).collect(),
                jdot_u: jdot_u.into(),
            });
        }
        results.push(StateOut {
            fd: Fd {
                base_acc: a0.into(),
                qdd,
            },
            id: Id { tau: tau_id },
            h: (0..nv)
                .map(|r| h.row(r).iter().copied().collect())
                .collect(),
            bias,
            jacobians,
        });
    }
    Ok(Output {
        joint_names: model.joint_names().iter().map(|s| s.to_string()).collect(),
        nv,
        results,
    })
}
