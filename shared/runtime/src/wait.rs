//! Waiting on several inputs without busy polling, for processes that drive their own loop
//! (truth, controller): one iceoryx2 `WaitSet` over the inputs' listeners, so the processes
//! themselves import no iceoryx2.

use crate::ProcessError;
use anyhow::anyhow;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Runs `body` with a wait function over `listeners`: `wait(timeout)` returns once one of them
/// has been notified or after `timeout` (drain the consumers' wake-ups after it, or the next
/// wait returns at once). `Duration::ZERO` only looks.
pub fn with_waiter<R>(
    listeners: &[&Listener<ipc::Service>],
    body: impl FnOnce(&mut dyn FnMut(Duration) -> Result<(), ProcessError>) -> Result<R, ProcessError>,
) -> Result<R, ProcessError> {
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("create waitset: {e:?}"))?;
    let mut guards = Vec::with_capacity(listeners.len());
    for l in listeners {
        guards.push(
            waitset
                .attach_notification(*l)
                .map_err(|e| anyhow!("attach listener: {e:?}"))?,
        );
    }
    let mut wait = |timeout: Duration| -> Result<(), ProcessError> {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, timeout)
            .map_err(|e| anyhow!("wait: {e:?}"))?;
        Ok(())
    };
    body(&mut wait)
}
