//! The onboard daemon: the sampler thread (I²C) → the ingest thread (the
//! energy log's only writer, the segmenter) → the policy task (refit,
//! replan, energy reserve, every mission transfer), beside the flight
//! monitor (the autopilot's messages in order), the GCS publisher, the
//! control API and the systemd watchdog. Tasks talk through channels;
//! one [`Shutdown`] signal stops them all, and stopping closes the open
//! flight cleanly.
//!
//! ```text
//! ADS1115 ─I²C─▶ sampler ─scans─▶ ingest ──samples, legs──▶ store
//!                                   ▲  │ legs
//! Pixhawk ─MAVLink─▶ link ─▶ monitor ┘  ▼
//!                      ▲            policy ── refit λ,γ → replan (LKH-D) → reserve
//!                      └──── mission upload, RTL ◀┘
//! ```

pub mod api;
pub mod api_files;
pub mod api_guard;
pub mod api_reply;
pub mod api_server;
pub mod api_tls;
pub mod assignment_file;
pub mod boot_clock;
pub mod config;
pub mod continuation;
pub mod coverage;
pub mod energy_source;
mod gcs;
pub mod ingest;
pub mod monitor;
pub mod policy;
pub mod reports;
pub mod reserve;
pub mod resume;
pub mod segmenter;
pub mod shared;
mod startup;
mod tasks;
pub mod vertical;
pub mod voltage;
pub mod watchdog;

pub use config::{ClockSource, DaemonConfig, ReserveAction};

pub use ingest::EnergyStatus;
pub use reports::PolicyStatus;

use crate::clock::Clock;
use crate::mav::Link;
use crate::sense::{Sampler, SamplerStats};
use crate::store::{FlightMeta, Store};
use embedded_hal::i2c::I2c;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// The one stop signal every task watches (after mini-redis's `Shutdown`).
#[derive(Clone)]
pub struct Shutdown(watch::Receiver<bool>);

impl Shutdown {
    /// Resolves once shutdown has been asked for.
    pub async fn wait(&mut self) {
        let _ = self.0.wait_for(|s| *s).await;
    }

    pub fn is_set(&self) -> bool {
        *self.0.borrow()
    }
}

const INGEST_THREAD: &str = "ingest thread";

/// A running daemon.
pub struct Daemon {
    stop: watch::Sender<bool>,
    /// Where the control API listens (when enabled).
    pub api_addr: Option<SocketAddr>,
    pub energy: watch::Receiver<EnergyStatus>,
    pub policy: watch::Receiver<PolicyStatus>,
    pub link: Link,
    pub sampler_stats: Arc<SamplerStats>,
    pub store: Arc<Store>,
    tasks: tasks::Tasks,
    ingest: Option<std::thread::JoinHandle<()>>,
    to_ingest: std::sync::mpsc::Sender<ingest::ToIngest>,
    sampler: Option<Sampler>,
}

impl Daemon {
    /// Opens the store, starts the link, the sampler (with `open_bus`, polled
    /// every `poll`), the ingest thread and every task, and binds the API.
    /// `clock` stamps samples and events (the simulator's clock in tests).
    pub async fn start<I2C, F>(
        cfg: DaemonConfig,
        open_bus: F,
        clock: Arc<dyn Clock>,
        poll: Duration,
    ) -> Result<Daemon, String>
    where
        I2C: I2c + Send + 'static,
        F: FnMut() -> Result<I2C, String> + Send + 'static,
    {
        cfg.validate().map_err(|e| e.to_string())?;
        let token = cfg.api_token()?;
        let read_token = cfg.api_read_token()?;
        let api_tls = startup::api_tls(&cfg)?;
        let (store, resume) = startup::open_store(&cfg)?;
        let (model, model_source) = startup::starting_model(&cfg, &store);
        let history = startup::recent_segments(&store, cfg.fit.window_flights);
        tracing::info!(
            "model λ = {} kJ/m, γ = {} kJ/deg ({model_source}); {} legs of earlier flights in the fit window",
            model.lambda_kj_per_m,
            model.gamma_kj_per_deg,
            history.len()
        );
        // With `link.clock = "autopilot"` everything is timed by the autopilot's clock.
        let (clock, autopilot_clock): (Arc<dyn Clock>, _) = match cfg.link.clock {
            ClockSource::System => (clock, None),
            ClockSource::Autopilot => {
                let c = crate::clock::AutopilotClock::new();
                (c.clone(), Some(c))
            }
        };
        let (mut sampler, mode) =
            startup::start_sampler(&cfg, open_bus, clock.clone(), poll).await?;
        let scans = sampler.as_mut().map(|s| s.take_receiver());
        let sampler_stats = sampler.as_ref().map_or_else(Default::default, |s| s.stats.clone());
        let link = startup::start_link(&cfg, autopilot_clock)?;
        let (api_listener, api_addr) =
            startup::bind_api(&cfg, &store, api_tls.as_ref().map(|t| &t.fingerprint)).await?;

        let (stop, stop_rx) = watch::channel(false);
        let shutdown = Shutdown(stop_rx);
        let (to_ingest, control) = std::sync::mpsc::channel();
        let (from_tx, from_rx) = mpsc::unbounded_channel();
        let (energy_tx, energy) = watch::channel(EnergyStatus::default());
        let (policy_tx, policy) = watch::channel(PolicyStatus::default());
        let (mission_tx, mission_rx) = watch::channel(Arc::new(shared::KnownMission::default()));
        let (assign_tx, assign_rx) = watch::channel(None);
        let (coverage_tx, coverage_rx) = watch::channel(shared::CoverageView::default());
        let (req_tx, req_rx) = mpsc::channel(8);
        let upload_hold: shared::UploadHold = Default::default();
        let ingest_pulse = Arc::new(AtomicU64::new(0));
        let energy_pulse = Arc::new(AtomicU64::new(0));
        let energy_active = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let volts = Arc::new(voltage::VoltageTrack::new());

        let parts = ingest::IngestParts {
            store: store.clone(),
            sense: cfg.sense.clone(),
            zero_path: cfg.store.dir.join("zero.json"),
            scans,
            sampler: sampler.as_ref().map(|s| s.stats.clone()),
            clock: clock.clone(),
            mode,
            control,
            out: from_tx,
            status: energy_tx,
            telemetry: link.telemetry(),
            volts: volts.clone(),
            pulse: ingest_pulse.clone(),
            energy_pulse: energy_pulse.clone(),
            energy_active: energy_active.clone(),
        };
        let mut tasks = tasks::Tasks::default();
        let ingest_end = tasks.thread(INGEST_THREAD);
        let ingest = std::thread::Builder::new()
            .name("eecpp-ingest".into())
            .spawn(move || {
                let _end = ingest_end;
                ingest::run(parts)
            })
            .map_err(|e| format!("cannot start the ingest thread: {e}"))?;

        tasks.spawn(
            "policy task",
            policy::run(policy::PolicyParts {
                link: link.clone(),
                store: store.clone(),
                cfg: cfg.clone(),
                clock: clock.clone(),
                to_ingest: to_ingest.clone(),
                from_ingest: from_rx,
                requests: req_rx,
                energy: energy.clone(),
                coverage: coverage_rx,
                mission: mission_tx,
                assignment: assign_tx,
                status: policy_tx,
                shutdown: shutdown.clone(),
                history,
                model,
                model_source,
                resume: resume.clone(),
                upload_hold: upload_hold.clone(),
            }),
        );
        // The policy's first status (the model, the assignment in use) is
        // there before anyone can ask the API.
        let mut first = policy.clone();
        let _ = tokio::time::timeout(Duration::from_secs(5), first.changed()).await;
        tasks.spawn(
            "flight monitor task",
            monitor::run(monitor::MonitorParts {
                volts,
                link: link.clone(),
                clock: clock.clone(),
                to_ingest: to_ingest.clone(),
                mission: mission_rx,
                assignment: assign_rx,
                policy: policy.clone(),
                coverage: coverage_tx,
                min_alt_m: cfg.replan.coverage_min_alt_m,
                shutdown: shutdown.clone(),
                resume,
                upload_hold,
            }),
        );
        if cfg.gcs.enabled {
            tasks.spawn(
                "ground-station display task",
                gcs::run(
                    link.clone(),
                    cfg.gcs.clone(),
                    cfg.reserve.clone(),
                    energy.clone(),
                    policy.clone(),
                    shutdown.clone(),
                ),
            );
        }
        if let Some(l) = api_listener {
            let state = api::ApiState {
                store: store.clone(),
                energy: energy.clone(),
                policy: policy.clone(),
                link: link.clone(),
                sampler: sampler_stats.clone(),
                requests: req_tx,
                token: token.map(Arc::from),
                read_token: read_token.map(Arc::from),
                tls_fingerprint: api_tls.as_ref().map(|t| t.fingerprint.to_string()),
                calibration_path: crate::calib::applied::path_for(&cfg.store.dir),
                started: Instant::now(),
                guard: Arc::new(api_guard::RequestPolicy {
                    bind: l.local_addr().map_err(|e| format!("api.bind {}: {e}", cfg.api.bind))?,
                    hosts: cfg.api.hosts.clone(),
                }),
                limits: api_server::Limits {
                    max_connections: cfg.api.max_connections,
                    headers: Duration::from_secs_f64(cfg.api.request_timeout_s),
                    body: Duration::from_secs_f64(cfg.api.request_timeout_s),
                    ..api_server::Limits::default()
                },
            };
            if let Some(t) = &api_tls {
                tracing::info!(bind = %cfg.api.bind, fingerprint = %t.fingerprint, "control API over TLS");
            }
            let acceptor = api_tls.map(|t| t.acceptor);
            tasks.spawn("control API task", api::serve(l, state, acceptor, shutdown.clone()));
        }
        tasks.spawn(
            "watchdog task",
            watchdog::run(
                watchdog::Pulses {
                    energy: energy_pulse,
                    energy_active,
                    ingest: ingest_pulse,
                    link: link.clone(),
                },
                shutdown.clone(),
            ),
        );
        Ok(Daemon {
            stop,
            api_addr,
            energy,
            policy,
            link,
            sampler_stats,
            store,
            tasks,
            ingest: Some(ingest),
            to_ingest,
            sampler,
        })
    }

    /// Resolves when a task or the ingest thread has ended although no stop
    /// was asked for (a panic or a bug), naming it — the caller then shuts
    /// down and exits non-zero so that systemd restarts the service. (A task
    /// that hangs instead stops the watchdog pings.)
    pub async fn failure(&mut self) -> String {
        loop {
            match self.tasks.next_end().await {
                Some(_) if *self.stop.borrow() => {}
                Some((name, Ok(()))) => return format!("the {name} ended unexpectedly"),
                Some((name, Err(how))) => return format!("the {name} {how}"),
                None => std::future::pending::<()>().await,
            }
        }
    }

    /// Asks every task to stop.
    pub fn stop(&self) {
        self.stop.send_replace(true);
    }

    /// Stops (if not yet asked), closes the open flight — unless the vehicle
    /// is still armed: then the flight stays open for the next daemon to
    /// carry on with (see [`resume`]) — flushes the store and waits for
    /// every task; returns the flight it closed, if one was.
    pub async fn shutdown(self) -> Option<FlightMeta> {
        self.stop_all(true).await
    }

    /// [`Daemon::shutdown`] that closes the open flight whatever the vehicle
    /// does (the whole simulated system stops with it).
    pub async fn shutdown_closing_flight(self) -> Option<FlightMeta> {
        self.stop_all(false).await
    }

    async fn stop_all(mut self, may_keep_open: bool) -> Option<FlightMeta> {
        self.stop();
        // Every task ends on the signal; the ingest thread ends below, once
        // it is told whether to keep the flight open.
        for name in self.tasks.stop_within(Duration::from_secs(5), &[INGEST_THREAD]).await {
            tracing::warn!(task = name, "did not stop within 5 s");
        }
        let (tx, rx) = std::sync::mpsc::channel();
        // A flight the vehicle is still flying stays open for the next daemon.
        let keep_open = may_keep_open
            && self.link.telemetry().borrow().armed
            && self.energy.borrow().flight.is_some();
        let closed =
            if self.to_ingest.send(ingest::ToIngest::Shutdown { reply: tx, keep_open }).is_ok() {
                tokio::task::spawn_blocking(move || {
                    rx.recv_timeout(Duration::from_secs(10)).ok().flatten()
                })
                .await
                .ok()
                .flatten()
            } else {
                None
            };
        if let Some(h) = self.ingest.take() {
            let _ = tokio::task::spawn_blocking(move || h.join()).await;
        }
        if let Some(s) = self.sampler.take() {
            let _ = tokio::task::spawn_blocking(move || s.stop()).await;
        }
        self.link.shutdown();
        closed
    }

    /// The daemon's own link (tests and the demo read telemetry through it).
    pub fn link(&self) -> &Link {
        &self.link
    }
}
