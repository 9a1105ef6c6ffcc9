//! The whole system in one process, in accelerated time: a ground plan of
//! an area (made with the model the drone starts with), the simulated
//! autopilot with its ground-truth energy model, the real daemon reading a
//! simulated ADS1115 on that autopilot's power draw over a second port, and
//! a ground station on the first port that uploads the plan, arms and
//! starts the mission — then waits for the landing and reports what the
//! daemon measured, fitted, replanned and predicted.

use crate::area::{self, Area, CellId, LatLon, LoadOptions, LocalFrame};
use crate::daemon::{Daemon, DaemonConfig, PolicyStatus};
use crate::energy::EnergyModel;
use crate::mav::command::CommandConfig;
use crate::mav::dialect::MavMessage;
use crate::mav::mission::{TransferConfig, download, upload_mission};
use crate::mav::{Link, LinkConfig, LinkState};
use crate::mission::{Mission, MissionSettings, cmd, mission_for_path};
use crate::plan::{Algo, Assignment, LkhdOptions, Problem, SolveOptions, solve};
use crate::sense::{SimAds1115, SimFaults};
use crate::sim::{SimAutopilot, SimConfig, TruthModel};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What to simulate.
#[derive(Clone, Debug)]
pub struct SimulationOptions {
    pub map: PathBuf,
    pub cell_m: f64,
    /// Launch cell (ROW,COL); default: the map's `S`.
    pub start: Option<String>,
    pub settings: MissionSettings,
    pub truth: TruthModel,
    pub time_scale: f64,
    /// The daemon's configuration; `link`, `replan.assignment` and `api.bind` are filled in.
    pub config: DaemonConfig,
    /// Where the assignment file is written.
    pub work_dir: PathBuf,
    pub seed: u64,
    /// Give up after this much real time.
    pub timeout: Duration,
    /// Stop the daemon this many simulated seconds after take-off, if set.
    pub stop_after_s: Option<f64>,
    /// Or when this turns true (a signal): the daemon then stops mid-flight.
    pub cancel: Option<tokio::sync::watch::Receiver<bool>>,
    /// Unplug the ADC from this many simulated seconds after take-off to
    /// that many (the daemon must carry on from the autopilot's battery monitor).
    pub adc_outage: Option<(f64, f64)>,
    /// The autopilot's battery monitor (its lag, noise and calibration error).
    pub battery_monitor: crate::sim::BatteryMonitor,
}

/// What happened.
#[derive(Clone, Debug, Serialize)]
pub struct SimulationReport {
    pub area: String,
    pub cells: usize,
    pub truth: (f64, f64),
    pub start_model: EnergyModel,
    pub ground_plan_kj: f64,
    /// Energy the simulated drone really spent, and what the daemon logged.
    pub truth_kj: f64,
    pub logged_kj: f64,
    pub policy: PolicyStatus,
    pub samples: u64,
    pub scans_per_sim_s: f64,
    /// NAMED_VALUE_FLOAT / BATTERY_STATUS messages of ours the ground station received.
    pub gcs_named_values: u64,
    pub gcs_battery_status: u64,
    pub flight: Option<u64>,
    pub sim_seconds: f64,
    pub real_seconds: f64,
    /// Our STATUSTEXTs the ground station received (the ADC's health changes).
    pub gcs_texts: Vec<String>,
    /// The flight as the store has it (totals of both sources, how they compare, its gaps).
    pub flight_meta: Option<crate::store::FlightMeta>,
    pub flight_gaps: Vec<crate::store::GapRecord>,
    /// The energy status at the end (the source in use, the ADC's health).
    pub energy: crate::daemon::EnergyStatus,
    /// "Auto mission changed, restarted command" alarms the vehicle raised
    /// (ArduCopter raises one per item written while it flies AUTO).
    pub mission_change_alarms: u64,
    /// The last mission the vehicle held, as downloaded by the ground station.
    pub final_mission_items: usize,
    pub final_mission_check: Option<String>,
    pub api: Option<String>,
}

fn place(area: &mut Area, home_cell: CellId, home: LatLon) {
    // Put the launch cell's centre on the simulator's home position.
    let g = &area.grid;
    let c = g.cell(home_cell);
    let s = g.cell_m();
    let west = -(f64::from(c.col) + 0.5) * s;
    let north = (f64::from(c.row) + 0.5) * s;
    area.grid = g.clone().georeferenced(west, north, Some(LocalFrame::new(home)));
}

/// Runs one simulated flight end to end.
pub async fn run(opts: SimulationOptions) -> Result<SimulationReport, String> {
    let started = Instant::now();
    let sim_cfg = SimConfig {
        battery_monitor: opts.battery_monitor,
        time_scale: opts.time_scale,
        truth: opts.truth,
        seed: opts.seed,
        ekf_ready_after: Duration::from_secs(2),
        ..SimConfig::default()
    };
    let (area, home_cell) = load_area(&opts, sim_cfg.home)?;
    let plan = ground_plan(&area, home_cell, &opts)?;

    // The vehicle, with a second port for the companion computer.
    let sim = SimAutopilot::start(sim_cfg).await.map_err(|e| format!("simulator: {e}"))?;
    let (daemon, cfg, adc_faults) = start_daemon(&sim, &opts, &plan.assignment_path).await?;
    let api = daemon.api_addr.map(|a| format!("http://{a}"));
    let clock = sim.clock();

    // The ground station.
    let gcs = Link::start(LinkConfig {
        component_id: 190,
        system_id: 255,
        ..LinkConfig::new(sim.address())
    })?;
    let heard = GcsHeard::start(&gcs, cfg.gcs.battery_id);
    let result = fly(&gcs, &daemon, &plan.mission, &opts, &sim, &adc_faults).await;
    if matches!(result, Ok(Ending::Landed)) {
        // Let the daemon see the disarm and close the flight.
        let mut pol = daemon.policy.clone();
        let _ = tokio::time::timeout(
            Duration::from_secs(10),
            pol.wait_for(|p| p.last_flight.is_some()),
        )
        .await;
    }
    let final_items = match download(&gcs, &TransferConfig::default()).await {
        Ok((items, _)) => items,
        Err(_) => Vec::new(),
    };
    let final_check = check_final(&plan.assignment_path, &final_items);
    let energy = daemon.energy.borrow().clone();
    let policy = daemon.policy.borrow().clone();
    let scans = daemon.sampler_stats.scans.load(Ordering::Relaxed);
    let closed = daemon.shutdown_closing_flight().await;
    let flight = policy.last_flight.as_ref().map(|f| f.id).or(closed.as_ref().map(|m| m.id));
    let (flight_meta, flight_gaps) = stored_flight(&cfg.store.dir, flight);
    heard.task.abort();
    gcs.shutdown();
    let sim_seconds = clock.now().as_secs_f64();
    result?;
    let logged_kj = closed
        .as_ref()
        .and_then(|m| m.totals.map(|t| t.energy_kj))
        .or_else(|| policy.last_flight.as_ref().map(|f| f.energy_kj))
        .unwrap_or(energy.flight_kj);
    Ok(SimulationReport {
        area: area.source.clone(),
        cells: plan.cells,
        truth: (opts.truth.lambda_kj_per_m, opts.truth.gamma_kj_per_deg),
        start_model: plan.model,
        ground_plan_kj: plan.energy_kj,
        truth_kj: sim.energy_kj(),
        logged_kj,
        samples: energy.samples,
        scans_per_sim_s: scans as f64 / sim_seconds.max(1e-9),
        gcs_named_values: heard.named.load(Ordering::Relaxed),
        gcs_battery_status: heard.batteries.load(Ordering::Relaxed),
        flight,
        policy,
        sim_seconds,
        real_seconds: started.elapsed().as_secs_f64(),
        gcs_texts: heard.texts.lock().map(|v| v.clone()).unwrap_or_default(),
        flight_meta,
        flight_gaps,
        energy: energy.clone(),
        mission_change_alarms: sim.with_vehicle(|v| v.mission_change_alarms).unwrap_or(0),
        final_mission_items: final_items.len(),
        final_mission_check: final_check,
        api,
    })
}

/// The area, connected, with its launch cell's centre on the simulator's home.
fn load_area(opts: &SimulationOptions, home: LatLon) -> Result<(Area, CellId), String> {
    let lo = LoadOptions { cell_m: opts.cell_m, ..LoadOptions::default() };
    let mut area = area::load(&opts.map, &lo).map_err(|e| e.to_string())?;
    area.check_connected().map_err(|e| e.to_string())?;
    let home_cell = match &opts.start {
        Some(s) => area.start_from_rowcol(s).map_err(|e| e.to_string())?,
        None => *area.starts.first().ok_or("the map marks no launch cell (S); give a start")?,
    };
    place(&mut area, home_cell, home);
    Ok((area, home_cell))
}

/// The ground plan, made with the model the drone starts with.
struct GroundPlan {
    model: EnergyModel,
    energy_kj: f64,
    mission: Mission,
    cells: usize,
    /// The drone's assignment, written to the work directory.
    assignment_path: PathBuf,
}

fn ground_plan(
    area: &Area,
    home_cell: CellId,
    opts: &SimulationOptions,
) -> Result<GroundPlan, String> {
    let g = &area.grid;
    let frame = *g.frame().ok_or("internal: the area has no frame")?;
    let model = opts.config.model();
    let problem = Problem::closed_tour(g, home_cell, model).map_err(|e| e.to_string())?;
    let sol = solve(
        &problem,
        &SolveOptions {
            algo: Algo::Lkhd,
            lkhd: LkhdOptions { seed: opts.seed, ..LkhdOptions::default() },
            dls_depth: 2,
        },
    )
    .map_err(|e| e.to_string())?;
    let mission = mission_for_path(g, &frame, &sol.path, &opts.settings);
    let region = g.free_cells();
    let assignment =
        Assignment::for_drone(g, &area.source, 1, home_cell, &region, &opts.settings, model)
            .ok_or("internal: no assignment")?;
    std::fs::create_dir_all(&opts.work_dir)
        .map_err(|e| format!("{}: {e}", opts.work_dir.display()))?;
    let assignment_path = opts.work_dir.join("drone-1.assignment.json");
    let text = serde_json::to_string_pretty(&assignment).map_err(|e| e.to_string())?;
    std::fs::write(&assignment_path, text)
        .map_err(|e| format!("{}: {e}", assignment_path.display()))?;
    Ok(GroundPlan {
        model,
        energy_kj: sol.stats.energy_kj,
        mission,
        cells: region.len(),
        assignment_path,
    })
}

/// The daemon on the simulator's second port, reading a simulated ADS1115
/// on the vehicle's power draw; its configuration and the ADC's fault switch.
async fn start_daemon(
    sim: &SimAutopilot,
    opts: &SimulationOptions,
    assignment_path: &Path,
) -> Result<(Daemon, DaemonConfig, Arc<SimFaults>), String> {
    let companion = sim.add_port().await.map_err(|e| format!("simulator: {e}"))?;
    let mut cfg = opts.config.clone();
    cfg.link.address = companion;
    cfg.replan.assignment = Some(assignment_path.to_path_buf());
    if cfg.api.enabled {
        cfg.api.bind = "127.0.0.1:0".into();
    }
    let clock = sim.clock();
    let signal = sim.adc_signal(cfg.sense.sensor(), cfg.sense.divider);
    let faults = Arc::new(SimFaults::default());
    let adc_faults = faults.clone();
    let address = cfg.sense.address;
    let open_bus = move || {
        Ok::<_, String>(SimAds1115::new(address, signal.clone(), clock.clone(), faults.clone(), 1))
    };
    let daemon =
        Daemon::start(cfg.clone(), open_bus, sim.clock(), Duration::from_micros(150)).await?;
    Ok((daemon, cfg, adc_faults))
}

/// What the ground station heard of ours: NAMED_VALUE_FLOATs and
/// STATUSTEXTs from the daemon's component, our BATTERY_STATUS.
struct GcsHeard {
    named: Arc<AtomicU64>,
    batteries: Arc<AtomicU64>,
    texts: Arc<std::sync::Mutex<Vec<String>>>,
    task: tokio::task::JoinHandle<()>,
}

impl GcsHeard {
    fn start(gcs: &Link, battery_id: u8) -> Self {
        let named = Arc::new(AtomicU64::new(0));
        let batteries = Arc::new(AtomicU64::new(0));
        let texts = Arc::new(std::sync::Mutex::new(Vec::new()));
        let (n, b, x) = (named.clone(), batteries.clone(), texts.clone());
        let mut rx = gcs.subscribe();
        let task = tokio::spawn(async move {
            while let Ok(inc) = rx.recv().await {
                match inc.msg {
                    MavMessage::NAMED_VALUE_FLOAT(_) if inc.header.component_id == 191 => {
                        n.fetch_add(1, Ordering::Relaxed);
                    }
                    MavMessage::STATUSTEXT(t) if inc.header.component_id == 191 => {
                        if let (Ok(s), Ok(mut v)) = (t.text.to_str(), x.lock()) {
                            v.push(s.trim_end_matches('\0').to_string());
                        }
                    }
                    MavMessage::BATTERY_STATUS(m) if m.id == battery_id => {
                        b.fetch_add(1, Ordering::Relaxed);
                    }
                    _ => {}
                }
            }
        });
        GcsHeard { named, batteries, texts, task }
    }
}

/// The flight as the store has it (its record and gaps), if it can be read.
fn stored_flight(
    dir: &Path,
    id: Option<u64>,
) -> (Option<crate::store::FlightMeta>, Vec<crate::store::GapRecord>) {
    let Some(id) = id else { return (None, Vec::new()) };
    match crate::store::Store::open(crate::store::StoreConfig::new(dir)) {
        Ok((s, _)) => match s.read_flight(id) {
            Ok(d) => (Some(d.meta), d.gaps),
            Err(_) => (None, Vec::new()),
        },
        Err(_) => (None, Vec::new()),
    }
}

/// Independently re-checks the mission the vehicle ended with against the
/// assignment: its waypoints (home excluded), then the home cell, walked
/// cell by cell over the cells the drone may fly.
fn check_final(
    assignment: &std::path::Path,
    items: &[crate::mission::MissionItem],
) -> Option<String> {
    let a = crate::daemon::assignment_file::load(assignment).ok()?;
    let mut cells: Vec<CellId> = items
        .iter()
        .skip(1) // home
        .filter(|i| i.command == cmd::NAV_WAYPOINT)
        .map(|i| {
            let (e, n) = a.local(LatLon { lat: i.lat, lon: i.lon });
            a.grid.cell_at_m(e, n)
        })
        .collect::<Option<Vec<_>>>()?;
    cells.push(a.home);
    Some(match crate::daemon::continuation::walk(&a, &cells) {
        Ok(cells) => format!("ok: {} cells flown over", cells.len()),
        Err(e) => format!("FAILED: {e}"),
    })
}

enum Ending {
    Landed,
    Stopped,
}

async fn fly(
    gcs: &Link,
    daemon: &Daemon,
    mission: &crate::mission::Mission,
    opts: &SimulationOptions,
    sim: &SimAutopilot,
    adc: &SimFaults,
) -> Result<Ending, String> {
    gcs.wait_up(Duration::from_secs(10)).await.ok_or("the simulated autopilot did not answer")?;
    daemon
        .link()
        .wait_up(Duration::from_secs(10))
        .await
        .ok_or("the daemon did not reach the autopilot")?;
    let tcfg = TransferConfig::default();
    let ccfg = CommandConfig::default();
    upload_mission(gcs, mission, &tcfg).await.map_err(|e| format!("upload: {e}"))?;
    // Let the daemon calibrate its zero while disarmed.
    let mut energy = daemon.energy.clone();
    let _ = tokio::time::timeout(
        Duration::from_secs(10),
        energy.wait_for(|e| e.zero.as_ref().is_some_and(|z| z.scans > 0)),
    )
    .await;
    crate::mav::start::start_mission(gcs, Duration::from_secs(30), &ccfg)
        .await
        .map_err(|e| format!("start: {e}"))?;
    let t0 = sim.clock().now();
    let deadline = Instant::now() + opts.timeout;
    let mut telemetry = gcs.telemetry();
    loop {
        if Instant::now() > deadline {
            return Err(format!("the flight did not end within {:?}", opts.timeout));
        }
        if let Some(s) = opts.stop_after_s
            && (sim.clock().now() - t0).as_secs_f64() >= s
        {
            return Ok(Ending::Stopped);
        }
        if opts.cancel.as_ref().is_some_and(|c| *c.borrow()) {
            return Ok(Ending::Stopped);
        }
        if let Some((from, to)) = opts.adc_outage {
            let since = (sim.clock().now() - t0).as_secs_f64();
            adc.absent.store((from..to).contains(&since), Ordering::SeqCst);
        }
        let _ = tokio::time::timeout(Duration::from_millis(50), telemetry.changed()).await;
        let t = telemetry.borrow().clone();
        if !t.armed && t.link == LinkState::Up && t.items_reached > 0 {
            return Ok(Ending::Landed);
        }
    }
}
