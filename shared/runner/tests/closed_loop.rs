//! The closed loop in-process (`configs/closed_loop.toml`): the flight software flies the
//! chaser on the estimate, captures the spinning target's handle, and holds while the estimate
//! is missing.

use smsnav_config::Scenario;
use smsnav_runner::run::{ClosedLoopTruth, RunOptions, run, run_with_feedback, with_options};
use smsnav_runner::summary::control_figures;
use std::cell::RefCell;
use std::path::PathBuf;

fn scenario() -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/closed_loop.toml");
    Scenario::load(&p).unwrap()
}

/// Setup: the closed-loop scenario, 600 s, twice. Expected: the controller declares capture
/// during the final approach's last seconds, the true EE then within the scenario's 1 cm and
/// 1° (measured 0.3 mm, 0.01°) and the truth's own capture condition met too; the approach
/// tracked to a few mm; no hold; the second run bit-identical (the loop is deterministic).
#[test]
fn the_closed_loop_captures_the_handle_within_a_centimetre_and_a_degree() {
    let s = scenario();
    let a = run(&s, &RunOptions::default()).unwrap();
    let c = a.control.clone().expect("a closed-loop track");
    let f = control_figures(&c);
    eprintln!("{f:?}");
    let at = f.truth_at_capture.expect("capture declared");
    let t_c = f.captured_s.unwrap();
    assert!((540.0..560.0).contains(&t_c), "capture at {t_c} s");
    assert!(at[0] <= 10.0 && at[1] <= 1.0, "true EE at capture {at:?}");
    let t_truth = f
        .truth_captured_s
        .expect("the truth met the capture condition");
    assert!((t_truth - t_c).abs() < 5.0, "{t_truth} vs {t_c}");
    assert!(f.approach_rms[0] < 5.0 && f.approach_rms[1] < 0.2, "{f:?}");
    assert_eq!(f.hold_s, 0.0);
    // the approach moved the EE 0.4 m down the handle's axis while the target turned
    let first = c.rows.iter().find(|r| r.0 >= c.grasp_times_s[1]).unwrap();
    assert!(first.3[0] > 0.3, "the approach starts 0.4 m off: {first:?}");
    let b = run(&s, &RunOptions::default()).unwrap();
    assert_eq!(b.control, a.control);
    assert_eq!(b.rows, a.rows);
}

/// Setup: the same run with every estimate of 495–505 s (mid-approach) withheld from the
/// controller (the estimator silent). Expected: hold 2.5 s after the last estimate (the
/// scenario's `estimate_silence_s`), resume after two healthy updates once estimates flow
/// again, and capture all the same, later than without the silence, within 1 cm and 1°.
#[test]
fn estimator_silence_holds_the_approach_and_capture_follows_the_resume() {
    let s = with_options(&scenario(), &RunOptions::default());
    let truth = RefCell::new(ClosedLoopTruth::new(&s, false).unwrap());
    let samples = std::iter::from_fn(|| truth.borrow_mut().next_item());
    let silent = 495_000_000_000..505_000_000_000u64;
    run_with_feedback(
        &s,
        &RunOptions::default(),
        samples,
        std::time::Instant::now(),
        &mut |e| {
            if !silent.contains(&e.header.t_sim_ns) {
                truth.borrow_mut().feed(e)
            }
        },
    )
    .unwrap();
    let c = truth.into_inner().track().clone();
    let text: Vec<String> = c
        .events
        .iter()
        .map(|e| format!("{:.2} {}", e.t_ns as f64 * 1e-9, e.text))
        .collect();
    eprintln!("{text:#?}");
    let hold = c
        .events
        .iter()
        .find(|e| e.text.contains("hold (estimator silent)"))
        .expect("a hold on silence");
    let t_hold = hold.t_ns as f64 * 1e-9;
    assert!((497.0..498.5).contains(&t_hold), "hold at {t_hold}");
    let resume = c
        .events
        .iter()
        .find(|e| e.text.contains("resume"))
        .expect("a resume");
    assert!((505.0..508.0).contains(&(resume.t_ns as f64 * 1e-9)));
    let f = control_figures(&c);
    assert!(f.hold_s > 5.0, "{f:?}");
    let at = f.truth_at_capture.expect("capture after the resume");
    assert!(f.captured_s.unwrap() > 545.0, "{f:?}");
    assert!(at[0] <= 10.0 && at[1] <= 1.0, "{at:?}");
}
