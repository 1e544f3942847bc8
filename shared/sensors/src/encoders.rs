//! Motor-side joint encoders: the motor angle quantized to the encoder's counts (plus optional
//! count noise), read through the gear ratio as a link angle; the rate as the encoder gives it,
//! the difference of successive readings over the sample period. Faults: stuck (the reading
//! holds) and bias (an offset on the link angle).

use rand_distr::{Distribution, StandardNormal};
use smsnav_config::random::{Stream, stream};
use smsnav_config::{Fault, FaultEffect, FaultTarget};

/// One joint encoder fault over `[start, end)`, ns.
#[derive(Debug, Clone, PartialEq)]
pub enum EncoderFault {
    /// The reading of `joint` holds its last value.
    Stuck {
        /// Joint index.
        joint: usize,
        /// Start, ns.
        start_ns: u64,
        /// End, ns.
        end_ns: u64,
    },
    /// The link angle of `joint` is offset by `bias_rad`.
    Bias {
        /// Joint index.
        joint: usize,
        /// Start, ns.
        start_ns: u64,
        /// End, ns.
        end_ns: u64,
        /// Offset, rad.
        bias_rad: f64,
    },
}

/// The encoder faults of a scenario.
pub fn encoder_faults(faults: &[Fault]) -> Vec<EncoderFault> {
    let ns = |s: f64| (s * 1e9).round() as u64;
    faults
        .iter()
        .filter_map(|f| {
            let FaultTarget::Joint(joint) = f.target else {
                return None;
            };
            let (joint, start_ns, end_ns) =
                (joint as usize, ns(f.window.start_s), ns(f.window.end_s));
            match f.effect {
                FaultEffect::EncoderStuck => Some(EncoderFault::Stuck {
                    joint,
                    start_ns,
                    end_ns,
                }),
                FaultEffect::EncoderBias { bias_deg } => Some(EncoderFault::Bias {
                    joint,
                    start_ns,
                    end_ns,
                    bias_rad: bias_deg.to_radians(),
                }),
                _ => None,
            }
        })
        .collect()
}

/// Why a set of motor angles cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncoderError {
    /// The sample's joint count is not the scenario's.
    #[error("{got} motor angles, the scenario's arm has {expected} joints")]
    JointCount {
        /// Angles given.
        got: usize,
        /// Joints of the scenario.
        expected: usize,
    },
}

/// One set of readings.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// Raw motor counts.
    pub counts: Vec<i64>,
    /// Link angle read through the gear, rad.
    pub q_link_rad: Vec<f64>,
    /// Link rate (difference of readings), rad/s.
    pub qd_link_rad_s: Vec<f64>,
}

/// The encoders of the arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoders {
    seed: u64,
    counts_per_rev: f64,
    noise_sigma_counts: f64,
    gear: Vec<f64>,
    faults: Vec<EncoderFault>,
    last: Option<(u64, Vec<i64>, Vec<f64>)>,
}

impl Encoders {
    /// From the scenario.
    pub fn new(scenario: &smsnav_config::Scenario) -> Encoders {
        let e = &scenario.file.sensors.encoders;
        Encoders {
            seed: scenario.file.run.seed,
            counts_per_rev: e.counts_per_rev as f64,
            noise_sigma_counts: e.noise_sigma_counts,
            gear: scenario.file.joints.gear_ratio.clone(),
            faults: encoder_faults(&scenario.file.faults),
            last: None,
        }
    }

    /// Reads motor angles `q_motor_rad` at sample `index`, time `t_ns`.
    pub fn read(
        &mut self,
        index: u64,
        t_ns: u64,
        q_motor_rad: &[f64],
    ) -> Result<Reading, EncoderError> {
        let n = q_motor_rad.len();
        if n != self.gear.len() {
            return Err(EncoderError::JointCount {
                got: n,
                expected: self.gear.len(),
            });
        }
        let mut rng = stream(self.seed, Stream::Encoders, index);
        let per_rad = self.counts_per_rev / std::f64::consts::TAU;
        let mut counts: Vec<i64> = q_motor_rad
            .iter()
            .map(|th| {
                let noise: f64 = StandardNormal.sample(&mut rng);
                (th * per_rad + noise * self.noise_sigma_counts).round() as i64
            })
            .collect();
        let mut bias = vec![0.0; n];
        for f in &self.faults {
            match f {
                EncoderFault::Stuck {
                    joint,
                    start_ns,
                    end_ns,
                } if t_ns >= *start_ns && t_ns < *end_ns && *joint < n => {
                    if let Some((_, c, _)) = &self.last {
                        counts[*joint] = c[*joint];
                    }
                }
                EncoderFault::Bias {
                    joint,
                    start_ns,
                    end_ns,
                    bias_rad,
                } if t_ns >= *start_ns && t_ns < *end_ns && *joint < n => {
                    bias[*joint] += bias_rad;
                }
                _ => {}
            }
        }
        let q: Vec<f64> = counts
            .iter()
            .enumerate()
            .map(|(i, c)| *c as f64 / per_rad / self.gear[i] + bias[i])
            .collect();
        let qd = match &self.last {
            Some((t0, _, q0)) if t_ns > *t0 => {
                let dt = (t_ns - t0) as f64 * 1e-9;
                q.iter().zip(q0).map(|(a, b)| (a - b) / dt).collect()
            }
            _ => vec![0.0; n],
        };
        self.last = Some((t_ns, counts.clone(), q.clone()));
        Ok(Reading {
            counts,
            q_link_rad: q,
            qd_link_rad_s: qd,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(faults: &str) -> smsnav_config::Scenario {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
        let text = std::fs::read_to_string(&path).unwrap() + faults;
        smsnav_config::Scenario::from_toml(&text, &path).unwrap()
    }

    #[test]
    fn readings_are_quantized_through_the_gear_with_differenced_rates() {
        let s = scenario("");
        let mut e = Encoders::new(&s);
        let lsb = std::f64::consts::TAU / 65536.0 / 100.0;
        let theta = |t: f64| {
            (0..7)
                .map(|i| 100.0 * (0.3 + 0.1 * i as f64 + 0.02 * t))
                .collect::<Vec<f64>>()
        };
        let r0 = e.read(0, 0, &theta(0.0)).unwrap();
        let r1 = e.read(1, 10_000_000, &theta(0.01)).unwrap();
        for i in 0..7 {
            assert!(
                (r1.q_link_rad[i] - theta(0.01)[i] / 100.0).abs() <= 0.5 * lsb + 1e-15,
                "quantization"
            );
            assert!(
                (r1.qd_link_rad_s[i] - 0.02).abs() < lsb / 0.01 + 1e-12,
                "rate {}",
                r1.qd_link_rad_s[i]
            );
        }
        assert_eq!(r0.qd_link_rad_s, vec![0.0; 7]);
        // same seed, same readings (noise off here, but the draw is keyed all the same)
        let mut e2 = Encoders::new(&s);
        assert_eq!(e2.read(0, 0, &theta(0.0)).unwrap(), r0);
        // a sample with another joint count is refused, not indexed out of bounds
        assert_eq!(
            e2.read(1, 10_000_000, &[0.0; 9]),
            Err(EncoderError::JointCount {
                got: 9,
                expected: 7
            })
        );
    }

    #[test]
    fn stuck_and_bias_faults_act_exactly_in_their_windows() {
        let s = scenario(
            "\n[[faults]]\nkind = \"encoder_stuck\"\njoint = 2\nstart_s = 0.05\nend_s = 0.1\n\n[[faults]]\nkind = \"encoder_bias\"\njoint = 4\nstart_s = 0.02\nend_s = 0.04\nbias_deg = 1.0\n",
        );
        let mut e = Encoders::new(&s);
        let mut readings = Vec::new();
        for k in 0..15u64 {
            let th: Vec<f64> = (0..7)
                .map(|i| 100.0 * (0.1 * i as f64 + 0.05 * k as f64))
                .collect();
            readings.push((k, e.read(k, k * 10_000_000, &th).unwrap()));
        }
        for (k, r) in &readings {
            let t = *k as f64 * 0.01;
            let expected = 0.05 * *k as f64;
            // windows in samples (10 ms): stuck over [50, 100) ms, biased over [20, 40) ms
            let stuck = (5..10).contains(k);
            let q2 = r.q_link_rad[2];
            if stuck {
                assert!(
                    (q2 - 0.2 - 0.05 * 4.0).abs() < 1e-5,
                    "joint 2 holds its 40 ms reading at {t}: {q2}"
                );
            } else {
                assert!((q2 - (0.2 + expected)).abs() < 1e-5, "joint 2 free at {t}");
            }
            let biased = (2..4).contains(k);
            let d4 = r.q_link_rad[4] - (0.4 + expected);
            assert!(
                (d4 - if biased { 1f64.to_radians() } else { 0.0 }).abs() < 1e-5,
                "joint 4 at {t}: {d4}"
            );
        }
    }
}
