//! The MAVLink link: one supervisor task keeps a connection open (reopening
//! it with backoff when the transport fails or the autopilot falls silent),
//! a reader task folds every message into the typed [`Telemetry`] (a `watch`
//! channel) and re-broadcasts it to protocol state machines, and a heartbeat
//! task announces us once a second as an onboard controller (component 191)
//! with the autopilot's system id. Corrupt bytes and unknown messages are
//! counted and skipped; they never stop the reader.

use super::address::{Address, parse_address};
use super::telemetry::{LinkState, Target, Telemetry};
use crate::clock::AutopilotClock;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::error::MessageReadError;
use mavlink::{AsyncMavConnection, MavHeader};
use serde::Serialize;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::{Notify, RwLock, broadcast, watch};
use tokio::time::Instant;

mod streams;

pub use streams::default_streams;
use streams::{StreamSeen, request_streams, silent_streams};

type Conn = mavlink::AsyncConnection<MavMessage>;

/// Settings of the link.
#[derive(Clone, Debug)]
pub struct LinkConfig {
    /// Connection string (see `mav::parse_address`).
    pub address: String,
    /// Silence after which the autopilot counts as lost (3–5 s is usual).
    pub heartbeat_timeout: Duration,
    /// Our component id (MAV_COMP_ID_ONBOARD_COMPUTER = 191).
    pub component_id: u8,
    /// Our system id until the autopilot's is known.
    pub system_id: u8,
    /// Telemetry to ask for once the autopilot is seen: (message id, Hz).
    pub streams: Vec<(u32, f32)>,
    /// Longest wait between reconnection attempts.
    pub reconnect_max: Duration,
    /// The BATTERY_STATUS id we publish our own energy under (ignored when reading).
    pub our_battery_id: u8,
    /// Fed with every `time_boot_ms` the autopilot sends, when the daemon
    /// keeps the autopilot's time (see [`AutopilotClock`]).
    pub autopilot_clock: Option<Arc<AutopilotClock>>,
}

impl LinkConfig {
    pub fn new(address: impl Into<String>) -> Self {
        LinkConfig {
            address: address.into(),
            heartbeat_timeout: Duration::from_secs(4),
            component_id: 191,
            system_id: 1,
            streams: default_streams(),
            reconnect_max: Duration::from_secs(2),
            our_battery_id: 7,
            autopilot_clock: None,
        }
    }
}

/// Why a message could not be sent.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("the link to the autopilot is down")]
    Down,
    #[error("sending failed: {0}")]
    Send(String),
}

/// A received message with its header.
#[derive(Clone, Debug)]
pub struct Incoming {
    pub header: MavHeader,
    pub msg: MavMessage,
}

impl Incoming {
    /// Whether it comes from system `id`.
    pub fn from_system(&self, id: u8) -> bool {
        self.header.system_id == u32::from(id)
    }
}

/// Link counters.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct LinkStats {
    pub received: u64,
    pub sent: u64,
    pub parse_errors: u64,
    pub connections: u64,
}

struct Inner {
    cfg: LinkConfig,
    address: Address,
    conn: RwLock<Option<Arc<Conn>>>,
    events: broadcast::Sender<Incoming>,
    telemetry: watch::Sender<Telemetry>,
    seq: AtomicU8,
    system_id: AtomicU8,
    stop: AtomicBool,
    stopped: Notify,
    received: AtomicU64,
    sent: AtomicU64,
    parse_errors: AtomicU64,
    connections: AtomicU64,
    /// Turns of the supervisor and heartbeat loops (proof of life for a watchdog).
    pulse: AtomicU64,
    /// When each requested stream was last heard, and when it was last asked for.
    streams: std::sync::Mutex<HashMap<u32, StreamSeen>>,
    /// When the autopilot was last declared lost (for the log line when it is back).
    lost_at: std::sync::Mutex<Option<Instant>>,
}

/// A handle on the link; cheap to clone.
#[derive(Clone)]
pub struct Link {
    inner: Arc<Inner>,
}

impl Link {
    /// Checks the address and starts the link's tasks on the current tokio runtime.
    pub fn start(cfg: LinkConfig) -> Result<Link, String> {
        let address = parse_address(&cfg.address)?;
        let (events, _) = broadcast::channel(4096);
        let (telemetry, _) = watch::channel(Telemetry::default());
        let inner = Arc::new(Inner {
            system_id: AtomicU8::new(cfg.system_id),
            cfg,
            address,
            conn: RwLock::new(None),
            events,
            telemetry,
            seq: AtomicU8::new(0),
            stop: AtomicBool::new(false),
            stopped: Notify::new(),
            received: AtomicU64::new(0),
            sent: AtomicU64::new(0),
            parse_errors: AtomicU64::new(0),
            connections: AtomicU64::new(0),
            pulse: AtomicU64::new(0),
            streams: std::sync::Mutex::new(HashMap::new()),
            lost_at: std::sync::Mutex::new(None),
        });
        tokio::spawn(supervise(inner.clone()));
        tokio::spawn(heartbeat(inner.clone()));
        Ok(Link { inner })
    }

    /// The autopilot's state, updated as messages arrive.
    pub fn telemetry(&self) -> watch::Receiver<Telemetry> {
        self.inner.telemetry.subscribe()
    }

    /// Every message received from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Incoming> {
        self.inner.events.subscribe()
    }

    /// The autopilot, once its heartbeat has been seen.
    pub fn target(&self) -> Option<Target> {
        self.inner.telemetry.borrow().target
    }

    pub fn state(&self) -> LinkState {
        self.inner.telemetry.borrow().link
    }

    pub fn stats(&self) -> LinkStats {
        LinkStats {
            received: self.inner.received.load(Ordering::Relaxed),
            sent: self.inner.sent.load(Ordering::Relaxed),
            parse_errors: self.inner.parse_errors.load(Ordering::Relaxed),
            connections: self.inner.connections.load(Ordering::Relaxed),
        }
    }

    /// Grows while the link's tasks run, connected or not; stalls if they are wedged.
    pub fn pulse(&self) -> u64 {
        self.inner.pulse.load(Ordering::Relaxed)
    }

    /// Sends one message with our header.
    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        send_on(&self.inner, msg).await
    }

    /// Stops the link's tasks and closes the connection.
    pub fn shutdown(&self) {
        self.inner.stop.store(true, Ordering::SeqCst);
        self.inner.stopped.notify_waiters();
    }

    /// Waits until the autopilot's heartbeat is seen, up to `limit`.
    pub async fn wait_up(&self, limit: Duration) -> Option<Target> {
        let mut rx = self.telemetry();
        let t = tokio::time::timeout(
            limit,
            rx.wait_for(|t| t.link == LinkState::Up && t.target.is_some()),
        )
        .await;
        t.ok().and_then(|r| r.ok()).and_then(|t| t.target)
    }
}

async fn send_on(inner: &Inner, msg: &MavMessage) -> Result<(), LinkError> {
    let conn = inner.conn.read().await.clone().ok_or(LinkError::Down)?;
    let header = MavHeader {
        system_id: u32::from(inner.system_id.load(Ordering::Relaxed)),
        component_id: inner.cfg.component_id,
        sequence: inner.seq.fetch_add(1, Ordering::Relaxed),
    };
    conn.send(&header, msg).await.map_err(|e| LinkError::Send(e.to_string()))?;
    inner.sent.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

fn set_state(inner: &Inner, s: LinkState) {
    inner.telemetry.send_if_modified(|t| {
        let changed = t.link != s;
        t.link = s;
        changed
    });
}

/// Keeps the link connected until stopped: connect (backing off after
/// failures), serve the connection until it dies or falls silent, again.
async fn supervise(inner: Arc<Inner>) {
    let mut backoff = BACKOFF_FIRST;
    while !inner.stop.load(Ordering::SeqCst) {
        inner.pulse.fetch_add(1, Ordering::Relaxed);
        set_state(&inner, LinkState::Connecting);
        let Some(conn) = connect(&inner, backoff).await else {
            sleep_or_stop(&inner, backoff).await;
            backoff = (backoff * 2).min(inner.cfg.reconnect_max);
            continue;
        };
        backoff = BACKOFF_FIRST;
        inner.connections.fetch_add(1, Ordering::Relaxed);
        inner.telemetry.send_modify(|t| t.connections += 1);
        *inner.conn.write().await = Some(conn.clone());
        serve(&inner, conn).await;
        *inner.conn.write().await = None;
        if inner.telemetry.borrow().link == LinkState::Up {
            note_lost(&inner);
            set_state(&inner, LinkState::Lost);
        }
        if !inner.stop.load(Ordering::SeqCst) {
            sleep_or_stop(&inner, backoff).await;
        }
    }
    set_state(&inner, LinkState::Down);
}

/// The first wait after a failed connection.
const BACKOFF_FIRST: Duration = Duration::from_millis(100);

/// One connection attempt (5 s at most); a failure marks the link down
/// (and is logged once per run of failures).
async fn connect(inner: &Inner, backoff: Duration) -> Option<Arc<Conn>> {
    let attempt = tokio::time::timeout(
        Duration::from_secs(5),
        mavlink::connect_async::<MavMessage>(&inner.address.mavlink),
    )
    .await;
    match attempt {
        Ok(Ok(c)) => Some(Arc::new(c)),
        Ok(Err(e)) => {
            if backoff == BACKOFF_FIRST {
                tracing::warn!(address = %inner.cfg.address, error = %e, "link down: cannot connect; retrying");
            }
            set_state(inner, LinkState::Down);
            inner.telemetry.send_modify(|t| {
                t.status_text = Some(format!("cannot connect to {}: {e}", inner.cfg.address))
            });
            None
        }
        Err(_) => {
            set_state(inner, LinkState::Down);
            None
        }
    }
}

/// Reads a connection until it dies, the link is stopped, or (on a
/// transport that can reconnect) the autopilot falls silent; meanwhile asks
/// again, once a second, for telemetry streams that went silent.
async fn serve(inner: &Arc<Inner>, conn: Arc<Conn>) {
    let last_heard = Arc::new(std::sync::Mutex::new(Instant::now()));
    let reader = tokio::spawn(read_loop(inner.clone(), conn, last_heard.clone()));
    let mut last_restream = Instant::now();
    loop {
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = inner.stopped.notified() => {}
        }
        inner.pulse.fetch_add(1, Ordering::Relaxed);
        if inner.stop.load(Ordering::SeqCst) || reader.is_finished() {
            break;
        }
        let silent = last_heard.lock().map_or(Duration::ZERO, |t| t.elapsed());
        if silent > inner.cfg.heartbeat_timeout {
            if inner.telemetry.borrow().link != LinkState::Lost {
                tracing::warn!(
                    address = %inner.cfg.address,
                    silent_s = format_args!("{:.1}", silent.as_secs_f64()),
                    "link lost: the autopilot fell silent"
                );
                note_lost(inner);
                set_state(inner, LinkState::Lost);
            }
            if inner.address.reconnects() {
                break;
            }
        } else if let Some(t) = inner.telemetry.borrow().target
            && last_restream.elapsed() > Duration::from_secs(1)
        {
            last_restream = Instant::now();
            let silent = silent_streams(inner);
            if !silent.is_empty() {
                tracing::info!("asking again for silent telemetry streams {silent:?}");
                tokio::spawn(request_streams(inner.clone(), t.system, t.component, Some(silent)));
            }
        }
    }
    reader.abort();
}

fn note_lost(inner: &Inner) {
    if let Ok(mut at) = inner.lost_at.lock() {
        at.get_or_insert_with(Instant::now);
    }
}

/// The journal's line for an autopilot heartbeat after silence: up the first
/// time, back (with the outage's length) after a loss.
fn log_up(inner: &Inner, system: u8, component: u8, msg: &MavMessage) {
    let connection = inner.connections.load(Ordering::Relaxed);
    let autopilot = match msg {
        MavMessage::HEARTBEAT(hb) => format!("{:?}", hb.autopilot),
        _ => String::new(),
    };
    let autopilot = autopilot.strip_prefix("MAV_AUTOPILOT_").unwrap_or(&autopilot);
    match inner.lost_at.lock().ok().and_then(|mut at| at.take()) {
        Some(since) => tracing::info!(
            system,
            component,
            connection,
            lost_s = format_args!("{:.1}", since.elapsed().as_secs_f64()),
            "link back: the autopilot answers again"
        ),
        None => tracing::info!(
            address = %inner.cfg.address,
            system,
            component,
            autopilot,
            "link up: autopilot on the link"
        ),
    }
}

async fn sleep_or_stop(inner: &Inner, d: Duration) {
    tokio::select! {
        _ = tokio::time::sleep(d) => {}
        _ = inner.stopped.notified() => {}
    }
}

/// The `time_boot_ms` a message carries, if any.
fn boot_ms(msg: &MavMessage) -> Option<u32> {
    match msg {
        MavMessage::GLOBAL_POSITION_INT(p) => Some(p.time_boot_ms),
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        MavMessage::SYSTEM_TIME(t) => Some(t.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(l) => Some(l.time_boot_ms),
        _ => None,
    }
}

async fn read_loop(inner: Arc<Inner>, conn: Arc<Conn>, last_heard: Arc<std::sync::Mutex<Instant>>) {
    let mut requested_for: Option<u8> = None;
    loop {
        match conn.recv().await {
            Ok((header, msg)) => {
                inner.received.fetch_add(1, Ordering::Relaxed);
                // MAVLink 2 allows ids beyond 255; no autopilot uses them.
                let system = u8::try_from(header.system_id).unwrap_or(0);
                let component = header.component_id;
                let mut is_hb = false;
                let mut was = LinkState::Up;
                inner.telemetry.send_modify(|t| {
                    was = t.link;
                    is_hb = t.apply(system, component, &msg, inner.cfg.our_battery_id)
                });
                if is_hb && was != LinkState::Up {
                    log_up(&inner, system, component, &msg);
                }
                let from_target = requested_for == Some(system);
                // Anything from the autopilot proves the link alive, not only
                // its 1 Hz heartbeat: at 20 % loss four heartbeats in a row
                // go missing about once in ten minutes while telemetry flows.
                if (is_hb || from_target)
                    && let Ok(mut t) = last_heard.lock()
                {
                    *t = Instant::now();
                }
                if from_target {
                    if let (Some(clock), Some(ms)) = (&inner.cfg.autopilot_clock, boot_ms(&msg)) {
                        clock.observe(ms);
                    }
                    if let Ok(mut seen) = inner.streams.lock()
                        && let Some(s) = seen.get_mut(&mavlink::Message::message_id(&msg))
                    {
                        s.heard = Some(Instant::now());
                    }
                }
                if is_hb {
                    inner.system_id.store(system, Ordering::Relaxed);
                    if requested_for != Some(system) {
                        requested_for = Some(system);
                        tokio::spawn(request_streams(inner.clone(), system, component, None));
                    }
                }
                let _ = inner.events.send(Incoming { header, msg });
            }
            Err(MessageReadError::Parse(_)) => {
                inner.parse_errors.fetch_add(1, Ordering::Relaxed);
            }
            Err(MessageReadError::Io(e)) => match e.kind() {
                std::io::ErrorKind::WouldBlock
                | std::io::ErrorKind::TimedOut
                | std::io::ErrorKind::Interrupted => {}
                _ => {
                    tracing::warn!(address = %inner.cfg.address, error = %e, "link failed: the transport closed");
                    return;
                }
            },
        }
    }
}

async fn heartbeat(inner: Arc<Inner>) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    while !inner.stop.load(Ordering::SeqCst) {
        tokio::select! {
            _ = tick.tick() => {}
            _ = inner.stopped.notified() => break,
        }
        inner.pulse.fetch_add(1, Ordering::Relaxed);
        let msg = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: apm::MavModeFlag::empty(),
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        let _ = send_on(&inner, &msg).await;
    }
}
