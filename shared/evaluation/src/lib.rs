//! The evaluation of a run against its truth, apart from how the run was made: the
//! `Evaluator` that pairs estimates with the truth and the encoders of their time (one for the
//! in-process runner and the logger), the run's output and its CSV writers, the summary
//! figures and text table, and the ensemble statistics of a campaign. It links no plant, no
//! pipeline step and no campaign code, so the logger evaluates what it records without them.

pub mod control;
pub mod ensemble;
pub mod evaluate;
pub mod images;
pub mod output;
pub mod summary;

pub use output::{Row, RunOutput};
pub use summary::{Summary, summarize};

/// Why a run or its evaluation failed.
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
