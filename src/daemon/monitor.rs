//! The flight monitor: reads the autopilot's messages in the order they
//! arrived (heartbeats, positions, MISSION_ITEM_REACHED) and turns them into
//! what the ingest thread needs — arming and disarming, positions in local
//! metres, reached waypoints with their positions — and into the covered-cell
//! mask the replanner reads. Every event is stamped with the daemon clock,
//! the same clock the samples carry.

use super::Shutdown;
use super::boot_clock::BootClock;
use super::coverage::Coverage;
use super::ingest::ToIngest;
use super::policy::{KnownMission, PolicyStatus};
use crate::area::{LatLon, LocalFrame};
use crate::clock::Clock;
use crate::mav::dialect::{self as apm, MavMessage};
use crate::mav::{Link, is_autopilot};
use crate::mission::cmd;
use crate::plan::Assignment;
use std::sync::Arc;
use std::sync::mpsc::Sender;
use tokio::sync::{broadcast, watch};

/// The covered cells of the present flight, as the replanner sees them.
#[derive(Clone, Debug, Default)]
pub struct CoverageView {
    pub mask: Arc<Vec<bool>>,
    pub count: usize,
    /// Which assignment (version) the mask belongs to.
    pub assignment_version: u64,
}

pub struct MonitorParts {
    pub link: Link,
    /// Where battery voltage reports go, stamped, for the ingest thread.
    pub volts: Arc<super::voltage::VoltageTrack>,
    pub clock: Arc<dyn Clock>,
    pub to_ingest: Sender<ToIngest>,
    pub mission: watch::Receiver<Arc<KnownMission>>,
    pub assignment: watch::Receiver<Option<(u64, Arc<Assignment>)>>,
    pub policy: watch::Receiver<PolicyStatus>,
    pub coverage: watch::Sender<CoverageView>,
    pub min_alt_m: f64,
    pub shutdown: Shutdown,
}

struct Monitor {
    p: MonitorParts,
    armed: Option<bool>,
    auto: bool,
    frame: Option<LocalFrame>,
    coverage: Option<(u64, Coverage)>,
    last_pos_ms: Option<u32>,
    reached_this_flight: u32,
    boot_clock: BootClock,
}

pub async fn run(p: MonitorParts) {
    let mut m = Monitor {
        p,
        armed: None,
        auto: false,
        frame: None,
        coverage: None,
        last_pos_ms: None,
        reached_this_flight: 0,
        boot_clock: BootClock::new(),
    };
    let mut rx = m.p.link.subscribe();
    let mut shutdown = m.p.shutdown.clone();
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            r = rx.recv() => match r {
                Ok(inc) => m.on_message(inc.header.system_id as u8, &inc.msg),
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::warn!("flight monitor fell {n} messages behind; legs restart at the next waypoint");
                    let _ = m.p.to_ingest.send(ToIngest::LeftMission);
                }
                Err(broadcast::error::RecvError::Closed) => break,
            },
        }
    }
}

impl Monitor {
    fn now(&self) -> std::time::Duration {
        self.p.clock.now()
    }

    fn send(&self, m: ToIngest) {
        if self.p.to_ingest.send(m).is_err() {
            tracing::error!("the ingest thread is gone; flight events are lost");
        }
    }

    fn local(&self, p: LatLon) -> Option<(f64, f64)> {
        if let Some((_, a)) = self.p.assignment.borrow().as_ref() {
            return Some(a.local(p));
        }
        self.frame.map(|f| f.to_local(p))
    }

    fn on_message(&mut self, system: u8, msg: &MavMessage) {
        if self.p.link.target().is_some_and(|t| t.system != system) {
            return;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) if is_autopilot(hb) => self.on_heartbeat(hb),
            MavMessage::GLOBAL_POSITION_INT(g) => self.on_position(g),
            MavMessage::MISSION_ITEM_REACHED(r) => self.on_reached(r.seq),
            MavMessage::SYS_STATUS(s) if s.voltage_battery != u16::MAX => {
                let t = self.now().as_micros() as u64;
                self.p.volts.push(t, f64::from(s.voltage_battery) / 1000.0);
            }
            _ => {}
        }
    }

    fn on_heartbeat(&mut self, hb: &apm::HEARTBEAT_DATA) {
        let armed = hb.base_mode.contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        let t = self.now();
        let mode = self.p.link.telemetry().borrow().mode.clone();
        let auto = mode == "AUTO" || mode == "AUTO.MISSION";
        match (self.armed, armed) {
            (Some(false) | None, true) => {
                let model = self.p.policy.borrow().model;
                self.send(ToIngest::Armed { t, model, note: format!("armed in {mode}") });
                self.reached_this_flight = 0;
                self.frame = self
                    .p
                    .link
                    .telemetry()
                    .borrow()
                    .position
                    .map(|p| LocalFrame::new(LatLon { lat: p.lat, lon: p.lon }));
                self.coverage = None;
                self.publish_coverage();
            }
            (Some(true), false) => self.send(ToIngest::Disarmed { t }),
            _ => {}
        }
        if self.auto && !auto {
            self.send(ToIngest::LeftMission);
        }
        self.armed = Some(armed);
        self.auto = auto;
    }

    fn on_position(&mut self, g: &apm::GLOBAL_POSITION_INT_DATA) {
        if self.last_pos_ms == Some(g.time_boot_ms) {
            return;
        }
        self.last_pos_ms = Some(g.time_boot_ms);
        let p = LatLon { lat: f64::from(g.lat) / 1e7, lon: f64::from(g.lon) / 1e7 };
        if self.frame.is_none() {
            self.frame = Some(LocalFrame::new(p));
        }
        let Some(pos) = self.local(p) else { return };
        let t = self.boot_clock.map(g.time_boot_ms, self.now());
        if self.armed == Some(true) {
            self.send(ToIngest::Position { t, pos });
        }
        // Coverage, over the assignment's cells, at survey height.
        let assignment = self.p.assignment.borrow().clone();
        let Some((version, a)) = assignment else { return };
        let cov = match &mut self.coverage {
            Some((v, c)) if *v == version => c,
            _ => {
                self.coverage = Some((version, Coverage::new(&a.grid, &a.region)));
                match &mut self.coverage {
                    Some((_, c)) => c,
                    None => return,
                }
            }
        };
        let flying =
            self.armed == Some(true) && f64::from(g.relative_alt) / 1000.0 >= self.p.min_alt_m;
        if !flying {
            cov.lift();
            return;
        }
        if cov.observe(&a.grid, pos) > 0 {
            self.publish_coverage();
        }
    }

    fn publish_coverage(&self) {
        let view = match &self.coverage {
            Some((v, c)) => CoverageView {
                mask: Arc::new(c.mask().to_vec()),
                count: c.count(),
                assignment_version: *v,
            },
            None => CoverageView::default(),
        };
        self.p.coverage.send_replace(view);
    }

    fn on_reached(&mut self, seq: u16) {
        let t = self.now();
        let mission = self.p.mission.borrow().clone();
        let item = mission.items.get(seq as usize).copied();
        let first = self.reached_this_flight == 0;
        self.reached_this_flight += 1;
        let takeoff = match item {
            Some(i) => i.command == cmd::NAV_TAKEOFF,
            None => first,
        };
        let vehicle = self
            .p
            .link
            .telemetry()
            .borrow()
            .position
            .and_then(|p| self.local(LatLon { lat: p.lat, lon: p.lon }));
        let pos = match item {
            Some(i) if i.command == cmd::NAV_WAYPOINT => {
                self.local(LatLon { lat: i.lat, lon: i.lon })
            }
            _ => vehicle,
        };
        let Some(pos) = pos else { return };
        self.send(ToIngest::Reached { t, seq, pos, takeoff });
    }
}
