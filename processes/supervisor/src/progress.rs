//! The supervisor's look at the pipeline for its progress line: truth's time, markers per
//! camera in the last frame, the EE position error of the latest estimate against the truth
//! of its time.

use smsnav_msgs::topics::{EstimateTopic, FeaturesTopic, TruthTopic};
use smsnav_runtime::ProcessError;
use smsnav_runtime::{Consumer, Received};
use std::collections::VecDeque;

/// What the progress line shows.
#[derive(Default)]
pub struct Live {
    pub truth_t_ns: u64,
    pub truth_ee: VecDeque<(u64, [f64; 3])>,
    pub markers: [u32; 2],
    pub ee_error_mm: Option<(f64, f64)>,
}

impl Live {
    /// The progress line at wall time `wall_s` of a run of `duration_s`.
    pub fn line(&self, duration_s: f64, wall_s: f64, restarts: u32) -> String {
        let t = self.truth_t_ns as f64 * 1e-9;
        let rtf = t / wall_s.max(1e-9);
        let ee = self.ee_error_mm.map_or("—".to_string(), |(e, s)| {
            format!("{e:.1} mm (3σ {s:.1} mm)")
        });
        format!(
            "t {t:6.1} / {duration_s:.0} s  {rtf:5.1}× real time  markers base {} EE {}  EE error {ee}  restarts {restarts}",
            self.markers[0], self.markers[1]
        )
    }
}

/// Drains the supervisor's look at the pipeline: truth time, markers per camera in the last
/// frame, the EE position error of the latest estimate against the truth of its time.
pub fn observe(
    truth_in: &Consumer<TruthTopic>,
    est_in: &Consumer<EstimateTopic>,
    frames_in: &Consumer<FeaturesTopic>,
    live: &mut Live,
) -> Result<(), ProcessError> {
    truth_in.drain_wakeups()?;
    while let Some(r) = truth_in.try_recv()? {
        if let Received::Valid(s) = r {
            let s = s.payload();
            live.truth_t_ns = live.truth_t_ns.max(s.header.t_sim_ns);
            live.truth_ee.push_back((s.header.t_sim_ns, s.ee.r_lvlh_m));
            while live.truth_ee.len() > 4096 {
                live.truth_ee.pop_front();
            }
        }
    }
    frames_in.drain_wakeups()?;
    while let Some(r) = frames_in.try_recv()? {
        if let Received::Valid(s) = r {
            let f = s.payload();
            live.markers = [0, 1].map(|c| f.iter().filter(|x| x.camera == c).count() as u32);
        }
    }
    est_in.drain_wakeups()?;
    while let Some(r) = est_in.try_recv()? {
        if let Received::Valid(s) = r {
            let e = s.payload();
            if let Some((_, tr)) = live.truth_ee.iter().find(|(t, _)| *t == e.header.t_sim_ns) {
                let d: f64 = (0..3)
                    .map(|k| (tr[k] - e.ee.r_lvlh_m[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let s3: f64 = (15..18).map(|k| e.sigma3[k].powi(2)).sum::<f64>().sqrt();
                live.ee_error_mm = Some((d * 1e3, s3 * 1e3));
            }
        }
    }
    Ok(())
}
