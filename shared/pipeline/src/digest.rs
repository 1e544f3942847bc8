//! A digest of the sensor streams (FNV-1a over every field a consumer can read), computed the
//! same way by `smsnav ipc-probe sensors` on the IPC streams and by in-process runs, so a test
//! can show the processes publish exactly what the library computes.

use smsnav_msgs::{Feature, FeatureFrameHeader, JointReadings};

const OFFSET: u64 = 0xcbf29ce484222325;
const PRIME: u64 = 0x100000001b3;

fn fnv(d: &mut u64, x: u64) {
    for b in x.to_le_bytes() {
        *d = (*d ^ b as u64).wrapping_mul(PRIME);
    }
}

/// One digest per stream (each stream is in order; their interleaving depends on timing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorDigest {
    joints: u64,
    frames: u64,
}

impl Default for SensorDigest {
    fn default() -> Self {
        SensorDigest {
            joints: OFFSET,
            frames: OFFSET,
        }
    }
}

impl SensorDigest {
    /// Adds a joint reading: header (seq, time, flags), count, mask, and per joint the raw
    /// counts, angle and rate.
    pub fn add_joints(&mut self, j: &JointReadings) {
        let d = &mut self.joints;
        fnv(d, j.header.seq);
        fnv(d, j.header.t_sim_ns);
        fnv(d, j.header.flags as u64);
        fnv(d, ((j.n_joints as u64) << 32) | j.valid_mask as u64);
        let n = (j.n_joints as usize).min(j.q_link_rad.len());
        for i in 0..n {
            fnv(d, j.counts[i] as u64);
            fnv(d, j.q_link_rad[i].to_bits());
            fnv(d, j.qd_link_rad_s[i].to_bits());
        }
    }

    /// Adds a feature frame: header (seq, time, flags), count, camera mask, and every feature.
    pub fn add_frame(&mut self, h: &FeatureFrameHeader, features: &[Feature]) {
        let d = &mut self.frames;
        fnv(d, h.header.seq);
        fnv(d, h.header.t_sim_ns);
        fnv(d, h.header.flags as u64);
        fnv(d, ((h.n_features as u64) << 32) | h.camera_mask as u64);
        for f in features {
            fnv(d, ((f.camera as u64) << 32) | f.marker_id as u64);
            fnv(d, f.u_px.to_bits());
            fnv(d, f.v_px.to_bits());
            for c in f.cov_px2 {
                fnv(d, c.to_bits());
            }
        }
    }

    /// Both streams combined, as printed (`{:016x}`).
    pub fn value(&self) -> u64 {
        let mut d = self.joints;
        fnv(&mut d, self.frames);
        d
    }
}

/// A digest of the estimate stream: every field of every estimate, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EstimateDigest(u64);

impl Default for EstimateDigest {
    fn default() -> Self {
        EstimateDigest(OFFSET)
    }
}

impl EstimateDigest {
    /// Adds an estimate.
    pub fn add(&mut self, e: &smsnav_msgs::Estimate) {
        let d = &mut self.0;
        fnv(d, e.header.seq);
        fnv(d, e.header.t_sim_ns);
        fnv(d, e.header.flags as u64);
        for b in [&e.base, &e.ee] {
            for x in b
                .r_lvlh_m
                .iter()
                .chain(&b.v_lvlh_m_s)
                .chain(&b.q_lvlh_from_body_xyzw)
                .chain(&b.omega_body_rad_s)
            {
                fnv(d, x.to_bits());
            }
        }
        for x in &e.sigma3 {
            fnv(d, x.to_bits());
        }
        fnv(d, e.nis.to_bits());
        fnv(d, ((e.n_measurements as u64) << 32) | e.n_rejected as u64);
        fnv(d, e.flags as u64);
    }

    /// The digest, as printed (`{:016x}`).
    pub fn value(&self) -> u64 {
        self.0
    }
}
