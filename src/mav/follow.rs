//! Following a started mission until the vehicle is back on the ground, and
//! telling a landing from the things that only look like one: an autopilot
//! that rebooted (it comes back disarmed with a fresh boot clock), a link
//! that dropped and came back, a vehicle that disarmed on the ground
//! without flying, or one that landed before its last waypoint. A mission
//! changed in flight (the onboard daemon replanned it) is downloaded and
//! followed as it now stands.

use super::dialect::MavMessage;
use super::link::Link;
use super::mission::{TransferConfig, download};
use super::progress::{MissionProgress, Passed};
use super::telemetry::{LinkState, Telemetry};
use crate::mission::MissionItem;
use std::time::Duration;
use tokio::sync::broadcast;
use tokio::time::Instant;

/// A flight that ended on the ground with every item flown.
#[derive(Clone, Debug, PartialEq)]
pub struct Landed {
    pub items_passed: usize,
    /// Navigation items whose MISSION_ITEM_REACHED never came (inferred).
    pub inferred: usize,
    pub seconds: f64,
    pub max_alt_m: f64,
}

/// How a followed flight went wrong.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    #[error(
        "the autopilot rebooted during the flight (its clock went back{}): not a landing",
        .after.map(|s| format!(" after item {s}")).unwrap_or_default()
    )]
    Rebooted { after: Option<u16> },
    #[error("lost the link to the autopilot for {0:.0} s during the flight")]
    LinkLost(f64),
    #[error("the vehicle disarmed without taking off{}", .reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default())]
    NeverFlew { reason: Option<String> },
    #[error(
        "the vehicle landed and disarmed after item {after} of {last}, before the end of its mission"
    )]
    Incomplete { after: u16, last: u16 },
    #[error("the flight did not end within {0:.0} s")]
    Timeout(f64),
}

/// Follows the vehicle from a started mission (`items` as the autopilot
/// numbers them, real items from `first`) until it is disarmed on the
/// ground; `on_pass` sees each navigation item as it is passed.
pub async fn follow(
    link: &Link,
    items: &[MissionItem],
    first: u16,
    limit: Duration,
    mut on_pass: impl FnMut(&Passed),
) -> Result<Landed, FlightError> {
    let mut events = link.subscribe();
    let mut telemetry = link.telemetry();
    let mut f = Follower::new(items, first, &telemetry.borrow());
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    loop {
        let mut newly = Vec::new();
        tokio::select! {
            e = events.recv() => match e {
                Ok(inc) => match inc.msg {
                    MavMessage::MISSION_ITEM_REACHED(r) => newly = f.progress.reached(r.seq),
                    MavMessage::MISSION_CURRENT(c) => newly = f.progress.current(c.seq),
                    _ => {}
                },
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return Err(FlightError::LinkLost(0.0)),
            },
            _ = telemetry.changed() => {}
            _ = tick.tick() => {}
        }
        for p in &newly {
            f.passed += 1;
            f.inferred += usize::from(!p.reported);
            f.last_passed = Some(p.seq);
            on_pass(p);
        }
        let t = telemetry.borrow().clone();
        f.follow_changes(link, &t).await;
        if let Some(end) = f.verdict(&t, limit) {
            return end;
        }
    }
}

/// What following a flight has seen so far.
struct Follower {
    started: Instant,
    reboots0: u64,
    connections0: u64,
    progress: MissionProgress,
    /// Items of the mission as last known.
    held: usize,
    last_fetch: Option<Instant>,
    passed: usize,
    inferred: usize,
    max_alt: f64,
    last_passed: Option<u16>,
    lost_since: Option<Instant>,
}

impl Follower {
    fn new(items: &[MissionItem], first: u16, t0: &Telemetry) -> Self {
        Follower {
            started: Instant::now(),
            reboots0: t0.reboots,
            connections0: t0.connections,
            progress: MissionProgress::new(items, first),
            held: items.len(),
            last_fetch: None,
            passed: 0,
            inferred: 0,
            max_alt: 0.0,
            last_passed: None,
            lost_since: None,
        }
    }

    /// The mission changed in flight: follow it as it now stands
    /// (downloaded at most every 2 s).
    async fn follow_changes(&mut self, link: &Link, t: &Telemetry) {
        if t.armed
            && t.mission_items().is_some_and(|n| n != self.held)
            && self.last_fetch.is_none_or(|f| f.elapsed() > Duration::from_secs(2))
        {
            self.last_fetch = Some(Instant::now());
            if let Ok((now_items, _)) = download(link, &TransferConfig::default()).await {
                tracing::info!("the mission changed in flight: {} items now", now_items.len());
                self.held = now_items.len();
                self.progress.replace_items(&now_items);
            }
        }
    }

    /// How the flight ended, if it has: landed with the mission done, or
    /// one of the failures; `None` while it goes on.
    fn verdict(&mut self, t: &Telemetry, limit: Duration) -> Option<Result<Landed, FlightError>> {
        if t.reboots > self.reboots0 {
            return Some(Err(FlightError::Rebooted { after: self.last_passed }));
        }
        if let Some(p) = t.position {
            self.max_alt = self.max_alt.max(p.rel_alt_m);
        }
        if t.link != LinkState::Up {
            let since = *self.lost_since.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_secs(30) {
                return Some(Err(FlightError::LinkLost(since.elapsed().as_secs_f64())));
            }
            return None;
        }
        self.lost_since = None;
        if t.connections > self.connections0 && !t.armed {
            // The link came back to a disarmed vehicle: it rebooted (maybe
            // before any stamped message proved it), it did not land.
            return Some(Err(FlightError::Rebooted { after: self.last_passed }));
        }
        if !t.armed {
            return Some(self.landed(t));
        }
        if self.started.elapsed() > limit {
            return Some(Err(FlightError::Timeout(limit.as_secs_f64())));
        }
        None
    }

    /// Disarmed on the ground: a flight, and a whole mission, or not.
    fn landed(&self, t: &Telemetry) -> Result<Landed, FlightError> {
        if self.max_alt < 1.0 {
            return Err(FlightError::NeverFlew { reason: t.status_text.clone() });
        }
        if !self.progress.complete_on_landing() {
            let last = self.progress.nav_items().last().copied().unwrap_or(0);
            return Err(FlightError::Incomplete { after: self.last_passed.unwrap_or(0), last });
        }
        Ok(Landed {
            items_passed: self.passed,
            inferred: self.inferred,
            seconds: self.started.elapsed().as_secs_f64(),
            max_alt_m: self.max_alt,
        })
    }
}
