//! The simulated autopilot's side of the link: accepts one TCP client at a
//! time (later ones wait, as on a real autopilot's port), parses its
//! messages with the `mavlink` crate, answers commands and the mission
//! protocol (re-acknowledging a late retry of an upload's last item, as
//! PX4 does, when its acceptance was lost), streams what was asked for at
//! the requested rates, and forwards a client's telemetry to the other ports.

use super::Shared;
use super::physics::{Event, Phase, Severity, copter_mode};
use crate::clock::Clock;
use crate::mav::Autopilot;
use crate::mission::MissionItem;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkVersion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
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
    let (read, mut write) = stream.into_split();
    let (tx, mut rx) = mpsc::unbounded_channel::<Outgoing>();
    let wshared = shared.clone();
    let writer = tokio::spawn(async move {
        let mut rng = ChaCha8Rng::seed_from_u64(wshared.cfg.seed ^ 0x5eed);
        let mut seq: u8 = 0;
        let mut held: Option<Outgoing> = None;
        loop {
            // A held-back packet goes out behind the next one, or after 20 ms.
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
                if wshared.paused.load(Ordering::SeqCst) {
                    continue;
                }
                if rng.random_range(0.0..1.0) < wshared.cfg.loss {
                    wshared.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                if held.is_none() && rng.random_range(0.0..1.0) < wshared.cfg.reorder {
                    held = Some(msg);
                    wshared.stats.reordered.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                batch.push(msg);
            }
            if let Some(h) = held.take() {
                batch.push(h);
            }
            for (from, m) in batch {
                let (system, component) = from.unwrap_or((wshared.cfg.system_id, 1));
                let header = MavHeader {
                    system_id: u32::from(system),
                    component_id: component,
                    sequence: seq,
                };
                seq = seq.wrapping_add(1);
                if mavlink::write_versioned_msg_async(&mut write, MavlinkVersion::V2, header, &m)
                    .await
                    .is_err()
                {
                    return;
                }
            }
        }
    });
    let mut s = Session {
        id: shared.stats.clients.load(Ordering::Relaxed),
        shared: shared.clone(),
        out: tx,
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
    };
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
                Ok((h, msg)) => {
                    if shared.paused.load(Ordering::SeqCst) {
                        continue;
                    }
                    if s.rng.random_range(0.0..1.0) < shared.cfg.loss {
                        shared.stats.dropped_in.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    s.client = (h.system_id as u8, h.component_id);
                    if routed(&msg) {
                        let _ = shared.routes.send((s.id, s.client, msg.clone()));
                    }
                    s.handle(&msg);
                }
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
                let now = shared.clock.now();
                if now.saturating_sub(last_hb) >= Duration::from_secs(1) {
                    last_hb = now;
                    if !shared.heartbeats_muted.load(Ordering::SeqCst) {
                        s.send(s.heartbeat());
                    }
                }
                s.streams_due(now);
                s.upload_timeouts();
            }
        }
    }
    drop(s);
    writer.abort();
}

#[allow(deprecated)]
impl Session {
    fn send(&self, m: MavMessage) {
        let _ = self.out.send((None, m));
    }

    fn mission_type() -> apm::MavMissionType {
        apm::MavMissionType::MAV_MISSION_TYPE_MISSION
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

    fn mission_ack(&self, r: apm::MavMissionResult) {
        self.send(MavMessage::MISSION_ACK(apm::MISSION_ACK_DATA {
            target_system: self.client.0,
            target_component: self.client.1,
            mavtype: r,
            mission_type: Self::mission_type(),
            opaque_id: 0,
        }));
    }

    fn request(&self, seq: u16) {
        // ArduCopter asks with the legacy MISSION_REQUEST; PX4 with MISSION_REQUEST_INT.
        let m = if self.shared.cfg.flavour == Autopilot::Px4 {
            MavMessage::MISSION_REQUEST_INT(apm::MISSION_REQUEST_INT_DATA {
                seq,
                target_system: self.client.0,
                target_component: self.client.1,
                mission_type: Self::mission_type(),
            })
        } else {
            MavMessage::MISSION_REQUEST(apm::MISSION_REQUEST_DATA {
                seq,
                target_system: self.client.0,
                target_component: self.client.1,
                mission_type: Self::mission_type(),
            })
        };
        self.send(m);
    }

    fn item(&self, seq: u16) -> Option<MavMessage> {
        let v = self.shared.vehicle.lock().ok()?;
        let it = *v.items.get(seq as usize)?;
        let target = crate::mav::Target {
            system: self.client.0,
            component: self.client.1,
            autopilot: self.shared.cfg.flavour,
        };
        let mut m = crate::mav::mission::to_item_int(&it, seq, &target);
        m.current = u8::from(seq == v.current);
        Some(MavMessage::MISSION_ITEM_INT(m))
    }

    fn handle(&mut self, msg: &MavMessage) {
        if let Some(reply) = super::geofence_rally::answer(msg, self.client) {
            self.send(reply);
            return;
        }
        match msg {
            MavMessage::COMMAND_LONG(c) => self.command(c),
            // The older SET_MODE message (Mission Planner, DroneKit): taken as
            // DO_SET_MODE, and answered with its COMMAND_ACK as ArduPilot does.
            MavMessage::SET_MODE(m) => {
                let (p2, p3) = match self.shared.cfg.flavour {
                    Autopilot::Px4 => ((m.custom_mode >> 16) & 0xff, (m.custom_mode >> 24) & 0xff),
                    _ => (m.custom_mode, 0),
                };
                self.command(&apm::COMMAND_LONG_DATA {
                    command: apm::MavCmd::MAV_CMD_DO_SET_MODE,
                    param1: m.base_mode.bits() as f32,
                    param2: p2 as f32,
                    param3: p3 as f32,
                    ..Default::default()
                });
            }
            MavMessage::REQUEST_DATA_STREAM(r) => self.request_data_stream(r),
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..super::params::count() {
                    let p =
                        self.shared.vehicle.lock().ok().and_then(|v| {
                            super::params::by_index(&v, self.shared.cfg.system_id, i)
                        });
                    if let Some((name, value)) = p {
                        self.param_value(name, value, i);
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                let sys = self.shared.cfg.system_id;
                let name = param_name(&r.param_id);
                let found = self.shared.vehicle.lock().ok().and_then(|v| {
                    if r.param_index >= 0 {
                        super::params::by_index(&v, sys, r.param_index as u16)
                            .map(|(n, x)| (n.to_string(), x, r.param_index as u16))
                    } else {
                        super::params::by_name(&v, sys, &name).map(|(i, x)| (name.clone(), x, i))
                    }
                });
                // An unknown name gets no answer, as on ArduPilot.
                if let Some((n, x, i)) = found {
                    self.param_value(&n, x, i);
                }
            }
            MavMessage::PARAM_SET(p) => {
                let sys = self.shared.cfg.system_id;
                let name = param_name(&p.param_id);
                let now = self
                    .shared
                    .vehicle
                    .lock()
                    .ok()
                    .and_then(|mut v| super::params::set(&mut v, sys, &name, p.param_value));
                if let Some((i, x)) = now {
                    self.param_value(&name, x, i);
                }
            }
            // No MAVFTP here (AUTOPILOT_VERSION does not claim it): every
            // request is refused at once, so a client falls back to the
            // parameter protocol instead of waiting out its timeouts.
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => self.ftp_nak(f),
            MavMessage::MISSION_COUNT(c) if c.mission_type == Self::mission_type() => {
                if c.count == 0 {
                    if let Ok(mut v) = self.shared.vehicle.lock() {
                        v.items.clear();
                    }
                    self.mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED);
                    return;
                }
                self.accepted_count = None;
                if self.shared.cfg.flavour == Autopilot::ArduPilot
                    && let Ok(mut v) = self.shared.vehicle.lock()
                {
                    // ArduPilot cuts its mission to the new length at once
                    // and then writes each item as it arrives.
                    let n = usize::from(c.count);
                    if v.items.len() > n {
                        v.items.truncate(n);
                    }
                }
                self.receiving = Some(Receiving {
                    count: c.count,
                    next: 0,
                    items: Vec::new(),
                    asked_at: Instant::now(),
                    asks: 1,
                });
                self.request(0);
            }
            MavMessage::MISSION_ITEM_INT(m) if m.mission_type == Self::mission_type() => {
                self.receive_item(m);
            }
            // The legacy float item (MAVProxy, older Mission Planner):
            // ArduPilot takes it as it takes MISSION_ITEM_INT.
            MavMessage::MISSION_ITEM(m) if m.mission_type == Self::mission_type() => {
                self.receive_item(&legacy_item(m));
            }
            MavMessage::MISSION_REQUEST_LIST(r) if r.mission_type == Self::mission_type() => {
                let n = self.shared.vehicle.lock().map(|v| v.items.len()).unwrap_or(0) as u16;
                self.send(MavMessage::MISSION_COUNT(apm::MISSION_COUNT_DATA {
                    count: n,
                    target_system: self.client.0,
                    target_component: self.client.1,
                    mission_type: Self::mission_type(),
                    opaque_id: 0,
                }));
            }
            MavMessage::MISSION_REQUEST_INT(r) if r.mission_type == Self::mission_type() => {
                if let Some(m) = self.item(r.seq) {
                    self.send(m);
                }
            }
            MavMessage::MISSION_REQUEST(r) if r.mission_type == Self::mission_type() => {
                if let Some(m) = self.item(r.seq) {
                    self.send(m);
                }
            }
            MavMessage::MISSION_CLEAR_ALL(c) if c.mission_type == Self::mission_type() => {
                let flying =
                    self.shared.vehicle.lock().map(|v| v.armed && v.auto_mode).unwrap_or(false);
                if flying {
                    self.mission_ack(apm::MavMissionResult::MAV_MISSION_ERROR);
                } else {
                    if let Ok(mut v) = self.shared.vehicle.lock() {
                        v.items.clear();
                        v.current = 0;
                    }
                    self.mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED);
                }
            }
            MavMessage::MISSION_SET_CURRENT(m) => {
                if let Ok(mut v) = self.shared.vehicle.lock()
                    && (m.seq as usize) < v.items.len()
                {
                    v.current = m.seq;
                }
                self.current();
            }
            _ => {}
        }
    }

    /// One uploaded item (MISSION_ITEM_INT, or a legacy item converted).
    fn receive_item(&mut self, m: &apm::MISSION_ITEM_INT_DATA) {
        let Some(r) = self.receiving.as_mut() else {
            // A late retry of the last item: our acceptance was lost; say it again.
            if self.accepted_count.is_some_and(|n| n > 0 && m.seq + 1 == n) {
                self.mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED);
            }
            return;
        };
        if m.seq != r.next {
            // Out of order or a duplicate: ask again for the one we need.
            let next = r.next;
            self.request(next);
            return;
        }
        let item = crate::mav::mission::from_item_int(m);
        let seq = usize::from(r.next);
        r.next += 1;
        r.asks = 1;
        r.asked_at = Instant::now();
        let done = r.next >= r.count;
        let count = r.count;
        if self.shared.cfg.flavour == Autopilot::ArduPilot {
            let mut events = Vec::new();
            if let Ok(mut v) = self.shared.vehicle.lock() {
                // Item 0 is home: the vehicle keeps its own.
                let item = if seq == 0 { v.home_item() } else { item };
                if seq < v.items.len() {
                    v.items[seq] = item;
                } else {
                    v.items.push(item);
                }
                v.item_written(seq, &mut events);
            }
            for e in events {
                let _ = self.shared.events.send(e);
            }
        } else {
            r.items.push(item);
        }
        if !done {
            let next = r.next;
            self.request(next);
            return;
        }
        let items = std::mem::take(&mut r.items);
        self.accepted_count = Some(count);
        self.receiving = None;
        if self.shared.cfg.flavour != Autopilot::ArduPilot
            && let Ok(mut v) = self.shared.vehicle.lock()
        {
            // PX4 switches to the new mission once it is complete.
            v.items = items;
        }
        self.shared.stats.uploads_accepted.fetch_add(1, Ordering::Relaxed);
        self.mission_ack(apm::MavMissionResult::MAV_MISSION_ACCEPTED);
    }

    fn upload_timeouts(&mut self) {
        let Some(r) = self.receiving.as_mut() else { return };
        if r.asked_at.elapsed() < self.shared.cfg.item_timeout {
            return;
        }
        if r.asks >= 20 {
            self.receiving = None;
            self.mission_ack(apm::MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
            return;
        }
        r.asks += 1;
        r.asked_at = Instant::now();
        let next = r.next;
        self.shared.stats.re_requests.fetch_add(1, Ordering::Relaxed);
        self.request(next);
    }

    fn command(&mut self, c: &apm::COMMAND_LONG_DATA) {
        use apm::MavCmd as C;
        use apm::MavResult as R;
        self.shared.advance();
        match c.command {
            C::MAV_CMD_COMPONENT_ARM_DISARM => {
                let mut events = Vec::new();
                let r = self.shared.vehicle.lock().map(|mut v| {
                    let r = if c.param1 > 0.5 { v.arm() } else { v.disarm() };
                    if r.is_ok() {
                        v.px4_auto_start(&mut events);
                    }
                    r
                });
                self.answer(c.command, r.unwrap_or(Err("internal error")));
                for e in events {
                    self.event(e);
                }
            }
            C::MAV_CMD_DO_SET_MODE => {
                let px4 = self.shared.cfg.flavour == Autopilot::Px4;
                let (custom, auto, rtl) = if px4 {
                    let main = c.param2 as u32;
                    let sub = c.param3 as u32;
                    ((main << 16) | (sub << 24), main == 4 && sub == 4, main == 4 && sub == 5)
                } else {
                    let m = c.param2 as u32;
                    (m, m == 3, m == 6)
                };
                let mut events = Vec::new();
                let r = self.shared.vehicle.lock().map(|mut v| {
                    let r = v.set_mode(custom, auto, rtl);
                    if r.is_ok() {
                        v.px4_auto_start(&mut events);
                    }
                    r
                });
                self.answer(c.command, r.unwrap_or(Err("internal error")));
                for e in events {
                    self.event(e);
                }
            }
            C::MAV_CMD_MISSION_START => {
                let mut events = Vec::new();
                let ok = self
                    .shared
                    .vehicle
                    .lock()
                    .map(|mut v| v.auto_mode && v.start_mission(&mut events))
                    .unwrap_or(false);
                for e in events {
                    self.event(e);
                }
                self.ack(c.command, if ok { R::MAV_RESULT_ACCEPTED } else { R::MAV_RESULT_FAILED });
            }
            C::MAV_CMD_DO_SET_MISSION_CURRENT => {
                let ok = self
                    .shared
                    .vehicle
                    .lock()
                    .map(|mut v| {
                        let seq = c.param1 as usize;
                        if seq < v.items.len() {
                            v.current = seq as u16;
                            true
                        } else {
                            false
                        }
                    })
                    .unwrap_or(false);
                self.ack(c.command, if ok { R::MAV_RESULT_ACCEPTED } else { R::MAV_RESULT_DENIED });
                self.current();
            }
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                let px4 = self.shared.cfg.flavour == Autopilot::Px4;
                let custom = if px4 { (4 << 16) | (5 << 24) } else { copter_mode::RTL };
                let r = self.shared.vehicle.lock().map(|mut v| v.set_mode(custom, false, true));
                self.answer(c.command, r.unwrap_or(Err("internal error")));
            }
            C::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = c.param1 as u32;
                // As ArduCopter 4.5.7 SITL answers: a message it cannot
                // send is DENIED, -1 stops it, 0 is its default rate (here 1 Hz).
                if !STREAMABLE.contains(&id) {
                    self.ack(c.command, R::MAV_RESULT_DENIED);
                    return;
                }
                if c.param2 < 0.0 {
                    self.streams.remove(&id);
                } else {
                    let us = if c.param2 == 0.0 { 1_000_000.0 } else { f64::from(c.param2) };
                    let us = us.clamp(1_000.0, 60_000_000.0);
                    self.streams.insert(id, (Duration::from_secs_f64(us / 1e6), Duration::ZERO));
                }
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
            }
            C::MAV_CMD_REQUEST_MESSAGE => {
                let id = c.param1 as u32;
                let now = self.shared.clock.now();
                match self.telemetry(id, now) {
                    Some(m) => {
                        self.ack(c.command, R::MAV_RESULT_ACCEPTED);
                        self.send(m);
                    }
                    None => self.ack(c.command, R::MAV_RESULT_FAILED),
                }
            }
            C::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                let now = self.shared.clock.now();
                self.ack(c.command, R::MAV_RESULT_ACCEPTED);
                if let Some(m) = self.telemetry(AUTOPILOT_VERSION, now) {
                    self.send(m);
                }
            }
            other => self.ack(other, R::MAV_RESULT_UNSUPPORTED),
        }
    }

    /// A standard normal draw (Box–Muller) from the session's generator.
    fn normal(&self) -> f64 {
        let mut rng = self.noise.lock().unwrap_or_else(|e| e.into_inner());
        let u1: f64 = rng.random_range(f64::EPSILON..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// COMMAND_ACK, and when refused the reason after it (as ArduPilot sends them).
    fn answer(&self, command: apm::MavCmd, r: Result<(), &'static str>) {
        match r {
            Ok(()) => self.ack(command, apm::MavResult::MAV_RESULT_ACCEPTED),
            Err(why) => {
                self.ack(command, apm::MavResult::MAV_RESULT_FAILED);
                self.text_at(apm::MavSeverity::MAV_SEVERITY_CRITICAL, why);
            }
        }
    }

    fn mission_current(&self) -> MavMessage {
        let (seq, items) =
            self.shared.vehicle.lock().map(|v| (v.current, v.items.len())).unwrap_or((0, 0));
        // ArduPilot's total is the last sequence number (home excluded from
        // the count); PX4 sends the count.
        let total = match self.shared.cfg.flavour {
            Autopilot::Px4 => items,
            _ => items.saturating_sub(1),
        } as u16;
        MavMessage::MISSION_CURRENT(apm::MISSION_CURRENT_DATA { seq, total, ..Default::default() })
    }

    fn current(&self) {
        self.send(self.mission_current());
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

    fn param_value(&self, name: &str, value: f32, index: u16) {
        let mut id = [0u8; 16];
        for (d, c) in id.iter_mut().zip(name.bytes()) {
            *d = c;
        }
        self.send(MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
            param_value: value,
            param_count: super::params::count(),
            param_index: index,
            param_id: id.into(),
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
    }

    /// A MAVFTP NAK "UnknownCommand" (error code 7) for any request, echoing
    /// its sequence number and opcode.
    fn ftp_nak(&self, f: &apm::FILE_TRANSFER_PROTOCOL_DATA) {
        let req = &f.payload;
        let mut payload = [0u8; 251];
        let seq = u16::from_le_bytes([req[0], req[1]]).wrapping_add(1);
        payload[0..2].copy_from_slice(&seq.to_le_bytes());
        payload[2] = req[2]; // session
        payload[3] = 129; // NAK
        payload[4] = 1; // one data byte: the error
        payload[5] = req[3]; // the opcode refused
        payload[12] = 7; // UnknownCommand
        self.send(MavMessage::FILE_TRANSFER_PROTOCOL(apm::FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: self.client.0,
            target_component: self.client.1,
            payload,
        }));
    }

    /// REQUEST_DATA_STREAM, as ArduPilot's GCS link takes it: every message
    /// of the stream group (or of all groups) at the rate asked, or stopped
    /// (`start_stop` 0); a start with rate 0 changes nothing.
    fn request_data_stream(&mut self, r: &apm::REQUEST_DATA_STREAM_DATA) {
        let hz = match (r.start_stop, r.req_message_rate) {
            (0, _) => 0.0,
            (_, 0) => return,
            (_, rate) => f64::from(rate),
        };
        for &(group, ids) in STREAM_GROUPS {
            let asked = r.req_stream_id as u8;
            if asked != 0 && asked != group {
                continue;
            }
            for &id in ids {
                if hz == 0.0 {
                    self.streams.remove(&id);
                } else {
                    self.streams.insert(id, (Duration::from_secs_f64(1.0 / hz), Duration::ZERO));
                }
            }
        }
    }

    fn streams_due(&mut self, now: Duration) {
        let due: Vec<u32> = self
            .streams
            .iter_mut()
            .filter_map(|(&id, (every, next))| {
                if now >= *next {
                    *next = now + *every;
                    Some(id)
                } else {
                    None
                }
            })
            .collect();
        for id in due {
            if let Some(m) = self.telemetry(id, now) {
                self.send(m);
            }
        }
    }

    fn telemetry(&self, id: u32, now: Duration) -> Option<MavMessage> {
        // Report the state of this instant, as an autopilot's main loop does.
        self.shared.advance();
        let v = self.shared.vehicle.lock().ok()?;
        let ready = v.position_ready;
        let boot_ms = now.as_millis() as u32;
        let p = v.position();
        // The power module's reading: lagged, noisy, as calibrated.
        let amps = v.reported_amps(self.normal());
        let (vn, ve) = {
            let h = v.heading_deg.to_radians();
            (v.speed * h.cos(), v.speed * h.sin())
        };
        Some(match id {
            // 0,0 until the GPS has a fix, as ArduPilot reports it.
            33 => MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
                time_boot_ms: boot_ms,
                lat: if ready { (p.lat * 1e7).round() as i32 } else { 0 },
                lon: if ready { (p.lon * 1e7).round() as i32 } else { 0 },
                alt: ((v.home_alt_amsl + v.alt) * 1000.0) as i32,
                relative_alt: (v.alt * 1000.0) as i32,
                vx: (vn * 100.0) as i16,
                vy: (ve * 100.0) as i16,
                vz: 0,
                hdg: (v.heading_deg * 100.0) as u16,
            }),
            74 => MavMessage::VFR_HUD(apm::VFR_HUD_DATA {
                airspeed: v.speed as f32,
                groundspeed: v.speed as f32,
                alt: (v.home_alt_amsl + v.alt) as f32,
                climb: 0.0,
                heading: v.heading_deg.round() as i16,
                throttle: if v.armed { 50 } else { 0 },
            }),
            30 => MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: boot_ms,
                yaw: v.heading_deg.to_radians() as f32,
                ..Default::default()
            }),
            1 => MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
                onboard_control_sensors_present: apm::MavSysStatusSensor::from_bits_truncate(
                    SENSORS_PRESENT,
                ),
                onboard_control_sensors_enabled: apm::MavSysStatusSensor::from_bits_truncate(
                    if ready { SENSORS_ENABLED_READY } else { SENSORS_ENABLED_BOOT },
                ),
                onboard_control_sensors_health: apm::MavSysStatusSensor::from_bits_truncate(
                    if ready { SENSORS_HEALTHY_READY } else { SENSORS_HEALTHY_BOOT },
                ),
                onboard_control_sensors_present_extended: apm::MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_enabled_extended: apm::MavSysStatusSensorExtended::empty(),
                onboard_control_sensors_health_extended: apm::MavSysStatusSensorExtended::empty(),
                voltage_battery: (v.battery_v * 1000.0) as u16,
                current_battery: (amps * 100.0).round() as i16,
                battery_remaining: (100.0 - v.energy_j / (10.0 * 22.2 * 3600.0) * 100.0)
                    .clamp(0.0, 100.0) as i8,
                ..Default::default()
            }),
            147 => MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
                current_consumed: (v.energy_j / v.battery_v.max(1.0) / 3.6) as i32,
                energy_consumed: (v.energy_j / 100.0) as i32,
                current_battery: (amps * 100.0).round() as i16,
                // The pack voltage in the first cell field, the rest unknown (as ArduPilot sends a pack without cell voltages).
                voltages: {
                    let mut c = [u16::MAX; 10];
                    c[0] = (v.battery_v * 1000.0) as u16;
                    c
                },
                id: 0,
                battery_remaining: (100.0 - v.energy_j / (10.0 * 22.2 * 3600.0) * 100.0)
                    .clamp(0.0, 100.0) as i8,
                // No fault (the dialect's default for a flag set is its first flag).
                fault_bitmask: apm::MavBatteryFault::empty(),
                ..Default::default()
            }),
            42 => {
                drop(v);
                self.mission_current()
            }
            242 if ready => MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
                latitude: (v.home.lat * 1e7).round() as i32,
                longitude: (v.home.lon * 1e7).round() as i32,
                altitude: (v.home_alt_amsl * 1000.0) as i32,
                ..Default::default()
            }),
            24 => MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
                time_usec: now.as_micros() as u64,
                fix_type: if ready {
                    apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                lat: if ready { (p.lat * 1e7).round() as i32 } else { 0 },
                lon: if ready { (p.lon * 1e7).round() as i32 } else { 0 },
                satellites_visible: if ready { 12 } else { 0 },
                ..Default::default()
            }),
            193 => MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
                flags: if ready {
                    apm::EkfStatusFlags::EKF_ATTITUDE
                        | apm::EkfStatusFlags::EKF_VELOCITY_HORIZ
                        | apm::EkfStatusFlags::EKF_POS_HORIZ_REL
                        | apm::EkfStatusFlags::EKF_POS_HORIZ_ABS
                        | apm::EkfStatusFlags::EKF_POS_VERT_ABS
                } else {
                    apm::EkfStatusFlags::EKF_ATTITUDE
                },
                ..Default::default()
            }),
            245 => MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
                vtol_state: apm::MavVtolState::MAV_VTOL_STATE_MC,
                landed_state: match v.phase {
                    Phase::Landed | Phase::ArmedOnGround => {
                        apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    }
                    Phase::TakingOff => apm::MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                    Phase::Landing => apm::MavLandedState::MAV_LANDED_STATE_LANDING,
                    Phase::Cruising | Phase::Returning => {
                        apm::MavLandedState::MAV_LANDED_STATE_IN_AIR
                    }
                },
            }),
            AUTOPILOT_VERSION => MavMessage::AUTOPILOT_VERSION(apm::AUTOPILOT_VERSION_DATA {
                // Only what this simulator does: MAVLink 2 and MISSION_ITEM_INT.
                capabilities: apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | apm::MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                flight_sw_version: (4 << 24) | (5 << 16) | (7 << 8) | 255,
                ..Default::default()
            }),
            _ => return None,
        })
    }
}

/// AUTOPILOT_VERSION's message id.
const AUTOPILOT_VERSION: u32 = 148;

/// Every message this simulator can stream (SET_MESSAGE_INTERVAL for any
/// other is DENIED, as ArduCopter SITL answers for a message it does not know).
const STREAMABLE: &[u32] = &[1, 24, 30, 33, 42, 74, 147, 193, 242, 245];

/// What PX4 streams on a link without being asked (its MAVLink "normal"
/// mode, `configure_streams_to_default`), cut to the messages this
/// simulator sends: (message id, Hz). MISSION_CURRENT comes from its
/// mission manager at about 1 Hz.
const PX4_DEFAULT_STREAMS: &[(u32, f64)] = &[
    (1, 1.0),
    (24, 1.0),
    (30, 15.0),
    (33, 5.0),
    (42, 1.0),
    (74, 4.0),
    (147, 0.5),
    (242, 0.5),
    (245, 1.0),
];

/// ArduCopter 4.5's stream groups (GCS_Mavlink.cpp `all_stream_entries`),
/// SYS_STATUS sensor bits as ArduCopter 4.5.7 SITL reports them (measured
/// with pymavlink): present never changes; at boot GPS (0x20) and AHRS
/// (0x200000) are not yet enabled or healthy and the pre-arm bit
/// (0x10000000) is not healthy; once the EKF has a position all three are.
const SENSORS_PRESENT: u32 = 0x5371_fc2f;
const SENSORS_ENABLED_BOOT: u32 = 0x5241_9c0f;
const SENSORS_HEALTHY_BOOT: u32 = 0x4751_9c0f;
const SENSORS_ENABLED_READY: u32 = 0x5261_9c2f;
const SENSORS_HEALTHY_READY: u32 = 0x5771_9c2f;

/// cut to the messages this simulator sends: EXTENDED_STATUS (2) SYS_STATUS,
/// MISSION_CURRENT, GPS_RAW_INT; POSITION (6) GLOBAL_POSITION_INT; EXTRA1
/// (10) ATTITUDE; EXTRA2 (11) VFR_HUD; EXTRA3 (12) BATTERY_STATUS,
/// EKF_STATUS_REPORT. EXTENDED_SYS_STATE and HOME_POSITION are in no group
/// (asked for by interval or REQUEST_MESSAGE), as on ArduCopter.
const STREAM_GROUPS: &[(u8, &[u32])] =
    &[(2, &[1, 42, 24]), (6, &[33]), (10, &[30]), (11, &[74]), (12, &[147, 193])];

/// A legacy MISSION_ITEM as MISSION_ITEM_INT: positions of global frames in
/// degrees × 10⁷, other frames' x and y as they are. (Deprecated in MAVLink,
/// still sent by MAVProxy and older ground stations.)
#[allow(deprecated)]
fn legacy_item(m: &apm::MISSION_ITEM_DATA) -> apm::MISSION_ITEM_INT_DATA {
    use apm::MavFrame as F;
    let global = matches!(
        m.frame,
        F::MAV_FRAME_GLOBAL
            | F::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | F::MAV_FRAME_GLOBAL_INT
            | F::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | F::MAV_FRAME_GLOBAL_TERRAIN_ALT
            | F::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    );
    let fixed = |v: f32| if global { (f64::from(v) * 1e7).round() as i32 } else { v as i32 };
    apm::MISSION_ITEM_INT_DATA {
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: fixed(m.x),
        y: fixed(m.y),
        z: m.z,
        seq: m.seq,
        command: m.command,
        target_system: m.target_system,
        target_component: m.target_component,
        frame: m.frame,
        current: m.current,
        autocontinue: m.autocontinue,
        mission_type: m.mission_type,
    }
}

/// A parameter name from its 16-byte, NUL-padded field.
fn param_name(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}
