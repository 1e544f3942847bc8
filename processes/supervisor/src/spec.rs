//! The processes of a run in one table: each one's role, binary and how it is started. A
//! process is named once, by its `ProcessId` (the scenario's), whose name is its health
//! source's name and its binary's suffix.

use smsnav_config::SensorPipeline;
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

/// The processes of a run in start order: the consumers first, then the controller, truth
/// last (it waits for every other process to report ready). Truth and the controller whose
/// commands it waits for are the critical path; the consumers have truth's 10 s flow window
/// of slack. The camera is one process with `sensors.pipeline = "projected"`, two with
/// `"images"`: the extractor (`features`), then the renderer (`render`), which waits for the
/// extractor's progress.
pub fn specs(pipeline: SensorPipeline) -> Vec<ProcessSpec> {
    let mut v = vec![
        ProcessSpec {
            output_dir: true,
            ..consumer(ProcessId::Logger, Source::Logger)
        },
        consumer(ProcessId::Estimator, Source::Estimator),
        consumer(ProcessId::Encoders, Source::Encoders),
    ];
    match pipeline {
        SensorPipeline::Projected => v.push(consumer(ProcessId::Camera, Source::Camera)),
        SensorPipeline::Images => {
            v.push(consumer(ProcessId::Features, Source::Features));
            v.push(consumer(ProcessId::Render, Source::Render));
        }
    }
    v.push(ProcessSpec {
        niceness: 0,
        grace: true,
        ..consumer(ProcessId::Controller, Source::Controller)
    });
    let others = v.len();
    v.push(ProcessSpec {
        niceness: 0,
        grace: true,
        resume_flag: Some("--resume"),
        consumers: Some(others),
        ..consumer(ProcessId::Truth, Source::Truth)
    });
    v
}

/// The name of a process (its binary is `smsnav-<name>`).
pub fn process_name(p: ProcessId) -> &'static str {
    match p {
        ProcessId::Truth => "truth",
        ProcessId::Camera => "camera",
        ProcessId::Encoders => "encoders",
        ProcessId::Estimator => "estimator",
        ProcessId::Logger => "logger",
        ProcessId::Controller => "controller",
        ProcessId::Render => "render",
        ProcessId::Features => "features",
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

    /// Every process once, named as its health source, truth last and waiting for all others;
    /// the camera one process or the image chain's two, the extractor started before the
    /// renderer that waits for it.
    #[test]
    fn the_table_names_each_process_once_and_truth_waits_for_the_rest() {
        for (pipeline, n, cameras) in [
            (SensorPipeline::Projected, 6, vec!["camera"]),
            (SensorPipeline::Images, 7, vec!["features", "render"]),
        ] {
            let specs = specs(pipeline);
            assert_eq!(specs.len(), n);
            let mut names: Vec<&str> = specs.iter().map(|s| s.name()).collect();
            for s in &specs {
                assert_eq!(s.name(), s.source.name(), "{s:?}");
            }
            assert_eq!(specs.last().unwrap().id, ProcessId::Truth);
            assert_eq!(specs.last().unwrap().consumers, Some(specs.len() - 1));
            let chain: Vec<&str> = names
                .iter()
                .copied()
                .filter(|n| ["camera", "features", "render"].contains(n))
                .collect();
            assert_eq!(chain, cameras);
            names.sort();
            names.dedup();
            assert_eq!(names.len(), specs.len());
        }
    }

    #[test]
    fn only_a_restarted_truth_gets_the_resume_flag() {
        let specs = specs(SensorPipeline::Projected);
        let truth = specs.last().unwrap();
        let out = Path::new("/out");
        let first = truth.args(20.0, out, 0);
        assert!(!first.contains(&"--resume".into()));
        assert!(first.contains(&"--consumers".into()));
        assert!(truth.args(20.0, out, 1).contains(&"--resume".into()));
        let logger = &specs[0];
        assert_eq!(
            logger.args(20.0, out, 2),
            vec![OsString::from("--output-dir"), OsString::from("/out")]
        );
    }
}
