//! The simulated autopilot's side of the link: accepts one TCP client at a
//! time (later ones wait, as on a real autopilot's port), parses its
//! messages with the `mavlink` crate, answers commands and the mission
//! protocol (re-acknowledging a late retry of an upload's last item, as
//! PX4 does, when its acceptance was lost), streams what was asked for at
//! the requested rates, and forwards a client's telemetry to the other ports.

mod commands;
mod messages;
mod mission_service;
mod param_service;
mod streams;

use super::Shared;
use crate::clock::Clock;
use crate::mav::Autopilot;
use crate::mission::MissionItem;
use crate::sim::physics::{Event, Severity, copter_mode};
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkVersion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use streams::*;
use tokio::net::TcpStream;
use tokio::sync::mpsc;
use tokio::time::Instant;

pub(crate) async fn serve(shared: Arc<Shared>, listener: tokio::net::TcpListener) {
    while !shared.stop.load(Ordering::SeqCst) {
        let Ok(Ok((stream, _))) =
            tokio::time::timeout(Duration::from_millis(200), listener.accept()).await
        else {
            continue;
        };
        shared.stats.clients.fetch_add(1, Ordering::Relaxed);
        let _ = stream.set_nodelay(true);
        client(shared.clone(), stream).await;
    }
}

/// Where an upload from the client stands.
struct Receiving {
    count: u16,
    next: u16,
    items: Vec<MissionItem>,
    asked_at: Instant,
    asks: u32,
}

/// A message to write: from the vehicle itself (`None`) or routed from
/// another port's client (its system and component ids).
type Outgoing = (Option<(u8, u8)>, MavMessage);

/// Messages from one port's client that the vehicle forwards to its other
/// ports, as ArduPilot routes a companion computer's telemetry to the GCS.
fn routed(msg: &MavMessage) -> bool {
    matches!(
        msg,
        MavMessage::HEARTBEAT(_)
            | MavMessage::NAMED_VALUE_FLOAT(_)
            | MavMessage::BATTERY_STATUS(_)
            | MavMessage::STATUSTEXT(_)
    )
}

struct Session {
    id: u64,
    shared: Arc<Shared>,
    out: mpsc::UnboundedSender<Outgoing>,
    streams: HashMap<u32, (Duration, Duration)>,
    receiving: Option<Receiving>,
    /// Item count of the last upload accepted (to re-acknowledge a late retry).
    accepted_count: Option<u16>,
    rng: ChaCha8Rng,
    /// Noise of the battery monitor's reports.
    noise: std::sync::Mutex<ChaCha8Rng>,
    client: (u8, u8),
}

#[allow(deprecated)]
async fn client(shared: Arc<Shared>, stream: TcpStream) {
    let (read, write) = stream.into_split();
    let (tx, rx) = mpsc::unbounded_channel::<Outgoing>();
    let writer = tokio::spawn(write_loop(shared.clone(), write, rx));
    let mut s = Session::new(shared.clone(), tx);
    let mut events = shared.events.subscribe();
    let mut routes = shared.routes.subscribe();
    let mut reader = AsyncMavlinkReader::new(read);
    // Streams are served on a tick of 40 ms of simulated time (1..10 ms of
    // real time), so requested rates up to ~20 Hz hold in accelerated time too.
    let tick_s = (0.04 / shared.cfg.time_scale.max(1e-3)).clamp(0.001, 0.010);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(tick_s));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last_hb = Duration::ZERO;
    loop {
        tokio::select! {
            r = reader.read_any_message::<MavMessage>() => match r {
                Ok((h, msg)) => s.received(&h, &msg),
                Err(mavlink::error::MessageReadError::Parse(_)) => {}
                Err(_) => break,
            },
            r = routes.recv() => {
                if let Ok((from, ids, msg)) = r
                    && from != s.id
                {
                    let _ = s.out.send((Some(ids), msg));
                }
            }
            e = events.recv() => {
                if let Ok(e) = e {
                    s.event(e);
                }
            }
            _ = tick.tick() => {
                if shared.stop.load(Ordering::SeqCst) {
                    break;
                }
                s.tick(&mut last_hb);
            }
        }
    }
    drop(s);
    writer.abort();
}

/// Writes a client's outgoing messages, dropping (`loss`) and holding one
/// back behind the next (`reorder`) as configured; a held-back packet goes
/// out behind the next one, or after 20 ms.
async fn write_loop(
    shared: Arc<Shared>,
    mut write: tokio::net::tcp::OwnedWriteHalf,
    mut rx: mpsc::UnboundedReceiver<Outgoing>,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(shared.cfg.seed ^ 0x5eed);
    let mut seq: u8 = 0;
    let mut held: Option<Outgoing> = None;
    loop {
        let msg = if held.is_some() {
            match tokio::time::timeout(Duration::from_millis(20), rx.recv()).await {
                Ok(Some(m)) => Some(m),
                Ok(None) => return,
                Err(_) => None,
            }
        } else {
            match rx.recv().await {
                Some(m) => Some(m),
                None => return,
            }
        };
        let mut batch = Vec::with_capacity(2);
        if let Some(msg) = msg {
            if shared.paused.load(Ordering::SeqCst) {
                continue;
            }
            if rng.random_range(0.0..1.0) < shared.cfg.loss {
                shared.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            if held.is_none() && rng.random_range(0.0..1.0) < shared.cfg.reorder {
                held = Some(msg);
                shared.stats.reordered.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            batch.push(msg);
        }
        if let Some(h) = held.take() {
            batch.push(h);
        }
        for (from, m) in batch {
            let (system, component) = from.unwrap_or((shared.cfg.system_id, 1));
            let header =
                MavHeader { system_id: u32::from(system), component_id: component, sequence: seq };
            seq = seq.wrapping_add(1);
            if mavlink::write_versioned_msg_async(&mut write, MavlinkVersion::V2, header, &m)
                .await
                .is_err()
            {
                return;
            }
        }
    }
}

#[allow(deprecated)]
impl Session {
    fn new(shared: Arc<Shared>, out: mpsc::UnboundedSender<Outgoing>) -> Self {
        Session {
            id: shared.stats.clients.load(Ordering::Relaxed),
            streams: match shared.cfg.flavour {
                Autopilot::Px4 => PX4_DEFAULT_STREAMS
                    .iter()
                    .map(|&(id, hz)| (id, (Duration::from_secs_f64(1.0 / hz), Duration::ZERO)))
                    .collect(),
                _ => HashMap::new(),
            },
            receiving: None,
            accepted_count: None,
            rng: ChaCha8Rng::seed_from_u64(shared.cfg.seed ^ 0xc11e),
            noise: std::sync::Mutex::new(ChaCha8Rng::seed_from_u64(shared.cfg.seed ^ 0xba77)),
            client: (255, 190),
            out,
            shared,
        }
    }

    /// A message from the client: lost as configured, else routed to the
    /// other clients (the kinds a router forwards) and handled.
    fn received(&mut self, h: &MavHeader, msg: &MavMessage) {
        if self.shared.paused.load(Ordering::SeqCst) {
            return;
        }
        if self.rng.random_range(0.0..1.0) < self.shared.cfg.loss {
            self.shared.stats.dropped_in.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.client = (h.system_id as u8, h.component_id);
        if routed(msg) {
            let _ = self.shared.routes.send((self.id, self.client, msg.clone()));
        }
        self.handle(msg);
    }

    /// The session's clock tick: a heartbeat each second (unless muted), the
    /// streams due, the upload's timeouts.
    fn tick(&mut self, last_hb: &mut Duration) {
        let now = self.shared.clock.now();
        if now.saturating_sub(*last_hb) >= Duration::from_secs(1) {
            *last_hb = now;
            if !self.shared.heartbeats_muted.load(Ordering::SeqCst) {
                self.send(self.heartbeat());
            }
        }
        self.streams_due(now);
        self.upload_timeouts();
    }
}

#[allow(deprecated)]
impl Session {
    fn send(&self, m: MavMessage) {
        let _ = self.out.send((None, m));
    }

    fn heartbeat(&self) -> MavMessage {
        let (armed, custom) =
            self.shared.vehicle.lock().map(|v| (v.armed, v.custom_mode)).unwrap_or((false, 0));
        let mut base = apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: custom,
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot: match self.shared.cfg.flavour {
                Autopilot::Px4 => apm::MavAutopilot::MAV_AUTOPILOT_PX4,
                _ => apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            },
            base_mode: base,
            system_status: if armed {
                apm::MavState::MAV_STATE_ACTIVE
            } else {
                apm::MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn ack(&self, command: apm::MavCmd, result: apm::MavResult) {
        self.send(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: self.client.0,
            target_component: self.client.1,
        }));
    }

    fn text_at(&self, severity: apm::MavSeverity, t: &str) {
        self.send(MavMessage::STATUSTEXT(apm::STATUSTEXT_DATA {
            severity,
            text: t.into(),
            id: 0,
            chunk_seq: 0,
        }));
    }

    fn handle(&mut self, msg: &MavMessage) {
        if let Some(reply) = crate::sim::geofence_rally::answer(msg, self.client) {
            self.send(reply);
            return;
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => self.command(c),
            MavMessage::SET_MODE(m) => self.set_mode_message(m),
            MavMessage::REQUEST_DATA_STREAM(r) => self.request_data_stream(r),
            MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_) => self.handle_param(msg),
            // No MAVFTP here (AUTOPILOT_VERSION does not claim it): every
            // request is refused at once, so a client falls back to the
            // parameter protocol instead of waiting out its timeouts.
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => self.ftp_nak(f),
            _ => self.handle_mission(msg),
        }
    }

    /// A standard normal draw (Box–Muller) from the session's generator.
    fn normal(&self) -> f64 {
        let mut rng = self.noise.lock().unwrap_or_else(|e| e.into_inner());
        let u1: f64 = rng.random_range(f64::EPSILON..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    fn event(&self, e: Event) {
        match e {
            Event::ItemReached(seq) => {
                self.send(MavMessage::MISSION_ITEM_REACHED(apm::MISSION_ITEM_REACHED_DATA { seq }))
            }
            // The heartbeat says so within a second, as on ArduPilot.
            Event::Disarmed => {}
            Event::Text(severity, t) => self.text_at(
                match severity {
                    Severity::Critical => apm::MavSeverity::MAV_SEVERITY_CRITICAL,
                    Severity::Warning => apm::MavSeverity::MAV_SEVERITY_WARNING,
                    Severity::Info => apm::MavSeverity::MAV_SEVERITY_INFO,
                },
                t,
            ),
        }
    }
}
