//! `smsnav-features`: the image chain's extractor (`sensors.pipeline = "images"`). It reads each
//! image frame of `smsnav-render` where it lies in shared memory (no copy), extracts the
//! markers with their covariances, applies the scenario's feature faults and publishes the
//! feature frame on `FeaturesTopic` — the contract of `smsnav-camera`, so the estimator and
//! the logger need no change. Thin shell: the step is `smsnav_extraction::FeatureStep` (the
//! extractor `smsnav_vision::Extractor`); it links neither the plant nor the renderer.
//!
//! With each feature frame goes the frame's preview for the recording (`PreviewsTopic`: each
//! image as a JPEG file, which the logger puts under the camera views' detections).
//!
//! A frame whose header fails validation (a corrupted header) is refused whole and counted;
//! no feature frame goes out for it (the estimator sees a gap in the sequence).

use clap::Parser;
use smsnav_extraction::{FeatureStep, FrameError, preview};
use smsnav_msgs::topics::{FeaturesTopic, ImagesTopic, PreviewsTopic};
use smsnav_msgs::{ImageFrameHeader, Source};
use smsnav_runtime::inputs::{InputStream, Stream};
use smsnav_runtime::{
    CommonArgs, Context, HealthReporter, ProcessError, Producer, exit_code, follow_inputs,
    init_logging, load_scenario,
};
use std::cell::RefCell;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "smsnav-features",
    version,
    about = "Image chain: markers extracted from the images in shared memory, published as feature frames"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    exit_code(run(&Args::parse()))
}

/// What one image frame gave (its feature frame and preview already published).
enum Extracted {
    Published {
        features: usize,
        preview_bytes: usize,
    },
    Refused(u64, String),
    Failed(String),
}

fn run(args: &Args) -> Result<(), ProcessError> {
    init_logging(&args.common.log_level)?;
    let scenario = load_scenario(&args.common)?;
    let step =
        RefCell::new(FeatureStep::new(&scenario).map_err(|e| anyhow::anyhow!("extractor: {e}"))?);
    let ctx = Context::start("features", &args.common)?;
    let out = Producer::<FeaturesTopic>::create(&ctx.node)?;
    let previews = Producer::<PreviewsTopic>::create(&ctx.node)?;
    let mut reporter = HealthReporter::create(&ctx.node, Source::Features)?;
    let preview_s = std::cell::Cell::new(0.0f64);
    let mut jpeg = Vec::new();
    // the extraction runs while the sample is borrowed from shared memory; the feature frame
    // goes out at once, the preview (for the recording) after it
    let images = Stream::<ImagesTopic, Extracted, _>::create(
        &ctx.node,
        "images",
        |h: &ImageFrameHeader, pixels: &[u8]| {
            let mut s = step.borrow_mut();
            let header = match s.on_frame(h, pixels) {
                Ok(header) => header,
                Err(FrameError::Refused(e)) => {
                    return Extracted::Refused(h.header.seq, e.to_string());
                }
                Err(e) => return Extracted::Failed(e.to_string()),
            };
            if let Err(e) = out.send_with(&header, s.features()) {
                return Extracted::Failed(e.to_string());
            }
            let t0 = std::time::Instant::now();
            let sent = preview(h, pixels, &mut jpeg)
                .and_then(|p| previews.send_with(&p, &jpeg).map_err(|e| e.to_string()));
            preview_s.set(preview_s.get() + t0.elapsed().as_secs_f64());
            match sent {
                Ok(_) => Extracted::Published {
                    features: s.features().len(),
                    preview_bytes: jpeg.len(),
                },
                Err(e) => Extracted::Failed(e),
            }
        },
    )?;
    let (mut frames, mut features, mut refused, mut preview_bytes) = (0u64, 0u64, 0u64, 0u64);
    let followed = follow_inputs(
        &mut reporter,
        scenario.truth_period_ns,
        None,
        &[&images as &dyn InputStream<Extracted>],
        |e| match e {
            Extracted::Published {
                features: n,
                preview_bytes: b,
            } => {
                frames += 1;
                features += n as u64;
                preview_bytes += b as u64;
                Ok(())
            }
            Extracted::Refused(seq, why) => {
                refused += 1;
                tracing::warn!(seq, "image frame refused: {why}");
                Ok(())
            }
            Extracted::Failed(why) => Err(anyhow::anyhow!("features: {why}").into()),
        },
        || {
            out.connect_late_subscribers()?;
            previews.connect_late_subscribers()?;
            Ok(None)
        },
    )?;
    let c = followed.streams[0];
    let s = step.borrow();
    let (m0, x0) = s.timing().ms(0);
    let (m1, x1) = s.timing().ms(1);
    println!(
        "{{\"role\":\"features\",\"images\":{},\"rejected\":{},\"refused\":{refused},\"missed\":{},\"frames\":{frames},\"features\":{features},\"preview_bytes\":{preview_bytes},\"preview_ms\":{:.2},\"extract_ms\":[{m0:.2},{m1:.2}],\"longest_ms\":[{x0:.2},{x1:.2}]}}",
        c.samples,
        c.rejected,
        c.missed,
        1e3 * preview_s.get() / frames.max(1) as f64
    );
    Ok(())
}
