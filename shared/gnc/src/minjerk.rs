//! Minimum-jerk interpolation between keypoints (Flash & Hogan 1985): on each segment
//! `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, τ = (t − t0)/(t1 − t0), so velocity and acceleration are zero at
//! every keypoint and continuous everywhere. Before the first keypoint and after the last the
//! value holds.

use nalgebra::SVector;

/// A piecewise minimum-jerk trajectory of `N`-vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct MinJerk<const N: usize> {
    times_s: Vec<f64>,
    values: Vec<SVector<f64, N>>,
}

/// Value, first and second time derivative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<const N: usize> {
    /// Value.
    pub p: SVector<f64, N>,
    /// d/dt.
    pub v: SVector<f64, N>,
    /// d²/dt².
    pub a: SVector<f64, N>,
}

impl<const N: usize> MinJerk<N> {
    /// Keypoints `(t_s, value)` with strictly increasing times (validated by the scenario).
    pub fn new(points: Vec<(f64, SVector<f64, N>)>) -> MinJerk<N> {
        assert!(
            !points.is_empty(),
            "at least one keypoint (scenario invariant)"
        );
        let (times_s, values) = points.into_iter().unzip();
        MinJerk { times_s, values }
    }

    /// The trajectory at `t_s`.
    pub fn at(&self, t_s: f64) -> Sample<N> {
        let hold = |v: &SVector<f64, N>| Sample {
            p: *v,
            v: SVector::zeros(),
            a: SVector::zeros(),
        };
        let n = self.times_s.len();
        if t_s <= self.times_s[0] {
            return hold(&self.values[0]);
        }
        if t_s >= self.times_s[n - 1] {
            return hold(&self.values[n - 1]);
        }
        let k = self.times_s.partition_point(|t| *t <= t_s) - 1;
        let (t0, t1) = (self.times_s[k], self.times_s[k + 1]);
        let d = t1 - t0;
        let tau = (t_s - t0) / d;
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau) / d;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (d * d);
        let delta = self.values[k + 1] - self.values[k];
        Sample {
            p: self.values[k] + delta * s,
            v: delta * ds,
            a: delta * dds,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector1;

    #[test]
    fn minimum_jerk_hits_keypoints_at_rest_and_derivatives_are_consistent() {
        let m = MinJerk::new(vec![
            (0.0, Vector1::new(0.0)),
            (10.0, Vector1::new(2.0)),
            (30.0, Vector1::new(-1.0)),
        ]);
        for (t, p) in [(0.0, 0.0), (10.0, 2.0), (30.0, -1.0)] {
            let s = m.at(t);
            assert!((s.p[0] - p).abs() < 1e-12 && s.v[0].abs() < 1e-12 && s.a[0].abs() < 1e-12);
        }
        assert!((m.at(5.0).p[0] - 1.0).abs() < 1e-12, "symmetric midpoint");
        let h = 1e-5;
        for t in [1.3, 7.7, 12.0, 25.0] {
            let (sp, sm, s) = (m.at(t + h), m.at(t - h), m.at(t));
            assert!(((sp.p - sm.p)[0] / (2.0 * h) - s.v[0]).abs() < 1e-8);
            assert!(((sp.v - sm.v)[0] / (2.0 * h) - s.a[0]).abs() < 1e-7);
        }
        // peak speed of a min-jerk segment is 15/8 of the mean speed
        assert!((m.at(5.0).v[0] - 1.875 * 0.2).abs() < 1e-12);
        assert_eq!(m.at(-1.0).p[0], 0.0);
        assert_eq!(m.at(99.0).p[0], -1.0);
    }
}
