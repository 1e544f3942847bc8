//! The children's ends: stopping them all, and the last error one wrote to its log.

use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Ends every running process: SIGTERM, then SIGKILL after 5 s; reaps them all.
pub fn stop<'a>(children: impl Iterator<Item = &'a mut Option<Child>>) {
    let children: Vec<&mut Option<Child>> = children.collect();
    for c in &children {
        if let Some(c) = c.as_ref() {
            let _ = Command::new("kill")
                .args(["-TERM", &c.id().to_string()])
                .status();
        }
    }
    let until = Instant::now() + Duration::from_secs(5);
    for c in children {
        if let Some(mut c) = c.take() {
            while Instant::now() < until && matches!(c.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The last error a child wrote to its log (the line after the last `error: ` or ` ERROR `, of
/// the log's last 64 KiB), for the supervisor's own last line.
pub fn last_error(log: &Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(log).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(64 * 1024)))
        .ok()?;
    let mut text = String::new();
    let mut bytes = Vec::new();
    f.read_to_end(&mut bytes).ok()?;
    text.push_str(&String::from_utf8_lossy(&bytes));
    text.lines().rev().find_map(|l| {
        let at = l
            .find("error: ")
            .map(|i| i + "error: ".len())
            .or_else(|| l.find(" ERROR ").map(|i| i + " ERROR ".len()))?;
        let e = l[at..].trim();
        (!e.is_empty()).then(|| e.chars().take(400).collect())
    })
}
