//! The truth's plant snapshots on disk (`<root>/truth-snapshots/<seq>.snap`, written by rename):
//! a restarted truth continues from the newest one before the first sample a consumer still
//! needs, under the commands of the controller's history.

use smsnav_pipeline::truth::TruthSnapshot;
use std::path::{Path, PathBuf};

/// Snapshots older than this many samples behind the newest are removed (a live consumer is
/// never further behind than the flow window).
const KEEP_SAMPLES: u64 =
    smsnav_msgs::topics::FLOW_WINDOW_SAMPLES + 3 * smsnav_msgs::topics::TRUTH_SNAPSHOT_SAMPLES;

/// The snapshots directory of a run root.
pub fn dir(root: &Path) -> PathBuf {
    root.join("truth-snapshots")
}

fn seqs(dir: &Path) -> Vec<u64> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<u64> = entries
        .filter_map(|e| {
            e.ok()?
                .file_name()
                .to_str()?
                .strip_suffix(".snap")?
                .parse()
                .ok()
        })
        .collect();
    v.sort_unstable();
    v
}

/// Writes `s` and removes the snapshots it makes unnecessary.
pub fn save(dir: &Path, s: &TruthSnapshot) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join("next.tmp");
    std::fs::write(&tmp, s.to_bytes())?;
    std::fs::rename(&tmp, dir.join(format!("{}.snap", s.seq)))?;
    for old in seqs(dir).into_iter().filter(|q| q + KEEP_SAMPLES < s.seq) {
        let _ = std::fs::remove_file(dir.join(format!("{old}.snap")));
    }
    Ok(())
}

/// The newest readable snapshot of a sample before `before`.
pub fn newest_before(dir: &Path, before: u64) -> Option<TruthSnapshot> {
    seqs(dir)
        .into_iter()
        .rev()
        .filter(|q| *q < before)
        .find_map(|q| {
            let b = std::fs::read(dir.join(format!("{q}.snap"))).ok()?;
            TruthSnapshot::from_bytes(&b).filter(|s| s.seq == q)
        })
}
