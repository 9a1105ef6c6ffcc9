//! The simulated copter's flight: the ArduCopter-like state machine (arming
//! needs a position estimate; AUTO alone does not take off, MISSION_START
//! does; it disarms on touchdown and after 10 s armed on the ground), a
//! point-mass flying the mission legs at the cruise speed with bounded
//! acceleration and slowing into turns (the sharper the turn, the slower —
//! the paper's Fig. 3c), and the electrical power the energy ground truth
//! implies: P = λ·v plus, for a second after each waypoint, γ·θ of turn
//! energy, each leg scaled by its own noise factor.

use crate::area::{LatLon, LocalFrame};
use crate::mission::{MissionItem, cmd};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod flight;

/// The energy the simulated drone really spends (what calibration must find).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthModel {
    pub lambda_kj_per_m: f64,
    pub gamma_kj_per_deg: f64,
    /// Relative standard deviation of each leg's energy (the paper's error bars).
    pub leg_noise: f64,
    /// Power drawn while on the ground armed or hovering without moving, W.
    pub idle_w: f64,
}

impl Default for TruthModel {
    fn default() -> Self {
        TruthModel { lambda_kj_per_m: 0.10, gamma_kj_per_deg: 0.02, leg_noise: 0.03, idle_w: 0.0 }
    }
}

/// The autopilot's own battery monitor (a power module): what SYS_STATUS and
/// BATTERY_STATUS report, from the same true current that drives the
/// simulated ADC, seen through a first-order lag, with white noise and a
/// calibration error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatteryMonitor {
    /// Time constant of its low-pass, s (a power module's filtering plus
    /// the autopilot's sampling; 0 = none).
    pub lag_s: f64,
    /// Standard deviation of white noise on each report, A.
    pub noise_a: f64,
    /// Reported current per true current (a mis-calibrated power module: 1.03).
    pub scale: f64,
}

impl Default for BatteryMonitor {
    fn default() -> Self {
        BatteryMonitor { lag_s: 0.2, noise_a: 0.2, scale: 1.0 }
    }
}

/// Flight phases.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Landed,
    /// Armed on the ground, waiting for MISSION_START.
    ArmedOnGround,
    TakingOff,
    Cruising,
    Returning,
    Landing,
}

/// Kinematic limits.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics {
    pub cruise_m_s: f64,
    pub accel_m_s2: f64,
    pub climb_m_s: f64,
    /// Speed kept through a turn of 180° as a share of cruise (0° keeps full speed).
    pub u_turn_share: f64,
    /// Waypoint acceptance radius, m.
    pub accept_m: f64,
}

impl Default for Kinematics {
    fn default() -> Self {
        Kinematics {
            cruise_m_s: 5.0,
            accel_m_s2: 2.5,
            climb_m_s: 2.5,
            u_turn_share: 0.1,
            accept_m: 0.5,
        }
    }
}

/// Events for the protocol side to report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// MISSION_ITEM_REACHED, coalesced as ArduPilot sends it: when DO items
    /// run right after a navigation item, only the last of them is reported.
    ItemReached(u16),
    Disarmed,
    /// A STATUSTEXT to every port.
    Text(Severity, &'static str),
}

/// STATUSTEXT severities the simulator uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    Critical,
    Warning,
    Info,
}

/// ArduCopter's flight modes the simulator knows (custom_mode numbers).
pub mod copter_mode {
    pub const STABILIZE: u32 = 0;
    pub const AUTO: u32 = 3;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
}

/// The vehicle's physical and mission state.
pub struct Vehicle {
    pub frame: LocalFrame,
    pub home: LatLon,
    pub home_alt_amsl: f64,
    pub kin: Kinematics,
    pub truth: TruthModel,
    pub phase: Phase,
    pub armed: bool,
    pub auto_mode: bool,
    pub custom_mode: u32,
    /// Behave like PX4 (arms in any mode with a position; no mission-change alarm).
    pub px4: bool,
    /// The position estimate is ready (GPS fix, EKF origin, home set).
    pub position_ready: bool,
    /// STATUSTEXTs "Auto mission changed, restarted command" raised so far.
    pub mission_change_alarms: u64,
    /// The mission's RTL item being flown (reported reached at touchdown).
    rtl_item: Option<u16>,
    /// Local ENU position (m) and altitude above home (m).
    pub pos: (f64, f64),
    pub alt: f64,
    pub speed: f64,
    pub heading_deg: f64,
    /// The mission as uploaded (seq 0 = home for ArduPilot).
    pub items: Vec<MissionItem>,
    pub current: u16,
    pub target_alt: f64,
    /// Energy used so far, J, and the present power, W.
    pub energy_j: f64,
    pub power_w: f64,
    pub battery_v: f64,
    /// The battery monitor's filtered current (before its noise and scale), A.
    pub monitor_amps: f64,
    pub monitor: BatteryMonitor,
    armed_on_ground_s: f64,
    turn_left_s: f64,
    /// Seconds still to wait at a waypoint with a hold time (param1).
    hold_left_s: f64,
    turn_power_w: f64,
    leg_factor: f64,
    rng: ChaCha8Rng,
    pub t: f64,
}

/// Extra power while pulling out of a turn, W: a turn's energy is drawn at
/// this rate (so sharper turns take longer), within 0.3..2.5 s.
const TURN_POWER_W: f64 = 1500.0;
const NOMINAL_V: f64 = 22.2;

impl Vehicle {
    pub fn new(
        home: LatLon,
        home_alt_amsl: f64,
        kin: Kinematics,
        truth: TruthModel,
        seed: u64,
    ) -> Self {
        Vehicle {
            frame: LocalFrame::new(home),
            home,
            home_alt_amsl,
            kin,
            truth,
            phase: Phase::Landed,
            armed: false,
            auto_mode: false,
            custom_mode: copter_mode::STABILIZE,
            px4: false,
            position_ready: false,
            mission_change_alarms: 0,
            rtl_item: None,
            pos: (0.0, 0.0),
            alt: 0.0,
            speed: 0.0,
            heading_deg: 0.0,
            items: Vec::new(),
            current: 0,
            target_alt: 10.0,
            energy_j: 0.0,
            power_w: 0.0,
            battery_v: NOMINAL_V,
            monitor_amps: 0.0,
            monitor: BatteryMonitor::default(),
            armed_on_ground_s: 0.0,
            turn_left_s: 0.0,
            hold_left_s: 0.0,
            turn_power_w: 0.0,
            leg_factor: 1.0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            t: 0.0,
        }
    }

    /// Seq 0 of an ArduPilot mission: the vehicle's own home.
    pub fn home_item(&self) -> MissionItem {
        MissionItem {
            command: cmd::NAV_WAYPOINT,
            frame: crate::mission::frame::GLOBAL,
            params: [0.0; 4],
            lat: self.home.lat,
            lon: self.home.lon,
            alt: self.home_alt_amsl,
            autocontinue: true,
        }
    }

    /// The current the battery monitor reports now: lagged, scaled, with
    /// noise `z` (a standard normal draw), never below zero.
    pub fn reported_amps(&self, z: f64) -> f64 {
        (self.monitor_amps * self.monitor.scale + self.monitor.noise_a * z).max(0.0)
    }

    pub fn position(&self) -> LatLon {
        self.frame.to_geo(self.pos.0, self.pos.1)
    }

    fn new_leg(&mut self) {
        let z: f64 = {
            // Box–Muller from the seeded generator.
            let u1: f64 = self.rng.random_range(f64::EPSILON..1.0);
            let u2: f64 = self.rng.random_range(0.0..1.0);
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        self.leg_factor = (1.0 + self.truth.leg_noise * z).max(0.2);
    }

    /// Index of the first navigable item at or after `from` (skipping home and DO commands).
    fn next_nav(&self, from: u16) -> Option<u16> {
        (from..self.items.len() as u16).find(|&i| {
            matches!(
                self.items[i as usize].command,
                cmd::NAV_WAYPOINT | cmd::NAV_TAKEOFF | cmd::NAV_LAND | cmd::NAV_RETURN_TO_LAUNCH
            ) && (i > 0 || self.px4)
        })
    }

    /// Starts the mission at the current item (MISSION_START).
    pub fn start_mission(&mut self, events: &mut Vec<Event>) -> bool {
        // ArduPilot's item 0 is home; PX4's missions start at item 0.
        let first = if self.px4 { 0 } else { 1 };
        if !self.armed || self.items.len() <= first {
            return false;
        }
        if self.phase != Phase::ArmedOnGround {
            // Already flying it in the mission mode: accepted again and
            // nothing changes (ArduCopter: start_or_resume only when not
            // running; PX4 likewise).
            return self.auto_mode;
        }
        self.current = self.current.max(first as u16);
        self.phase = Phase::TakingOff;
        // Without a take-off item PX4 climbs to the first waypoint's altitude.
        match self.items.iter().find(|i| i.command == cmd::NAV_TAKEOFF) {
            Some(to) => self.target_alt = to.alt.max(1.0),
            None => self.target_alt = self.items[first].alt.max(1.0),
        }
        self.new_leg();
        events.push(Event::Text(Severity::Info, "Mission: 1 Takeoff"));
        true
    }

    /// PX4 takes off as soon as it is armed on the ground in AUTO.MISSION
    /// with a mission on board (whichever came first, the arming or the
    /// mode); ArduPilot waits for MISSION_START. True when it started.
    pub fn px4_auto_start(&mut self, events: &mut Vec<Event>) -> bool {
        self.px4
            && self.auto_mode
            && self.phase == Phase::ArmedOnGround
            && self.start_mission(events)
    }

    /// Runs the DO items at the current position of the mission (they act
    /// at once); returns the last one run.
    fn apply_do_commands(&mut self) -> Option<u16> {
        let mut last = None;
        while let Some(it) = self.items.get(self.current as usize) {
            if crate::mav::progress::is_nav(it.command) {
                break;
            }
            if it.command == cmd::DO_CHANGE_SPEED && it.params[1] > 0.0 {
                self.kin.cruise_m_s = it.params[1];
            }
            last = Some(self.current);
            self.current += 1;
        }
        last
    }

    /// A navigation item `seq` is done: the DO items after it run at once
    /// and, as on ArduPilot, only the last item of that burst is reported.
    fn item_done(&mut self, seq: u16, events: &mut Vec<Event>) {
        self.current = seq + 1;
        let last = self.apply_do_commands().unwrap_or(seq);
        events.push(Event::ItemReached(last));
    }

    /// An item was written (ArduPilot writes each uploaded item as it
    /// arrives). While it flies the mission in AUTO, ArduCopter 4.5 then
    /// restarts the current command and says so, CRITICAL, on every port —
    /// for each item but home, whatever it holds (measured on SITL 4.5.7).
    pub fn item_written(&mut self, seq: usize, events: &mut Vec<Event>) {
        if self.px4 || seq == 0 || !(self.auto_mode && self.phase == Phase::Cruising) {
            return;
        }
        self.mission_change_alarms += 1;
        events.push(Event::Text(Severity::Critical, "Auto mission changed, restarted command"));
    }

    /// A mode change; the reasons ArduCopter refuses one with.
    pub fn set_mode(&mut self, custom: u32, auto: bool, rtl: bool) -> Result<(), &'static str> {
        if !self.px4 {
            let needs_position = matches!(
                custom,
                copter_mode::AUTO | copter_mode::GUIDED | copter_mode::LOITER | copter_mode::RTL
            );
            if needs_position && !self.position_ready {
                return Err(match custom {
                    copter_mode::AUTO => "Mode change to AUTO failed: requires position",
                    copter_mode::GUIDED => "Mode change to GUIDED failed: requires position",
                    copter_mode::LOITER => "Mode change to LOITER failed: requires position",
                    _ => "Mode change to RTL failed: requires position",
                });
            }
            let starts_with_takeoff =
                self.items.get(1).is_some_and(|i| i.command == cmd::NAV_TAKEOFF);
            if auto && self.armed && self.alt < 0.5 && !starts_with_takeoff {
                return Err("Auto: Missing Takeoff Cmd");
            }
        }
        self.custom_mode = custom;
        self.auto_mode = auto;
        if rtl && self.alt > 0.5 {
            self.phase = Phase::Returning;
            self.rtl_item = None;
        }
        Ok(())
    }

    fn waypoint_local(&self, seq: u16) -> (f64, f64) {
        let it = &self.items[seq as usize];
        self.frame.to_local(LatLon { lat: it.lat, lon: it.lon })
    }

    /// Exterior angle at waypoint `seq` between the leg into it and out of it, degrees.
    fn turn_at(&self, seq: u16, from: (f64, f64)) -> f64 {
        let here = self.waypoint_local(seq);
        let Some(next) = self.next_nav(seq + 1) else {
            // The mission ends here: the drone stops.
            return 180.0;
        };
        let there = match self.items[next as usize].command {
            cmd::NAV_WAYPOINT | cmd::NAV_LAND => self.waypoint_local(next),
            cmd::NAV_RETURN_TO_LAUNCH => (0.0, 0.0),
            _ => return 180.0,
        };
        crate::energy::exterior_angle_deg(from, here, there)
    }
}
