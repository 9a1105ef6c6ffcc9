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
mod wiring;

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
use std::time::Duration;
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

use wiring::INGEST_THREAD;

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
        let token = cfg.api_token().map_err(|e| e.to_string())?;
        let read_token = cfg.api_read_token().map_err(|e| e.to_string())?;
        let api_tls = startup::api_tls(&cfg)?;
        let (store, resume) = startup::open_store(&cfg)?;
        let start = startup::policy_start(&cfg, &store, resume.clone());
        let (clock, autopilot_clock) = startup::daemon_clock(cfg.link.clock, clock);
        let (mut sampler, mode) =
            startup::start_sampler(&cfg, open_bus, clock.clone(), poll).await?;
        let scans = sampler.as_mut().map(|s| s.take_receiver());
        let sampler_stats = sampler.as_ref().map_or_else(Default::default, |s| s.stats.clone());
        let link = startup::start_link(&cfg, autopilot_clock)?;
        let (api_listener, api_addr) =
            startup::bind_api(&cfg, &store, api_tls.as_ref().map(|t| &t.fingerprint)).await?;

        let (stop, stop_rx) = watch::channel(false);
        let (to_ingest, control) = std::sync::mpsc::channel();
        let (from_tx, from_rx) = mpsc::unbounded_channel();
        let (energy_tx, energy) = watch::channel(EnergyStatus::default());
        let (policy_tx, policy) = watch::channel(PolicyStatus::default());
        let (req_tx, req_rx) = mpsc::channel(8);
        let c = wiring::Common {
            cfg,
            store,
            link,
            clock,
            shutdown: Shutdown(stop_rx),
            to_ingest,
            energy,
            policy,
        };
        let w = wiring::Wires::new();
        let mut tasks = tasks::Tasks::default();
        let sampler_for_ingest = sampler.as_ref().map(|s| s.stats.clone());
        let (out, status) = (from_tx, energy_tx);
        let inputs =
            wiring::IngestInputs { scans, sampler: sampler_for_ingest, mode, control, out, status };
        let ingest = wiring::spawn_ingest(&c, &w, inputs, &mut tasks)?;
        wiring::spawn_policy(&c, &w, start, from_rx, req_rx, policy_tx, &mut tasks).await;
        wiring::spawn_monitor(&c, &w, resume, &mut tasks);
        wiring::spawn_gcs(&c, &mut tasks);
        if let Some(listener) = api_listener {
            let sampler = sampler_stats.clone();
            let api = wiring::ApiInputs {
                listener,
                tls: api_tls,
                token,
                read_token,
                sampler,
                requests: req_tx,
            };
            wiring::spawn_api(&c, api, &mut tasks)?;
        }
        wiring::spawn_watchdog(&c, &w, &mut tasks);
        Ok(Daemon {
            stop,
            api_addr,
            energy: c.energy,
            policy: c.policy,
            link: c.link,
            sampler_stats,
            store: c.store,
            tasks,
            ingest: Some(ingest),
            to_ingest: c.to_ingest,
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
