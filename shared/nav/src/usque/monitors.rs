//! The filter's health monitors: the NIS against its χ² bound (divergence after
//! [`DIVERGENCE_STREAK`] updates above it) and, per camera, the updates without an accepted
//! feature (degraded after `DEGRADED_AFTER_FRAMES`). Their streaks are part of the filter's
//! state and travel in the checkpoint, so a resumed filter flags as the uninterrupted one.

use smsnav_msgs::{DEGRADED_AFTER_FRAMES, EST_FLAG_DEGRADED, EST_FLAG_INCONSISTENT};

/// Updates in a row with NIS above its 99.9 % bound before the filter flags divergence.
pub const DIVERGENCE_STREAK: u32 = 5;

/// z of the 99.9 % one-sided normal quantile.
pub const Z_999: f64 = 3.090_232_306_167_813;
/// z of the 97.5 % quantile.
pub const Z_975: f64 = 1.959_963_984_540_054;

/// χ² quantile for `k` degrees of freedom at the normal quantile `z` (Wilson–Hilferty: within
/// 3 % for k ≥ 2 in the tails used here, 0.1 % for k ≥ 100; the mean-NIS bands of a run have
/// thousands of degrees of freedom).
pub fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The monitors' streaks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Monitors {
    /// Updates in a row with NIS above its 99.9 % bound.
    pub nis_streak: u32,
    /// Per camera, updates in a row without an accepted feature of it.
    pub starved: [u32; 2],
}

impl Monitors {
    /// Whether a camera has given no accepted feature for [`DEGRADED_AFTER_FRAMES`] updates.
    pub fn degraded(&self) -> bool {
        self.starved.iter().any(|s| *s >= DEGRADED_AFTER_FRAMES)
    }

    /// Records one step: its NIS over `n_measurements` scalars (no update: 0) and, per camera,
    /// whether it gave an accepted feature. Returns the flags that hold after it
    /// (`EST_FLAG_INCONSISTENT`, `EST_FLAG_DEGRADED`).
    pub fn record(&mut self, nis: f64, n_measurements: u32, seen: [bool; 2]) -> u32 {
        let mut flags = 0;
        if n_measurements > 0 {
            if nis > chi2_quantile(n_measurements as f64, Z_999) {
                self.nis_streak += 1;
            } else {
                self.nis_streak = 0;
            }
        }
        if self.nis_streak >= DIVERGENCE_STREAK {
            flags |= EST_FLAG_INCONSISTENT;
        }
        for (starved, seen) in self.starved.iter_mut().zip(seen) {
            *starved = if seen { 0 } else { starved.saturating_add(1) };
        }
        if self.degraded() {
            flags |= EST_FLAG_DEGRADED;
        }
        flags
    }
}
