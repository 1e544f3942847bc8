//! What the controller hears (the estimator's progress, the consumers' needs, new estimates)
//! and its journal of the estimates it used.

use anyhow::Context as _;
use smsnav_msgs::{Estimate, Source};
use smsnav_runtime::FlowGate;
use smsnav_runtime::health::Progress;
use std::collections::VecDeque;
use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

/// One journal record: the tick it was observed before, then the estimate's bytes.
pub const RECORD: usize = 8 + size_of::<Estimate>();

/// The journal at `path`: what it holds (when `resume`, else nothing) and the file, open for
/// appending after its last whole record (a record cut by the crash, or anything after an
/// invalid one, goes, so appends stay aligned).
pub fn open_journal(
    path: &Path,
    resume: bool,
) -> anyhow::Result<(VecDeque<(u64, Estimate)>, std::fs::File)> {
    let replay: VecDeque<_> = if resume {
        read_journal(path).into()
    } else {
        VecDeque::new()
    };
    let journal = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    journal
        .set_len((replay.len() * RECORD) as u64)
        .context("truncating the journal")?;
    Ok((replay, journal))
}

fn read_journal(path: &Path) -> Vec<(u64, Estimate)> {
    let bytes = std::fs::read(path).unwrap_or_default();
    // a record cut by a crash is dropped; an invalid one ends the journal
    bytes
        .chunks_exact(RECORD)
        .map_while(|r| {
            let tick = u64::from_le_bytes(r[..8].try_into().ok()?);
            let e: Estimate = smsnav_msgs::from_bytes(&r[8..])?;
            smsnav_msgs::Validate::validate(&e).ok()?;
            Some((tick, e))
        })
        .collect()
}

/// Appends `e`, observed before tick `tick`, to the journal.
pub fn append(journal: &mut std::fs::File, tick: u64, e: &Estimate) -> std::io::Result<()> {
    let mut record = tick.to_le_bytes().to_vec();
    record.extend_from_slice(smsnav_msgs::bytes_of(e));
    journal.write_all(&record)
}

/// What the controller has heard from the others.
pub struct Seen {
    /// The window over the truth.
    pub flow: FlowGate,
    /// What every consumer of the commands still needs.
    pub needs: FlowGate,
    /// The newest estimate's sequence number.
    pub last_seq: Option<u64>,
    /// The estimator's progress (the newest over its restarts), ns.
    pub est_progress: Option<u64>,
    /// When the estimator last reported.
    pub est_heard: Instant,
    pub truth_seen: bool,
    /// Estimates received and not yet observed.
    pub fresh: Vec<Estimate>,
}

impl Seen {
    /// Takes one health report of another process.
    pub fn health(&mut self, h: &smsnav_msgs::Health, now: Instant) {
        let src = Source::try_from(h.header.source);
        if src == Ok(Source::Truth) {
            self.truth_seen = true;
            self.flow.observe(h, now);
        }
        if matches!(
            src,
            Ok(Source::Truth | Source::Estimator | Source::Logger | Source::Probe)
        ) {
            self.needs.observe(h, now);
        }
        if src == Ok(Source::Estimator) {
            self.est_heard = now;
            if h.progress_seq != u64::MAX {
                self.est_progress = Some(self.est_progress.unwrap_or(0).max(h.progress_t_ns));
            }
        }
    }
}

/// The time of the last camera frame strictly before `t_ns` (`None` before the first).
pub fn last_frame_before(periods_ns: &[u64; 2], t_ns: u64) -> Option<u64> {
    let x = t_ns.checked_sub(1)?;
    periods_ns.iter().map(|p| x / p * p).max()
}

pub fn progress(k: u64, period: u64) -> Progress {
    Progress {
        t_ns: k * period,
        seq: Some(k),
        received: 0,
        rejected: 0,
    }
}
