//! The policy task: what the daemon decides. It keeps the window of legs and
//! refits λ, γ after each new one (adopting a fit only by the rule in
//! `energy::fit`), knows the vehicle's mission (downloaded at arming, or the
//! one it uploaded), replans the remaining cells with LKH-D when a refit
//! changes γ/λ enough, when asked through the API or when the assignment
//! file changes, and checks after every leg that the battery will last —
//! dropping the farthest cells or returning home when it will not. Every
//! mission transfer goes through this one task, so two never overlap.
//!
//! This file holds the task's state and its event loop (`run`); each concern
//! is a file of its own: `fit_window` (legs and refits), `assignment`,
//! `mission_sync`, `flight` (arming to landing), `replan`, `upload`,
//! `reserve_watch`, `calibration`, and `reports` (what the API serves).

use super::continuation::{self, Anchor};
use super::ingest::{EnergyStatus, FromIngest, ToIngest};
use super::reserve::{self, ReserveCheck};
use super::segmenter::usable_for_fit;
use super::{DaemonConfig, ReserveAction, Shutdown};
use crate::area::{CellId, LatLon};
use crate::clock::Clock;
use crate::energy::EnergyModel;
use crate::energy::fit::{Observation, fit, fit_with_noise, judge};
use crate::mav::command::{self, CommandConfig};
use crate::mav::mission::{TransferConfig, download, items_for, upload};
use crate::mav::{Autopilot, Link, Telemetry};
use crate::mission::{MissionItem, cmd};
use crate::plan::replan::{order_along, plan_remaining, remaining_cells};
use crate::plan::{Algo, Assignment, LkhdOptions, SolveOptions};
use crate::store::{EnergySource, FitRecord, FlightMeta, SegmentRecord, Store};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};
use tokio::sync::{mpsc, oneshot, watch};
use tracing::Instrument as _;

mod assignment;
mod calibration;
mod decide;
mod errors;
mod fit_window;
mod flight;
mod mission_sync;
mod replan;
mod reserve_watch;
mod upload;

pub use super::reports::*;
use super::shared::{CoverageView, KnownMission, UploadHold};
pub use assignment::uploaded_assignment_path;
pub use errors::PolicyError;

/// A request from the control API.
pub enum Request {
    Replan {
        reply: oneshot::Sender<Result<ReplanReport, PolicyError>>,
    },
    /// Use this assignment (the text of a `drone-<k>.assignment.json`) from now
    /// on, kept next to the store; replan at once when flying.
    Assign {
        text: String,
        reply: oneshot::Sender<Result<AssignReport, PolicyError>>,
    },
    /// Upload a calibration flight and tag its legs; with `start`, arm and fly it.
    Calibrate {
        mission: crate::mission::Mission,
        table: crate::calib::LegTable,
        start: bool,
        reply: oneshot::Sender<Result<CalibrationReport, PolicyError>>,
    },
}

pub struct PolicyParts {
    pub link: Link,
    pub store: Arc<Store>,
    pub cfg: DaemonConfig,
    pub clock: Arc<dyn Clock>,
    pub to_ingest: std::sync::mpsc::Sender<ToIngest>,
    pub from_ingest: mpsc::UnboundedReceiver<FromIngest>,
    pub requests: mpsc::Receiver<Request>,
    pub energy: watch::Receiver<EnergyStatus>,
    pub coverage: watch::Receiver<CoverageView>,
    pub mission: watch::Sender<Arc<KnownMission>>,
    pub assignment: watch::Sender<Option<(u64, Arc<Assignment>)>>,
    pub status: watch::Sender<PolicyStatus>,
    pub shutdown: Shutdown,
    /// Segments of earlier flights, oldest first, for the fit window.
    pub history: Vec<(u64, SegmentRecord)>,
    pub model: EnergyModel,
    pub model_source: String,
    /// What the previous daemon knew of a flight it left open.
    pub resume: Option<super::resume::FlightState>,
    /// Tells the monitor that a LOITER is the policy's own hold for an upload.
    pub upload_hold: UploadHold,
}

struct Policy {
    p: PolicyParts,
    window: VecDeque<(u64, SegmentRecord)>,
    st: PolicyStatus,
    assignment: Option<(u64, Arc<Assignment>, Option<SystemTime>)>,
    was_armed: bool,
    /// The flight being flown (or about to be), rebuilt at arming.
    flight: ThisFlight,
    tcfg: TransferConfig,
    ccfg: CommandConfig,
    uploaded_at: Option<Instant>,
    /// When `calibration.json` was last looked at (its modification time).
    calibration_seen: Option<SystemTime>,
    /// The assignment file last read and its modification time.
    assignment_seen: Option<(PathBuf, Option<SystemTime>)>,
    /// When the open flight's state was last kept for a restart.
    state_saved: Option<Instant>,
    /// The calibration mission whose legs the segmenter tags (one flight).
    calibration_items: Option<Vec<MissionItem>>,
    vertical: super::vertical::VerticalModel,
    /// The span of the flight being flown (none on the ground): every line
    /// the policy logs in flight carries its id.
    flight_span: tracing::Span,
}

/// What the policy knows of one flight: rebuilt at arming, or taken over
/// from the state the previous daemon kept of a flight it left open.
#[derive(Default)]
struct ThisFlight {
    /// Where the vehicle armed (before arming: the uploaded mission's home).
    home: Option<LatLon>,
    /// Cells given up for the energy reserve.
    dropped: Vec<CellId>,
    /// Whether the reserve has acted in this flight (it acts once).
    reserve_acted: bool,
    /// Legs logged in this flight.
    segments: usize,
}

/// How often the open flight's state is kept for a restart of the daemon.
const STATE_EVERY: Duration = Duration::from_secs(2);

fn unix_ms() -> u64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

pub async fn run(p: PolicyParts) {
    let p_vertical = p.cfg.model.vertical;
    let mut window: VecDeque<(u64, SegmentRecord)> = p.history.iter().cloned().collect();
    while window.len() > p.cfg.fit.window_segments {
        window.pop_front();
    }
    let st = PolicyStatus {
        model: p.model,
        model_source: p.model_source.clone(),
        window_segments: window.len(),
        ..Default::default()
    };
    let mut pol = Policy {
        p,
        window,
        st,
        assignment: None,
        was_armed: false,
        flight: ThisFlight::default(),
        tcfg: TransferConfig::default(),
        ccfg: CommandConfig::default(),
        uploaded_at: None,
        calibration_seen: None,
        assignment_seen: None,
        state_saved: None,
        calibration_items: None,
        vertical: super::vertical::VerticalModel::new(p_vertical),
        flight_span: tracing::Span::none(),
    };
    for (_, seg) in &pol.p.history {
        pol.vertical.learn(seg, &pol.st.model);
    }
    if let Some(scale) =
        pol.p.store.flights().unwrap_or_default().iter().rev().find_map(AutopilotScale::from_flight)
    {
        pol.st.autopilot_scale = scale;
    }
    // The starting model already weighed the calibration file as it is now.
    pol.calibration_seen = pol.calibration_mtime();
    pol.reload_assignment();
    pol.publish();
    let mut telemetry = pol.p.link.telemetry();
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let mut shutdown = pol.p.shutdown.clone();
    // Without the control API nobody sends requests: a closed channel is
    // always ready, so its branch is switched off rather than polled.
    let mut requests_open = true;
    loop {
        let event = tokio::select! {
            _ = shutdown.wait() => Event::Shutdown,
            m = pol.p.from_ingest.recv() => m.map_or(Event::InputsClosed, Event::Ingest),
            r = pol.p.requests.recv(), if requests_open => match r {
                Some(r) => Event::Request(r),
                None => {
                    requests_open = false;
                    continue;
                }
            },
            c = telemetry.changed() => match c {
                Ok(()) => Event::Telemetry(Box::new(telemetry.borrow_and_update().clone())),
                Err(_) => Event::InputsClosed,
            },
            _ = tick.tick() => Event::Tick,
        };
        let span = pol.flight_span.clone();
        if pol.handle(event).instrument(span).await == Flow::Stop {
            break;
        }
    }
}

/// Everything the policy reacts to.
enum Event {
    /// The daemon stops.
    Shutdown,
    /// The ingest thread or the link went away: nothing more will come.
    InputsClosed,
    Ingest(FromIngest),
    Request(Request),
    Telemetry(Box<Telemetry>),
    /// Once a second: files to reload, the mission's size, state to keep.
    Tick,
}

#[derive(Debug, PartialEq, Eq)]
enum Flow {
    Go,
    Stop,
}

impl Policy {
    async fn handle(&mut self, event: Event) -> Flow {
        match event {
            Event::Shutdown => {
                // The next daemon may carry on with the flight from here.
                self.keep_flight_state();
                return Flow::Stop;
            }
            Event::InputsClosed => return Flow::Stop,
            Event::Ingest(FromIngest::Segment { flight, segment }) => {
                self.on_segment(flight, segment).await
            }
            Event::Ingest(FromIngest::FlightOpened { id, resumed }) => {
                self.flight_span = tracing::info_span!("flight", id);
                let _in = self.flight_span.clone().entered();
                self.on_flight_opened(id, resumed)
            }
            Event::Ingest(FromIngest::FlightClosed { meta }) => {
                self.on_flight_closed(&meta);
                self.flight_span = tracing::Span::none();
            }
            Event::Request(Request::Replan { reply }) => {
                let result = self.replan("api").await;
                let _ = reply.send(result);
            }
            Event::Request(Request::Assign { text, reply }) => {
                let result = self.assign(&text).await;
                let _ = reply.send(result);
            }
            Event::Request(Request::Calibrate { mission, table, start, reply }) => {
                let result = self.calibrate(mission, table, start).await;
                let _ = reply.send(result);
            }
            Event::Telemetry(t) => self.on_telemetry(&t).await,
            Event::Tick => self.on_tick().await,
        }
        Flow::Go
    }

    async fn on_tick(&mut self) {
        self.reload_calibration_if_applied();
        if self.assignment_file_changed() {
            self.reload_assignment();
            if self.flying() {
                let r = self.replan("assignment changed").await;
                if let Err(e) = r {
                    tracing::warn!("replan after the assignment changed: {e}");
                }
            }
        }
        self.check_mission_total().await;
        if self.state_saved.is_none_or(|t| t.elapsed() >= STATE_EVERY) {
            self.keep_flight_state();
        }
        self.publish();
    }
}

impl Policy {
    fn publish(&mut self) {
        self.st.vertical = Some(self.vertical.terms(&self.st.model));
        self.st.covered_cells = self.p.coverage.borrow().count;
        self.st.dropped_cells = match &self.assignment {
            Some((_, a, _)) => self.flight.dropped.iter().map(|&c| a.grid.cell(c)).collect(),
            None => Vec::new(),
        };
        self.p.status.send_replace(self.st.clone());
    }

    fn now_s(&self) -> f64 {
        self.p.clock.now().as_secs_f64()
    }

    fn telemetry(&self) -> Telemetry {
        self.p.link.telemetry().borrow().clone()
    }

    fn flying(&self) -> bool {
        let t = self.telemetry();
        t.armed && t.position.is_some_and(|p| p.rel_alt_m >= self.p.cfg.replan.coverage_min_alt_m)
    }

    // ----- calibration applied while running -----
}
