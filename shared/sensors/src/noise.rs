//! Pixel noise and the scenario's camera faults, drawn from counter-based streams keyed by
//! (seed, camera, frame index, marker): a rerun, a restarted camera process and an in-process run
//! draw exactly the same numbers, whatever else happened before.

use crate::camera::Rejection;
use nalgebra::Vector2;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use smsnav_config::random::{Stream, stream};
use smsnav_config::{Fault, FaultEffect};

/// One camera's faults, active over `[start, end)` in ns.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraFault {
    /// No image.
    Outage,
    /// With `probability` per feature, a displacement of `size_px` in a random direction.
    Outliers {
        /// Probability per feature.
        probability: f64,
        /// Displacement, px.
        size_px: f64,
    },
    /// With `probability` per feature, NaN coordinates.
    NanPixels {
        /// Probability per feature.
        probability: f64,
    },
    /// With `probability` per feature, another marker's id.
    WrongIds {
        /// Probability per feature.
        probability: f64,
    },
    /// Something in the image (the image chain's renderer draws it; features unaffected here).
    Image(smsnav_config::ImageFault),
}

/// A fault with its window.
#[derive(Debug, Clone, PartialEq)]
pub struct Windowed {
    /// Start, ns.
    pub start_ns: u64,
    /// End (exclusive), ns.
    pub end_ns: u64,
    /// The fault.
    pub fault: CameraFault,
}

impl Windowed {
    /// Whether it acts at `t_ns`.
    pub fn active(&self, t_ns: u64) -> bool {
        t_ns >= self.start_ns && t_ns < self.end_ns
    }
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// The faults of camera `cam` (0 base, 1 EE) in a scenario.
pub fn camera_faults(faults: &[Fault], cam: usize) -> Vec<Windowed> {
    faults
        .iter()
        .filter(|f| f.camera_index() == Some(cam))
        .filter_map(|f| {
            let fault = match f.effect {
                FaultEffect::Outage => CameraFault::Outage,
                FaultEffect::PixelOutliers {
                    probability,
                    size_px,
                } => CameraFault::Outliers {
                    probability,
                    size_px,
                },
                FaultEffect::NanPixels { probability } => CameraFault::NanPixels { probability },
                FaultEffect::WrongMarkerIds { probability } => {
                    CameraFault::WrongIds { probability }
                }
                FaultEffect::Image(k) => CameraFault::Image(k),
                _ => return None,
            };
            Some(Windowed {
                start_ns: ns(f.window.start_s),
                end_ns: ns(f.window.end_s),
                fault,
            })
        })
        .collect()
}

/// One reported feature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Reported marker id (wrong under a wrong-id fault).
    pub marker_id: u32,
    /// Pixel coordinates with noise (and faults), px.
    pub uv: Vector2<f64>,
}

/// One camera's output for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Whether an image was delivered (false during an outage).
    pub delivered: bool,
    /// Reported features, in marker order.
    pub detections: Vec<Detection>,
    /// Markers not reported, with why.
    pub rejected: Vec<(u32, Rejection)>,
}

/// Noise and faults of one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraNoise {
    /// Scenario seed.
    pub seed: u64,
    /// Camera index.
    pub camera: u32,
    /// Pixel noise, 1σ per coordinate, px.
    pub sigma_px: f64,
    /// Faults with their windows.
    pub faults: Vec<Windowed>,
}

impl CameraNoise {
    /// Applies noise and faults to the ideal projections of frame `frame_index` at `t_ns`.
    /// `ideal` is, per marker id, its projection or why it is not seen; `all_ids` the target's
    /// marker ids (for wrong-id faults).
    pub fn frame(
        &self,
        frame_index: u64,
        t_ns: u64,
        ideal: &[(u32, Result<Vector2<f64>, Rejection>)],
        all_ids: &[u32],
    ) -> Frame {
        self.apply(frame_index, t_ns, ideal, all_ids, self.sigma_px)
    }

    /// The faults alone on measured positions (`measured`: per marker id, where an extractor
    /// found it, or why it is not reported): the same draws as [`CameraNoise::frame`], no pixel
    /// noise added (the image chain's noise is in its images).
    pub fn faults_on(
        &self,
        frame_index: u64,
        t_ns: u64,
        measured: &[(u32, Result<Vector2<f64>, Rejection>)],
        all_ids: &[u32],
    ) -> Frame {
        self.apply(frame_index, t_ns, measured, all_ids, 0.0)
    }

    /// Whether camera images are delivered at `t_ns` (no outage).
    pub fn delivers(&self, t_ns: u64) -> bool {
        !self
            .faults
            .iter()
            .any(|f| f.active(t_ns) && matches!(f.fault, CameraFault::Outage))
    }

    fn apply(
        &self,
        frame_index: u64,
        t_ns: u64,
        ideal: &[(u32, Result<Vector2<f64>, Rejection>)],
        all_ids: &[u32],
        sigma_px: f64,
    ) -> Frame {
        let active: Vec<&CameraFault> = self
            .faults
            .iter()
            .filter(|f| f.active(t_ns))
            .map(|f| &f.fault)
            .collect();
        if active.iter().any(|f| matches!(f, CameraFault::Outage)) {
            return Frame {
                delivered: false,
                detections: Vec::new(),
                rejected: Vec::new(),
            };
        }
        let mut out = Frame {
            delivered: true,
            detections: Vec::new(),
            rejected: Vec::new(),
        };
        for (id, seen) in ideal {
            let uv = match seen {
                Ok(uv) => *uv,
                Err(why) => {
                    out.rejected.push((*id, *why));
                    continue;
                }
            };
            // stream key: camera (8 bits), frame (32 bits), marker (16 bits)
            let key = ((self.camera as u64) << 48)
                | ((frame_index & 0xffff_ffff) << 16)
                | (*id as u64 & 0xffff);
            let mut rng = stream(self.seed, Stream::Camera, key);
            // fixed draw order, so a fault never changes the other draws
            let (nu, nv): (f64, f64) = (
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            );
            let (u_fault, u_dir, u_nan, u_id, u_pick): (f64, f64, f64, f64, f64) = (
                rng.random(),
                rng.random(),
                rng.random(),
                rng.random(),
                rng.random(),
            );
            let mut d = Detection {
                marker_id: *id,
                uv: uv + Vector2::new(nu, nv) * sigma_px,
            };
            for f in &active {
                match f {
                    CameraFault::Outliers {
                        probability,
                        size_px,
                    } if u_fault < *probability => {
                        let a = u_dir * std::f64::consts::TAU;
                        d.uv += Vector2::new(a.cos(), a.sin()) * *size_px;
                    }
                    CameraFault::NanPixels { probability } if u_nan < *probability => {
                        d.uv = Vector2::new(f64::NAN, f64::NAN);
                    }
                    CameraFault::WrongIds { probability }
                        if u_id < *probability && all_ids.len() > 1 =>
                    {
                        let others: Vec<u32> =
                            all_ids.iter().copied().filter(|x| x != id).collect();
                        d.marker_id =
                            others[((u_pick * others.len() as f64) as usize).min(others.len() - 1)];
                    }
                    _ => {}
                }
            }
            out.detections.push(d);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ideal() -> Vec<(u32, Result<Vector2<f64>, Rejection>)> {
        (0..8)
            .map(|i| {
                (
                    i,
                    if i % 3 == 2 {
                        Err(Rejection::Unlit)
                    } else {
                        Ok(Vector2::new(100.0 + i as f64, 200.0))
                    },
                )
            })
            .collect()
    }

    #[test]
    fn same_seed_same_measurements_and_unit_sigma() {
        let n = CameraNoise {
            seed: 42,
            camera: 1,
            sigma_px: 1.0,
            faults: vec![],
        };
        let ids: Vec<u32> = (0..8).collect();
        let a = n.frame(17, 17_000_000_000, &ideal(), &ids);
        assert_eq!(a, n.frame(17, 17_000_000_000, &ideal(), &ids));
        assert_ne!(a, n.frame(18, 18_000_000_000, &ideal(), &ids));
        assert_ne!(
            a,
            CameraNoise {
                seed: 43,
                ..n.clone()
            }
            .frame(17, 17_000_000_000, &ideal(), &ids)
        );
        assert_eq!(
            a.rejected,
            vec![(2, Rejection::Unlit), (5, Rejection::Unlit)]
        );
        // the noise has the configured σ
        let (mut s, mut s2, mut k) = (0.0, 0.0, 0.0);
        for f in 0..2000 {
            for d in n.frame(f, f * 1_000_000_000, &ideal(), &ids).detections {
                let e = d.uv.x - (100.0 + d.marker_id as f64);
                s += e;
                s2 += e * e;
                k += 1.0;
            }
        }
        let (mean, sd) = (s / k, (s2 / k - (s / k).powi(2)).sqrt());
        assert!(
            mean.abs() < 0.03 && (sd - 1.0).abs() < 0.03,
            "mean {mean} sd {sd}"
        );
    }

    #[test]
    fn faults_appear_exactly_in_their_windows() {
        let w = |start_s: f64, end_s: f64, fault| Windowed {
            start_ns: ns(start_s),
            end_ns: ns(end_s),
            fault,
        };
        let n = CameraNoise {
            seed: 7,
            camera: 0,
            sigma_px: 1.0,
            faults: vec![
                w(10.0, 20.0, CameraFault::Outage),
                w(30.0, 40.0, CameraFault::NanPixels { probability: 1.0 }),
                w(
                    50.0,
                    60.0,
                    CameraFault::Outliers {
                        probability: 1.0,
                        size_px: 50.0,
                    },
                ),
                w(70.0, 80.0, CameraFault::WrongIds { probability: 1.0 }),
            ],
        };
        let ids: Vec<u32> = (0..8).collect();
        let at = |t: f64| n.frame(t as u64, ns(t), &ideal(), &ids);
        for t in [9.0, 20.0, 29.0, 40.0, 49.0, 60.0, 69.0, 80.0] {
            let f = at(t);
            assert!(
                f.delivered
                    && f.detections.iter().all(|d| d.uv.x.is_finite()
                        && (d.uv.x - (100.0 + d.marker_id as f64)).abs() < 6.0),
                "clean at {t} s"
            );
        }
        assert!(!at(10.0).delivered && !at(19.0).delivered);
        assert!(
            at(30.0).detections.iter().all(|d| d.uv.x.is_nan())
                && at(39.0).detections.iter().all(|d| d.uv.y.is_nan())
        );
        for d in at(55.0).detections {
            let e = (d.uv - Vector2::new(100.0 + d.marker_id as f64, 200.0)).norm();
            assert!((e - 50.0).abs() < 6.0, "outlier size {e}");
        }
        let clean = at(69.0);
        let wrong = at(75.0);
        assert!(
            wrong
                .detections
                .iter()
                .zip(ideal().iter().filter(|(_, r)| r.is_ok()))
                .all(|(d, (id, _))| d.marker_id != *id)
        );
        assert!(
            clean
                .detections
                .iter()
                .zip(ideal().iter().filter(|(_, r)| r.is_ok()))
                .all(|(d, (id, _))| d.marker_id == *id)
        );
    }
}
