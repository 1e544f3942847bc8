//! DESIGN invariant 7: flight software links no simulation; the logger no campaign code; only
//! the runtime (and the payloads' derive) name iceoryx2.
//! Workspace dependencies followed transitively through the manifests (`cargo metadata
//! --no-deps`, normal dependencies only): the estimator process reaches neither the truth plant
//! nor the runner, the pipeline's truth steps or the recording; the logger neither the plant,
//! the pipeline nor the runner.

use std::collections::{BTreeMap, BTreeSet};

/// Workspace package → its normal (non-dev, non-build) dependencies, external ones included.
fn direct_dependencies() -> BTreeMap<String, Vec<String>> {
    let out = std::process::Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null())
                .map(|d| d["name"].as_str().unwrap().to_string())
                .collect();
            (p["name"].as_str().unwrap().to_string(), deps)
        })
        .collect()
}

/// Workspace package → its normal dependencies that are workspace packages.
fn workspace_graph() -> BTreeMap<String, Vec<String>> {
    let all = direct_dependencies();
    let names: BTreeSet<String> = all.keys().cloned().collect();
    all.into_iter()
        .map(|(p, deps)| (p, deps.into_iter().filter(|d| names.contains(d)).collect()))
        .collect()
}

/// Setup: the workspace's manifests. Expected: iceoryx2 is a direct dependency of `runtime`
/// (the transport) and of `msgs` (its payloads derive `ZeroCopySend`) only; no process — the
/// `smsnav` tool included — names it, they reach it through `runtime`.
#[test]
fn only_the_runtime_and_the_payloads_name_iceoryx2() {
    let direct = direct_dependencies();
    let users: BTreeSet<&str> = direct
        .iter()
        .filter(|(_, deps)| deps.iter().any(|d| d.starts_with("iceoryx2")))
        .map(|(p, _)| p.as_str())
        .collect();
    assert_eq!(
        users,
        BTreeSet::from(["smsnav-msgs", "smsnav-runtime"]),
        "crates depending on iceoryx2 directly"
    );
    let g = workspace_graph();
    for process in [
        "smsnav-truth",
        "smsnav-camera",
        "smsnav-render-process",
        "smsnav-features",
        "smsnav-logger",
        "smsnav-cli",
    ] {
        assert!(reach(&g, process).contains("smsnav-runtime"), "{process}");
    }
}

fn reach(graph: &BTreeMap<String, Vec<String>>, from: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![from.to_string()];
    while let Some(p) = todo.pop() {
        for d in graph.get(&p).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

/// Setup: the workspace's manifests. Expected: the flight software's processes —
/// `smsnav-estimator` (reaching `smsnav-nav`, its filter), `smsnav-controller` (reaching
/// `smsnav-gnc`) and the image chain's extractor `smsnav-features` (reaching `smsnav-vision`)
/// — link none of the simulation crates, nor does `smsnav-gnc` itself; the estimator and the
/// extractor may link the camera model (`smsnav-sensors`: the extractor applies the scenario's
/// feature faults and border margins with it), never the plant nor the renderer; the truth
/// process does reach the plant (the check sees transitive dependencies).
#[test]
fn the_flight_software_links_no_simulation_crate() {
    let g = workspace_graph();
    for (who, own) in [
        ("smsnav-estimator", "smsnav-nav"),
        ("smsnav-controller", "smsnav-gnc"),
        ("smsnav-gnc", "smsnav-multibody"),
        ("smsnav-features", "smsnav-vision"),
    ] {
        let r = reach(&g, who);
        assert!(r.contains(own), "{who}: {r:?}");
        for sim in [
            "smsnav-plant",
            "smsnav-runner",
            "smsnav-pipeline",
            "smsnav-recording",
            "smsnav-sensors",
            "smsnav-render",
        ] {
            assert!(
                !r.contains(sim)
                    || (["smsnav-estimator", "smsnav-features"].contains(&who)
                        && sim == "smsnav-sensors"),
                "{who} links {sim}: {r:?}"
            );
        }
    }
    assert!(reach(&g, "smsnav-truth").contains("smsnav-plant"));
}

/// Setup: the workspace's manifests. Expected: the logger (and the recording crate it writes
/// with) evaluate what they record through `smsnav-evaluation` and reach neither the truth
/// plant, the pipeline's steps nor the runner (in-process runs, campaigns, the model truth);
/// the runner does reach the evaluation and the plant (the check sees both).
#[test]
fn the_logger_links_neither_the_plant_nor_the_campaign_code() {
    let g = workspace_graph();
    for who in ["smsnav-logger", "smsnav-recording"] {
        let r = reach(&g, who);
        assert!(r.contains("smsnav-evaluation"), "{who}: {r:?}");
        for sim in ["smsnav-plant", "smsnav-runner", "smsnav-pipeline"] {
            assert!(!r.contains(sim), "{who} links {sim}: {r:?}");
        }
    }
    let runner = reach(&g, "smsnav-runner");
    assert!(runner.contains("smsnav-evaluation") && runner.contains("smsnav-plant"));
    let eval = reach(&g, "smsnav-evaluation");
    assert!(
        !eval.contains("smsnav-plant") && !eval.contains("smsnav-runner"),
        "{eval:?}"
    );
}
