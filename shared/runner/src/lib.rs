//! In-process runs: the truth, the sensors and the estimator in one process, with the same
//! library steps the pipeline processes use (`pipeline`, `nav::Estimator`), so a run here gives
//! the multi-process pipeline's estimates bit for bit. `smsnav estimate` and the Monte-Carlo
//! campaigns build on it. Also the filter's initial estimate, which the estimator process
//! computes the same way.

pub mod campaign;
pub mod evaluate;
pub mod model_truth;
pub mod run;
pub mod summary;

pub use run::{Row, RunOptions, RunOutput, run};
/// The initial estimate (`nav::initial`; re-exported for the runner's callers).
pub use smsnav_nav::initial;
pub use smsnav_nav::initial::{initial_filter, planned_initial_state};
pub use summary::{Summary, summarize};

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The truth plant failed.
    #[error("truth: {0}")]
    Truth(String),
    /// A sensor step failed.
    #[error("sensors: {0}")]
    Sensors(String),
    /// The navigation model or filter could not be built.
    #[error("navigation: {0}")]
    Nav(String),
    /// Writing outputs failed.
    #[error("output: {0}")]
    Io(#[from] std::io::Error),
}

impl From<smsnav_nav::NavError> for RunError {
    fn from(e: smsnav_nav::NavError) -> RunError {
        RunError::Nav(e.to_string())
    }
}
