//! The processes of a run in one table: each one's role, binary and how it is started. A
//! process is named once, by its `ProcessId` (the scenario's), whose name is its health
//! source's name and its binary's suffix.

use smsnav_config::schema::ProcessId;
use smsnav_msgs::Source;
use std::ffi::OsString;
use std::path::Path;

/// How one process is started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessSpec {
    /// The process.
    pub id: ProcessId,
    /// The source of its health reports.
    pub source: Source,
    /// Niceness: 0 on the pipeline's critical path, else it yields.
    pub niceness: i32,
    /// Takes `--grace-s` (it waits for its consumers).
    pub grace: bool,
    /// Flag it gets when restarted (`None`: it resumes from its own files).
    pub resume_flag: Option<&'static str>,
    /// Takes `--output-dir`.
    pub output_dir: bool,
    /// Waits for this many consumers to be ready before its first sample.
    pub consumers: Option<usize>,
}

/// Niceness of the processes off the critical path (raising one's own needs no privilege).
/// Measured on 2 cores, default scenario: without it the pipeline took 1.10–1.17× the
/// in-process run, truth being preempted by its consumers.
pub const CONSUMER_NICENESS: i32 = 5;

const fn consumer(id: ProcessId, source: Source) -> ProcessSpec {
    ProcessSpec {
        id,
        source,
        niceness: CONSUMER_NICENESS,
        grace: false,
        resume_flag: None,
        output_dir: false,
        consumers: None,
    }
}

/// Start order: the consumers first, then the controller, truth last (it waits for the other
/// five to report ready). Truth and the controller whose commands it waits for are the
/// critical path; the consumers have truth's 10 s flow window of slack.
pub const SPECS: [ProcessSpec; 6] = [
    ProcessSpec {
        output_dir: true,
        ..consumer(ProcessId::Logger, Source::Logger)
    },
    consumer(ProcessId::Estimator, Source::Estimator),
    consumer(ProcessId::Encoders, Source::Encoders),
    consumer(ProcessId::Camera, Source::Camera),
    ProcessSpec {
        niceness: 0,
        grace: true,
        ..consumer(ProcessId::Controller, Source::Controller)
    },
    ProcessSpec {
        niceness: 0,
        grace: true,
        resume_flag: Some("--resume"),
        consumers: Some(5),
        ..consumer(ProcessId::Truth, Source::Truth)
    },
];

/// The name of a process (its binary is `smsnav-<name>`).
pub fn process_name(p: ProcessId) -> &'static str {
    match p {
        ProcessId::Truth => "truth",
        ProcessId::Camera => "camera",
        ProcessId::Encoders => "encoders",
        ProcessId::Estimator => "estimator",
        ProcessId::Logger => "logger",
        ProcessId::Controller => "controller",
    }
}

impl ProcessSpec {
    /// Its name.
    pub fn name(&self) -> &'static str {
        process_name(self.id)
    }

    /// Its binary's file name.
    pub fn binary(&self) -> String {
        format!("smsnav-{}", self.name())
    }

    /// Its own arguments (after the common `--config`, `--run-id`, `--log-level`).
    pub fn args(&self, grace_s: f64, out_root: &Path, restarts: u32) -> Vec<OsString> {
        let mut a: Vec<OsString> = Vec::new();
        if let Some(n) = self.consumers {
            a.extend(["--consumers".into(), n.to_string().into()]);
        }
        if self.grace {
            a.extend(["--grace-s".into(), format!("{grace_s}").into()]);
        }
        if self.output_dir {
            a.extend(["--output-dir".into(), out_root.as_os_str().to_owned()]);
        }
        if let Some(flag) = self.resume_flag.filter(|_| restarts > 0) {
            a.push(flag.into());
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every process once, named as its health source, truth last and waiting for all others.
    #[test]
    fn the_table_names_each_process_once_and_truth_waits_for_the_rest() {
        let mut names: Vec<&str> = SPECS.iter().map(|s| s.name()).collect();
        for s in &SPECS {
            assert_eq!(s.name(), s.source.name(), "{s:?}");
        }
        assert_eq!(SPECS.last().unwrap().id, ProcessId::Truth);
        assert_eq!(SPECS.last().unwrap().consumers, Some(SPECS.len() - 1));
        names.sort();
        names.dedup();
        assert_eq!(names.len(), SPECS.len());
    }

    #[test]
    fn only_a_restarted_truth_gets_the_resume_flag() {
        let truth = SPECS.last().unwrap();
        let out = Path::new("/out");
        let first = truth.args(20.0, out, 0);
        assert!(!first.contains(&"--resume".into()));
        assert!(first.contains(&"--consumers".into()));
        assert!(truth.args(20.0, out, 1).contains(&"--resume".into()));
        let logger = &SPECS[0];
        assert_eq!(
            logger.args(20.0, out, 2),
            vec![OsString::from("--output-dir"), OsString::from("/out")]
        );
    }
}
