//! A simulated autopilot, in process, speaking real MAVLink 2 bytes over a
//! loopback TCP port, behaving like ArduCopter does on a companion link (see
//! `shared/reference/autopilot-behaviour.md`): heartbeat always, telemetry
//! only once asked for (SET_MESSAGE_INTERVAL), mission upload with the
//! legacy MISSION_REQUEST and home at seq 0, arming refused until the
//! position estimate is ready, MISSION_START needed to take off, no
//! MISSION_ITEM_REACHED for a final LAND, disarm on touchdown, one client
//! served per port (several ports: the daemon on one, a ground station on
//! another, messages routed between them), ground stations' requests
//! (REQUEST_DATA_STREAM by stream group, REQUEST_MESSAGE, parameters,
//! legacy MISSION_ITEM) answered as ArduCopter answers them, and PX4's
//! flavour (`--px4`: its modes and streams, take-off on AUTO.MISSION).
//! Optional packet loss and reordering; a pause switch to play a frozen
//! autopilot. Its power draw follows a ground-truth energy
//! model and drives a simulated ADC ([`SimAutopilot::adc_signal`]), so the
//! daemon can be tested end to end — in accelerated time via `time_scale`.

mod geofence_rally;
mod params;
mod physics;
mod server;

pub use physics::{
    BatteryMonitor, Event, Kinematics, Phase, Severity, TruthModel, Vehicle, copter_mode,
};

use crate::area::LatLon;
use crate::clock::{Clock, ScaledClock};
use crate::mav::Autopilot;
use crate::sense::{Acs712, Signal};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How the simulated autopilot behaves.
#[derive(Clone, Debug)]
pub struct SimConfig {
    pub flavour: Autopilot,
    pub system_id: u8,
    pub home: LatLon,
    pub home_alt_amsl_m: f64,
    pub kinematics: Kinematics,
    pub truth: TruthModel,
    /// Simulated seconds per real second.
    pub time_scale: f64,
    /// Arming is refused until this much simulated time has passed.
    pub ekf_ready_after: Duration,
    /// Probability that a packet (either way) is lost.
    pub loss: f64,
    /// Probability that an outgoing packet is held back behind the next one.
    pub reorder: f64,
    pub seed: u64,
    /// White noise on each simulated sensor output, volts.
    pub adc_noise_v: f64,
    /// How long the vehicle waits for an uploaded item before asking again
    /// (ArduPilot-like 250 ms; shorter makes lossy tests quicker on loopback).
    pub item_timeout: Duration,
    /// Loopback TCP port to listen on (0: any free port).
    pub port: u16,
    /// The autopilot's battery monitor (SYS_STATUS / BATTERY_STATUS).
    pub battery_monitor: BatteryMonitor,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            flavour: Autopilot::ArduPilot,
            system_id: 1,
            home: LatLon { lat: 43.0008, lon: -78.7890 },
            home_alt_amsl_m: 180.0,
            kinematics: Kinematics::default(),
            truth: TruthModel::default(),
            time_scale: 1.0,
            ekf_ready_after: Duration::from_secs(3),
            loss: 0.0,
            reorder: 0.0,
            seed: 1,
            adc_noise_v: 0.002,
            item_timeout: Duration::from_millis(250),
            port: 0,
            battery_monitor: BatteryMonitor::default(),
        }
    }
}

/// Counters the simulator keeps (for tests).
#[derive(Default, Debug)]
pub struct SimStats {
    pub dropped_out: AtomicU64,
    pub dropped_in: AtomicU64,
    pub reordered: AtomicU64,
    pub re_requests: AtomicU64,
    pub uploads_accepted: AtomicU64,
    pub clients: AtomicU64,
}

pub(crate) struct Shared {
    pub cfg: SimConfig,
    pub clock: Arc<ScaledClock>,
    pub vehicle: Mutex<Vehicle>,
    /// Simulated time (ns) the vehicle has been stepped to; changed only
    /// under the vehicle lock.
    pub stepped_to_ns: AtomicU64,
    pub paused: AtomicBool,
    /// Heartbeats withheld (everything else still flows).
    pub heartbeats_muted: AtomicBool,
    pub stop: AtomicBool,
    pub stats: SimStats,
    pub events: tokio::sync::broadcast::Sender<Event>,
    /// Client messages forwarded between ports: (session, (system, component), message).
    pub routes: tokio::sync::broadcast::Sender<(
        u64,
        (u8, u8),
        mavlink::dialects::ardupilotmega::MavMessage,
    )>,
}

/// A running simulated autopilot.
pub struct SimAutopilot {
    shared: Arc<Shared>,
    port: u16,
}

impl SimAutopilot {
    /// Starts the vehicle on a free loopback TCP port.
    pub async fn start(cfg: SimConfig) -> std::io::Result<SimAutopilot> {
        let clock = ScaledClock::new(cfg.time_scale);
        let t0 = clock.now().as_nanos() as u64;
        let mut vehicle =
            Vehicle::new(cfg.home, cfg.home_alt_amsl_m, cfg.kinematics, cfg.truth, cfg.seed);
        vehicle.px4 = cfg.flavour == Autopilot::Px4;
        vehicle.monitor = cfg.battery_monitor;
        let (events, _) = tokio::sync::broadcast::channel(1024);
        let (routes, _) = tokio::sync::broadcast::channel(256);
        let shared = Arc::new(Shared {
            cfg,
            clock,
            vehicle: Mutex::new(vehicle),
            stepped_to_ns: AtomicU64::new(t0),
            paused: AtomicBool::new(false),
            heartbeats_muted: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            stats: SimStats::default(),
            events,
            routes,
        });
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", shared.cfg.port)).await?;
        let port = listener.local_addr()?.port();
        tokio::spawn(physics_loop(shared.clone()));
        tokio::spawn(server::serve(shared.clone(), listener));
        Ok(SimAutopilot { shared, port })
    }

    /// The address the daemon connects to.
    pub fn address(&self) -> String {
        format!("tcpout:127.0.0.1:{}", self.port)
    }

    /// Opens another loopback port onto the same vehicle — the second
    /// telemetry port a companion computer uses while the ground station
    /// holds the first — and returns its address.
    pub async fn add_port(&self) -> std::io::Result<String> {
        self.add_port_at(0).await
    }

    /// [`SimAutopilot::add_port`] on a given loopback port (0: any free one).
    pub async fn add_port_at(&self, port: u16) -> std::io::Result<String> {
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", port)).await?;
        let port = listener.local_addr()?.port();
        tokio::spawn(server::serve(self.shared.clone(), listener));
        Ok(format!("tcpout:127.0.0.1:{port}"))
    }

    /// Freezes (true) or thaws the autopilot: while frozen it neither sends
    /// nor answers, like a hung or rebooting flight controller.
    pub fn pause(&self, frozen: bool) {
        self.shared.paused.store(frozen, Ordering::SeqCst);
    }

    /// Withholds (true) or resumes the heartbeat while telemetry and the
    /// mission protocol carry on: the lost-heartbeats-on-a-lossy-radio case.
    pub fn mute_heartbeats(&self, muted: bool) {
        self.shared.heartbeats_muted.store(muted, Ordering::SeqCst);
    }

    pub fn stats(&self) -> &SimStats {
        &self.shared.stats
    }

    /// The simulator's clock (simulated time).
    pub fn clock(&self) -> Arc<dyn Clock> {
        self.shared.clock.clone()
    }

    /// Reads the vehicle's state.
    pub fn with_vehicle<T>(&self, f: impl FnOnce(&Vehicle) -> T) -> Option<T> {
        self.shared.vehicle.lock().ok().map(|v| f(&v))
    }

    /// Ground-truth energy spent so far, kJ.
    pub fn energy_kj(&self) -> f64 {
        self.with_vehicle(|v| v.energy_j / 1000.0).unwrap_or(0.0)
    }

    /// The volts an ADS1115 sees from ACS712 sensors (`sensor`, behind a
    /// divider of `divider` ADC volts per sensor volt) on each motor lead
    /// for the present power draw, with a little noise and imbalance, the
    /// output clipped at the sensor's rails — the signal to build a
    /// `SimAds1115` on.
    pub fn adc_signal(&self, sensor: Acs712, divider: f64) -> Signal {
        let shared = self.shared.clone();
        Arc::new(move |ch, t| {
            shared.advance();
            let (p, v) =
                shared.vehicle.lock().map(|v| (v.power_w, v.battery_v)).unwrap_or((0.0, 22.2));
            let imbalance = [0.02, -0.01, 0.01, -0.02];
            let amps = p / v.max(1.0) / 4.0 * (1.0 + imbalance[ch % 4]);
            // Deterministic noise from (time, channel).
            let h = (t.as_nanos() as u64 ^ (ch as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15))
                .wrapping_mul(0xbf58_476d_1ce4_e5b9);
            let n = ((h >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
            let per_amp = sensor.sensitivity_5v * sensor.supply_v / 5.0;
            let out = sensor.nominal_zero_v() + amps * per_amp + n * shared.cfg.adc_noise_v;
            out.clamp(0.0, sensor.supply_v) * divider
        })
    }

    /// Stops the simulator's tasks.
    pub fn stop(&self) {
        self.shared.stop.store(true, Ordering::SeqCst);
    }
}

impl Drop for SimAutopilot {
    fn drop(&mut self) {
        self.stop();
    }
}

async fn physics_loop(shared: Arc<Shared>) {
    while !shared.stop.load(Ordering::SeqCst) {
        tokio::time::sleep(Duration::from_millis(5)).await;
        shared.advance();
    }
}

impl Shared {
    /// Steps the vehicle up to the present simulated time (in steps of at
    /// most 20 ms) and publishes the events that happened. Called by the
    /// physics task and before every ADC read, so a read sees the power of
    /// its own instant rather than of the last physics tick — at 25× a tick
    /// of the task is already 125 ms of flight.
    pub fn advance(&self) {
        let mut events = Vec::new();
        if let Ok(mut v) = self.vehicle.lock() {
            let now = self.clock.now().as_nanos() as u64;
            v.position_ready = self.clock.now() >= self.cfg.ekf_ready_after;
            let last = self.stepped_to_ns.load(Ordering::SeqCst);
            if now <= last {
                return;
            }
            self.stepped_to_ns.store(now, Ordering::SeqCst);
            let mut left = (now - last) as f64 * 1e-9;
            while left > 1e-9 {
                let dt = left.min(0.02);
                v.step(dt, &mut events);
                left -= dt;
            }
        }
        for e in events {
            let _ = self.events.send(e);
        }
    }
}
