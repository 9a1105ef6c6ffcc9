//! The flight monitor: reads the autopilot's messages in the order they
//! arrived (heartbeats, positions, MISSION_ITEM_REACHED, MISSION_CURRENT)
//! and turns them into what the ingest thread needs — arming and disarming,
//! positions in local metres, the navigation items passed with their
//! positions — and into the covered-cell mask and mission progress the
//! replanner reads. ArduPilot coalesces MISSION_ITEM_REACHED (a waypoint's
//! is lost when a DO item follows it, the take-off's usually), so progress
//! comes from [`MissionProgress`]: every navigation item is passed once, in
//! order, whichever message proved it. Every event is stamped with the
//! daemon clock, the same clock the samples carry.

use super::Shutdown;
use super::boot_clock::{BootClock, untimed_event_at};
use super::coverage::Coverage;
use super::ingest::ToIngest;
use super::reports::PolicyStatus;
use super::shared::{CoverageView, KnownMission, UploadHold};
use crate::area::{LatLon, LocalFrame};
use crate::clock::Clock;
use crate::mav::dialect::{self as apm, MavMessage};
use crate::mav::progress::MissionProgress;
use crate::mav::{FlightMode, Link, is_autopilot};
use crate::plan::Assignment;
use std::sync::Arc;
use std::sync::mpsc::Sender;
use tokio::sync::{broadcast, watch};

mod legs;
mod progress;

pub use legs::{LegEvent, first_item, leg_event};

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
    /// A flight the last daemon left open: carried on if the vehicle still flies it.
    pub resume: Option<super::resume::FlightState>,
    /// Until when the policy holds the vehicle in LOITER for an upload.
    pub upload_hold: UploadHold,
}

struct Monitor {
    p: MonitorParts,
    armed: Option<bool>,
    auto: bool,
    frame: Option<LocalFrame>,
    coverage: Option<(u64, Coverage)>,
    last_pos_ms: Option<u32>,
    /// When the newest position was measured, on the daemon's clock.
    last_pos_at: Option<std::time::Duration>,
    reached_this_flight: u32,
    boot_clock: BootClock,
    /// Progress through the known mission, from arming on.
    progress: Option<MissionProgress>,
    mission_version: u64,
    /// When the autopilot's primary BATTERY_STATUS was last seen.
    battery_status_at: Option<std::time::Duration>,
    /// A flight the last daemon left open, until it is decided.
    resume: Option<super::resume::FlightState>,
    started: std::time::Instant,
    /// The link's reboot and connection counts at arming, and whether the
    /// heartbeat stopped for a while since: a disarm after any of these may
    /// be an autopilot that restarted, not a landing.
    reboots_at_arm: u64,
    connections_at_arm: u64,
    link_trouble: bool,
    last_heartbeat: Option<std::time::Instant>,
    /// A disarm waiting for the autopilot's clock to tell reboot from landing.
    pending_disarm: Option<(std::time::Duration, std::time::Instant)>,
    /// The mode of the last disarmed heartbeat.
    mode_disarmed: Option<FlightMode>,
}

/// A heartbeat this much later than the last one is a link interruption.
const HEARTBEAT_GAP: std::time::Duration = std::time::Duration::from_secs(3);
/// How long a disarm after a link interruption waits for the autopilot's clock.
const DISARM_VERDICT_WAIT: std::time::Duration = std::time::Duration::from_secs(10);
/// How long a left-open flight waits for the autopilot's clock to be known.
const RESUME_WAIT: std::time::Duration = std::time::Duration::from_secs(15);

/// While BATTERY_STATUS comes, SYS_STATUS's current is not used as well.
const BATTERY_STATUS_PREFERRED: std::time::Duration = std::time::Duration::from_secs(3);

/// The pack voltage a BATTERY_STATUS carries: the sum of its cell fields
/// that are not "unknown" (ArduPilot puts the whole pack in the first when
/// it has no cell voltages, and the rest of a pack above 65.5 V in the next).
pub fn pack_volts(b: &apm::BATTERY_STATUS_DATA) -> Option<f64> {
    let mv: u64 = b
        .voltages
        .iter()
        .filter(|&&v| v != u16::MAX)
        .chain(b.voltages_ext.iter().filter(|&&v| v != 0 && v != u16::MAX))
        .map(|&v| u64::from(v))
        .sum();
    (mv > 0).then(|| mv as f64 / 1000.0)
}

pub async fn run(p: MonitorParts) {
    let mut m = Monitor {
        p,
        armed: None,
        auto: false,
        frame: None,
        coverage: None,
        last_pos_ms: None,
        last_pos_at: None,
        reached_this_flight: 0,
        boot_clock: BootClock::new(),
        progress: None,
        mission_version: 0,
        battery_status_at: None,
        resume: None,
        started: std::time::Instant::now(),
        reboots_at_arm: 0,
        connections_at_arm: 0,
        link_trouble: false,
        last_heartbeat: None,
        pending_disarm: None,
        mode_disarmed: None,
    };
    m.resume = m.p.resume.take();
    let mut rx = m.p.link.subscribe();
    let mut shutdown = m.p.shutdown.clone();
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            r = rx.recv() => match r {
                // Ids beyond 255 (MAVLink 2) are no vehicle of ours, as the link reads them.
                Ok(inc) => m.on_message(
                    u8::try_from(inc.header.system_id).unwrap_or(0),
                    inc.header.component_id,
                    &inc.msg,
                ),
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

    /// When an untimed flight event happened (see [`untimed_event_at`]).
    fn event_time(&self) -> std::time::Duration {
        untimed_event_at(self.now(), self.last_pos_at)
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

    /// The autopilot's component id (1 until its heartbeat says otherwise).
    fn autopilot_component(&self) -> u8 {
        self.p.link.target().map_or(1, |t| t.component)
    }

    fn on_message(&mut self, system: u8, component: u8, msg: &MavMessage) {
        if self.p.link.target().is_some_and(|t| t.system != system) {
            return;
        }
        self.sync_mission();
        self.decide_pending_disarm();
        match msg {
            MavMessage::HEARTBEAT(hb) if is_autopilot(hb) => self.on_heartbeat(hb),
            MavMessage::GLOBAL_POSITION_INT(g) => self.on_position(g),
            MavMessage::MISSION_ITEM_REACHED(r) => self.on_reached(r.seq),
            MavMessage::MISSION_CURRENT(c) if self.armed == Some(true) => {
                if let Some(p) = self.progress.as_mut() {
                    let passed = p.current(c.seq);
                    self.on_passed(&passed);
                }
            }
            MavMessage::SYS_STATUS(s) if s.voltage_battery != u16::MAX => {
                let t = self.now();
                let volts = f64::from(s.voltage_battery) / 1000.0;
                self.p.volts.push(t.as_micros() as u64, volts);
                // The battery current when the autopilot sends no BATTERY_STATUS.
                let recent = self
                    .battery_status_at
                    .is_some_and(|b| t.saturating_sub(b) < BATTERY_STATUS_PREFERRED);
                if s.current_battery >= 0 && !recent && component == self.autopilot_component() {
                    let amps = f64::from(s.current_battery) / 100.0;
                    self.send(ToIngest::Battery { t, amps, volts });
                }
            }
            MavMessage::BATTERY_STATUS(b)
                if b.id == 0
                    && b.current_battery >= 0
                    && component == self.autopilot_component() =>
            {
                if let Some(volts) = pack_volts(b) {
                    let t = self.now();
                    self.battery_status_at = Some(t);
                    let amps = f64::from(b.current_battery) / 100.0;
                    self.send(ToIngest::Battery { t, amps, volts });
                }
            }
            _ => {}
        }
    }

    /// A disarm seen after a link interruption: once the autopilot's clock
    /// is known again, a clock that went back is a reboot, not a landing.
    fn decide_pending_disarm(&mut self) {
        let Some((t, since)) = self.pending_disarm else { return };
        let tel = self.p.link.telemetry().borrow().clone();
        let ended = if tel.reboots > self.reboots_at_arm {
            "the autopilot restarted during the flight (not a landing)"
        } else if tel.boot_ms.is_some() && tel.connections == self.connections_at_arm {
            "disarmed (landing not seen: the link was interrupted)"
        } else if since.elapsed() > DISARM_VERDICT_WAIT {
            "disarmed after the link was interrupted (landing not seen)"
        } else {
            return;
        };
        self.pending_disarm = None;
        tracing::warn!("flight closed: {ended}");
        self.send(ToIngest::Disarmed { t, ended: ended.into() });
    }

    /// A flight the last daemon left open: carries on with it when the
    /// vehicle still flies it (same autopilot, armed, its clock not
    /// restarted), else closes it. `false` while the autopilot's clock is
    /// not known yet (the heartbeat is then not acted on).
    fn decide_resume(&mut self, armed: bool) -> bool {
        let Some(state) = self.resume.clone() else { return true };
        let tel = self.p.link.telemetry().borrow().clone();
        let (Some(target), Some(boot_ms)) = (tel.target, tel.boot_ms) else {
            return self.started.elapsed() > RESUME_WAIT && {
                self.resume = None;
                self.send(ToIngest::CloseInterrupted {
                    id: state.flight,
                    why: "the daemon restarted and the autopilot's clock could not be read".into(),
                });
                true
            };
        };
        self.resume = None;
        if !state.same_flight(target.system, armed, boot_ms, tel.reboots) {
            let why = if !armed {
                "the daemon restarted during the flight; the vehicle had landed when it came back"
            } else {
                "the daemon restarted during the flight; the autopilot had restarted too"
            };
            self.send(ToIngest::CloseInterrupted { id: state.flight, why: why.into() });
            return true;
        }
        let gap_us = u64::from(boot_ms.saturating_sub(state.boot_ms)) * 1000;
        self.send(ToIngest::Resume { id: state.flight, gap_us });
        let km = self.p.mission.borrow().clone();
        self.mission_version = km.version;
        let mut progress = MissionProgress::new(&km.items, first_item(km.autopilot));
        if let Some(next) = state.mission_next {
            progress.skip_to(next);
        }
        self.progress = Some(progress);
        self.armed = Some(true);
        self.reboots_at_arm = tel.reboots;
        self.connections_at_arm = tel.connections;
        self.link_trouble = false;
        self.frame = state.home.map(LocalFrame::new);
        if let Some((version, a)) = self.p.assignment.borrow().clone() {
            let mut c = Coverage::new(&a.grid, &a.region);
            c.mark(&state.covered);
            self.coverage = Some((version, c));
        }
        self.publish_coverage();
        false
    }

    fn on_heartbeat(&mut self, hb: &apm::HEARTBEAT_DATA) {
        let armed = hb.base_mode.contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        if self.resume.is_some() && !self.decide_resume(armed) {
            return;
        }
        let t = self.now();
        let tel = self.p.link.telemetry().borrow().clone();
        let mode = tel.mode;
        let auto = mode.is_mission();
        let now = std::time::Instant::now();
        if self.armed == Some(true) && self.last_heartbeat.is_some_and(|h| now - h > HEARTBEAT_GAP)
        {
            self.link_trouble = true;
        }
        self.last_heartbeat = Some(now);
        if !armed {
            self.mode_disarmed = Some(mode);
        }
        match (self.armed, armed) {
            (Some(false) | None, true) => {
                let model = self.p.policy.borrow().model;
                self.reboots_at_arm = tel.reboots;
                self.connections_at_arm = tel.connections;
                self.link_trouble = false;
                self.pending_disarm = None;
                // The heartbeat comes once a second: a start that armed in
                // GUIDED and switched to AUTO within it is first seen in AUTO.
                let note = match &self.mode_disarmed {
                    Some(before) if *before != mode => {
                        format!("armed after {before}, first seen armed in {mode}")
                    }
                    _ => format!("armed in {mode}"),
                };
                self.send(ToIngest::Armed { t, model, note });
                self.reached_this_flight = 0;
                let km = self.p.mission.borrow().clone();
                self.mission_version = km.version;
                self.progress = Some(MissionProgress::new(&km.items, first_item(km.autopilot)));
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
            (Some(true), false) => {
                let interrupted = self.link_trouble || tel.connections != self.connections_at_arm;
                if tel.reboots > self.reboots_at_arm {
                    let ended = "the autopilot restarted during the flight (not a landing)";
                    tracing::warn!("flight closed: {ended}");
                    self.send(ToIngest::Disarmed { t, ended: ended.into() });
                } else if interrupted {
                    // Reboot or landing? The autopilot's clock tells, shortly.
                    self.pending_disarm = Some((t, now));
                } else {
                    self.send(ToIngest::Disarmed { t, ended: "disarmed".into() });
                }
                self.progress = None;
                self.publish_coverage();
            }
            _ => {}
        }
        // Leaving AUTO ends the legs, unless it is the daemon's own short
        // hold for an upload (the leg around it is tagged `replan` instead).
        let holding = self.p.upload_hold.lock().is_ok_and(|h| h.is_some_and(|until| now < until));
        if self.auto && !auto && !holding {
            self.send(ToIngest::LeftMission);
        }
        self.armed = Some(armed);
        self.auto = auto;
    }
}
