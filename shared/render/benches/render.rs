//! Cost of one camera frame of the image chain on one core: the renderer and the marker
//! extractor on the EE camera's view at ≈ 9 m (the target's rectangle ≈ 660 × 640 px, three
//! faces lit, six markers: the default run's late frames are 750 × 600 at 450–600 s) and at
//! ≈ 4.5 m (1340 × 1130 px, closer than the default run comes).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use smsnav_render::{Renderer, look_at};
use smsnav_sensors::{Scene, TargetBox};
use smsnav_vision::extract::Extractor;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/images.toml");
    let scenario = smsnav_config::Scenario::load(&path).expect("configs/images.toml");
    let renderer = Renderer::new(&scenario);
    let [w, h] = renderer.intrinsics(1).size_px;
    let target = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7);
    let boxed = TargetBox {
        half_size_m: renderer.layout().half_size_m,
    };
    let sun = Vector3::new(0.6, 0.5, 0.62).normalize();
    let mut extractor = Extractor::new(renderer.layout().clone(), w, h).expect("extractor");
    for (name, eye) in [
        ("9 m (the run's late frames)", Vector3::new(7.2, 4.0, 3.4)),
        ("4.5 m", Vector3::new(3.6, 2.0, 1.7)),
    ] {
        let camera = look_at(&eye, &Vector3::zeros(), &Vector3::z());
        let scene = Scene {
            camera: &camera,
            target: &target,
            target_box: &boxed,
            sun_dir: &sun,
            in_shadow: false,
            occluders: &[],
        };
        let mut out = vec![0u8; (w * h) as usize];
        let mut frame = 0u64;
        let mut render = |out: &mut [u8]| {
            frame += 1;
            renderer
                .render(
                    1,
                    frame,
                    frame * 1_000_000_000,
                    &scene,
                    &Vector3::zeros(),
                    out,
                )
                .expect("render")
        };
        let (_, stats) = render(&mut out);
        let found = extractor.extract(&out).expect("extract").features.len();
        let roi = stats.roi;
        eprintln!(
            "EE camera, {name}: ROI {} × {} px, {} edge pixels, {found} markers extracted",
            roi[2] - roi[0],
            roi[3] - roi[1],
            stats.edge_pixels
        );
        c.bench_function(&format!("render EE camera, {name}"), |b| {
            b.iter(|| black_box(render(&mut out)))
        });
        c.bench_function(&format!("extract EE camera, {name}"), |b| {
            b.iter(|| black_box(extractor.extract(&out).expect("extract").features.len()))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
