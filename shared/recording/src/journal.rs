//! The logger's durability: a recording is a sequence of segment files (`run.rrd`,
//! `run.1.rrd`, …), a journal of what the summary needs (evaluated rows, innovations, visible
//! markers, events) and a commit record.
//!
//! Exactly-once across a crash: the logger flushes the segment and the journal, then writes
//! the commit record (atomically, by rename) with both files' lengths and, per input stream,
//! the last sequence number written. A restarted logger truncates the last segment and the
//! journal to the committed lengths (whatever a killed logger wrote after its last commit goes,
//! so nothing is written twice), opens the next segment and skips every sample up to the
//! watermarks while it back-fills from the publishers' history (so nothing is lost, as long as
//! the outage is shorter than the history: the logger reports only committed progress to
//! truth's flow control, so truth is never further ahead of the commit than its window).

use serde::{Deserialize, Serialize};
use smsnav_evaluation::Row;
use smsnav_evaluation::evaluate::{row_from_flat, row_to_flat};
use smsnav_msgs::Innovation;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Why the journal failed.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A record could not be encoded or decoded.
    #[error("{path}: {msg}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The input streams whose samples are written exactly once.
pub const STREAMS: [&str; 6] = [
    "truth",
    "commands",
    "joints",
    "features",
    "estimates",
    "innovations",
];

/// The commit record (`logger.commit`, JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Commit {
    /// Segment being written (0: `run.rrd`, k: `run.<k>.rrd`).
    pub segment: u32,
    /// Committed length of that segment, bytes.
    pub rrd_bytes: u64,
    /// Committed length of the journal, bytes.
    pub journal_bytes: u64,
    /// Per stream ([`STREAMS`] order), the last sequence number written (`None`: none yet).
    pub watermarks: [Option<u64>; 6],
    /// Simulation time up to which every input is written, ns.
    pub t_ns: u64,
    /// Whether the run's recording is complete.
    pub finished: bool,
    /// Wall-clock start of the first segment, s since the Unix epoch.
    pub started_unix_s: f64,
    /// Segments started after a crash.
    pub restarts: u32,
}

/// One journal record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Entry {
    /// An evaluated estimate (`evaluate::row_to_flat`).
    Row(Vec<f64>),
    /// An update's innovations at a time, ns: camera, marker, ν (2), S (3), d², accepted.
    Innovations(u64, Vec<[f64; 9]>),
    /// Features per camera of a frame at a time, ns.
    Visible(u64, [u32; 2]),
    /// A text event at a time, ns.
    Event(u64, String),
}

impl Entry {
    /// A row's record.
    pub fn row(r: &Row) -> Entry {
        Entry::Row(row_to_flat(r))
    }

    /// An update's record.
    pub fn innovations(t_ns: u64, items: &[Innovation]) -> Entry {
        Entry::Innovations(
            t_ns,
            items
                .iter()
                .map(|i| {
                    [
                        f64::from(i.camera),
                        f64::from(i.marker_id),
                        i.nu_px[0],
                        i.nu_px[1],
                        i.s_px2[0],
                        i.s_px2[1],
                        i.s_px2[2],
                        i.d2,
                        f64::from(i.accepted),
                    ]
                })
                .collect(),
        )
    }
}

/// What a journal holds, in the runner's form (for `summary::summarize`).
#[derive(Debug, Clone, Default)]
pub struct Contents {
    /// Evaluated estimates.
    pub rows: Vec<Row>,
    /// Innovations per update.
    pub innovations: Vec<(u64, Vec<Innovation>)>,
    /// Features per frame and camera.
    pub visible: Vec<(u64, [u32; 2])>,
    /// Events: time (ns) and text.
    pub events: Vec<(u64, String)>,
}

impl Contents {
    /// Adds one record.
    pub fn apply(&mut self, e: &Entry) {
        match e {
            Entry::Row(v) => {
                if let Some(r) = row_from_flat(v) {
                    self.rows.push(r);
                }
            }
            Entry::Innovations(t, items) => self.innovations.push((
                *t,
                items
                    .iter()
                    .map(|a| Innovation {
                        camera: a[0] as u32,
                        marker_id: a[1] as u32,
                        nu_px: [a[2], a[3]],
                        s_px2: [a[4], a[5], a[6]],
                        d2: a[7],
                        accepted: a[8] as u32,
                        _pad: 0,
                    })
                    .collect(),
            )),
            Entry::Visible(t, v) => self.visible.push((*t, *v)),
            Entry::Event(t, s) => self.events.push((*t, s.clone())),
        }
    }
}

const CONFIG: bincode::config::Configuration = bincode::config::standard();

/// The journal file, appended record by record (each: u32 length, little endian, and the
/// bincode-2 record).
pub struct Journal {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    bytes: u64,
}

impl Journal {
    /// Opens `path` truncated to `committed` bytes and reads the records it keeps.
    pub fn open(path: &Path, committed: u64) -> Result<(Journal, Contents), JournalError> {
        let mut contents = Contents::default();
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(path)
            .map_err(io(path))?;
        file.set_len(committed).map_err(io(path))?;
        let mut data = Vec::new();
        (&file).read_to_end(&mut data).map_err(io(path))?;
        let mut at = 0usize;
        while at + 4 <= data.len() {
            let n = u32::from_le_bytes(data[at..at + 4].try_into().expect("4 bytes")) as usize;
            let Some(rec) = data.get(at + 4..at + 4 + n) else {
                break;
            };
            let (e, _): (Entry, usize) =
                bincode::serde::decode_from_slice(rec, CONFIG).map_err(|e| {
                    JournalError::Format {
                        path: path.to_path_buf(),
                        msg: e.to_string(),
                    }
                })?;
            contents.apply(&e);
            at += 4 + n;
        }
        let mut file = std::io::BufWriter::new(file);
        use std::io::Seek as _;
        file.seek(std::io::SeekFrom::Start(committed))
            .map_err(io(path))?;
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
                bytes: committed,
            },
            contents,
        ))
    }

    /// Appends a record (buffered until [`Journal::flush`]).
    pub fn append(&mut self, e: &Entry) -> Result<(), JournalError> {
        let rec = bincode::serde::encode_to_vec(e, CONFIG).map_err(|e| JournalError::Format {
            path: self.path.clone(),
            msg: e.to_string(),
        })?;
        let n = u32::try_from(rec.len()).map_err(|_| JournalError::Format {
            path: self.path.clone(),
            msg: "record too large".into(),
        })?;
        self.file
            .write_all(&n.to_le_bytes())
            .and_then(|()| self.file.write_all(&rec))
            .map_err(io(&self.path))?;
        self.bytes += 4 + u64::from(n);
        Ok(())
    }

    /// Writes the buffered records; returns the journal's length, bytes.
    pub fn flush(&mut self) -> Result<u64, JournalError> {
        self.file.flush().map_err(io(&self.path))?;
        Ok(self.bytes)
    }
}

/// Path of segment `k` in `dir`.
pub fn segment_path(dir: &Path, k: u32) -> PathBuf {
    if k == 0 {
        dir.join("run.rrd")
    } else {
        dir.join(format!("run.{k}.rrd"))
    }
}

/// Path of the commit record in `dir`.
pub fn commit_path(dir: &Path) -> PathBuf {
    dir.join("logger.commit")
}

/// Path of the journal in `dir`.
pub fn journal_path(dir: &Path) -> PathBuf {
    dir.join("logger.journal")
}

/// Reads the commit record of `dir` (`None` if there is none).
pub fn read_commit(dir: &Path) -> Result<Option<Commit>, JournalError> {
    let path = commit_path(dir);
    match std::fs::read(&path) {
        Ok(b) => serde_json::from_slice(&b)
            .map(Some)
            .map_err(|e| JournalError::Format {
                path,
                msg: e.to_string(),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(JournalError::Io { path, source: e }),
    }
}

/// Writes the commit record of `dir` atomically (temporary file, then rename).
pub fn write_commit(dir: &Path, c: &Commit) -> Result<(), JournalError> {
    let path = commit_path(dir);
    let tmp = path.with_extension("tmp");
    let json = serde_json::to_vec_pretty(c).map_err(|e| JournalError::Format {
        path: tmp.clone(),
        msg: e.to_string(),
    })?;
    std::fs::write(&tmp, json).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

/// Truncates a segment to its committed length (drops what a killed logger wrote after its
/// last commit; a segment cut at a flush boundary is a valid recording without a footer).
pub fn truncate_segment(path: &Path, bytes: u64) -> Result<(), JournalError> {
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(io(path))?;
    f.set_len(bytes).map_err(io(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("smsnav-journal-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn journal_round_trips_and_truncates_at_the_commit() {
        let d = tmp("rt");
        let p = journal_path(&d);
        let (mut j, c) = Journal::open(&p, 0).unwrap();
        assert!(c.rows.is_empty());
        let inn = Innovation {
            camera: 1,
            marker_id: 5,
            nu_px: [0.25, -1.5],
            s_px2: [1.1, 0.01, 1.2],
            d2: 3.5,
            accepted: 1,
            _pad: 0,
        };
        j.append(&Entry::Visible(1_000, [3, 4])).unwrap();
        j.append(&Entry::innovations(1_000, &[inn])).unwrap();
        let committed = j.flush().unwrap();
        j.append(&Entry::Event(2_000, "after the commit".into()))
            .unwrap();
        let longer = j.flush().unwrap();
        assert!(longer > committed);
        drop(j);
        let (_, c) = Journal::open(&p, committed).unwrap();
        assert_eq!(c.visible, vec![(1_000, [3, 4])]);
        assert_eq!(c.innovations, vec![(1_000, vec![inn])]);
        assert!(c.events.is_empty(), "a record after the commit survived");
        assert_eq!(std::fs::metadata(&p).unwrap().len(), committed);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn commit_round_trips() {
        let d = tmp("commit");
        assert_eq!(read_commit(&d).unwrap(), None);
        let c = Commit {
            segment: 2,
            rrd_bytes: 12345,
            journal_bytes: 678,
            watermarks: [Some(1), None, Some(3), Some(4), Some(5), Some(6)],
            t_ns: 9,
            finished: false,
            started_unix_s: 1.5,
            restarts: 2,
        };
        write_commit(&d, &c).unwrap();
        assert_eq!(read_commit(&d).unwrap(), Some(c));
        let _ = std::fs::remove_dir_all(&d);
    }
}
