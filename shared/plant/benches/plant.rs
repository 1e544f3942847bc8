//! Real-time factor of the truth plant alone, default scenario, one core: simulated seconds per
//! wall-clock second (guidance, control, flexible-joint multibody, orbit; no IPC).

use criterion::{Criterion, criterion_group, criterion_main};
use smsnav_plant::{Options, Plant};
use std::path::PathBuf;
use std::time::Instant;

fn bench(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    let scenario = smsnav_config::Scenario::load(&path).unwrap();
    // Whole 600 s runs, timed: the machine is shared, so report the median and the spread of
    // five passes as real-time factors (simulated seconds per wall-clock second).
    let samples = scenario.duration_ns / scenario.truth_period_ns;
    let sim = scenario.duration_ns as f64 * 1e-9;
    let mut factors: Vec<f64> = (0..5)
        .map(|_| {
            let mut plant = Plant::new(&scenario, Options::default()).unwrap();
            let t0 = Instant::now();
            for _ in 0..samples {
                plant.advance_sample().unwrap();
                std::hint::black_box(plant.output());
            }
            sim / t0.elapsed().as_secs_f64()
        })
        .collect();
    factors.sort_by(f64::total_cmp);
    println!(
        "default scenario, 600 s, 5 passes: real-time factor median {:.0}x (min {:.0}x, max {:.0}x)",
        factors[2], factors[0], factors[4]
    );
    // and criterion's view of one truth sample (10 integration steps + one control update + output)
    let mut plant = Plant::new(&scenario, Options::default()).unwrap();
    c.bench_function("plant: one 10 ms truth sample (default scenario)", |b| {
        b.iter(|| {
            plant.advance_sample().unwrap();
            std::hint::black_box(plant.output())
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
