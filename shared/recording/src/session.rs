//! One logger session: the recording of a run from the pipeline's samples, durable across a
//! crash (see [`crate::journal`]). Pure of IPC: the logger process feeds it what it receives,
//! and the tests feed it an in-process run, kill it (drop it without [`Session::finish`]) and
//! open the next one.

use crate::journal::{self, Commit, Contents, Entry, Journal, segment_path};
use crate::{CAMERAS, Recorder, RecordingError, SceneInfo};
use smsnav_evaluation::evaluate::Evaluator;
use smsnav_evaluation::{Row, RunOutput, Summary};
use smsnav_msgs::{
    Commands, EST_FLAG_COVARIANCE_REPAIRED, EST_FLAG_DEGRADED, EST_FLAG_INCONSISTENT,
    EST_FLAG_REACQUIRED, EST_FLAG_RESUMED, EST_FLAG_UPDATE_REFUSED, Estimate, Feature,
    FeatureFrameHeader, Health, HealthState, Innovation, InnovationHeader, JointReadings,
    PreviewHeader, Source, TruthState,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Why a session failed.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// Writing the recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The journal or the commit record failed.
    #[error(transparent)]
    Journal(#[from] journal::JournalError),
    /// The evaluation failed.
    #[error("evaluation: {0}")]
    Evaluation(String),
    /// The run directory already holds a finished recording.
    #[error("{0} already holds a finished recording; give the run a new run id")]
    Finished(PathBuf),
    /// The output's file system is (nearly) full: stopping keeps the recording whole.
    #[error(
        "{dir}: {free_mib:.1} MiB free, under run.min_free_disk_mib = {min_mib} MiB: no space left for the recording (free some, or choose another run.output_dir)"
    )]
    NoSpace {
        /// The run directory.
        dir: PathBuf,
        /// Free space, MiB.
        free_mib: f64,
        /// The scenario's floor, MiB.
        min_mib: f64,
    },
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// Bytes available to this user on the file system of `dir` (`None`: unknown).
pub fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: `c` is a valid NUL-terminated path and `s` a properly sized, writable statvfs.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return None;
    }
    Some(s.f_bavail as u64 * s.f_frsize as u64)
}

/// Commit every this much simulated time (and at least every flush interval of wall time):
/// truth's flow window is 10.24 s and the pipeline runs only as far ahead of the last commit
/// as that window; each commit starts new chunks in the recording, so fewer commits make a
/// smaller, faster file.
pub const COMMIT_SIM_NS: u64 = 5_000_000_000;

/// Stream indices ([`journal::STREAMS`] order).
const TRUTH: usize = 0;
const COMMANDS: usize = 1;
const JOINTS: usize = 2;
const FEATURES: usize = 3;
const ESTIMATES: usize = 4;
const INNOVATIONS: usize = 5;

fn now_unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// What [`Session::finish`] produced.
#[derive(Debug, Clone)]
pub struct Finished {
    /// The run's figures (also in `summary.json`).
    pub summary: Summary,
    /// Segment files, in order.
    pub segments: Vec<PathBuf>,
    /// Their total size, bytes.
    pub bytes: u64,
    /// Rows logged by this session.
    pub rows: u64,
}

/// The recording of one run by one logger process.
pub struct Session {
    dir: PathBuf,
    recorder: Recorder,
    journal: Journal,
    contents: Contents,
    evaluator: Evaluator,
    commit: Commit,
    /// Last sequence number seen per stream (the watermark at the next commit).
    seen: [Option<u64>; 6],
    /// The last estimate turned into a row (an estimate waiting for its truth is not yet
    /// written, so it is not below the watermark).
    last_row_seq: Option<u64>,
    faults: Vec<(f64, f64, String)>,
    last_truth_t: Option<u64>,
    health: BTreeMap<u32, (u32, u32, u32)>,
    last_flags: u32,
    /// The newest commands received (the closed loop's events are its changes).
    last_commands: Option<Commands>,
    /// The closed loop judged on the truth; not carried across a restart (its figures are
    /// then left out of the summary).
    judge: Option<smsnav_evaluation::control::ControlJudge>,
    last_commit_wall: Instant,
    /// A producer was restarted: commit at the next batch (what its dead predecessor
    /// published is in no history any more, only in this session's buffers).
    commit_soon: bool,
    flush_interval: Duration,
    truth_period_ns: u64,
    duration_s: f64,
    grp: smsnav_geometry::Grp,
    /// `run.min_free_disk_mib`.
    min_free_mib: f64,
}

impl Session {
    /// Opens the recording of run `run_id` in `dir`: a fresh one, or the continuation of a
    /// killed logger's (next segment, same recording id). `flush_interval`: the longest wall
    /// time between commits.
    pub fn open(
        dir: &Path,
        run_id: &str,
        scenario: &smsnav_config::Scenario,
        flush_interval: Duration,
    ) -> Result<Session, SessionError> {
        let io = |source| SessionError::Io {
            path: dir.to_path_buf(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let jpath = journal::journal_path(dir);
        let (commit, journal, contents) = match journal::read_commit(dir)? {
            Some(c) if c.finished => return Err(SessionError::Finished(dir.to_path_buf())),
            Some(c) => {
                // drop whatever the killed logger wrote after its last commit
                journal::truncate_segment(&segment_path(dir, c.segment), c.rrd_bytes)?;
                let (j, contents) = Journal::open(&jpath, c.journal_bytes)?;
                let next = Commit {
                    segment: c.segment + 1,
                    rrd_bytes: 0,
                    restarts: c.restarts + 1,
                    ..c
                };
                (next, j, contents)
            }
            None => {
                // nothing committed: whatever is there is incomplete, start over
                for k in 0..1024 {
                    if std::fs::remove_file(segment_path(dir, k)).is_err() && k > 0 {
                        break;
                    }
                }
                let (j, contents) = Journal::open(&jpath, 0)?;
                let c = Commit {
                    segment: 0,
                    rrd_bytes: 0,
                    journal_bytes: 0,
                    watermarks: [None; 6],
                    t_ns: 0,
                    finished: false,
                    started_unix_s: now_unix_s(),
                    restarts: 0,
                };
                (c, j, contents)
            }
        };
        let seg = segment_path(dir, commit.segment);
        let info = SceneInfo::from_scenario(scenario)?;
        let grp = info.grp;
        let recorder = Recorder::new(crate::open(&seg, run_id, &info.eye)?, info)?;
        let faults = scenario
            .file
            .faults
            .iter()
            .map(|f| {
                let (a, b) = f.window_s();
                (a, b, f.describe())
            })
            .collect();
        let restarted = commit.segment > 0;
        let mut s = Session {
            dir: dir.to_path_buf(),
            recorder,
            journal,
            contents,
            evaluator: Evaluator::new(scenario)
                .map_err(|e| SessionError::Evaluation(e.to_string()))?,
            last_row_seq: commit.watermarks[ESTIMATES],
            commit,
            seen: [None; 6],
            faults,
            last_truth_t: None,
            health: BTreeMap::new(),
            last_flags: 0,
            last_commands: None,
            judge: if restarted {
                None
            } else {
                smsnav_evaluation::control::ControlJudge::new(scenario)
            },
            last_commit_wall: Instant::now(),
            commit_soon: false,
            flush_interval,
            truth_period_ns: scenario.truth_period_ns,
            duration_s: scenario.duration_ns as f64 * 1e-9,
            grp,
            min_free_mib: scenario.file.run.min_free_disk_mib,
        };
        s.check_space()?;
        let t = s.commit.t_ns;
        if restarted {
            let text = format!(
                "logger restarted: segment {} continues the recording from {:.2} s",
                seg.display(),
                t as f64 * 1e-9
            );
            s.event(t, "WARN", text)?;
        } else {
            s.event(t, "INFO", format!("logger started: {}", seg.display()))?;
        }
        Ok(s)
    }

    /// The segment this session writes.
    pub fn segment(&self) -> PathBuf {
        segment_path(&self.dir, self.commit.segment)
    }

    /// Simulation time up to which everything is committed, ns (the progress to report).
    pub fn committed_t_ns(&self) -> u64 {
        self.commit.t_ns
    }

    fn is_new(&mut self, stream: usize, seq: u64) -> bool {
        self.seen[stream] = Some(seq);
        self.commit.watermarks[stream].is_none_or(|w| seq > w)
    }

    fn append(&mut self, e: &Entry) -> Result<(), SessionError> {
        self.contents.apply(e);
        self.journal.append(e)?;
        Ok(())
    }

    /// Logs a text event (`level`: INFO, WARN, ERROR) and keeps it for the summary.
    pub fn event(&mut self, t_ns: u64, level: &str, text: String) -> Result<(), SessionError> {
        tracing::info!(t_s = t_ns as f64 * 1e-9, "{text}");
        self.recorder.event(t_ns, level, &text)?;
        self.append(&Entry::Event(t_ns, text))
    }

    /// A truth sample.
    pub fn on_truth(&mut self, ts: &TruthState) -> Result<(), SessionError> {
        self.evaluator.on_truth(ts);
        let t1 = ts.header.t_sim_ns;
        self.last_truth_t = Some(t1);
        if !self.is_new(TRUTH, ts.header.seq) {
            return Ok(());
        }
        self.recorder.truth(ts)?;
        if let Some(j) = self.judge.as_mut() {
            j.on_truth(ts);
        }
        // a fault time belongs to the one truth sample that reaches it (exactly once, also
        // across a restart)
        let t0 = t1.checked_sub(self.truth_period_ns);
        let crossed = |s: f64| {
            let ns = (s * 1e9).round().max(0.0) as u64;
            t0.is_none_or(|t0| ns > t0) && ns <= t1
        };
        let mut events = Vec::new();
        for (start, end, what) in &self.faults {
            if crossed(*start) {
                events.push(("WARN", format!("fault active: {what}")));
            }
            if end > start && crossed(*end) {
                events.push(("INFO", format!("fault over: {what}")));
            }
        }
        for (level, text) in events {
            self.event(t1, level, text)?;
        }
        Ok(())
    }

    /// A commands sample.
    pub fn on_commands(&mut self, c: &Commands) -> Result<(), SessionError> {
        let prev = self.last_commands.replace(*c);
        if self.is_new(COMMANDS, c.header.seq) {
            self.recorder.commands(c);
            if let Some(j) = self.judge.as_mut() {
                j.on_commands(c);
            }
            // the closed loop's transitions and capture (re-published samples before the
            // watermark only set `prev`, so a restarted logger does not repeat them)
            for (level, text) in smsnav_evaluation::control::control_events(prev.as_ref(), c) {
                self.event(c.header.t_sim_ns, level, text)?;
            }
        }
        Ok(())
    }

    /// An encoder reading.
    pub fn on_joints(&mut self, j: &JointReadings) {
        self.evaluator.on_joints(j);
        if self.is_new(JOINTS, j.header.seq) {
            self.recorder.joints(j);
        }
    }

    /// A feature frame.
    pub fn on_frame(&mut self, h: &FeatureFrameHeader, f: &[Feature]) -> Result<(), SessionError> {
        self.recorder.remember_frame(h.header.t_sim_ns, f);
        if self.is_new(FEATURES, h.header.seq) {
            self.recorder.frame(h, f)?;
            let per = |c: u32| f.iter().filter(|x| x.camera == c).count() as u32;
            self.append(&Entry::Visible(h.header.t_sim_ns, [per(0), per(1)]))?;
        }
        Ok(())
    }

    /// A preview frame (the image chain's images): logged once, as its feature frame (the
    /// same sequence number) is.
    pub fn on_preview(&mut self, h: &PreviewHeader, jpeg: &[u8]) -> Result<(), SessionError> {
        if self.commit.watermarks[FEATURES].is_none_or(|w| h.header.seq > w) {
            self.recorder.preview(h, jpeg)?;
        }
        Ok(())
    }

    /// A published estimate.
    pub fn on_estimate(&mut self, e: &Estimate) -> Result<(), SessionError> {
        // a restarted logger skips what its rows already hold
        self.seen[ESTIMATES] = Some(e.header.seq);
        if self.commit.watermarks[ESTIMATES].is_some_and(|w| e.header.seq <= w) {
            return Ok(());
        }
        self.evaluator.on_estimate(e);
        let t = e.header.t_sim_ns;
        let f = e.flags;
        if f & EST_FLAG_COVARIANCE_REPAIRED != 0 {
            self.event(
                t,
                "WARN",
                "covariance repaired (it lost positive definiteness)".into(),
            )?;
        }
        if f & EST_FLAG_RESUMED != 0 {
            self.event(t, "WARN", "estimator resumed from its checkpoint".into())?;
        }
        if f & EST_FLAG_UPDATE_REFUSED != 0 {
            self.event(
                t,
                "WARN",
                "update refused: the innovation covariance of the accepted features was not \
                 positive definite; they were not applied"
                    .into(),
            )?;
        }
        if f & EST_FLAG_REACQUIRED != 0 {
            self.event(
                t,
                "WARN",
                "camera re-acquired: every feature gated after frames without an accepted one; \
                 the covariance of the body it observes grown until they fit"
                    .into(),
            )?;
        }
        // flags that hold over a stretch of the run: an event where they rise and fall
        let stretches = [
            (
                EST_FLAG_INCONSISTENT,
                (
                    "ERROR",
                    "filter flagged inconsistent: NIS above its bound (divergence suspected)",
                ),
                ("INFO", "filter consistent again"),
            ),
            (
                EST_FLAG_DEGRADED,
                (
                    "WARN",
                    "degraded: a camera gives no accepted feature (propagating on the model)",
                ),
                (
                    "INFO",
                    "every camera contributes again: degraded state over",
                ),
            ),
        ];
        for (flag, on, off) in stretches {
            let (was, is) = (self.last_flags & flag != 0, f & flag != 0);
            if is != was {
                let (level, text) = if is { on } else { off };
                self.event(t, level, text.into())?;
            }
        }
        self.last_flags = f;
        Ok(())
    }

    /// An update's innovations.
    pub fn on_innovations(
        &mut self,
        h: &InnovationHeader,
        items: &[Innovation],
    ) -> Result<(), SessionError> {
        if !self.is_new(INNOVATIONS, h.header.seq) {
            return Ok(());
        }
        let t = h.header.t_sim_ns;
        self.recorder.innovations(h, items)?;
        self.append(&Entry::innovations(t, items))?;
        let gated: Vec<String> = items
            .iter()
            .filter(|i| i.accepted == 0)
            .map(|i| {
                let cam = CAMERAS.get(i.camera as usize).copied().unwrap_or("?");
                format!("m{} ({cam} camera, d² = {:.1})", i.marker_id, i.d2)
            })
            .collect();
        if !gated.is_empty() {
            self.event(t, "WARN", format!("features gated: {}", gated.join(", ")))?;
        }
        Ok(())
    }

    /// A health report of another process: restarts and failures become events.
    pub fn on_health(&mut self, h: &Health) -> Result<(), SessionError> {
        let src = h.header.source;
        if src == Source::Logger as u32 {
            return Ok(());
        }
        let name = Source::try_from(src).map_or("unknown", Source::name);
        let prev = self.health.insert(src, (h.pid, h.state, h.restarts));
        let t = h.progress_t_ns;
        match prev {
            Some((pid, _, restarts)) if pid != h.pid || restarts != h.restarts => {
                self.commit_soon = true;
                self.event(
                    t,
                    "WARN",
                    format!(
                        "{name} restarted (pid {pid} → {}, restart {})",
                        h.pid, h.restarts
                    ),
                )
            }
            Some((_, state, _)) if state != h.state && h.state == HealthState::Failed as u32 => {
                self.event(t, "ERROR", format!("{name} failed"))
            }
            None if h.restarts > 0 => self.event(
                t,
                "WARN",
                format!("{name} running after {} restarts", h.restarts),
            ),
            _ => Ok(()),
        }
    }

    fn rows_ready(&mut self, end: bool) -> Result<(), SessionError> {
        let mut rows: Vec<Row> = Vec::new();
        self.evaluator
            .ready(end, &mut rows)
            .map_err(|e| SessionError::Evaluation(e.to_string()))?;
        for r in &rows {
            self.recorder.row(r);
            self.append(&Entry::row(r))?;
            self.last_row_seq = Some(r.seq);
        }
        Ok(())
    }

    /// After a batch of inputs: evaluates what can be, and commits when due (`consumed_t_ns`:
    /// the time every input has reached, if all have started). Returns the committed time,
    /// the progress to report.
    pub fn after_batch(&mut self, consumed_t_ns: Option<u64>) -> Result<u64, SessionError> {
        self.rows_ready(false)?;
        if let Some(t) = consumed_t_ns {
            let due = t >= self.commit.t_ns + COMMIT_SIM_NS
                || self.commit_soon
                || self.last_commit_wall.elapsed() >= self.flush_interval;
            if due && t >= self.commit.t_ns {
                self.commit(t, false)?;
            }
        }
        Ok(self.commit.t_ns)
    }

    /// [`SessionError::NoSpace`] when less than `run.min_free_disk_mib` is free for the run's
    /// directory.
    fn check_space(&self) -> Result<(), SessionError> {
        match free_bytes(&self.dir) {
            Some(free) if (free as f64) < self.min_free_mib * 1024.0 * 1024.0 => {
                Err(SessionError::NoSpace {
                    dir: self.dir.clone(),
                    free_mib: free as f64 / (1024.0 * 1024.0),
                    min_mib: self.min_free_mib,
                })
            }
            _ => Ok(()),
        }
    }

    /// Flushes the segment and the journal, then writes the commit record; first refuses when
    /// the disk is nearly full (`run.min_free_disk_mib`), so that what was committed stays a
    /// whole recording (Rerun's file writer only logs a failed write and stops).
    fn commit(&mut self, t_ns: u64, finished: bool) -> Result<(), SessionError> {
        self.check_space()?;
        self.recorder.flush()?;
        let journal_bytes = self.journal.flush()?;
        let seg = self.segment();
        let rrd_bytes = std::fs::metadata(&seg)
            .map_err(|source| SessionError::Io {
                path: seg.clone(),
                source,
            })?
            .len();
        let mut w = self.seen;
        w[ESTIMATES] = self.last_row_seq;
        for (k, m) in w.iter_mut().enumerate() {
            *m = (*m).max(self.commit.watermarks[k]);
        }
        self.commit = Commit {
            rrd_bytes,
            journal_bytes,
            watermarks: w,
            t_ns,
            finished,
            ..self.commit.clone()
        };
        journal::write_commit(&self.dir, &self.commit)?;
        self.last_commit_wall = Instant::now();
        self.commit_soon = false;
        Ok(())
    }

    /// Interrupted: commits what is there and closes the segment with its footer (the run
    /// stays open for a restarted logger).
    pub fn close(mut self) -> Result<(), SessionError> {
        let t = self.commit.t_ns;
        self.commit(t, false)?;
        self.recorder.finish()?;
        Ok(())
    }

    /// The end of the run: the last rows, `summary.json` and `summary.txt` (the figures of
    /// `runner::summarize`, as `smsnav estimate` writes them, plus the events), the final
    /// commit and the segment's footer.
    pub fn finish(mut self) -> Result<Finished, SessionError> {
        let t_end = self.last_truth_t.unwrap_or(self.commit.t_ns);
        self.rows_ready(true)?;
        if self.evaluator.unmatched > 0 {
            let n = self.evaluator.unmatched;
            self.event(
                t_end,
                "WARN",
                format!("{n} estimates without a truth sample of their time"),
            )?;
        }
        let c = self.contents.clone();
        let out = RunOutput {
            calibration: None,
            rows: c.rows,
            innovations: c.innovations,
            visible: c.visible,
            counters: None,
            wall_s: now_unix_s() - self.commit.started_unix_s,
            filter_wall_s: 0.0,
            cycles: 0,
            max_cycle_s: 0.0,
            duration_s: self.duration_s,
            bounds: None,
            // the logger has only the published 3σ, not the full covariance
            nees: Vec::new(),
            nees_bodies: Vec::new(),
            control: self.judge.as_ref().map(|j| j.track().clone()),
            images: None,
        };
        let mut summary = smsnav_evaluation::summarize(&out, &self.grp);
        summary.events = c
            .events
            .iter()
            .map(|(t, s)| format!("{:8.2} s  {s}", *t as f64 * 1e-9))
            .collect();
        let write = |name: &str, text: &str| {
            let path = self.dir.join(name);
            std::fs::write(&path, text).map_err(|source| SessionError::Io { path, source })
        };
        let json = serde_json::to_string_pretty(&summary).unwrap_or_default();
        write("summary.json", &json)?;
        write(
            "summary.txt",
            &smsnav_evaluation::summary::text_table(&summary),
        )?;
        self.commit(t_end, true)?;
        let rows = self.recorder.rows;
        let segments: Vec<PathBuf> = (0..=self.commit.segment)
            .map(|k| segment_path(&self.dir, k))
            .collect();
        self.recorder.finish()?;
        let bytes = segments
            .iter()
            .filter_map(|p| std::fs::metadata(p).ok())
            .map(|m| m.len())
            .sum();
        Ok(Finished {
            summary,
            segments,
            bytes,
            rows,
        })
    }
}
