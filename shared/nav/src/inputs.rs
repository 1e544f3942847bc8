//! The filter's known inputs between two updates: joint readings (interpolated linearly between
//! samples, as the paper's exact encoders) and commands (zero-order hold: each holds from its
//! time until the next), kept in simulation-time order.

use crate::NavError;
use smsnav_msgs::{Commands, Header, JointReadings, MAX_JOINTS, Source};
use std::collections::VecDeque;

/// Joint angles and rates at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample {
    /// Time, ns.
    pub t_ns: u64,
    /// Link angles, rad.
    pub q: [f64; MAX_JOINTS],
    /// Link rates, rad/s.
    pub qd: [f64; MAX_JOINTS],
}

/// Commands in force from `t_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandSample {
    /// Time from which they hold, ns.
    pub t_ns: u64,
    /// Base torque, N·m, base body axes.
    pub torque_body: [f64; 3],
    /// Base force, N, base body axes.
    pub force_body: [f64; 3],
    /// Link-side joint torques, N·m.
    pub tau: [f64; MAX_JOINTS],
    /// The rigid model's feed-forward link torques τ_ff, N·m: the drives pre-compensate their
    /// deflection τ_ff/K in the motor reference.
    pub tau_ff: [f64; MAX_JOINTS],
    /// The drives' joint reference at `t_ns`, rad (ramped with `qd_ref` until the next).
    pub q_ref: [f64; MAX_JOINTS],
    /// Its rate, rad/s.
    pub qd_ref: [f64; MAX_JOINTS],
    /// Its acceleration, rad/s² (held until the next).
    pub qdd_ref: [f64; MAX_JOINTS],
}

impl CommandSample {
    /// The sample a command message carries.
    pub fn of(c: &Commands) -> CommandSample {
        CommandSample {
            t_ns: c.header.t_sim_ns,
            torque_body: c.torque_base_body_nm,
            force_body: c.force_base_body_n,
            tau: c.tau_joint_nm,
            tau_ff: c.tau_ff_nm,
            q_ref: c.q_ref_rad,
            qd_ref: c.qd_ref_rad_s,
            qdd_ref: c.qdd_ref_rad_s2,
        }
    }

    /// The command message of this sample (`n_joints` joints, from `source`): what a
    /// checkpoint carries, so that [`CommandSample::of`] gives this sample back.
    pub fn message(&self, source: Source, n_joints: u32) -> Commands {
        Commands {
            header: Header::new(source, 0, self.t_ns),
            n_joints,
            torque_base_body_nm: self.torque_body,
            force_base_body_n: self.force_body,
            tau_joint_nm: self.tau,
            tau_ff_nm: self.tau_ff,
            q_ref_rad: self.q_ref,
            qd_ref_rad_s: self.qd_ref,
            qdd_ref_rad_s2: self.qdd_ref,
            ..Commands::default()
        }
    }

    /// The drives' reference rate and acceleration at `t_ns` (at or after the sample's time):
    /// the rate ramped with the acceleration (the first `qd.len()` joints).
    pub fn reference_motion_at(&self, t_ns: u64, qd: &mut [f64], qdd: &mut [f64]) {
        let dt = t_ns.saturating_sub(self.t_ns) as f64 * 1e-9;
        for i in 0..qd.len() {
            qdd[i] = self.qdd_ref[i];
            qd[i] = self.qd_ref[i] + self.qdd_ref[i] * dt;
        }
    }
}

/// Why an input sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum InputRejection {
    /// Its time is not after the last accepted one (duplicate or going backwards).
    #[error("time {t_ns} ns not after the last accepted {last_ns} ns")]
    NotAfterLast {
        /// The sample's time.
        t_ns: u64,
        /// The last accepted time.
        last_ns: u64,
    },
    /// Its joint count is not the model's.
    #[error("{got} joints, the model has {expected}")]
    JointCount {
        /// In the sample.
        got: usize,
        /// The model's.
        expected: usize,
    },
    /// A joint is flagged invalid (stuck or unusable encoder).
    #[error("joint readings with invalid joints (mask {mask:#x})")]
    InvalidJoints {
        /// The valid mask.
        mask: u32,
    },
}

/// Encoder counts per sample a joint must have moved by for a reading that repeats the last
/// one exactly to count as a stuck encoder: stopping from that rate within one 10 ms sample
/// takes a deceleration of ≥ 1.5 counts per sample² (≈ 0.015 rad/s² at the link with the
/// default encoders), some fifty times the guidance's largest joint acceleration.
pub const STUCK_COUNTS: f64 = 2.0;

/// Input history.
#[derive(Debug, Clone)]
pub struct Inputs {
    n_joints: usize,
    joints: VecDeque<JointSample>,
    commands: VecDeque<CommandSample>,
    /// One encoder count at the link, rad, per joint (0: no stuck check).
    count_rad: [f64; MAX_JOINTS],
    /// The last reading's angles as the encoders gave them.
    raw_last: Option<[f64; MAX_JOINTS]>,
    /// Joints whose encoder is held as stuck.
    stuck: [bool; MAX_JOINTS],
    /// Joint readings in which at least one joint was held as stuck (and extrapolated).
    pub stuck_readings: u64,
}

impl Inputs {
    /// Empty history for an arm of `n_joints`, without the stuck-encoder check.
    pub fn new(n_joints: usize) -> Inputs {
        Inputs {
            n_joints,
            joints: VecDeque::new(),
            commands: VecDeque::new(),
            count_rad: [0.0; MAX_JOINTS],
            raw_last: None,
            stuck: [false; MAX_JOINTS],
            stuck_readings: 0,
        }
    }

    /// With the stuck-encoder check for encoders of `count_rad` (one count at the link, rad,
    /// per joint): a joint whose reading repeats the last one exactly although it moved by at
    /// least [`STUCK_COUNTS`] counts in the sample before is held as stuck; its angle is
    /// extrapolated at its last rate until the reading moves again (then the rate is taken
    /// against the extrapolation, not the frozen value), and the reading is counted in
    /// [`Inputs::stuck_readings`].
    pub fn with_stuck_check(mut self, count_rad: &[f64]) -> Inputs {
        for (c, v) in self.count_rad.iter_mut().zip(count_rad) {
            *c = *v;
        }
        self
    }

    /// The checks every input sample passes: this arm's joint count, a time after the last.
    fn check(&self, n: usize, t_ns: u64, last_ns: Option<u64>) -> Result<(), InputRejection> {
        if n != self.n_joints {
            return Err(InputRejection::JointCount {
                got: n,
                expected: self.n_joints,
            });
        }
        match last_ns {
            Some(last_ns) if t_ns <= last_ns => Err(InputRejection::NotAfterLast { t_ns, last_ns }),
            _ => Ok(()),
        }
    }

    /// Adds a validated joint reading.
    pub fn push_joints(&mut self, j: &JointReadings) -> Result<(), InputRejection> {
        let n = j.n_joints as usize;
        let t = j.header.t_sim_ns;
        self.check(n, t, self.joints.back().map(|s| s.t_ns))?;
        let all = ((1u64 << n) - 1) as u32;
        if j.valid_mask & all != all {
            return Err(InputRejection::InvalidJoints { mask: j.valid_mask });
        }
        let (mut q, mut qd) = (j.q_link_rad, j.qd_link_rad_s);
        if let (Some(raw), Some(last)) = (self.raw_last, self.joints.back()) {
            let dt = (t - last.t_ns) as f64 * 1e-9;
            let mut held = false;
            for i in 0..n {
                let frozen = q[i] == raw[i];
                let was_moving = (last.qd[i] * dt).abs() >= STUCK_COUNTS * self.count_rad[i];
                if self.count_rad[i] > 0.0 && frozen && (self.stuck[i] || was_moving) {
                    self.stuck[i] = true;
                    held = true;
                    q[i] = last.q[i] + last.qd[i] * dt;
                    qd[i] = last.qd[i];
                } else if self.stuck[i] {
                    // moving again: the encoder's difference spans the freeze
                    self.stuck[i] = false;
                    qd[i] = (q[i] - last.q[i]) / dt;
                }
            }
            self.stuck_readings += held as u64;
        }
        self.raw_last = Some(j.q_link_rad);
        self.joints.push_back(JointSample { t_ns: t, q, qd });
        Ok(())
    }

    /// Adds a validated command.
    pub fn push_commands(&mut self, c: &Commands) -> Result<(), InputRejection> {
        let t = c.header.t_sim_ns;
        self.check(c.n_joints as usize, t, self.commands.back().map(|s| s.t_ns))?;
        self.commands.push_back(CommandSample::of(c));
        Ok(())
    }

    /// Time up to which joint readings are known (the latest sample), ns.
    pub fn joints_until(&self) -> Option<u64> {
        self.joints.back().map(|j| j.t_ns)
    }

    /// Time up to which commands are known, ns.
    pub fn commands_until(&self) -> Option<u64> {
        self.commands.back().map(|c| c.t_ns)
    }

    /// The latest joint sample and command at or before `t_ns` (what a checkpoint at `t_ns`
    /// carries, so a resumed filter can interpolate from there).
    pub fn last_at_or_before(&self, t_ns: u64) -> (Option<&JointSample>, Option<&CommandSample>) {
        let j = self.joints.partition_point(|s| s.t_ns <= t_ns);
        let c = self.commands.partition_point(|s| s.t_ns <= t_ns);
        (
            j.checked_sub(1).and_then(|k| self.joints.get(k)),
            c.checked_sub(1).and_then(|k| self.commands.get(k)),
        )
    }

    /// Joint angles and rates at `t_ns`, linear between the bracketing samples (exact at a
    /// sample). Writes the first `n_joints` entries.
    pub fn joints_at(&self, t_ns: u64, q: &mut [f64], qd: &mut [f64]) -> Result<(), NavError> {
        let n = self.n_joints;
        // the first sample at or after t
        let k = self.joints.partition_point(|s| s.t_ns < t_ns);
        let after = self
            .joints
            .get(k)
            .ok_or_else(|| NavError::MissingInput(format!("joint readings up to {t_ns} ns")))?;
        if after.t_ns == t_ns || k == 0 {
            if after.t_ns != t_ns {
                return Err(NavError::MissingInput(format!(
                    "joint readings before {t_ns} ns"
                )));
            }
            q[..n].copy_from_slice(&after.q[..n]);
            qd[..n].copy_from_slice(&after.qd[..n]);
            return Ok(());
        }
        let before = &self.joints[k - 1];
        let s = (t_ns - before.t_ns) as f64 / (after.t_ns - before.t_ns) as f64;
        for i in 0..n {
            q[i] = before.q[i] + s * (after.q[i] - before.q[i]);
            qd[i] = before.qd[i] + s * (after.qd[i] - before.qd[i]);
        }
        Ok(())
    }

    /// Link rates at `t_ns` from what the drives were commanded and the encoder angles read
    /// since `from_ns` (samples in `[from_ns, t_ns]`): the drives' reference rate at `t_ns`
    /// plus the slope of a least-squares line through the tracking residuals `q − q_ref(t)`
    /// (each reading against the reference ramped to its time), written into `qd` (first
    /// `n_joints`). Returns `f`, the slope's variance per unit variance of an angle reading
    /// (`1 / Σ(τ − τ̄)²`, τ in s), or `None` with fewer than four readings or a reading without
    /// a command in force (then `qd` is untouched).
    ///
    /// Why the reference: the readings' own rates are 10 ms differences of quantized angles
    /// (one count in 10 ms is 1e-4 rad/s at the link with the default encoders, 10× the EE
    /// rates' σ), and a polynomial through the angles alone cannot follow the drives' motion
    /// (a quadratic over 0.5 s left 3.8e-6 rad/s RMS on the EE's rate, 2.6e-6 of it without
    /// quantization). The drives hold the motors to their reference, so the residual is slow
    /// and small, and the reference is known onboard exactly (test `arm_kinematics`).
    pub fn joint_rates_tracking(
        &self,
        from_ns: u64,
        t_ns: u64,
        compliance_rad_per_nm: &[f64],
        qd: &mut [f64],
    ) -> Option<f64> {
        let n = self.n_joints;
        let lo = self.joints.partition_point(|s| s.t_ns < from_ns);
        let hi = self.joints.partition_point(|s| s.t_ns <= t_ns);
        if hi < lo + 4 {
            return None;
        }
        let now = self.command_at(t_ns).ok()?;
        let readings = self.joints.range(lo..hi);
        let mut refs = Vec::with_capacity(hi - lo);
        for s in readings.clone() {
            refs.push(self.command_at(s.t_ns).ok()?);
        }
        let tau = |s: &JointSample| (s.t_ns as f64 - t_ns as f64) * 1e-9;
        let mean_tau = readings.clone().map(tau).sum::<f64>() / (hi - lo) as f64;
        let sxx: f64 = readings.clone().map(|s| (tau(s) - mean_tau).powi(2)).sum();
        for (i, out) in qd.iter_mut().enumerate().take(n) {
            // the motor-side reading less the deflection the drive was commanded to hold
            // (its motor reference is N (q_ref + τ_ff/K)): the link angle the drive aims at
            let compliance = compliance_rad_per_nm.get(i).copied().unwrap_or(0.0);
            let residual = |s: &JointSample, c: &CommandSample| {
                s.q[i]
                    - c.tau_ff[i] * compliance
                    - (c.q_ref[i] + c.qd_ref[i] * (s.t_ns - c.t_ns) as f64 * 1e-9)
            };
            // about the first residual, for conditioning
            let r0 = residual(&self.joints[lo], refs[0]);
            let sxy: f64 = readings
                .clone()
                .zip(&refs)
                .map(|(s, c)| (tau(s) - mean_tau) * (residual(s, c) - r0))
                .sum();
            *out = now.qd_ref[i] + sxy / sxx;
        }
        Some(1.0 / sxx)
    }

    /// The joints' accelerations over `[lo_ns, hi_ns]` from the encoder angles read in it: per
    /// joint a least-squares cubic, returned as `(t_ref_ns, [(a, b)])` with
    /// `q̈(t) = a + b (t − t_ref)` (s), or `None` with fewer than eight readings. One count of
    /// the default encoders (1e-6 rad at the link) over a 1.5 s window gives a q̈ of ≈ 1e-6
    /// rad/s²; the readings' own 10 ms rates differenced would give 1e-2.
    pub fn joint_accel_fit(&self, lo_ns: u64, hi_ns: u64) -> Option<(u64, Vec<(f64, f64)>)> {
        let n = self.n_joints;
        let lo = self.joints.partition_point(|s| s.t_ns < lo_ns);
        let hi = self.joints.partition_point(|s| s.t_ns <= hi_ns);
        if hi < lo + 8 {
            return None;
        }
        let t_ref = self.joints[lo].t_ns / 2 + self.joints[hi - 1].t_ns / 2;
        let tau = |s: &JointSample| (s.t_ns as f64 - t_ref as f64) * 1e-9;
        let row = |s: &JointSample| {
            let t = tau(s);
            nalgebra::Vector4::new(1.0, t, t * t, t * t * t)
        };
        let mut xtx = nalgebra::Matrix4::<f64>::zeros();
        for s in self.joints.range(lo..hi) {
            let x = row(s);
            xtx += x * x.transpose();
        }
        let inv = xtx.try_inverse()?;
        let coef = (0..n)
            .map(|i| {
                let q0 = self.joints[lo].q[i];
                let mut xty = nalgebra::Vector4::<f64>::zeros();
                for s in self.joints.range(lo..hi) {
                    xty += row(s) * (s.q[i] - q0);
                }
                let c = inv * xty;
                (2.0 * c[2], 6.0 * c[3])
            })
            .collect();
        Some((t_ref, coef))
    }

    /// The command in force at `t_ns`: the latest with `t ≤ t_ns`.
    pub fn command_at(&self, t_ns: u64) -> Result<&CommandSample, NavError> {
        let k = self.commands.partition_point(|c| c.t_ns <= t_ns);
        if k == 0 {
            return Err(NavError::MissingInput(format!("commands at {t_ns} ns")));
        }
        Ok(&self.commands[k - 1])
    }

    /// Drops what no propagation from `t_ns` on needs (keeps the bracketing samples).
    pub fn prune_before(&mut self, t_ns: u64) {
        while self.joints.len() > 1 && self.joints[1].t_ns <= t_ns {
            self.joints.pop_front();
        }
        while self.commands.len() > 1 && self.commands[1].t_ns <= t_ns {
            self.commands.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use smsnav_msgs::{Header, Source};

    /// A reading of one joint at `k` × 10 ms: `counts` encoder counts of `count` rad, the
    /// rate differenced against `prev_counts` as the encoders give it.
    fn reading(k: u64, counts: i64, prev_counts: i64, count: f64) -> JointReadings {
        let mut j = JointReadings {
            header: Header::new(Source::Encoders, k, k * 10_000_000),
            n_joints: 1,
            valid_mask: 1,
            ..JointReadings::default()
        };
        j.q_link_rad[0] = counts as f64 * count;
        j.qd_link_rad_s[0] = (counts - prev_counts) as f64 * count / 0.01;
        j
    }

    /// A joint moving 10 counts per sample whose encoder then repeats its reading for 5
    /// samples is held as stuck: the angle continues at the last rate (exactly where the
    /// moving joint really is) and every frozen reading is counted; when the reading moves
    /// again, the rate is taken against the extrapolation, not the frozen value. A joint
    /// creeping at under a count per sample repeats readings legitimately and is not held.
    #[test]
    fn a_stuck_encoder_is_extrapolated_and_counted_and_slow_motion_is_not() {
        let count = 1e-6;
        let mut inputs = Inputs::new(1).with_stuck_check(&[count]);
        let truth = |k: u64| 10 * k as i64; // counts of the moving joint
        for k in 0..5 {
            inputs
                .push_joints(&reading(k, truth(k), truth(k.saturating_sub(1)), count))
                .unwrap();
        }
        // frozen at sample 4's reading for samples 5..10
        for k in 5..10 {
            inputs
                .push_joints(&reading(k, truth(4), truth(4), count))
                .unwrap();
        }
        assert_eq!(inputs.stuck_readings, 5);
        let (mut q, mut qd) = ([0.0], [0.0]);
        inputs.joints_at(90_000_000, &mut q, &mut qd).unwrap();
        assert!((q[0] - truth(9) as f64 * count).abs() < 1e-15, "{q:?}");
        assert!((qd[0] - 10.0 * count / 0.01).abs() < 1e-12, "{qd:?}");
        // moving again: the encoders' rate spans the freeze (6 samples' motion in one)
        inputs
            .push_joints(&reading(10, truth(10), truth(4), count))
            .unwrap();
        inputs.joints_at(100_000_000, &mut q, &mut qd).unwrap();
        assert!((qd[0] - 10.0 * count / 0.01).abs() < 1e-9, "{qd:?}");
        assert_eq!(inputs.stuck_readings, 5);

        let mut slow = Inputs::new(1).with_stuck_check(&[count]);
        let creep = |k: u64| (k / 3) as i64; // one count every third sample
        for k in 0..30 {
            slow.push_joints(&reading(k, creep(k), creep(k.saturating_sub(1)), count))
                .unwrap();
        }
        assert_eq!(slow.stuck_readings, 0);
        // without the check (Inputs::new), a frozen reading is taken as it is
        let mut plain = Inputs::new(1);
        for k in 0..10 {
            let c = truth(k.min(4));
            plain
                .push_joints(&reading(k, c, truth(k.saturating_sub(1).min(4)), count))
                .unwrap();
        }
        assert_eq!(plain.stuck_readings, 0);
    }

    /// A command of one joint at `k` × 10 ms holding the reference `q_ref` with rate `qd_ref`.
    fn command(k: u64, q_ref: f64, qd_ref: f64) -> Commands {
        let mut c = Commands {
            header: Header::new(Source::Controller, k, k * 10_000_000),
            n_joints: 1,
            ..Commands::default()
        };
        c.q_ref_rad[0] = q_ref;
        c.qd_ref_rad_s[0] = qd_ref;
        c
    }

    /// Setup: commands every 10 ms of a reference `q_ref = a t²/2` with its rate and
    /// acceleration. Expected: between two commands, the reference motion is the held
    /// command's rate ramped with its acceleration — the next command's rate at the next
    /// command's time, to rounding — and its acceleration; the first command pushed is the one
    /// in force at its own time.
    #[test]
    fn the_reference_motion_ramps_the_rate_with_the_acceleration() {
        let a = 0.3;
        let mut inputs = Inputs::new(1);
        for k in 0..3u64 {
            let t = k as f64 * 0.01;
            let mut c = command(k, 0.5 * a * t * t, a * t);
            c.qdd_ref_rad_s2[0] = a;
            inputs.push_commands(&c).unwrap();
        }
        let (mut qd, mut qdd) = ([0.0], [0.0]);
        for (t_ns, rate) in [
            (10_000_000, 0.003),
            (15_000_000, 0.0045),
            (19_999_999, 0.006),
        ] {
            let c = inputs.command_at(t_ns).unwrap();
            c.reference_motion_at(t_ns, &mut qd, &mut qdd);
            assert!((qd[0] - rate).abs() < 1e-9, "{t_ns}: {qd:?}");
            assert_eq!(qdd[0], a);
        }
        let c = inputs.command_at(20_000_000).unwrap();
        assert_eq!(c.t_ns, 20_000_000);
        c.reference_motion_at(20_000_000, &mut qd, &mut qdd);
        assert!((qd[0] - 0.006).abs() < 1e-15, "{qd:?}");
    }

    /// Setup: a joint whose drive follows an accelerating reference `q_ref = a t²` (the
    /// commands carry it and its rate) with a tracking residual growing at 3e-5 rad/s, its
    /// motor side ahead of the link by the deflection τ_ff/K the drive is commanded to hold
    /// (τ_ff growing at 0.5 N·m/s, K = 1e4 N·m/rad: 5e-5 rad/s), read by an encoder of 1e-6
    /// rad counts every 10 ms. Expected: the rate at 1 s from the readings of the last second,
    /// with the compliance 1/K, is the reference's rate plus the residual's, within the
    /// quantization's 3σ (the returned variance factor times count²/12), and the factor is
    /// 1/Σ(τ − τ̄)² of the readings' times; without it the fit takes the deflection's rate for
    /// the link's (off by 5e-5 rad/s); a quadratic through the angles alone would be off
    /// by the reference's curvature over the window, and the 10 ms differences by up to a count
    /// per 10 ms (1e-4 rad/s). Readings without a command in force give `None`.
    #[test]
    fn joint_rates_are_the_reference_rate_plus_the_fitted_tracking_residual() {
        let (count, a, drift) = (1e-6, 0.02, 3e-5);
        let (tau_rate, stiffness) = (0.5, 1e4);
        let tau_ff = |t: f64| 2.0 + tau_rate * t;
        let link = |t: f64| a * t * t + drift * t + 2e-4;
        let motor_side = |t: f64| link(t) + tau_ff(t) / stiffness;
        let mut inputs = Inputs::new(1);
        let mut prev = (motor_side(0.0) / count).round() as i64;
        // the first readings come before any command
        inputs.push_joints(&reading(0, prev, prev, count)).unwrap();
        let mut qd = [0.0];
        for k in 1..=100u64 {
            let t = k as f64 * 0.01;
            let mut cmd = command(k, a * t * t, 2.0 * a * t);
            cmd.tau_ff_nm[0] = tau_ff(t);
            inputs.push_commands(&cmd).unwrap();
            let c = (motor_side(t) / count).round() as i64;
            inputs.push_joints(&reading(k, c, prev, count)).unwrap();
            prev = c;
        }
        let compliance = [1.0 / stiffness];
        assert_eq!(
            inputs.joint_rates_tracking(0, 1_000_000_000, &compliance, &mut qd),
            None
        );
        let f = inputs
            .joint_rates_tracking(10_000_000, 1_000_000_000, &compliance, &mut qd)
            .unwrap();
        let expected = 2.0 * a * 1.0 + drift;
        let sigma = (f * count * count / 12.0).sqrt();
        assert!(
            (qd[0] - expected).abs() < 3.0 * sigma,
            "{} vs {expected} (σ {sigma:e})",
            qd[0]
        );
        let mut rigid = [0.0];
        inputs.joint_rates_tracking(10_000_000, 1_000_000_000, &[], &mut rigid);
        let deflection_rate = tau_rate / stiffness;
        assert!(
            (rigid[0] - expected - deflection_rate).abs() < 3.0 * sigma,
            "{} vs {}",
            rigid[0],
            expected + deflection_rate
        );
        // 100 readings at 10 ms over [0.01, 1] s: Σ(τ − τ̄)² = 100 (100² − 1) / 12 × 1e-4 s²
        let sxx = 100.0 * (100.0f64.powi(2) - 1.0) / 12.0 * 1e-4;
        assert!((f * sxx - 1.0).abs() < 1e-9, "{f} vs {}", 1.0 / sxx);
        assert!(sigma < 1e-6, "{sigma:e}");
    }
}
