//! The process noise: white accelerations per body, discretized exactly over an interval.

use super::Mat24;
use smsnav_geometry::Grp;
use smsnav_msgs::error_state as es;

/// Process-noise PSDs per block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Psd {
    /// Base linear acceleration, m²/s³.
    pub base_lin: f64,
    /// Base angular acceleration, rad²/s³.
    pub base_ang: f64,
    /// EE linear acceleration, m²/s³.
    pub ee_lin: f64,
    /// EE angular acceleration, rad²/s³.
    pub ee_ang: f64,
}

/// Discrete process noise of white accelerations over `dt_s`, error-state order: per axis
/// `[q dt³/3, q dt²/2; q dt²/2, q dt]` for (attitude, rate) and (position, velocity), the
/// attitude rows and columns in GRP units (`grp.per_radian()`, 1 for `a = 1, f = 4`).
pub fn process_noise24(psd: &Psd, dt_s: f64, grp: &Grp) -> Mat24 {
    let g = grp.per_radian();
    let blocks = [
        (es::BASE_ATTITUDE, es::BASE_RATE, psd.base_ang, g),
        (es::BASE_POSITION, es::BASE_VELOCITY, psd.base_lin, 1.0),
        (es::EE_ATTITUDE, es::EE_RATE, psd.ee_ang, g),
        (es::EE_POSITION, es::EE_VELOCITY, psd.ee_lin, 1.0),
    ];
    let mut q24 = Mat24::zeros();
    let (d2, d3) = (dt_s * dt_s / 2.0, dt_s * dt_s * dt_s / 3.0);
    for (a, b, s, g) in blocks {
        for k in 0..3 {
            q24[(a + k, a + k)] = s * d3 * (g * g);
            q24[(a + k, b + k)] = s * d2 * g;
            q24[(b + k, a + k)] = s * d2 * g;
            q24[(b + k, b + k)] = s * dt_s;
        }
    }
    q24
}
