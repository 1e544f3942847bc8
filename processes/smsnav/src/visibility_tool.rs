//! `smsnav visibility`: runs a scenario's truth plant in-process and, at every camera frame,
//! counts the markers each camera sees and why the others are not seen (the paper's Fig. 5).
//! Prints CSV: `t_s,base_visible,ee_visible,` then per camera the rejection counts.

use anyhow::anyhow;
use nalgebra::Vector3;
use smsnav_multibody::{BaseKind, Model, Workspace};
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::Options;
use smsnav_runtime::ProcessError;
use smsnav_sensors::{Intrinsics, Rejection, Scene, TargetBox, arm_capsules, observe};

#[derive(clap::Args)]
pub struct VisibilityArgs {
    /// Scenario file.
    #[arg(default_value = "configs/default.toml")]
    pub config: std::path::PathBuf,
}

const REASONS: [Rejection; 5] = [
    Rejection::BehindCamera,
    Rejection::OutsideImage,
    Rejection::FaceTurnedAway,
    Rejection::Unlit,
    Rejection::OccludedByArm,
];

pub fn run(a: &VisibilityArgs) -> Result<(), ProcessError> {
    let scenario = smsnav_config::Scenario::load(&a.config)?;
    let f = &scenario.file;
    // the plan flown open loop (a closed-loop scenario's plan, without its estimates)
    let mut open = scenario.clone();
    open.file.control.mode = smsnav_config::ControlMode::OpenLoop;
    let mut truth = TruthRun::new(&open, Options::default()).map_err(|e| anyhow!("truth: {e}"))?;
    let nominal = Model::from_urdf_file(&scenario.urdf_path, BaseKind::Floating)
        .map_err(|e| anyhow!("{e}"))?;
    let mut ws = Workspace::new(&nominal);
    let cams = [&f.sensors.cameras.base, &f.sensors.cameras.ee];
    let intr = cams.map(Intrinsics::from_config);
    let target_box = TargetBox {
        half_size_m: Vector3::from(f.target.size_m) / 2.0,
    };
    let markers: Vec<Vector3<f64>> = f
        .target
        .markers
        .iter()
        .map(|m| Vector3::from(m.position_body_m))
        .collect();
    let period = scenario.camera_period_ns[0];
    println!(
        "t_s,base_visible,ee_visible,{}",
        ["base", "ee"]
            .iter()
            .flat_map(|c| REASONS.iter().map(move |r| format!("{c}_{r:?}")))
            .collect::<Vec<_>>()
            .join(",")
    );
    while let Some(sample) = truth.next_sample() {
        let (o, ..) = sample.map_err(|e| anyhow!("truth: {e}"))?;
        if o.t_ns % period != 0 {
            continue;
        }
        let base_pose =
            nalgebra::Isometry3::from_parts(o.base.r_lvlh.into(), o.base.q_lvlh_from_body);
        let capsules = arm_capsules(
            &nominal,
            &mut ws,
            &base_pose,
            &o.q_link,
            scenario.file.chaser.link_radius_m,
        );
        let mut visible = [0usize; 2];
        let mut why = [[0usize; 5]; 2];
        for c in 0..2 {
            let scene = Scene {
                camera: &o.cameras[c],
                target: &o.q_lvlh_from_target,
                target_box: &target_box,
                sun_dir: &o.sun_dir_lvlh,
                in_shadow: o.in_shadow,
                occluders: if cams[c].occlusion_by_arm {
                    &capsules
                } else {
                    &[]
                },
            };
            for m in &markers {
                match observe(&intr[c], cams[c].image_margin_px, &scene, m) {
                    Ok(_) => visible[c] += 1,
                    Err(r) => why[c][REASONS.iter().position(|x| *x == r).unwrap_or(0)] += 1,
                }
            }
        }
        println!(
            "{},{},{},{}",
            o.t_ns / 1_000_000_000,
            visible[0],
            visible[1],
            why.iter()
                .flatten()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
    }
    Ok(())
}
