//! The policy task: what the daemon decides. It keeps the window of legs and
//! refits λ, γ after each new one (adopting a fit only by the rule in
//! `energy::fit`), knows the vehicle's mission (downloaded at arming, or the
//! one it uploaded), replans the remaining cells with LKH-D when a refit
//! changes γ/λ enough, when asked through the API or when the assignment
//! file changes, and checks after every leg that the battery will last —
//! dropping the farthest cells or returning home when it will not. Every
//! mission transfer goes through this one task, so two never overlap.

use super::continuation::{self, Anchor};
use super::ingest::{EnergyStatus, FromIngest, ToIngest};
use super::monitor::CoverageView;
use super::reserve::{self, ReserveCheck};
use super::segmenter::usable_for_fit;
use super::{DaemonConfig, ReserveAction, Shutdown};
use crate::area::{Cell, CellId, LatLon};
use crate::clock::Clock;
use crate::energy::EnergyModel;
use crate::energy::fit::{Fit, Observation, Verdict, fit, fit_with_noise, judge};
use crate::mav::command::{self, CommandConfig};
use crate::mav::mission::{TransferConfig, download, items_for, upload};
use crate::mav::{Autopilot, Link, Telemetry};
use crate::mission::{MissionItem, cmd};
use crate::plan::replan::{order_along, plan_remaining, remaining_cells};
use crate::plan::{Algo, Assignment, LkhdOptions, SolveOptions};
use crate::store::{EnergySource, FitRecord, FlightMeta, SegmentRecord, Store};
use serde::Serialize;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};
use tokio::sync::{mpsc, oneshot, watch};

/// The vehicle's mission as this daemon knows it (seq 0 first).
#[derive(Clone, Debug, Default)]
pub struct KnownMission {
    pub items: Vec<MissionItem>,
    pub autopilot: Option<Autopilot>,
    /// Bumped on every change.
    pub version: u64,
}

/// A request from the control API.
pub enum Request {
    Replan {
        reply: oneshot::Sender<Result<ReplanReport, String>>,
    },
    /// Use this assignment (the text of a `drone-<k>.assignment.json`) from now
    /// on, kept next to the store; replan at once when flying.
    Assign {
        text: String,
        reply: oneshot::Sender<Result<AssignReport, String>>,
    },
    /// Upload a calibration flight and tag its legs; with `start`, arm and fly it.
    Calibrate {
        mission: crate::mission::Mission,
        table: crate::calib::LegTable,
        start: bool,
        reply: oneshot::Sender<Result<CalibrationReport, String>>,
    },
}

/// What `POST /assignment` did.
#[derive(Clone, Debug, Serialize)]
pub struct AssignReport {
    pub drone: usize,
    pub cells: usize,
    pub source: String,
    /// Where the daemon keeps it.
    pub path: String,
    /// The replan made because the drone was flying.
    pub replan: Option<ReplanReport>,
    pub replan_error: Option<String>,
}

/// Where an assignment uploaded through the API is kept: next to the store
/// (`/var/lib/eecpp/assignment.json` for `/var/lib/eecpp/store`).
pub fn uploaded_assignment_path(store_dir: &Path) -> PathBuf {
    crate::store::beside(store_dir, "assignment.json")
}

fn modified(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// What `POST /calibration` did.
#[derive(Clone, Debug, Serialize)]
pub struct CalibrationReport {
    pub items: usize,
    pub pattern_legs: usize,
    pub started: bool,
    pub note: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct FitReport {
    pub fit: Fit,
    pub verdict: Verdict,
    pub unix_ms: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct ReplanReport {
    pub trigger: String,
    /// Daemon clock, seconds.
    pub at_s: f64,
    pub anchor_seq: u16,
    pub anchor_cell: Cell,
    pub cells: usize,
    pub waypoints: usize,
    pub items: usize,
    pub model: EnergyModel,
    /// Model energy of the remaining flight (drone → anchor → path → home → down), kJ.
    pub predicted_kj: f64,
    /// Logged energy of the flight when the plan was made, kJ.
    pub flight_kj_at: f64,
    pub plan_ms: f64,
    pub upload_ms: f64,
    pub dropped_cells: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct ReserveReport {
    pub check: ReserveCheck,
    pub action: Option<String>,
    pub at_s: f64,
}

/// How the last flight went against the last plan's prediction.
#[derive(Clone, Debug, Serialize)]
pub struct FlightReport {
    pub id: u64,
    pub energy_kj: f64,
    pub segments: usize,
    pub replans: usize,
    pub predicted_remainder_kj: Option<f64>,
    pub logged_remainder_kj: Option<f64>,
    /// (logged − predicted) / logged.
    pub prediction_error: Option<f64>,
    pub dropped_cells: Vec<Cell>,
    pub covered_cells: usize,
    /// The whole flight's energy predicted at take-off, and (logged − predicted) / logged.
    pub predicted_flight_kj: Option<f64>,
    pub flight_prediction_error: Option<f64>,
    /// How the flight ended.
    pub ended: Option<String>,
}

/// What the policy publishes.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PolicyStatus {
    pub model: EnergyModel,
    pub model_source: String,
    /// The model the present mission was planned with (γ/λ decides the route).
    pub plan_model: Option<EnergyModel>,
    pub last_fit: Option<FitReport>,
    pub fits: u64,
    pub adopted_fits: u64,
    pub window_segments: usize,
    pub assignment: Option<String>,
    pub assignment_cells: usize,
    pub covered_cells: usize,
    pub replans: Vec<ReplanReport>,
    pub last_replan_error: Option<String>,
    pub reserve: Option<ReserveReport>,
    pub dropped_cells: Vec<Cell>,
    pub mission_items: usize,
    pub flight: Option<u64>,
    pub last_flight: Option<FlightReport>,
    /// How take-off and landing are charged now.
    pub vertical: Option<super::vertical::VerticalTerms>,
    /// The ratio the fit applies to legs measured by the autopilot's battery monitor.
    pub autopilot_scale: AutopilotScale,
    /// Each source's scatter in the last fit and the weights it led to.
    pub source_scatter: Option<SourceScatter>,
    /// The open flight's energy predicted at take-off (model over the
    /// mission, take-off and landing included), kJ.
    pub predicted_flight_kj: Option<f64>,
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
    pub upload_hold: super::monitor::UploadHold,
}

struct Policy {
    p: PolicyParts,
    window: VecDeque<(u64, SegmentRecord)>,
    st: PolicyStatus,
    assignment: Option<(u64, Arc<Assignment>, Option<SystemTime>)>,
    dropped: Vec<CellId>,
    was_armed: bool,
    home: Option<LatLon>,
    segments_this_flight: usize,
    tcfg: TransferConfig,
    ccfg: CommandConfig,
    reserve_acted: bool,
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
}

/// How the autopilot's battery monitor reads against the ADC, from the
/// latest flight that had both long enough: its legs enter fits scaled by
/// `factor` (ADC-equivalent energy per autopilot energy).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AutopilotScale {
    pub factor: f64,
    /// The autopilot's energy per ADC energy, when measured.
    pub ratio: Option<f64>,
    pub from_flight: Option<u64>,
    pub overlap_s: f64,
    pub note: String,
}

impl Default for AutopilotScale {
    fn default() -> Self {
        AutopilotScale {
            factor: 1.0,
            ratio: None,
            from_flight: None,
            overlap_s: 0.0,
            note: "no flight with both the ADC and the autopilot's battery monitor yet: autopilot legs enter fits as measured".into(),
        }
    }
}

/// Both sources must have measured together this long for their ratio to count (s).
const SCALE_MIN_OVERLAP_S: f64 = 30.0;

impl AutopilotScale {
    /// From a closed flight, when it had both sources long enough.
    pub fn from_flight(meta: &FlightMeta) -> Option<AutopilotScale> {
        let c = meta.comparison?;
        let ratio = c.ratio().filter(|r| r.is_finite() && *r > 0.5 && *r < 2.0)?;
        (c.overlap_s >= SCALE_MIN_OVERLAP_S).then(|| AutopilotScale {
            factor: 1.0 / ratio,
            ratio: Some(ratio),
            from_flight: Some(meta.id),
            overlap_s: c.overlap_s,
            note: format!(
                "the autopilot's battery monitor read {:+.1} % against the ADC over {:.0} s of flight {}: its legs enter fits × {:.4}",
                (ratio - 1.0) * 100.0,
                c.overlap_s,
                meta.id,
                1.0 / ratio
            ),
        })
    }
}

/// How each energy source's legs scattered in the last fit.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SourceScatter {
    /// Relative RMS residual of the ADC's legs and of the autopilot's, and how many.
    pub ads1115: Option<f64>,
    pub autopilot: Option<f64>,
    pub ads1115_legs: usize,
    pub autopilot_legs: usize,
    /// Weight of an autopilot leg against an ADC leg in the fit (1 / noise²).
    pub autopilot_weight: f64,
}

/// Legs of a source needed before its scatter is trusted for weighting.
const SCATTER_MIN_LEGS: usize = 5;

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
        dropped: Vec::new(),
        was_armed: false,
        home: None,
        segments_this_flight: 0,
        tcfg: TransferConfig::default(),
        ccfg: CommandConfig::default(),
        reserve_acted: false,
        uploaded_at: None,
        calibration_seen: None,
        assignment_seen: None,
        state_saved: None,
        calibration_items: None,
        vertical: super::vertical::VerticalModel::new(p_vertical),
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
    loop {
        tokio::select! {
            _ = shutdown.wait() => {
                // The next daemon may carry on with the flight from here.
                pol.keep_flight_state();
                break;
            }
            m = pol.p.from_ingest.recv() => match m {
                Some(FromIngest::Segment { flight, segment }) => pol.on_segment(flight, segment).await,
                Some(FromIngest::FlightOpened { id, resumed }) => pol.on_flight_opened(id, resumed),
                Some(FromIngest::FlightClosed { meta }) => pol.on_flight_closed(&meta),
                None => break,
            },
            r = pol.p.requests.recv() => {
                match r {
                    Some(Request::Replan { reply }) => {
                        let result = pol.replan("api").await;
                        let _ = reply.send(result);
                    }
                    Some(Request::Assign { text, reply }) => {
                        let result = pol.assign(&text).await;
                        let _ = reply.send(result);
                    }
                    Some(Request::Calibrate { mission, table, start, reply }) => {
                        let result = pol.calibrate(mission, table, start).await;
                        let _ = reply.send(result);
                    }
                    None => {}
                }
            }
            c = telemetry.changed() => {
                if c.is_err() {
                    break;
                }
                let t = telemetry.borrow_and_update().clone();
                pol.on_telemetry(&t).await;
            }
            _ = tick.tick() => {
                pol.reload_calibration_if_applied();
                if pol.assignment_file_changed() {
                    pol.reload_assignment();
                    if pol.flying() {
                        let r = pol.replan("assignment changed").await;
                        if let Err(e) = r {
                            tracing::warn!("replan after the assignment changed: {e}");
                        }
                    }
                }
                pol.check_mission_total().await;
                if pol.state_saved.is_none_or(|t| t.elapsed() >= STATE_EVERY) {
                    pol.keep_flight_state();
                }
                pol.publish();
            }
        }
    }
}

impl Policy {
    fn publish(&mut self) {
        self.st.vertical = Some(self.vertical.terms(&self.st.model));
        self.st.covered_cells = self.p.coverage.borrow().count;
        self.st.dropped_cells = match &self.assignment {
            Some((_, a, _)) => self.dropped.iter().map(|&c| a.grid.cell(c)).collect(),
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

    fn calibration_mtime(&self) -> Option<SystemTime> {
        modified(&crate::calib::applied::path_for(&self.p.cfg.store.dir))
    }

    /// `eecpp calibrate fit --apply` while the daemon runs: the new
    /// calibration becomes the planning model at once when disarmed, or at
    /// the next disarm (never in the middle of a flight).
    fn reload_calibration_if_applied(&mut self) {
        if !self.p.cfg.model.resume || self.telemetry().armed {
            return;
        }
        let mtime = self.calibration_mtime();
        if mtime.is_none() || mtime == self.calibration_seen {
            return;
        }
        self.calibration_seen = mtime;
        let path = crate::calib::applied::path_for(&self.p.cfg.store.dir);
        match crate::calib::applied::AppliedCalibration::load(&path) {
            Ok(Some(c)) => match EnergyModel::new(c.lambda_kj_per_m, c.gamma_kj_per_deg) {
                Ok(m) => {
                    tracing::info!(
                        "calibration applied: λ = {} kJ/m, γ = {} kJ/deg (flights {:?})",
                        m.lambda_kj_per_m,
                        m.gamma_kj_per_deg,
                        c.flights
                    );
                    self.st.model = m;
                    self.st.model_source = format!("calibration of flights {:?}", c.flights);
                }
                Err(e) => tracing::warn!("{}: not used: {e}", path.display()),
            },
            Ok(None) => {}
            Err(e) => tracing::warn!("ignoring the applied calibration: {e}"),
        }
    }

    // ----- assignment -----

    /// The assignment in use: the configured file or the one uploaded
    /// through the API, whichever was written last.
    fn assignment_path(&self) -> Option<PathBuf> {
        let configured = self.p.cfg.replan.assignment.clone();
        let uploaded = uploaded_assignment_path(&self.p.cfg.store.dir);
        match (configured, modified(&uploaded)) {
            (Some(c), Some(u)) => {
                Some(if modified(&c).is_some_and(|m| m > u) { c } else { uploaded })
            }
            (Some(c), None) => Some(c),
            (None, Some(_)) => Some(uploaded),
            (None, None) => None,
        }
    }

    fn assignment_file_changed(&self) -> bool {
        let Some(path) = self.assignment_path() else { return false };
        let mtime = modified(&path);
        match &self.assignment_seen {
            Some((p, seen)) => mtime.is_some() && (p != &path || mtime != *seen),
            None => mtime.is_some(),
        }
    }

    fn reload_assignment(&mut self) {
        let Some(path) = self.assignment_path() else { return };
        let mtime = modified(&path);
        // Remembered even when the file is bad, so it is not re-read every second.
        self.assignment_seen = Some((path.clone(), mtime));
        match Assignment::load(&path) {
            Ok(a) => {
                let version = self.assignment.as_ref().map_or(1, |(v, _, _)| v + 1);
                tracing::info!(
                    "assignment {}: drone {}, {} cells from {}",
                    path.display(),
                    a.file.drone,
                    a.region.len(),
                    a.file.source
                );
                self.st.assignment = Some(path.display().to_string());
                self.st.assignment_cells = a.region.len();
                let a = Arc::new(a);
                self.p.assignment.send_replace(Some((version, a.clone())));
                self.assignment = Some((version, a, mtime));
                self.dropped.clear();
            }
            Err(e) => {
                tracing::error!("{e}; replanning is off until the file is fixed");
                self.st.last_replan_error = Some(e.to_string());
            }
        }
    }

    /// `POST /assignment` (the API checked the text): keeps it next to the
    /// store, switches to it and, when flying, replans the remaining cells
    /// at once.
    async fn assign(&mut self, text: &str) -> Result<AssignReport, String> {
        let path = uploaded_assignment_path(&self.p.cfg.store.dir);
        crate::store::write_atomically(&path, text)
            .map_err(|e| format!("cannot keep the assignment: {e}"))?;
        let before = self.assignment.as_ref().map(|(v, _, _)| *v);
        self.reload_assignment();
        let read_it = self.assignment_seen.as_ref().is_some_and(|(p, _)| p == &path);
        let a = match &self.assignment {
            Some((v, a, _)) if read_it && Some(*v) != before => a.clone(),
            _ => {
                let why = if read_it {
                    self.st.last_replan_error.clone().unwrap_or_default()
                } else {
                    "a newer configured file wins".into()
                };
                return Err(format!("{} was written but is not in use: {why}", path.display()));
            }
        };
        let (replan, replan_error) = if self.flying() {
            match self.replan("assignment uploaded").await {
                Ok(r) => (Some(r), None),
                Err(e) => (None, Some(e)),
            }
        } else {
            (None, None)
        };
        self.publish();
        Ok(AssignReport {
            drone: a.file.drone,
            cells: a.region.len(),
            source: a.file.source.clone(),
            path: path.display().to_string(),
            replan,
            replan_error,
        })
    }

    // ----- mission knowledge -----

    fn set_mission(&mut self, items: Vec<MissionItem>, autopilot: Autopilot) {
        let version = self.p.mission.borrow().version + 1;
        self.st.mission_items = items.len();
        self.p.mission.send_replace(Arc::new(KnownMission {
            items,
            autopilot: Some(autopilot),
            version,
        }));
    }

    async fn fetch_mission(&mut self) {
        let Some(target) = self.p.link.target() else { return };
        match download(&self.p.link, &self.tcfg).await {
            Ok((items, _)) => {
                if target.autopilot == Autopilot::ArduPilot
                    && let Some(h) = items.first()
                {
                    self.home = Some(LatLon { lat: h.lat, lon: h.lon });
                }
                tracing::info!("mission downloaded: {} items", items.len());
                // Calibration tags belong to the calibration mission only.
                if let Some(cal) = &self.calibration_items {
                    // The same route (commands and positions); parameters
                    // come back from the vehicle in its own form.
                    let same = cal.len() == items.len()
                        && cal.iter().zip(&items).skip(1).all(|(a, b)| {
                            a.command == b.command
                                && (a.lat - b.lat).abs() < 1e-6
                                && (a.lon - b.lon).abs() < 1e-6
                                && (a.alt - b.alt).abs() < 0.1
                        });
                    if !same {
                        tracing::warn!(
                            "the vehicle flies another mission than the calibration uploaded: its legs are not tagged as calibration"
                        );
                        self.calibration_items = None;
                        let _ = self.p.to_ingest.send(ToIngest::LegTags(None));
                    }
                }
                self.set_mission(items, target.autopilot);
            }
            Err(e) => tracing::warn!("cannot download the mission: {e}"),
        }
    }

    /// The GCS may upload a new mission in flight: notice it by the item
    /// count MISSION_CURRENT implies (see [`Telemetry::mission_items`]).
    async fn check_mission_total(&mut self) {
        let t = self.telemetry();
        let Some(count) = t.mission_items() else { return };
        // MISSION_CURRENT may still carry the old count just after our own upload.
        if self.uploaded_at.is_some_and(|u| u.elapsed() < Duration::from_secs(3)) {
            return;
        }
        let known = self.p.mission.borrow().items.len();
        if t.armed && count != known {
            tracing::info!(
                "the vehicle's mission changed ({count} items, {known} known): downloading it"
            );
            self.fetch_mission().await;
            let _ = self.p.to_ingest.send(ToIngest::MissionChanged { t: self.p.clock.now() });
        }
    }

    async fn on_telemetry(&mut self, t: &Telemetry) {
        if t.armed && !self.was_armed && self.p.resume.is_some() {
            // Armed already when this daemon started: a flight the last one
            // left open, about to be carried on (or closed); nothing to reset.
            self.was_armed = true;
            self.fetch_mission().await;
        } else if t.armed && !self.was_armed {
            self.was_armed = true;
            self.home = t.position.map(|p| LatLon { lat: p.lat, lon: p.lon });
            self.dropped.clear();
            self.reserve_acted = false;
            self.st.replans.clear();
            self.st.reserve = None;
            self.st.plan_model = Some(self.st.model);
            self.fetch_mission().await;
            self.st.predicted_flight_kj = self.predict_flight();
            if let Some(p) = self.st.predicted_flight_kj {
                tracing::info!(
                    "flight predicted at take-off: {p:.2} kJ (λ = {:.4} kJ/m, γ = {:.5} kJ/deg, take-off {:.3} kJ/m, landing {:.3} kJ/m)",
                    self.st.model.lambda_kj_per_m,
                    self.st.model.gamma_kj_per_deg,
                    self.vertical.terms(&self.st.model).climb_kj_per_m,
                    self.vertical.terms(&self.st.model).landing_kj_per_m
                );
            }
            self.publish();
        } else if !t.armed && self.was_armed {
            self.was_armed = false;
        }
    }

    fn on_flight_opened(&mut self, id: u64, resumed: bool) {
        self.st.flight = Some(id);
        self.segments_this_flight = 0;
        let kept = self.p.resume.take();
        if resumed && let Some(s) = kept.filter(|s| s.flight == id) {
            self.was_armed = true;
            tracing::info!(
                "flight {id} goes on: {} cells covered, {} replans, {} cells dropped before the restart",
                s.covered.len(),
                s.replans.len(),
                s.dropped.len()
            );
            self.st.replans = s.replans;
            self.dropped = s.dropped;
            self.st.plan_model = s.plan_model.or(self.st.plan_model);
            self.home = s.home.or(self.home);
            self.reserve_acted = s.reserve_acted;
            self.segments_this_flight = s.segments;
        }
        self.publish();
    }

    /// Keeps what this daemon knows of the open flight next to the store,
    /// while the vehicle flies; forgets it otherwise.
    fn keep_flight_state(&mut self) {
        let path = super::resume::path_for(&self.p.cfg.store.dir);
        let t = self.telemetry();
        let energy = self.p.energy.borrow().clone();
        let (Some(flight), Some(target), Some(boot_ms)) = (energy.flight, t.target, t.boot_ms)
        else {
            return;
        };
        if !t.armed {
            return;
        }
        let view = self.p.coverage.borrow().clone();
        let state = super::resume::FlightState {
            flight,
            system: target.system,
            boot_ms,
            last_sample_us: energy.last_sample_us,
            covered: (0..view.mask.len() as u32).filter(|&c| view.mask[c as usize]).collect(),
            mission_next: view.mission_next,
            replans: self.st.replans.clone(),
            dropped: self.dropped.clone(),
            plan_model: self.st.plan_model,
            home: self.home,
            reserve_acted: self.reserve_acted,
            segments: self.segments_this_flight,
        };
        if let Err(e) = state.save(&path) {
            tracing::warn!("cannot keep the flight's state for a restart: {e}");
        }
        self.state_saved = Some(Instant::now());
    }

    /// The whole mission's energy from the ground, by the model: the climb
    /// to the take-off height, the waypoints in order from where the
    /// vehicle armed, back there for an RTL, and the landing.
    fn predict_flight(&self) -> Option<f64> {
        let t = self.telemetry();
        let armed_at = t
            .home
            .map(|h| LatLon { lat: h.lat, lon: h.lon })
            .or(t.position.map(|p| LatLon { lat: p.lat, lon: p.lon }))?;
        let frame = crate::area::LocalFrame::new(armed_at);
        let km = self.p.mission.borrow().clone();
        let first = usize::from(km.autopilot != Some(Autopilot::Px4));
        let items = km.items.get(first..)?;
        let local = |i: &MissionItem| frame.to_local(LatLon { lat: i.lat, lon: i.lon });
        let climb = items.iter().find(|i| i.command == cmd::NAV_TAKEOFF).map(|i| i.alt)?;
        let wps: Vec<(f64, f64)> =
            items.iter().filter(|i| i.command == cmd::NAV_WAYPOINT).map(local).collect();
        let last_alt = items
            .iter()
            .rev()
            .find(|i| matches!(i.command, cmd::NAV_WAYPOINT | cmd::NAV_TAKEOFF))
            .map_or(climb, |i| i.alt);
        let end = match items.iter().rev().find(|i| crate::mav::progress::is_nav(i.command)) {
            Some(i) if i.command == cmd::NAV_LAND => local(i),
            _ => (0.0, 0.0),
        };
        let terms = self.vertical.terms(&self.st.model);
        Some(reserve::predict_flight_kj(
            &self.st.model,
            &terms,
            (0.0, 0.0),
            &wps,
            end,
            climb,
            last_alt,
        ))
    }

    fn on_flight_closed(&mut self, meta: &FlightMeta) {
        if let Some(scale) = AutopilotScale::from_flight(meta) {
            tracing::info!("{}", scale.note);
            self.st.autopilot_scale = scale;
        }
        let energy = meta.totals.map_or(0.0, |t| t.energy_kj);
        let last = self.st.replans.last();
        let predicted = last.map(|r| r.predicted_kj);
        let logged = last.map(|r| energy - r.flight_kj_at);
        let error = match (predicted, logged) {
            (Some(p), Some(l)) if l > 0.0 => Some((l - p) / l),
            _ => None,
        };
        let report = FlightReport {
            id: meta.id,
            energy_kj: energy,
            segments: self.segments_this_flight,
            replans: self.st.replans.len(),
            predicted_remainder_kj: predicted,
            logged_remainder_kj: logged,
            prediction_error: error,
            dropped_cells: self.st.dropped_cells.clone(),
            covered_cells: self.p.coverage.borrow().count,
            predicted_flight_kj: self.st.predicted_flight_kj,
            flight_prediction_error: self
                .st
                .predicted_flight_kj
                .filter(|_| energy > 0.0)
                .map(|p| (energy - p) / energy),
            ended: meta.ended.clone(),
        };
        if let (Some(p), Some(e)) = (report.predicted_flight_kj, report.flight_prediction_error) {
            tracing::info!(
                "flight {}: predicted {p:.2} kJ at take-off, {energy:.2} kJ logged ({:+.1} %)",
                meta.id,
                e * 100.0
            );
        }
        if let Some(e) = error {
            tracing::info!(
                "flight {}: the last plan predicted {:.2} kJ for the rest of the flight, {:.2} kJ were logged ({:+.1} %)",
                meta.id,
                predicted.unwrap_or(0.0),
                logged.unwrap_or(0.0),
                e * 100.0
            );
        }
        self.st.last_flight = Some(report);
        self.st.flight = None;
        if self.calibration_items.take().is_some() {
            // The calibration flight is over: its tags are not the next flight's.
            let _ = self.p.to_ingest.send(ToIngest::LegTags(None));
        }
        super::resume::forget(&super::resume::path_for(&self.p.cfg.store.dir));
        self.publish();
    }

    // ----- refit -----

    async fn on_segment(&mut self, flight: u64, seg: SegmentRecord) {
        self.segments_this_flight += 1;
        self.vertical.learn(&seg, &self.st.model);
        self.window.push_back((flight, seg));
        // Keep the configured number of flights and segments.
        let mut flights: Vec<u64> = self.window.iter().map(|(f, _)| *f).collect();
        flights.dedup();
        if flights.len() > self.p.cfg.fit.window_flights {
            let keep_from = flights[flights.len() - self.p.cfg.fit.window_flights];
            self.window.retain(|(f, _)| *f >= keep_from);
        }
        while self.window.len() > self.p.cfg.fit.window_segments {
            self.window.pop_front();
        }
        self.st.window_segments = self.window.len();
        let adopted = self.refit();
        if adopted && self.p.cfg.replan.enabled && self.ratio_changed() && self.assignment.is_some()
        {
            if let Err(e) = self.replan("refit").await {
                tracing::warn!("replan after the refit: {e}");
            }
        } else {
            self.check_reserve().await;
        }
        self.publish();
    }

    /// Fits the window; returns whether the fit was adopted. Legs the
    /// autopilot's battery monitor measured are scaled to the ADC's
    /// calibration when a flight with both told the ratio, and weighted by
    /// how much more they scatter than the ADC's when both have enough legs.
    fn refit(&mut self) -> bool {
        let legs: Vec<&SegmentRecord> =
            self.window.iter().filter(|(_, s)| usable_for_fit(s)).map(|(_, s)| s).collect();
        let scale = self.st.autopilot_scale.factor;
        let from_autopilot = |s: &SegmentRecord| s.source == Some(EnergySource::Autopilot);
        let obs: Vec<Observation> = legs
            .iter()
            .map(|s| Observation {
                energy_kj: s.energy_kj * if from_autopilot(s) { scale } else { 1.0 },
                distance_m: s.distance_m,
                turn_deg: s.turn_deg,
            })
            .collect();
        let opts = self.p.cfg.fit.options();
        let Ok(pre) = fit(&obs, &opts) else { return false };
        // Each source's relative scatter about the preliminary fit.
        let scatter_of = |autopilot: bool| -> (Option<f64>, usize) {
            let rel: Vec<f64> = legs
                .iter()
                .zip(&obs)
                .enumerate()
                .filter(|(i, (s, _))| from_autopilot(s) == autopilot && !pre.outliers.contains(i))
                .map(|(i, (_, o))| {
                    let e = pre.lambda_kj_per_m * o.distance_m + pre.gamma_kj_per_deg * o.turn_deg;
                    pre.residuals[i] / e.max(1e-9)
                })
                .collect();
            let n = rel.len();
            let rms = (n >= SCATTER_MIN_LEGS)
                .then(|| (rel.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt());
            (rms, n)
        };
        let (adc, adc_n) = scatter_of(false);
        let (ap, ap_n) = scatter_of(true);
        let ap_noise = match (adc, ap) {
            (Some(a), Some(b)) if a > 0.0 => b / a,
            _ => 1.0,
        };
        let noise: Vec<f64> =
            legs.iter().map(|s| if from_autopilot(s) { ap_noise } else { 1.0 }).collect();
        self.st.source_scatter = Some(SourceScatter {
            ads1115: adc,
            autopilot: ap,
            ads1115_legs: adc_n,
            autopilot_legs: ap_n,
            autopilot_weight: 1.0 / (ap_noise * ap_noise),
        });
        let Ok(f) = fit_with_noise(&obs, &noise, &opts) else { return false };
        let verdict = judge(&obs, &f, &self.st.model, &opts);
        let record = FitRecord {
            unix_ms: unix_ms(),
            lambda_kj_per_m: f.lambda_kj_per_m,
            gamma_kj_per_deg: f.gamma_kj_per_deg,
            lambda_se: f.lambda_se,
            gamma_se: f.gamma_se,
            segments: f.used as u32,
            adopted: verdict.adopt,
            note: verdict.reason.clone(),
        };
        if let Err(e) = self.p.store.record_fit(&record) {
            tracing::error!("cannot record the fit: {e}");
        }
        self.st.fits += 1;
        let adopt = verdict.adopt;
        if adopt {
            let new = EnergyModel {
                lambda_kj_per_m: f.lambda_kj_per_m,
                gamma_kj_per_deg: f.gamma_kj_per_deg,
            };
            tracing::info!(
                "adopted λ = {:.4} ± {:.4} kJ/m, γ = {:.5} ± {:.5} kJ/deg from {} legs ({})",
                new.lambda_kj_per_m,
                f.lambda_ci95,
                new.gamma_kj_per_deg,
                f.gamma_ci95,
                f.used,
                verdict.reason
            );
            self.st.model = new;
            self.st.model_source = format!("fit of {} legs", f.used);
            self.st.adopted_fits += 1;
        }
        self.st.last_fit = Some(FitReport { fit: f, verdict, unix_ms: record.unix_ms });
        adopt
    }

    fn ratio_changed(&self) -> bool {
        let Some(plan) = self.st.plan_model else { return true };
        let r0 = plan.gamma_kj_per_deg / plan.lambda_kj_per_m;
        let r1 = self.st.model.gamma_kj_per_deg / self.st.model.lambda_kj_per_m;
        ((r1 - r0) / r0).abs() > self.p.cfg.replan.ratio_change
    }

    // ----- replan -----

    fn solve_options(&self, cells: usize) -> SolveOptions {
        let r = &self.p.cfg.replan;
        SolveOptions {
            algo: Algo::Lkhd,
            lkhd: LkhdOptions {
                seed: r.seed,
                kicks: Some(((cells as f64 * r.kicks_per_cell).ceil() as usize).max(1)),
                time_limit: Some(Duration::from_millis(r.time_ms)),
                ..LkhdOptions::default()
            },
            dls_depth: 2,
        }
    }

    /// The item being flown: the newer of MISSION_CURRENT and the
    /// progress the monitor pieced together from every REACHED.
    fn current_item(&self, t: &Telemetry) -> Option<u16> {
        let progress = self.p.coverage.borrow().mission_next;
        match (t.mission_seq, progress) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }
    }

    /// Where the vehicle is and what it is flying to, checked for a replan
    /// (`held`: the daemon itself has it holding position for an upload).
    fn situation(
        &self,
        a: &Assignment,
        held: bool,
    ) -> Result<(Anchor, (f64, f64), Autopilot), String> {
        let t = self.telemetry();
        if !t.armed {
            return Err("the vehicle is not armed".into());
        }
        if !t.in_mission_mode() && !held {
            return Err(format!("the vehicle is in {}, not flying its mission", t.mode));
        }
        let p = t.position.ok_or("no position from the autopilot yet")?;
        if p.rel_alt_m < self.p.cfg.replan.coverage_min_alt_m {
            return Err("the vehicle is not at survey height yet".into());
        }
        let vehicle = a.local(LatLon { lat: p.lat, lon: p.lon });
        let km = self.p.mission.borrow().clone();
        let autopilot = km.autopilot.ok_or("the vehicle's mission is not known yet")?;
        let cur = self.current_item(&t).ok_or("the vehicle has not reported its current item")?;
        let anchor = continuation::anchor(a, &km.items, cur, vehicle)?;
        Ok((anchor, vehicle, autopilot))
    }

    /// Plans the rest of the flight over `targets` from the anchor; returns
    /// the checked items to upload and the predicted energy to finish.
    async fn plan(
        &self,
        a: &Arc<Assignment>,
        anchor: &Anchor,
        vehicle: (f64, f64),
        targets: Vec<CellId>,
    ) -> Result<(Vec<MissionItem>, f64, f64), String> {
        let opts = self.solve_options(targets.len());
        let model = self.st.model;
        let (a2, an) = (a.clone(), anchor.clone());
        let t0 = Instant::now();
        let tg = targets.clone();
        // Start from the rest of the mission being flown: never worse than flying on.
        let items = self.p.mission.borrow().items.clone();
        let warm = continuation::remaining_path(a, &items, anchor.seq)
            .map(|path| order_along(&path, anchor.cell, &targets));
        let sol = tokio::task::spawn_blocking(move || {
            plan_remaining(&a2, &tg, an.cell, an.heading, model, &opts, warm)
        })
        .await
        .map_err(|e| format!("the planner stopped: {e}"))?
        .map_err(|e| format!("no plan: {e}"))?;
        let plan_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t = self.telemetry();
        let armed_at = t.home.map(|h| LatLon { lat: h.lat, lon: h.lon });
        let end = continuation::ending(a, armed_at);
        if end == crate::mission::MissionEnd::Land {
            tracing::warn!(
                "RTL from the home cell to where the copter was armed would cross a cell it may not fly over: the continuation lands on the home cell"
            );
        }
        let new = continuation::mission_for(a, &items, anchor.seq, &sol.path, end);
        continuation::check(a, &items, &new, anchor, &targets)
            .map_err(|e| format!("the new mission failed its check and was not uploaded: {e}"))?;
        // The energy to finish: on through the kept waypoints, then the new path.
        let mut wps: Vec<(f64, f64)> = anchor.ahead.clone();
        wps.extend(
            new.iter()
                .skip(usize::from(anchor.seq) + 1)
                .filter(|i| i.command == cmd::NAV_WAYPOINT)
                .map(|i| a.local(LatLon { lat: i.lat, lon: i.lon })),
        );
        let home_local = armed_at.map_or_else(|| a.grid.centre_m(a.home), |h| a.local(h));
        let alt = t.position.map_or(a.file.alt_m, |p| p.rel_alt_m);
        let behind = self.behind_vehicle(&items, a);
        let down = self.vertical.terms(&model).landing_kj_per_m;
        let predicted = reserve::predict_kj(&model, down, behind, vehicle, &wps, home_local, alt);
        Ok((new, predicted, plan_ms))
    }

    /// The waypoint behind the vehicle on its present leg (local), if known.
    fn behind_vehicle(&self, items: &[MissionItem], a: &Assignment) -> Option<(f64, f64)> {
        let cur = usize::from(self.current_item(&self.telemetry())?);
        items[..cur.min(items.len())]
            .iter()
            .rev()
            .find(|i| i.command == cmd::NAV_WAYPOINT)
            .map(|i| a.local(LatLon { lat: i.lat, lon: i.lon }))
    }

    fn targets(&self, a: &Assignment, anchor: &Anchor, vehicle: (f64, f64)) -> Vec<CellId> {
        let view = self.p.coverage.borrow().clone();
        let mut cov = super::coverage::Coverage::new(&a.grid, &a.region);
        let mut covered: Vec<bool> = if view.mask.len() == a.grid.len() {
            view.mask.to_vec()
        } else {
            vec![false; a.grid.len()]
        };
        // The kept waypoints will be flown anyway.
        let mut from = vehicle;
        for &p in &anchor.ahead {
            cov.sweep(&a.grid, from, p);
            from = p;
        }
        for (c, m) in covered.iter_mut().zip(cov.mask()) {
            *c |= *m;
        }
        remaining_cells(a, &covered)
            .into_iter()
            .filter(|c| *c != anchor.cell && !self.dropped.contains(c))
            .collect()
    }

    async fn replan(&mut self, trigger: &str) -> Result<ReplanReport, String> {
        let result = self.replan_inner(trigger).await;
        match &result {
            Ok(r) => {
                tracing::info!(
                    "replanned ({trigger}): {} cells from item {} in {:.1} ms, uploaded {} items in {:.0} ms; {:.1} kJ to finish",
                    r.cells,
                    r.anchor_seq,
                    r.plan_ms,
                    r.items,
                    r.upload_ms,
                    r.predicted_kj
                );
                self.st.last_replan_error = None;
            }
            Err(e) => {
                tracing::warn!("no replan ({trigger}): {e}");
                self.st.last_replan_error = Some(e.clone());
            }
        }
        self.publish();
        result
    }

    async fn replan_inner(&mut self, trigger: &str) -> Result<ReplanReport, String> {
        let a = self.assignment.as_ref().map(|(_, a, _)| a.clone()).ok_or(
            "no assignment: set replan.assignment to the drone's assignment file (eecpp plan --out)",
        )?;
        // ArduCopter raises a CRITICAL "Auto mission changed, restarted
        // command" for every item written while it flies AUTO, whatever the
        // item: so the upload happens while it holds position in LOITER
        // (a stop of a second or so), and AUTO resumes the same waypoint.
        let mut held = false;
        let mut outcome = Err("the vehicle kept moving past the planned start".to_string());
        for _ in 0..3 {
            let (anchor, vehicle, autopilot) = match self.situation(&a, held) {
                Ok(s) => s,
                Err(e) => {
                    outcome = Err(e);
                    break;
                }
            };
            let targets = self.targets(&a, &anchor, vehicle);
            let (items, predicted, plan_ms) =
                match self.plan(&a, &anchor, vehicle, targets.clone()).await {
                    Ok(p) => p,
                    Err(e) => {
                        outcome = Err(e);
                        break;
                    }
                };
            if autopilot == Autopilot::ArduPilot && !held {
                // The heartbeat that shows LOITER comes up to a second late.
                if let Ok(mut h) = self.p.upload_hold.lock() {
                    *h = Some(Instant::now() + Duration::from_secs(5));
                }
                let _ = self.p.to_ingest.send(ToIngest::MissionChanged { t: self.p.clock.now() });
                if let Err(e) = command::set_mode_hold(&self.p.link, &self.ccfg).await {
                    outcome = Err(format!("cannot hold position for the upload: {e}"));
                    break;
                }
                held = true;
                // Where it stopped: if it passed the anchor meanwhile, plan again from there.
                if self.fresh_current_item().await.is_some_and(|c| c > anchor.seq) {
                    continue;
                }
            }
            outcome = self
                .upload(&a, &anchor, items, predicted, plan_ms, trigger, targets.len(), autopilot)
                .await;
            break;
        }
        if held {
            match &outcome {
                Ok(_) => {
                    let resumed = command::set_mode_auto(&self.p.link, &self.ccfg).await;
                    // The heartbeat that shows AUTO again comes up to a second late.
                    if let Ok(mut h) = self.p.upload_hold.lock() {
                        *h = Some(Instant::now() + Duration::from_millis(2500));
                    }
                    if let Err(e) = resumed {
                        return Err(format!(
                            "uploaded, but AUTO was refused after the upload ({e}): the vehicle holds position, switch to AUTO from the ground station"
                        ));
                    }
                }
                Err(e) => {
                    return Err(format!(
                        "{e}; the vehicle holds position in LOITER (its mission may be partly replaced): check it and resume from the ground station"
                    ));
                }
            }
        }
        let report = outcome?;
        self.check_reserve().await;
        Ok(report)
    }

    /// The item being flown, from the next MISSION_CURRENT the vehicle sends.
    async fn fresh_current_item(&self) -> Option<u16> {
        let mut rx = self.p.link.subscribe();
        let seen = tokio::time::timeout(Duration::from_millis(1500), async {
            loop {
                match rx.recv().await {
                    Ok(inc) => {
                        if let crate::mav::dialect::MavMessage::MISSION_CURRENT(c) = inc.msg {
                            return Some(c.seq);
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(_) => return None,
                }
            }
        })
        .await;
        let progress = self.p.coverage.borrow().mission_next;
        match (seen.ok().flatten(), progress) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }
    }

    /// Uploads a checked continuation (tried three times). The kept items
    /// stay current on their own; only PX4, which restarts an uploaded
    /// mission, is told which item it was flying.
    #[allow(clippy::too_many_arguments)]
    async fn upload(
        &mut self,
        a: &Assignment,
        anchor: &Anchor,
        items: Vec<MissionItem>,
        predicted: f64,
        plan_ms: f64,
        trigger: &str,
        cells: usize,
        autopilot: Autopilot,
    ) -> Result<ReplanReport, String> {
        let t0 = Instant::now();
        let current_before = self.current_item(&self.telemetry());
        let _ = self.p.to_ingest.send(ToIngest::MissionChanged { t: self.p.clock.now() });
        let mut sent = upload(&self.p.link, &items, &self.tcfg).await;
        for _ in 0..2 {
            if sent.is_ok() {
                break;
            }
            sent = upload(&self.p.link, &items, &self.tcfg).await;
        }
        sent.map_err(|e| format!("upload failed: {e}"))?;
        self.uploaded_at = Some(Instant::now());
        let current_after = self.current_item(&self.telemetry());
        if autopilot == Autopilot::Px4 && current_after.is_some_and(|c| c > anchor.seq) {
            // The vehicle flew past every kept waypoint during the upload and
            // is on a leg that was never checked: hold, let the pilot decide.
            let _ = command::set_mode_hold(&self.p.link, &self.ccfg).await;
            self.set_mission(items, autopilot);
            return Err(format!(
                "the vehicle passed the anchor (item {}) during the upload; holding position (resume from the ground station)",
                anchor.seq
            ));
        }
        if autopilot == Autopilot::Px4
            && let Some(c) = current_before
        {
            command::set_current(&self.p.link, c, &self.ccfg)
                .await
                .map_err(|e| format!("uploaded, but setting the current item failed: {e}"))?;
        }
        let upload_ms = t0.elapsed().as_secs_f64() * 1e3;
        let waypoints = items
            .iter()
            .skip(usize::from(anchor.seq))
            .filter(|i| i.command == cmd::NAV_WAYPOINT)
            .count();
        let n_items = items.len();
        self.set_mission(items, autopilot);
        self.st.plan_model = Some(self.st.model);
        let report = ReplanReport {
            trigger: trigger.into(),
            at_s: self.now_s(),
            anchor_seq: anchor.seq,
            anchor_cell: a.grid.cell(anchor.cell),
            cells,
            waypoints,
            items: n_items,
            model: self.st.model,
            predicted_kj: predicted,
            flight_kj_at: self.p.energy.borrow().flight_kj,
            plan_ms,
            upload_ms,
            dropped_cells: self.dropped.len(),
        };
        self.st.replans.push(report.clone());
        Ok(report)
    }

    // ----- calibration -----

    /// Uploads a calibration flight (checked first), tells the segmenter
    /// which legs are which, and with `start` arms, switches to AUTO and
    /// starts it; otherwise the pilot starts it in AUTO.
    async fn calibrate(
        &mut self,
        mission: crate::mission::Mission,
        table: crate::calib::LegTable,
        start: bool,
    ) -> Result<CalibrationReport, String> {
        crate::calib::check(&mission, &table)
            .map_err(|e| format!("the calibration plan fails its check: {e}"))?;
        let Some(target) = self.p.link.target() else {
            return Err("no autopilot on the link yet".into());
        };
        if self.telemetry().armed {
            return Err("the vehicle is armed: upload a calibration flight on the ground".into());
        }
        let items = items_for(&mission, target.autopilot);
        let offset: u16 = if target.autopilot == Autopilot::ArduPilot { 1 } else { 0 };
        let mut tags = std::collections::HashMap::new();
        for l in &table.legs {
            tags.insert((l.from_item as u16 + offset, l.to_item as u16 + offset), l.tag.clone());
        }
        let pattern_legs = table.legs.iter().filter(|l| l.tag.starts_with("cal:")).count();
        upload(&self.p.link, &items, &self.tcfg)
            .await
            .map_err(|e| format!("upload failed: {e}"))?;
        self.uploaded_at = Some(Instant::now());
        self.home = Some(mission.home);
        self.set_mission(items.clone(), target.autopilot);
        self.calibration_items = Some(items.clone());
        let _ = self.p.to_ingest.send(ToIngest::LegTags(Some(Arc::new(tags))));
        tracing::info!(
            "calibration flight uploaded: {} items, {pattern_legs} pattern legs",
            items.len()
        );
        let mut note = "uploaded; arm and switch to AUTO to fly it".to_string();
        if start {
            crate::mav::start::start_mission(&self.p.link, Duration::from_secs(120), &self.ccfg)
                .await
                .map_err(|e| format!("uploaded, but the start failed: {e}"))?;
            note = "uploaded and started".into();
        }
        Ok(CalibrationReport { items: items.len(), pattern_legs, started: start, note })
    }

    // ----- reserve -----

    /// Model energy to finish the mission as it stands, from the vehicle's position.
    fn predict_current(&self) -> Option<f64> {
        let t = self.telemetry();
        let p = t.position?;
        let home = self.home?;
        let frame = crate::area::LocalFrame::new(home);
        let km = self.p.mission.borrow().clone();
        let cur = usize::from(self.current_item(&t)?);
        let local = |i: &MissionItem| frame.to_local(LatLon { lat: i.lat, lon: i.lon });
        let wps: Vec<(f64, f64)> = km
            .items
            .iter()
            .skip(cur)
            .filter(|i| i.command == cmd::NAV_WAYPOINT)
            .map(local)
            .collect();
        let behind = km.items[..cur.min(km.items.len())]
            .iter()
            .rev()
            .find(|i| i.command == cmd::NAV_WAYPOINT)
            .map(local);
        let vehicle = frame.to_local(LatLon { lat: p.lat, lon: p.lon });
        let down = self.vertical.terms(&self.st.model).landing_kj_per_m;
        Some(reserve::predict_kj(
            &self.st.model,
            down,
            behind,
            vehicle,
            &wps,
            (0.0, 0.0),
            p.rel_alt_m,
        ))
    }

    fn reserve_check(&self, predicted: f64) -> ReserveCheck {
        let r = &self.p.cfg.reserve;
        let pct = if r.use_autopilot_remaining {
            self.telemetry().battery_remaining_pct.map(f64::from)
        } else {
            None
        };
        reserve::check(r.capacity_wh, r.margin, self.p.energy.borrow().flight_kj, pct, predicted)
    }

    async fn check_reserve(&mut self) {
        if !self.p.cfg.reserve.enabled || !self.flying() {
            return;
        }
        let Some(predicted) = self.predict_current() else { return };
        let check = self.reserve_check(predicted);
        let mut report = ReserveReport { check, action: None, at_s: self.now_s() };
        if !check.ok && !self.reserve_acted {
            self.reserve_acted = true;
            tracing::warn!(
                "energy reserve: {:.1} kJ needed + {:.1} kJ reserve > {:.1} kJ left",
                check.predicted_kj,
                check.reserve_kj,
                check.left_kj
            );
            let action = match self.p.cfg.reserve.action {
                ReserveAction::Warn => "warned only".to_string(),
                ReserveAction::Rtl => self.rtl().await,
                ReserveAction::DropCells => match self.drop_cells().await {
                    Ok(msg) => msg,
                    Err(e) => format!("{e}; {}", self.rtl().await),
                },
            };
            tracing::warn!("energy reserve: {action}");
            report.action = Some(action);
        }
        self.st.reserve = Some(report);
    }

    async fn rtl(&mut self) -> String {
        match command::return_to_launch(&self.p.link, &self.ccfg).await {
            Ok(()) => "commanded return to launch".into(),
            Err(e) => format!("return to launch failed: {e}"),
        }
    }

    /// Drops the cells farthest from home until the rest fits the reserve.
    async fn drop_cells(&mut self) -> Result<String, String> {
        let a = self
            .assignment
            .as_ref()
            .map(|(_, a, _)| a.clone())
            .ok_or("no assignment to drop cells from")?;
        let (anchor, vehicle, autopilot) = self.situation(&a, false)?;
        let mut targets = self.targets(&a, &anchor, vehicle);
        let home = a.grid.centre_m(a.home);
        targets.sort_by(|&x, &y| {
            let d = |c: CellId| {
                let p = a.grid.centre_m(c);
                (p.0 - home.0).hypot(p.1 - home.1)
            };
            d(y).total_cmp(&d(x))
        });
        let n = targets.len();
        let fits = |pred: f64, s: &Self| s.reserve_check(pred).ok;
        // Dropping all of them: straight home from the anchor.
        let (m_all, p_all, _) = self.plan(&a, &anchor, vehicle, Vec::new()).await?;
        if !fits(p_all, self) {
            return Err("even flying straight home does not keep the reserve".into());
        }
        // Binary search for the fewest cells to drop.
        let (mut lo, mut hi) = (0usize, n);
        let mut best = (m_all, p_all, n);
        while lo + 1 < hi {
            let mid = (lo + hi) / 2;
            let keep = targets[mid..].to_vec();
            match self.plan(&a, &anchor, vehicle, keep).await {
                Ok((m, p, _)) if fits(p, self) => {
                    best = (m, p, mid);
                    hi = mid;
                }
                _ => lo = mid,
            }
        }
        let (m, predicted, dropped) = best;
        self.dropped.extend_from_slice(&targets[..dropped]);
        let r =
            self.upload(&a, &anchor, m, predicted, 0.0, "reserve", n - dropped, autopilot).await?;
        Ok(format!(
            "dropped {dropped} of {n} remaining cells (farthest from home); {} cells left, {:.1} kJ to finish",
            r.cells, r.predicted_kj
        ))
    }
}
