//! Real-time factor of the truth plant, default scenario, one core: simulated seconds per
//! wall-clock second, with its flight software (guidance, control: the in-process run) and
//! alone under recorded commands (the truth process's work); flexible-joint multibody, orbit;
//! no IPC.

use criterion::{Criterion, criterion_group, criterion_main};
use smsnav_gnc::Controller;
use smsnav_plant::{Options, Plant};

/// The plant and its open-loop flight software, one truth sample on.
fn sample(plant: &mut Plant, control: &mut Controller) {
    plant.advance_sample().unwrap();
    let o = plant.output();
    let cmd = control.command(o.t_ns).unwrap();
    plant.apply(cmd).unwrap();
    std::hint::black_box(o);
}

fn flown(scenario: &smsnav_config::Scenario) -> (Plant, Controller) {
    let mut plant = Plant::new(scenario, Options::default()).unwrap();
    let mut control = Controller::new(scenario, plant.nominal_model(), true).unwrap();
    plant.apply(control.command(0).unwrap()).unwrap();
    (plant, control)
}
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
            let (mut plant, mut control) = flown(&scenario);
            let t0 = Instant::now();
            for _ in 0..samples {
                sample(&mut plant, &mut control);
            }
            sim / t0.elapsed().as_secs_f64()
        })
        .collect();
    factors.sort_by(f64::total_cmp);
    println!(
        "default scenario, 600 s, 5 passes, plant and its flight software (in-process): real-time factor median {:.0}x (min {:.0}x, max {:.0}x)",
        factors[2], factors[0], factors[4]
    );
    // the truth process's share: the plant alone under the commands the controller process
    // computed (recorded once)
    let nominal = Plant::new(&scenario, Options::default()).unwrap();
    let mut control = Controller::new(&scenario, nominal.nominal_model(), true).unwrap();
    let commands: Vec<_> = (0..=samples)
        .map(|k| control.command(k * scenario.truth_period_ns).unwrap())
        .collect();
    let mut alone: Vec<f64> = (0..5)
        .map(|_| {
            let mut plant = Plant::new(&scenario, Options::default()).unwrap();
            let t0 = Instant::now();
            for c in &commands[..samples as usize] {
                plant.advance_with(c.clone()).unwrap();
                std::hint::black_box(plant.output());
            }
            sim / t0.elapsed().as_secs_f64()
        })
        .collect();
    alone.sort_by(f64::total_cmp);
    println!(
        "default scenario, 600 s, 5 passes, the plant alone under recorded commands (the truth process): real-time factor median {:.0}x (min {:.0}x, max {:.0}x)",
        alone[2], alone[0], alone[4]
    );
    // and criterion's view of one truth sample (10 integration steps + one control update + output)
    let (mut plant, mut control) = flown(&scenario);
    c.bench_function("plant: one 10 ms truth sample (default scenario)", |b| {
        b.iter(|| sample(&mut plant, &mut control))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
