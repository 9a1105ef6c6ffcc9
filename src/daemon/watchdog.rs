//! systemd notification: READY once every task runs, STATUS lines, and the
//! watchdog ping — sent only while the ingest thread and the MAVLink link
//! show progress and, when an energy source is in use, its samples keep
//! coming (sensor faults are not progress), so a wedged task stops the
//! pings and systemd restarts the service. Without `NOTIFY_SOCKET` (not
//! under systemd) these are no-ops.

use super::Shutdown;
use crate::mav::Link;
use sd_notify::NotifyState;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// Tells systemd the service is up.
pub fn ready(status: &str) {
    if let Err(e) = sd_notify::notify(&[NotifyState::Ready, NotifyState::Status(status)]) {
        tracing::warn!("cannot notify systemd: {e}");
    }
}

/// Tells systemd the service is stopping.
pub fn stopping() {
    let _ = sd_notify::notify(&[NotifyState::Stopping]);
}

/// Progress counters of the watched tasks.
pub struct Pulses {
    /// Samples of the energy source in use, and whether one is in use.
    pub energy: Arc<AtomicU64>,
    pub energy_active: Arc<AtomicBool>,
    pub ingest: Arc<AtomicU64>,
    pub link: Link,
}

impl Pulses {
    fn read(&self) -> [u64; 3] {
        // With no source in use (no ADC, autopilot silent) there is nothing
        // to measure: that is shown in the status, not cured by a restart.
        let energy = if self.energy_active.load(Ordering::Relaxed) {
            self.energy.load(Ordering::Relaxed)
        } else {
            u64::MAX - self.ingest.load(Ordering::Relaxed)
        };
        [energy, self.ingest.load(Ordering::Relaxed), self.link.pulse()]
    }
}

/// Pings the watchdog at half its interval while every task makes progress.
pub async fn run(pulses: Pulses, mut shutdown: Shutdown) {
    let Some(interval) = sd_notify::watchdog_enabled() else {
        // Not under a systemd watchdog: nothing to ping, but stay until told
        // to stop (a task that ends early is taken for a failure).
        shutdown.wait().await;
        return;
    };
    let every = (interval / 2).max(Duration::from_millis(100));
    tracing::info!(
        "systemd watchdog every {interval:?}: pinging every {every:?} while tasks progress"
    );
    let mut last = pulses.read();
    let mut tick = tokio::time::interval(every);
    tick.tick().await;
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            _ = tick.tick() => {
                let now = pulses.read();
                let stuck: Vec<&str> = ["energy source", "ingest", "link"]
                    .iter()
                    .zip(now.iter().zip(last.iter()))
                    .filter(|(_, (a, b))| a == b)
                    .map(|(n, _)| *n)
                    .collect();
                if stuck.is_empty() {
                    let _ = sd_notify::notify(&[NotifyState::Watchdog]);
                } else {
                    tracing::error!("no progress from {}: withholding the watchdog ping", stuck.join(", "));
                }
                last = now;
            }
        }
    }
}
