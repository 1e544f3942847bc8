//! The filter's known inputs between two updates: joint readings (interpolated linearly between
//! samples, as the paper's exact encoders) and commands (zero-order hold: each holds from its
//! time until the next), kept in simulation-time order.

use crate::NavError;
use smsnav_msgs::{Commands, JointReadings, MAX_JOINTS};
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

/// Input history.
#[derive(Debug, Clone)]
pub struct Inputs {
    n_joints: usize,
    joints: VecDeque<JointSample>,
    commands: VecDeque<CommandSample>,
}

impl Inputs {
    /// Empty history for an arm of `n_joints`.
    pub fn new(n_joints: usize) -> Inputs {
        Inputs {
            n_joints,
            joints: VecDeque::new(),
            commands: VecDeque::new(),
        }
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
        self.joints.push_back(JointSample {
            t_ns: t,
            q: j.q_link_rad,
            qd: j.qd_link_rad_s,
        });
        Ok(())
    }

    /// Adds a validated command.
    pub fn push_commands(&mut self, c: &Commands) -> Result<(), InputRejection> {
        let t = c.header.t_sim_ns;
        self.check(c.n_joints as usize, t, self.commands.back().map(|s| s.t_ns))?;
        self.commands.push_back(CommandSample {
            t_ns: t,
            torque_body: c.torque_base_body_nm,
            force_body: c.force_base_body_n,
            tau: c.tau_joint_nm,
        });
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
