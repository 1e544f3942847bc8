//! `smsnav render-frames`: runs a scenario's truth in-process through the image chain and
//! writes both cameras' rendered frames at the times asked for as PNG files, with the markers
//! the extractor found and the ones the projected camera reports (CSV beside them).

use anyhow::{Context as _, anyhow};
use smsnav_config::SensorPipeline;
use smsnav_pipeline::CameraStep;
use smsnav_pipeline::truth::TruthRun;
use smsnav_plant::Options;
use smsnav_runtime::ProcessError;
use std::io::Write as _;

#[derive(clap::Args)]
pub struct FramesArgs {
    /// Scenario file (its sensors.pipeline is set to "images").
    #[arg(default_value = "configs/default.toml")]
    pub config: std::path::PathBuf,
    /// Simulation times of the frames, s (camera frame times), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [100.0, 300.0, 500.0])]
    pub times_s: Vec<f64>,
    /// Output directory: frame_<t>_<camera>.png and features.csv.
    #[arg(long, default_value = "runs/frames")]
    pub out: std::path::PathBuf,
}

pub fn run(a: &FramesArgs) -> Result<(), ProcessError> {
    let loaded = smsnav_config::Scenario::load(&a.config)?;
    let mut file = loaded.file.clone();
    file.sensors.pipeline = SensorPipeline::Images;
    file.control.mode = smsnav_config::ControlMode::OpenLoop;
    let scenario = smsnav_config::Scenario::resolve(file, &a.config)?;
    let wanted: Vec<u64> = a.times_s.iter().map(|t| (t * 1e9).round() as u64).collect();
    for (t, ns) in a.times_s.iter().zip(&wanted) {
        if !(0..2).any(|c| ns % scenario.camera_period_ns[c] == 0) || *ns > scenario.duration_ns {
            return Err(ProcessError::BadInput(format!(
                "--times-s {t}: allowed camera frame times within the run (0..={} s)",
                scenario.duration_ns as f64 * 1e-9
            )));
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut truth =
        TruthRun::new(&scenario, Options::default()).map_err(|e| anyhow!("truth: {e}"))?;
    let mut camera = CameraStep::new(&scenario).map_err(|e| anyhow!("cameras: {e}"))?;
    let last = *wanted.iter().max().unwrap_or(&0);
    let csv_path = a.out.join("features.csv");
    let io = |e: std::io::Error| anyhow!("writing {}: {e}", csv_path.display());
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&csv_path).map_err(io)?);
    writeln!(csv, "t_s,camera,marker_id,u_px,v_px,sd_u_px,sd_v_px").map_err(io)?;
    while let Some(sample) = truth.next_sample() {
        let (_, state, ..) = sample.map_err(|e| anyhow!("truth: {e}"))?;
        let t_ns = state.header.t_sim_ns;
        if !wanted.contains(&t_ns) {
            if t_ns > last {
                break;
            }
            continue;
        }
        let Some((_, features)) = camera.on_truth(&state, false).map_err(|e| anyhow!("{e}"))?
        else {
            continue;
        };
        for f in features {
            writeln!(
                csv,
                "{},{},{},{},{},{},{}",
                t_ns as f64 * 1e-9,
                f.camera,
                f.marker_id,
                f.u_px,
                f.v_px,
                f.cov_px2[0].sqrt(),
                f.cov_px2[2].sqrt()
            )
            .map_err(io)?;
        }
        for (c, name) in ["base", "ee"].iter().enumerate() {
            if t_ns % scenario.camera_period_ns[c] != 0 {
                continue;
            }
            let [w, h] = scenario.file.sensors.cameras.base.resolution_px;
            let [w, h] = if c == 0 {
                [w, h]
            } else {
                scenario.file.sensors.cameras.ee.resolution_px
            };
            let img = camera.image(c).expect("the image chain");
            let path = a
                .out
                .join(format!("frame_{:.0}s_{name}.png", t_ns as f64 * 1e-9));
            image::save_buffer(&path, img, w, h, image::ExtendedColorType::L8)
                .map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
            eprintln!("wrote {}", path.display());
        }
    }
    csv.flush().map_err(io)?;
    eprintln!("wrote {}", csv_path.display());
    Ok(())
}
