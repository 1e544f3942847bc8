//! What the supervisor does when a process exits: a pure function of the scenario's
//! `[supervisor]` policy, the exit and the restarts so far.

use smsnav_config::schema::{RestartPolicy, Supervisor};
use std::time::Duration;

/// How a process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// Exit code 0.
    Success,
    /// Another exit code.
    Code(i32),
    /// Killed by a signal.
    Signal,
}

impl From<std::process::ExitStatus> for Exit {
    fn from(s: std::process::ExitStatus) -> Exit {
        match s.code() {
            Some(0) => Exit::Success,
            Some(c) => Exit::Code(c),
            None => Exit::Signal,
        }
    }
}

/// What to do about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// The process is done.
    Finished,
    /// Restart it after this backoff.
    Restart(Duration),
    /// End the run: bad input (exit 2) does not get better by restarting.
    StopBadInput,
    /// End the run: the environment refuses (exit 3, e.g. a full disk).
    StopEnvironment,
    /// End the run: the process failed and the policy allows no (more) restarts.
    StopNoRestartsLeft,
}

/// The decision for a process that ended with `exit` after `restarts` restarts: the backoff
/// doubles per restart from `backoff_s`.
pub fn decide(sup: &Supervisor, exit: Exit, restarts: u32) -> Action {
    match exit {
        Exit::Success => Action::Finished,
        Exit::Code(smsnav_config::EXIT_BAD_CONFIG) => Action::StopBadInput,
        Exit::Code(smsnav_runtime::EXIT_ENVIRONMENT) => Action::StopEnvironment,
        Exit::Code(_) | Exit::Signal => {
            if sup.restart == RestartPolicy::Never || restarts >= sup.max_restarts {
                Action::StopNoRestartsLeft
            } else {
                Action::Restart(Duration::from_secs_f64(
                    sup.backoff_s * f64::from(1u32 << restarts.min(10)),
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sup(restart: RestartPolicy) -> Supervisor {
        Supervisor {
            restart,
            max_restarts: 3,
            backoff_s: 0.5,
            ..Supervisor::default()
        }
    }

    #[test]
    fn failures_are_restarted_with_a_doubling_backoff_until_the_limit() {
        let s = sup(RestartPolicy::OnFailure);
        assert_eq!(decide(&s, Exit::Success, 0), Action::Finished);
        assert_eq!(decide(&s, Exit::Success, 3), Action::Finished);
        assert_eq!(
            decide(&s, Exit::Signal, 0),
            Action::Restart(Duration::from_millis(500))
        );
        assert_eq!(
            decide(&s, Exit::Code(1), 2),
            Action::Restart(Duration::from_secs(2))
        );
        assert_eq!(decide(&s, Exit::Code(1), 3), Action::StopNoRestartsLeft);
    }

    #[test]
    fn bad_input_and_a_refusing_environment_end_the_run_at_once() {
        let s = sup(RestartPolicy::OnFailure);
        assert_eq!(decide(&s, Exit::Code(2), 0), Action::StopBadInput);
        assert_eq!(decide(&s, Exit::Code(3), 0), Action::StopEnvironment);
    }

    #[test]
    fn never_restarts_nothing() {
        let s = sup(RestartPolicy::Never);
        assert_eq!(decide(&s, Exit::Signal, 0), Action::StopNoRestartsLeft);
        assert_eq!(decide(&s, Exit::Success, 0), Action::Finished);
    }
}
