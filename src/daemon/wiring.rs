//! The daemon's parts wired together once its resources are open: the
//! channels between them ([`Wires`]), then the ingest thread and each task
//! spawned under its name, every one handed the same [`Shutdown`].

use super::api_tls::ApiTls;
use super::config::DaemonConfig;
use super::ingest::{self, EnergyStatus, FromIngest, ToIngest};
use super::reports::PolicyStatus;
use super::shared::{CoverageView, KnownMission, UploadHold};
use super::startup::PolicyStart;
use super::tasks::Tasks;
use super::{
    Shutdown, api, api_guard, api_server, gcs, monitor, policy, resume, voltage, watchdog,
};
use crate::clock::Clock;
use crate::mav::Link;
use crate::plan::Assignment;
use crate::sense::SamplerStats;
use crate::store::Store;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// The name the ingest thread has among the tasks.
pub const INGEST_THREAD: &str = "ingest thread";

/// What every part is handed: the configuration, the store, the link, the
/// clock, the stop signal, the way to the ingest thread and the two status
/// channels the API and the GCS display read.
pub struct Common {
    pub cfg: DaemonConfig,
    pub store: Arc<Store>,
    pub link: Link,
    pub clock: Arc<dyn Clock>,
    pub shutdown: Shutdown,
    pub to_ingest: std::sync::mpsc::Sender<ToIngest>,
    pub energy: watch::Receiver<EnergyStatus>,
    pub policy: watch::Receiver<PolicyStatus>,
}

/// The channels and shared flags between the ingest thread, the policy, the
/// monitor and the watchdog, each end taken by the part that uses it.
pub struct Wires {
    pub mission: (watch::Sender<Arc<KnownMission>>, watch::Receiver<Arc<KnownMission>>),
    #[allow(clippy::type_complexity)]
    pub assignment: (
        watch::Sender<Option<(u64, Arc<Assignment>)>>,
        watch::Receiver<Option<(u64, Arc<Assignment>)>>,
    ),
    pub coverage: (watch::Sender<CoverageView>, watch::Receiver<CoverageView>),
    pub upload_hold: UploadHold,
    pub ingest_pulse: Arc<AtomicU64>,
    pub energy_pulse: Arc<AtomicU64>,
    pub energy_active: Arc<AtomicBool>,
    pub volts: Arc<voltage::VoltageTrack>,
}

impl Wires {
    pub fn new() -> Self {
        Wires {
            mission: watch::channel(Arc::new(KnownMission::default())),
            assignment: watch::channel(None),
            coverage: watch::channel(CoverageView::default()),
            upload_hold: UploadHold::default(),
            ingest_pulse: Arc::new(AtomicU64::new(0)),
            energy_pulse: Arc::new(AtomicU64::new(0)),
            energy_active: Arc::new(AtomicBool::new(false)),
            volts: Arc::new(voltage::VoltageTrack::new()),
        }
    }
}

/// What the ingest thread needs beyond [`Common`] and [`Wires`].
pub struct IngestInputs {
    pub scans: Option<std::sync::mpsc::Receiver<Vec<crate::sense::RawScan>>>,
    pub sampler: Option<Arc<SamplerStats>>,
    pub mode: crate::sense::SourceMode,
    pub control: std::sync::mpsc::Receiver<ToIngest>,
    pub out: mpsc::UnboundedSender<FromIngest>,
    pub status: watch::Sender<EnergyStatus>,
}

/// Starts the ingest thread; it counts among the tasks as [`INGEST_THREAD`].
pub fn spawn_ingest(
    c: &Common,
    w: &Wires,
    inputs: IngestInputs,
    tasks: &mut Tasks,
) -> Result<std::thread::JoinHandle<()>, String> {
    let parts = ingest::IngestParts {
        store: c.store.clone(),
        sense: c.cfg.sense.clone(),
        zero_path: c.cfg.store.dir.join("zero.json"),
        scans: inputs.scans,
        sampler: inputs.sampler,
        clock: c.clock.clone(),
        mode: inputs.mode,
        control: inputs.control,
        out: inputs.out,
        status: inputs.status,
        telemetry: c.link.telemetry(),
        volts: w.volts.clone(),
        pulse: w.ingest_pulse.clone(),
        energy_pulse: w.energy_pulse.clone(),
        energy_active: w.energy_active.clone(),
    };
    let end = tasks.thread(INGEST_THREAD);
    std::thread::Builder::new()
        .name("eecpp-ingest".into())
        .spawn(move || {
            let _end = end;
            ingest::run(parts)
        })
        .map_err(|e| format!("cannot start the ingest thread: {e}"))
}

/// Spawns the policy task and waits (≤ 5 s) for its first status, so that
/// the model and the assignment in use are there before anyone asks the API.
#[allow(clippy::too_many_arguments)]
pub async fn spawn_policy(
    c: &Common,
    w: &Wires,
    start: PolicyStart,
    from_ingest: mpsc::UnboundedReceiver<FromIngest>,
    requests: mpsc::Receiver<policy::Request>,
    status: watch::Sender<PolicyStatus>,
    tasks: &mut Tasks,
) {
    tasks.spawn(
        "policy task",
        policy::run(policy::PolicyParts {
            link: c.link.clone(),
            store: c.store.clone(),
            cfg: c.cfg.clone(),
            clock: c.clock.clone(),
            to_ingest: c.to_ingest.clone(),
            from_ingest,
            requests,
            energy: c.energy.clone(),
            coverage: w.coverage.1.clone(),
            mission: w.mission.0.clone(),
            assignment: w.assignment.0.clone(),
            status,
            shutdown: c.shutdown.clone(),
            history: start.history,
            model: start.model,
            model_source: start.model_source,
            resume: start.resume,
            upload_hold: w.upload_hold.clone(),
        }),
    );
    let mut first = c.policy.clone();
    let _ = tokio::time::timeout(Duration::from_secs(5), first.changed()).await;
}

/// Spawns the flight monitor (the autopilot's messages in order).
pub fn spawn_monitor(
    c: &Common,
    w: &Wires,
    resume: Option<resume::FlightState>,
    tasks: &mut Tasks,
) {
    tasks.spawn(
        "flight monitor task",
        monitor::run(monitor::MonitorParts {
            volts: w.volts.clone(),
            link: c.link.clone(),
            clock: c.clock.clone(),
            to_ingest: c.to_ingest.clone(),
            mission: w.mission.1.clone(),
            assignment: w.assignment.1.clone(),
            policy: c.policy.clone(),
            coverage: w.coverage.0.clone(),
            min_alt_m: c.cfg.replan.coverage_min_alt_m,
            shutdown: c.shutdown.clone(),
            resume,
            upload_hold: w.upload_hold.clone(),
        }),
    );
}

/// Spawns the ground-station display (when `gcs.enabled`).
pub fn spawn_gcs(c: &Common, tasks: &mut Tasks) {
    if c.cfg.gcs.enabled {
        tasks.spawn(
            "ground-station display task",
            gcs::run(
                c.link.clone(),
                c.cfg.gcs.clone(),
                c.cfg.reserve.clone(),
                c.energy.clone(),
                c.policy.clone(),
                c.shutdown.clone(),
            ),
        );
    }
}

/// What the control API needs beyond [`Common`].
pub struct ApiInputs {
    pub listener: tokio::net::TcpListener,
    pub tls: Option<ApiTls>,
    pub token: Option<String>,
    pub read_token: Option<String>,
    pub sampler: Arc<SamplerStats>,
    pub requests: mpsc::Sender<policy::Request>,
}

/// Spawns the control API on its bound socket.
pub fn spawn_api(c: &Common, api: ApiInputs, tasks: &mut Tasks) -> Result<(), String> {
    let cfg = &c.cfg;
    let bind = api.listener.local_addr().map_err(|e| format!("api.bind {}: {e}", cfg.api.bind))?;
    let state = api::ApiState {
        store: c.store.clone(),
        energy: c.energy.clone(),
        policy: c.policy.clone(),
        link: c.link.clone(),
        sampler: api.sampler,
        requests: api.requests,
        token: api.token.map(Arc::from),
        read_token: api.read_token.map(Arc::from),
        tls_fingerprint: api.tls.as_ref().map(|t| t.fingerprint.to_string()),
        calibration_path: crate::calib::applied::path_for(&cfg.store.dir),
        started: Instant::now(),
        guard: Arc::new(api_guard::RequestPolicy { bind, hosts: cfg.api.hosts.clone() }),
        limits: api_server::Limits {
            max_connections: cfg.api.max_connections,
            headers: Duration::from_secs_f64(cfg.api.request_timeout_s),
            body: Duration::from_secs_f64(cfg.api.request_timeout_s),
            ..api_server::Limits::default()
        },
    };
    if let Some(t) = &api.tls {
        tracing::info!(bind = %cfg.api.bind, fingerprint = %t.fingerprint, "control API over TLS");
    }
    let acceptor = api.tls.map(|t| t.acceptor);
    tasks.spawn("control API task", api::serve(api.listener, state, acceptor, c.shutdown.clone()));
    Ok(())
}

/// Spawns the systemd watchdog, fed by the ingest, energy and link pulses.
pub fn spawn_watchdog(c: &Common, w: &Wires, tasks: &mut Tasks) {
    tasks.spawn(
        "watchdog task",
        watchdog::run(
            watchdog::Pulses {
                energy: w.energy_pulse.clone(),
                energy_active: w.energy_active.clone(),
                ingest: w.ingest_pulse.clone(),
                link: c.link.clone(),
            },
            c.shutdown.clone(),
        ),
    );
}
