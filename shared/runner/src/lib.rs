//! In-process runs: the truth, the sensors and the estimator in one process, with the same
//! library steps the pipeline processes use (`pipeline`, `nav::Estimator`), so a run here gives
//! the multi-process pipeline's estimates bit for bit (a closed loop with the estimates fed
//! back to the flight software); the Monte-Carlo campaigns and the model truth. `smsnav
//! estimate` and `smsnav campaign` build on it. The evaluation of a run is
//! `smsnav-evaluation` (re-exported here).

pub mod campaign;
pub mod model_truth;
pub mod run;

pub use run::{RunOptions, run};
pub use smsnav_evaluation::{Row, RunError, RunOutput, Summary, evaluate, summarize, summary};
/// The initial estimate (`nav::initial`; re-exported for the runner's callers).
pub use smsnav_nav::initial;
pub use smsnav_nav::initial::{initial_filter, planned_initial_state};
