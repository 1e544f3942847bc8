//! End-to-end transport tests over real processes and real shared memory.

mod common;

use common::{TestRun, bin, json_u64};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);

fn check_summary(sub: &common::Proc, count: u64) {
    let out = sub.stdout();
    let line = out
        .lines()
        .find(|l| l.contains("\"role\":\"subscriber\""))
        .unwrap_or_else(|| {
            panic!(
                "no subscriber summary; stdout: {out}\nstderr: {}",
                sub.stderr()
            )
        });
    let frames = (0..count).filter(|s| s % 10 == 0 || s + 1 == count).count() as u64;
    assert_eq!(json_u64(line, "truth"), Some(count), "{line}");
    assert_eq!(json_u64(line, "frames"), Some(frames), "{line}");
    assert_eq!(json_u64(line, "errors"), Some(0), "{line}");
}

/// Setup: a subscriber and a publisher process of one run.
/// Traffic: 10 000 truth samples (fixed-size service) and 1 001 feature frames of 0–16 features
/// (slice service with user header), flow-controlled by the subscriber's health reports.
/// Expected: every sample arrives exactly once, in order, with the right contents.
/// Invariant: nothing of the run is left in /dev/shm or the root path afterwards.
#[test]
fn ten_thousand_samples_arrive_in_order_through_fixed_and_slice_services() {
    let run = TestRun::new("xport");
    let smsnav = bin("smsnav");
    let args = ["--count", "10000", "--salt", "11", "--timeout-s", "90"];
    let mut sub = run.spawn(
        "sub",
        &smsnav,
        &[&["ipc-probe", "subscribe"][..], &args].concat(),
    );
    let mut publ = run.spawn(
        "pub",
        &smsnav,
        &[&["ipc-probe", "publish", "--consumers", "1"][..], &args].concat(),
    );
    let ps = publ.wait(LIMIT);
    let ss = sub.wait(LIMIT);
    assert!(ps.success(), "publisher failed: {}", publ.stderr());
    assert!(
        ss.success(),
        "subscriber failed: {}\n{}",
        sub.stderr(),
        sub.stdout()
    );
    check_summary(&sub, 10_000);
    run.assert_clean();
}

/// Setup: two runs with different run ids, salts and counts, all four processes at once.
/// Expected: each subscriber sees exactly its own publisher's traffic (a sample of the other run
/// would break its count or its salted contents).
/// Invariant: both domains clean afterwards.
#[test]
fn concurrent_runs_with_different_run_ids_do_not_see_each_other() {
    let a = TestRun::new("iso-a");
    let b = TestRun::new("iso-b");
    let smsnav = bin("smsnav");
    let a_args = ["--count", "3000", "--salt", "1", "--timeout-s", "90"];
    let b_args = ["--count", "2000", "--salt", "2", "--timeout-s", "90"];
    let mut sa = a.spawn(
        "sub",
        &smsnav,
        &[&["ipc-probe", "subscribe"][..], &a_args].concat(),
    );
    let mut sb = b.spawn(
        "sub",
        &smsnav,
        &[&["ipc-probe", "subscribe"][..], &b_args].concat(),
    );
    let mut pa = a.spawn(
        "pub",
        &smsnav,
        &[&["ipc-probe", "publish"][..], &a_args].concat(),
    );
    let mut pb = b.spawn(
        "pub",
        &smsnav,
        &[&["ipc-probe", "publish"][..], &b_args].concat(),
    );
    for p in [&mut pa, &mut pb, &mut sa, &mut sb] {
        let status = p.wait(LIMIT);
        assert!(status.success(), "{} failed: {}", p.name, p.stderr());
    }
    check_summary(&sa, 3000);
    check_summary(&sb, 2000);
    assert_ne!(a.domain.prefix(), b.domain.prefix());
    a.assert_clean();
    b.assert_clean();
}

/// Setup: a subscriber waiting for a publisher that never comes.
/// Fault: SIGTERM.
/// Expected: the process leaves its loop, reports and exits by itself (an exit code, not death
/// by signal), removing its node: no dead node is left for others to clean.
#[test]
fn sigterm_shuts_a_waiting_process_down_cleanly() {
    let run = TestRun::new("sigterm");
    let mut sub = run.spawn(
        "sub",
        &bin("smsnav"),
        &[
            "ipc-probe",
            "subscribe",
            "--count",
            "5",
            "--timeout-s",
            "60",
        ],
    );
    // wait (bounded) until its node exists, then signal it
    run.wait_for_node(Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(200));
    sub.signal("TERM");
    let status = sub.wait(Duration::from_secs(20));
    assert_eq!(
        status.code(),
        Some(1),
        "expected a clean exit with code 1 (incomplete), got {status:?}"
    );
    assert!(sub.stderr().contains("interrupted"), "{}", sub.stderr());
    assert_eq!(
        run.domain.clean_dead_nodes().unwrap(),
        smsnav_runtime::DeadNodeCleanup::default(),
        "the process left a dead node behind"
    );
    run.assert_clean();
}

/// Setup: a subscriber of a run, killed as soon as its node exists, i.e. possibly half-way
/// through creating its services. Fault: SIGKILL (no cleanup possible).
/// Expected: `smsnav ipc-clean` finds the dead node, cleans what iceoryx2 can and deletes the
/// rest by force. Invariant: nothing of the run is left.
#[test]
fn a_killed_process_leaves_stale_resources_that_the_next_one_cleans() {
    let run = TestRun::new("sigkill");
    let smsnav = bin("smsnav");
    let mut sub = run.spawn(
        "sub",
        &smsnav,
        &[
            "ipc-probe",
            "subscribe",
            "--count",
            "5",
            "--timeout-s",
            "60",
        ],
    );
    run.wait_for_node(Duration::from_secs(20));
    sub.signal("KILL");
    let status = sub.wait(Duration::from_secs(20));
    assert_eq!(status.code(), None, "killed by signal");
    assert!(
        !run.domain.leftovers().is_empty(),
        "a SIGKILLed node leaves files behind"
    );
    let mut clean = run.spawn("clean", &smsnav, &["ipc-clean"]);
    assert!(
        clean.wait(Duration::from_secs(30)).success(),
        "{}",
        clean.stderr()
    );
    assert!(
        clean.stdout().contains("found 1 dead node(s)"),
        "{}",
        clean.stdout()
    );
    assert!(
        run.domain.leftovers().is_empty(),
        "{:?}",
        run.domain.leftovers()
    );
}
