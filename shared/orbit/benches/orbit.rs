//! Cost of the calls the truth model makes for every link at every integration step.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use smsnav_orbit::{Elements, Gravity, LvlhFrame, gravity_wrench, relative_accel};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let g = Gravity {
        mu_m3_s2: 3.986004418e14,
        radius_m: 6378137.0,
        j2: 1.08262668e-3,
    };
    let (r, v) = Elements {
        a_m: 6878137.0,
        e: 0.0,
        i_rad: 0.9,
        raan_rad: 0.0,
        argp_rad: 0.0,
        nu_rad: 0.3,
    }
    .to_state(g.mu_m3_s2);
    let frame = LvlhFrame::from_gravity(&g, &r, &v).unwrap();
    let rho = Vector3::new(-15.0, 2.0, 4.0);
    let rho_dot = Vector3::new(0.01, 0.0, -0.002);
    let f = Vector3::zeros();
    c.bench_function("relative_accel (Kepler+J2)", |b| {
        b.iter(|| {
            relative_accel(
                black_box(&frame),
                &g,
                black_box(&r),
                black_box(&rho),
                black_box(&rho_dot),
                &f,
            )
        })
    });
    let inertia = Matrix3::from_diagonal(&Vector3::new(0.9, 0.9, 0.1));
    c.bench_function("gravity_wrench per link (Kepler+J2)", |b| {
        b.iter(|| {
            gravity_wrench(
                black_box(&frame),
                &g,
                black_box(&r),
                black_box(&rho),
                25.0,
                black_box(&inertia),
            )
        })
    });
    c.bench_function("LvlhFrame::from_gravity (once per step)", |b| {
        b.iter(|| LvlhFrame::from_gravity(&g, black_box(&r), black_box(&v)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
