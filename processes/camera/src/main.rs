//! `smsnav-camera`: projects the target's markers into both cameras at their frame rate (1 Hz
//! default) with visibility, noise and the scenario's faults, and publishes one feature frame
//! per frame time, with the truth sample's time. Thin shell: the model is
//! `smsnav_sensors::CameraRig`.

use anyhow::anyhow;
use clap::Parser;
use nalgebra::{Isometry3, Translation3, Vector3};
use smsnav_geometry::quat_from_xyzw;
use smsnav_msgs::topics::FeaturesTopic;
use smsnav_msgs::{
    FLAG_END_OF_RUN, Feature, FeatureFrameHeader, Header, SliceProducer, Source, TruthState,
};
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, exit_code, follow_truth, init_logging,
    load_scenario,
};
use smsnav_sensors::{CameraRig, Truth};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smsnav-camera",
    version,
    about = "Cameras: marker projection, visibility, noise, faults"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Radius of the arm links' capsules for the occlusion check, m.
    #[arg(long, default_value_t = 0.1)]
    link_radius_m: f64,
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

fn pose(r: &[f64; 3], q: &[f64; 4]) -> Result<Isometry3<f64>, ProcessError> {
    let q = quat_from_xyzw(*q).map_err(|e| anyhow!("truth quaternion: {e}"))?;
    Ok(Isometry3::from_parts(
        Translation3::from(Vector3::from(*r)),
        q,
    ))
}

fn features(
    t: &TruthState,
    rig: &mut CameraRig,
    periods: [u64; 2],
    out: &mut Vec<Feature>,
) -> Result<u32, ProcessError> {
    let cameras = [
        pose(&t.r_cam_lvlh_m[0], &t.q_lvlh_from_cam_xyzw[0])?,
        pose(&t.r_cam_lvlh_m[1], &t.q_lvlh_from_cam_xyzw[1])?,
    ];
    let base = pose(&t.base.r_lvlh_m, &t.base.q_lvlh_from_body_xyzw)?;
    let target = quat_from_xyzw(t.q_lvlh_from_target_xyzw).map_err(|e| anyhow!("{e}"))?;
    let sun = Vector3::from(t.sun_dir_lvlh);
    let n = t.n_joints as usize;
    let truth = Truth {
        cameras: &cameras,
        base: &base,
        q_link: &t.q_link_rad[..n],
        target: &target,
        sun_dir: &sun,
        in_shadow: t.in_shadow == 1,
    };
    let t_ns = t.header.t_sim_ns;
    let mut mask = 0u32;
    // both cameras are computed, each publishes only at its own frame times
    let frames = rig.frames(t_ns / periods[0], t_ns, &truth);
    out.clear();
    for (c, frame) in frames.iter().enumerate() {
        if !t_ns.is_multiple_of(periods[c]) {
            continue;
        }
        if frame.delivered {
            mask |= 1 << c;
        }
        out.extend(frame.detections.iter().map(|d| Feature {
            camera: c as u32,
            marker_id: d.marker_id,
            u_px: d.uv.x,
            v_px: d.uv.y,
        }));
    }
    Ok(mask)
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    if !(args.link_radius_m.is_finite() && (0.0..=1.0).contains(&args.link_radius_m)) {
        return Err(ProcessError::BadInput(format!(
            "--link-radius-m = {}: allowed [0, 1]",
            args.link_radius_m
        )));
    }
    let mut rig =
        CameraRig::new(&scenario, args.link_radius_m).map_err(|e| anyhow!("camera rig: {e}"))?;
    let ctx = Context::start("camera", &args.common)?;
    let out = SliceProducer::<FeaturesTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Camera)?;
    let periods = scenario.camera_period_ns;
    let (mut seq, mut total) = (0u64, 0u64);
    let mut buffer = Vec::with_capacity(64);
    let followed = follow_truth(&ctx.node, &mut reporter, |t, last| {
        let t_ns = t.header.t_sim_ns;
        let frame_time = periods.iter().any(|p| t_ns.is_multiple_of(*p));
        if !frame_time && !last {
            return Ok(());
        }
        let mask = if frame_time {
            features(t, &mut rig, periods, &mut buffer)?
        } else {
            buffer.clear();
            0
        };
        let mut header = FeatureFrameHeader {
            header: Header::new(Source::Camera, seq, t_ns),
            n_features: buffer.len() as u32,
            camera_mask: mask,
        };
        if last {
            header.header.flags |= FLAG_END_OF_RUN;
        }
        out.send(&header, &buffer)?;
        seq += 1;
        total += buffer.len() as u64;
        Ok(())
    })?;
    println!(
        "{{\"role\":\"camera\",\"truth\":{},\"frames\":{seq},\"features\":{total}}}",
        followed.samples
    );
    Ok(())
}
