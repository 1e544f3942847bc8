//! One filter cycle (the unit of cost): 1 s of sigma-point propagation through the
//! manipulator dynamics + an update with 16 features (all 8 markers in both cameras), on the
//! default scenario's models and inputs. Also the same cycle with every sigma point running
//! its own forward dynamics, to show what sharing the dynamics saves, and the calibrated
//! filter's (`filter.calibration = "estimate"`: base + 28 calibration states, 81 sigma
//! points, the EE through the arm's kinematics), also with the camera mounts' 12 states
//! (`filter.camera_mount_states`: 52 states, 105 sigma points).

use criterion::{Criterion, criterion_group, criterion_main};
use smsnav_msgs::{FLAG_END_OF_RUN, Feature};
use smsnav_nav::inputs::Inputs;
use smsnav_nav::measurement::FeatureId;
use smsnav_pipeline::EncoderStep;
use smsnav_pipeline::truth::TruthRun;

fn setup() -> (smsnav_config::Scenario, Inputs, Vec<Feature>) {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let s = smsnav_config::Scenario::load(&path).unwrap();
    let mut truth = TruthRun::new(&s, smsnav_plant::Options::default()).unwrap();
    let mut enc = EncoderStep::new(&s);
    let mut inputs = Inputs::new(7);
    while let Some(x) = truth.next_sample() {
        let (_, ts, c, _) = x.unwrap();
        if ts.header.t_sim_ns > 1_000_000_000 {
            break;
        }
        let last = ts.header.flags & FLAG_END_OF_RUN != 0;
        inputs.push_commands(&c).unwrap();
        if let Some(j) = enc.on_truth(&ts, last).unwrap() {
            inputs.push_joints(&j).unwrap();
        }
    }
    // 16 features: every marker in both cameras, as the planned state at 1 s would see them
    let filter = smsnav_runner::initial_filter(&s, 0).unwrap();
    let ids: Vec<FeatureId> = (0..2)
        .flat_map(|c| {
            (0..8).map(move |m| FeatureId {
                camera: c,
                marker: m,
            })
        })
        .collect();
    let mut px = vec![0.0; 32];
    filter.model().predict(filter.state(), 1.0, &ids, &mut px);
    let features = ids
        .iter()
        .enumerate()
        .map(|(k, id)| Feature {
            camera: id.camera,
            marker_id: id.marker,
            u_px: px[2 * k] + 0.7,
            v_px: px[2 * k + 1] - 0.4,
            cov_px2: [0.0; 3],
        })
        .collect();
    (s, inputs, features)
}

fn bench(c: &mut Criterion) {
    let (s, inputs, features) = setup();
    let mut g = c.benchmark_group("filter_cycle");
    g.sample_size(30);
    let mut calibrated = s.clone();
    calibrated.file.filter.calibration = smsnav_config::CalibrationMode::Estimate;
    let mut mounts = calibrated.clone();
    mounts.file.filter.camera_mount_states = true;
    for (name, share, s) in [
        ("usque_1s_16_features", true, &s),
        ("usque_1s_16_features_unshared", false, &s),
        ("usque_calibrated_1s_16_features", true, &calibrated),
        ("usque_calibrated_mounts_1s_16_features", true, &mounts),
    ] {
        g.bench_function(name, |b| {
            b.iter_batched(
                || {
                    let f = smsnav_runner::initial_filter(s, 0).unwrap();
                    let mut cfg = f.config().clone();
                    cfg.share_dynamics = share;
                    cfg.output_period_ns = 0;
                    smsnav_nav::Filter::new(
                        cfg,
                        f.model().clone(),
                        0,
                        *f.state(),
                        &f.covariance24(),
                    )
                },
                |mut f| {
                    let mut out = Vec::new();
                    f.step(1_000_000_000, &inputs, &features, &mut out).unwrap()
                },
                criterion::BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
