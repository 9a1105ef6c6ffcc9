//! The autopilot's state as the link sees it, typed, and how each message
//! updates it.

use super::flight_mode::FlightMode;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use serde::Serialize;

/// Whether the autopilot is reachable.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkState {
    /// Not connected (yet, or the transport failed).
    #[default]
    Down,
    /// Transport open, no autopilot heartbeat yet.
    Connecting,
    /// Heartbeats arriving.
    Up,
    /// Heartbeats stopped for longer than the timeout.
    Lost,
}

/// The flight stack on the other end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Autopilot {
    ArduPilot,
    Px4,
    Other,
}

/// Which autopilot we talk to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Target {
    pub system: u8,
    pub component: u8,
    pub autopilot: Autopilot,
}

/// Position from GLOBAL_POSITION_INT.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Position {
    pub lat: f64,
    pub lon: f64,
    /// Altitude above mean sea level, m.
    pub alt_m: f64,
    /// Altitude above home, m.
    pub rel_alt_m: f64,
    /// Ground velocity north, east, down, m/s.
    pub vel_ned: [f64; 3],
    pub time_boot_ms: u32,
}

/// The vehicle's home (where it armed, or where the GCS set it): where
/// ArduPilot's RTL flies to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Home {
    pub lat: f64,
    pub lon: f64,
    /// Altitude above mean sea level, m.
    pub alt_m: f64,
}

/// EKF_STATUS_REPORT flags: a horizontal absolute position estimate.
pub const EKF_POS_HORIZ_ABS: u16 = 16;
/// EKF_STATUS_REPORT flags: the EKF is in constant-position mode (no GPS).
pub const EKF_CONST_POS_MODE: u16 = 128;
/// A boot clock this far behind the last one (ms) is a reboot.
const REBOOT_MS: u32 = 3_000;

/// Everything the daemon needs to know about the autopilot.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Telemetry {
    pub link: LinkState,
    pub target: Option<Target>,
    pub armed: bool,
    pub custom_mode: u32,
    pub mode: FlightMode,
    /// The last real position: GLOBAL_POSITION_INT reports 0,0 before the
    /// GPS fix, which is not one.
    pub position: Option<Position>,
    /// HOME_POSITION, once the autopilot has set it.
    pub home: Option<Home>,
    /// GPS_RAW_INT fix type (3 = 3D fix).
    pub gps_fix: Option<u8>,
    /// EKF_STATUS_REPORT flags.
    pub ekf_flags: Option<u16>,
    /// The autopilot's clock: the newest `time_boot_ms` seen.
    pub boot_ms: Option<u32>,
    /// Times the autopilot's clock went back (it rebooted) since the link started.
    pub reboots: u64,
    pub heading_deg: Option<f64>,
    pub groundspeed_m_s: Option<f64>,
    pub battery_v: Option<f64>,
    pub battery_a: Option<f64>,
    pub battery_remaining_pct: Option<i8>,
    pub battery_consumed_mah: Option<i32>,
    /// MISSION_CURRENT: the item being flown...
    pub mission_seq: Option<u16>,
    /// ...and its `total` as sent: the last sequence number on ArduPilot
    /// (home excluded from the count), the item count on PX4 (see
    /// [`Telemetry::mission_items`]).
    pub mission_total: Option<u16>,
    pub last_item_reached: Option<u16>,
    /// MISSION_ITEM_REACHED events seen (a counter, so none is missed); a
    /// repeat of the same item (an autopilot asked to stream the message
    /// repeats the last one) does not count again.
    pub items_reached: u64,
    pub status_text: Option<String>,
    /// Heartbeats from the autopilot since the link started.
    pub heartbeats: u64,
    /// Transport (re)connections.
    pub connections: u64,
}

/// Whether a heartbeat comes from a flight controller (not a GCS, camera, companion…).
pub fn is_autopilot(hb: &apm::HEARTBEAT_DATA) -> bool {
    hb.autopilot != apm::MavAutopilot::MAV_AUTOPILOT_INVALID
        && !matches!(
            hb.mavtype,
            apm::MavType::MAV_TYPE_GCS
                | apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER
                | apm::MavType::MAV_TYPE_GIMBAL
                | apm::MavType::MAV_TYPE_CAMERA
                | apm::MavType::MAV_TYPE_ADSB
                | apm::MavType::MAV_TYPE_ANTENNA_TRACKER
                | apm::MavType::MAV_TYPE_ODID
                | apm::MavType::MAV_TYPE_SERVO
                | apm::MavType::MAV_TYPE_BATTERY
                | apm::MavType::MAV_TYPE_LOG
                | apm::MavType::MAV_TYPE_OSD
                | apm::MavType::MAV_TYPE_IMU
                | apm::MavType::MAV_TYPE_GPS
                | apm::MavType::MAV_TYPE_WINCH
                | apm::MavType::MAV_TYPE_GENERIC
                | apm::MavType::MAV_TYPE_FLARM
        )
}

impl Telemetry {
    /// Notes the autopilot's clock; a clock that went back is a reboot,
    /// after which nothing known about the vehicle's state still holds.
    fn clock(&mut self, boot_ms: u32) {
        if let Some(last) = self.boot_ms
            && boot_ms.saturating_add(REBOOT_MS) < last
        {
            self.reboots += 1;
            self.home = None;
            self.position = None;
            self.gps_fix = None;
            self.ekf_flags = None;
            self.mission_seq = None;
            self.mission_total = None;
            self.last_item_reached = None;
        }
        if self
            .boot_ms
            .is_none_or(|last| boot_ms > last || boot_ms.saturating_add(REBOOT_MS) < last)
        {
            self.boot_ms = Some(boot_ms);
        }
    }

    /// Whether the autopilot can fly a mission from here: a position that
    /// is not 0,0, its home set, and — where the autopilot reports them — a
    /// 3D GPS fix and an EKF with an absolute horizontal position.
    pub fn position_ready(&self) -> bool {
        let ekf = self
            .ekf_flags
            .is_none_or(|f| f & EKF_POS_HORIZ_ABS != 0 && f & EKF_CONST_POS_MODE == 0);
        self.position.is_some() && self.home.is_some() && self.gps_fix.is_none_or(|f| f >= 3) && ekf
    }

    /// Items the vehicle holds, from MISSION_CURRENT's `total` (None while
    /// unknown or when the autopilot does not say): ArduPilot counts home
    /// (seq 0) apart, so it holds `total + 1`; PX4 sends the count.
    pub fn mission_items(&self) -> Option<usize> {
        let total = self.mission_total?;
        if total == u16::MAX {
            return Some(0);
        }
        match self.target?.autopilot {
            Autopilot::Px4 => Some(usize::from(total)),
            _ => Some(usize::from(total) + 1),
        }
    }

    /// Whether the vehicle flies its mission (ArduCopter AUTO, PX4 AUTO.MISSION).
    pub fn in_mission_mode(&self) -> bool {
        self.mode.is_mission()
    }

    /// Folds one message from `system`/`component` in. Returns true for an autopilot heartbeat.
    pub fn apply(
        &mut self,
        system: u8,
        component: u8,
        msg: &MavMessage,
        our_battery_id: u8,
    ) -> bool {
        let from_target = self.target.is_none_or(|t| t.system == system);
        match msg {
            // System 0 is the broadcast address, never a vehicle.
            MavMessage::HEARTBEAT(hb) if system != 0 && is_autopilot(hb) && from_target => {
                self.heartbeat(system, component, hb);
                return true;
            }
            _ if !from_target => {}
            MavMessage::GLOBAL_POSITION_INT(p) => self.global_position(p),
            MavMessage::VFR_HUD(v) => {
                self.heading_deg = Some(f64::from(v.heading));
                self.groundspeed_m_s = Some(f64::from(v.groundspeed));
            }
            MavMessage::HOME_POSITION(h) if !(h.latitude == 0 && h.longitude == 0) => {
                self.home = Some(Home {
                    lat: f64::from(h.latitude) / 1e7,
                    lon: f64::from(h.longitude) / 1e7,
                    alt_m: f64::from(h.altitude) / 1000.0,
                });
            }
            MavMessage::GPS_RAW_INT(g) => {
                self.gps_fix = Some(g.fix_type as u8);
            }
            MavMessage::EKF_STATUS_REPORT(e) => {
                self.ekf_flags = Some(e.flags.bits());
            }
            MavMessage::SYSTEM_TIME(st) => self.clock(st.time_boot_ms),
            MavMessage::ATTITUDE(a) => {
                self.clock(a.time_boot_ms);
                self.heading_deg = Some(f64::from(a.yaw).to_degrees().rem_euclid(360.0));
            }
            MavMessage::SYS_STATUS(s) => self.sys_status(s),
            MavMessage::BATTERY_STATUS(b) if b.id != our_battery_id => self.battery_status(b),
            MavMessage::MISSION_CURRENT(m) => {
                self.mission_seq = Some(m.seq);
                self.mission_total = Some(m.total);
            }
            MavMessage::MISSION_ITEM_REACHED(r) if self.last_item_reached != Some(r.seq) => {
                self.last_item_reached = Some(r.seq);
                self.items_reached += 1;
            }
            MavMessage::STATUSTEXT(t) => {
                if let Ok(s) = t.text.to_str() {
                    self.status_text = Some(s.trim_end_matches('\0').to_string());
                }
            }
            _ => {}
        }
        false
    }

    /// An autopilot's heartbeat: the target, armed state and flight mode.
    fn heartbeat(&mut self, system: u8, component: u8, hb: &apm::HEARTBEAT_DATA) {
        let autopilot = match hb.autopilot {
            apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Autopilot::ArduPilot,
            apm::MavAutopilot::MAV_AUTOPILOT_PX4 => Autopilot::Px4,
            _ => Autopilot::Other,
        };
        self.target = Some(Target { system, component, autopilot });
        self.armed = hb.base_mode.contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        self.custom_mode = hb.custom_mode;
        self.mode = FlightMode::from_heartbeat(autopilot, hb.custom_mode);
        self.heartbeats += 1;
        self.link = LinkState::Up;
    }

    /// The position (none before a fix: 0,0 is not one), and the heading
    /// until an ATTITUDE or VFR_HUD gives a better one.
    fn global_position(&mut self, p: &apm::GLOBAL_POSITION_INT_DATA) {
        self.clock(p.time_boot_ms);
        if p.lat == 0 && p.lon == 0 {
            return;
        }
        self.position = Some(Position {
            lat: f64::from(p.lat) / 1e7,
            lon: f64::from(p.lon) / 1e7,
            alt_m: f64::from(p.alt) / 1000.0,
            rel_alt_m: f64::from(p.relative_alt) / 1000.0,
            vel_ned: [f64::from(p.vx) / 100.0, f64::from(p.vy) / 100.0, f64::from(p.vz) / 100.0],
            time_boot_ms: p.time_boot_ms,
        });
        if p.hdg != u16::MAX && self.heading_deg.is_none() {
            self.heading_deg = Some(f64::from(p.hdg) / 100.0);
        }
    }

    /// The battery monitor's voltage, current and charge left (each when known).
    #[allow(deprecated)]
    fn sys_status(&mut self, s: &apm::SYS_STATUS_DATA) {
        if s.voltage_battery != u16::MAX {
            self.battery_v = Some(f64::from(s.voltage_battery) / 1000.0);
        }
        if s.current_battery >= 0 {
            self.battery_a = Some(f64::from(s.current_battery) / 100.0);
        }
        if s.battery_remaining >= 0 {
            self.battery_remaining_pct = Some(s.battery_remaining);
        }
    }

    /// The autopilot's battery (not the one we publish): charge used and left.
    fn battery_status(&mut self, b: &apm::BATTERY_STATUS_DATA) {
        if b.current_consumed >= 0 {
            self.battery_consumed_mah = Some(b.current_consumed);
        }
        if b.battery_remaining >= 0 {
            self.battery_remaining_pct = Some(b.battery_remaining);
        }
    }
}
