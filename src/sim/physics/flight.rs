//! The simulated copter's motion through its phases (on the ground, taking
//! off, cruising the mission, returning, landing) and the power each step
//! draws; arming and disarming as ArduCopter allows them.

use super::{Event, Severity};
use super::{NOMINAL_V, Phase, TURN_POWER_W, Vehicle, copter_mode};
use crate::mission::{MissionItem, cmd};

impl Vehicle {
    /// Advances the vehicle by `dt` seconds: its phase's motion, then the
    /// power it draws.
    pub fn step(&mut self, dt: f64, events: &mut Vec<Event>) {
        self.t += dt;
        let mut p_motion = 0.0;
        match self.phase {
            Phase::Landed => {}
            Phase::ArmedOnGround => self.wait_on_ground(dt, events),
            Phase::TakingOff => p_motion = self.climb(dt, events),
            Phase::Cruising if !self.auto_mode => p_motion = self.brake_to_hover(dt),
            Phase::Cruising if self.hold_left_s > 0.0 => {
                // A waypoint's hold time (NAV_WAYPOINT param1): hover in place.
                self.speed = 0.0;
                self.hold_left_s -= dt;
            }
            Phase::Cruising => {
                if !self.fly_mission(dt, events, &mut p_motion) {
                    return;
                }
            }
            Phase::Returning => {
                if self.fly_towards((0.0, 0.0), 0.0, dt, &mut p_motion) {
                    self.phase = Phase::Landing;
                }
            }
            Phase::Landing => p_motion = self.descend(dt, events),
        }
        self.draw_power(p_motion, dt);
    }

    /// Armed on the ground: ArduCopter disarms after 10 s without a take-off.
    fn wait_on_ground(&mut self, dt: f64, events: &mut Vec<Event>) {
        self.armed_on_ground_s += dt;
        if self.armed_on_ground_s > 10.0 {
            self.armed = false;
            self.phase = Phase::Landed;
            events.push(Event::Text(Severity::Info, "Disarming motors"));
            events.push(Event::Disarmed);
        }
    }

    /// Climbs to the take-off altitude; the motion power, W.
    fn climb(&mut self, dt: f64, events: &mut Vec<Event>) -> f64 {
        let climb = self.kin.climb_m_s.min((self.target_alt - self.alt) / dt.max(1e-9));
        self.alt += climb * dt;
        let p = 1000.0 * self.truth.lambda_kj_per_m * climb * self.leg_factor;
        if self.alt >= self.target_alt - 0.05 {
            self.alt = self.target_alt;
            // The takeoff item is reached; move on.
            if let Some(to) = self.items.iter().position(|i| i.command == cmd::NAV_TAKEOFF) {
                self.item_done(to as u16, events);
            }
            self.phase = Phase::Cruising;
            self.new_leg();
        }
        p
    }

    /// LOITER/HOLD: brakes to a stop and hovers where it is; the motion power, W.
    fn brake_to_hover(&mut self, dt: f64) -> f64 {
        self.speed = (self.speed - 2.0 * self.kin.accel_m_s2 * dt).max(0.0);
        let h = self.heading_deg.to_radians();
        self.pos.0 += self.speed * dt * h.sin();
        self.pos.1 += self.speed * dt * h.cos();
        1000.0 * self.truth.lambda_kj_per_m * self.speed * self.leg_factor
    }

    /// Flies the mission's current navigation item; false when there is none
    /// left (the vehicle returns, and this step draws no power).
    fn fly_mission(&mut self, dt: f64, events: &mut Vec<Event>, p: &mut f64) -> bool {
        self.apply_do_commands();
        let Some(seq) = self.next_nav(self.current) else {
            self.phase = Phase::Returning;
            return false;
        };
        self.current = seq;
        let it = self.items[seq as usize];
        match it.command {
            cmd::NAV_RETURN_TO_LAUNCH => {
                self.phase = Phase::Returning;
                self.rtl_item = Some(seq);
            }
            cmd::NAV_LAND => {
                let target = self.waypoint_local(seq);
                if self.fly_towards(target, 0.0, dt, p) {
                    self.phase = Phase::Landing;
                }
            }
            _ => self.fly_waypoint(seq, &it, dt, events, p),
        }
        true
    }

    /// Flies towards waypoint `seq`, slowing into the turn after it; on
    /// arrival the turn's energy is drawn as the drone pulls out of it.
    fn fly_waypoint(
        &mut self,
        seq: u16,
        it: &MissionItem,
        dt: f64,
        events: &mut Vec<Event>,
        p: &mut f64,
    ) {
        let target = self.waypoint_local(seq);
        let turn = self.turn_at(seq, self.pos);
        let hold = if it.params[0].is_finite() { it.params[0].max(0.0) } else { 0.0 };
        let corner = if hold > 0.0 {
            0.0
        } else {
            self.kin.cruise_m_s * (1.0 - (1.0 - self.kin.u_turn_share) * turn / 180.0)
        };
        if self.fly_towards(target, corner, dt, p) {
            self.item_done(seq, events);
            self.new_leg();
            let turn_j = 1000.0 * self.truth.gamma_kj_per_deg * turn * self.leg_factor;
            self.turn_left_s = (turn_j / TURN_POWER_W).clamp(0.3, 2.5);
            self.turn_power_w = turn_j / self.turn_left_s;
            self.hold_left_s = hold;
        }
    }

    /// Descends to touchdown; the motion power, W.
    fn descend(&mut self, dt: f64, events: &mut Vec<Event>) -> f64 {
        let d = self.kin.climb_m_s.min(self.alt / dt.max(1e-9));
        self.alt -= d * dt;
        let p = 1000.0 * self.truth.lambda_kj_per_m * d * self.leg_factor;
        if self.alt <= 0.02 {
            self.alt = 0.0;
            self.speed = 0.0;
            self.armed = false;
            self.phase = Phase::Landed;
            // ArduCopter reports a mission's RTL item at touchdown
            // (a final LAND is not reported) and then item 0.
            if let Some(rtl) = self.rtl_item.take() {
                events.push(Event::ItemReached(rtl));
            }
            self.current = 0;
            events.push(Event::Text(Severity::Info, "Disarming motors"));
            events.push(Event::Disarmed);
        }
        p
    }

    /// Adds the turn and idle power to the motion's, integrates the energy
    /// and updates the battery voltage and the monitor's filtered current.
    fn draw_power(&mut self, p_motion: f64, dt: f64) {
        let mut p = p_motion;
        if self.turn_left_s > 0.0 {
            let share = dt.min(self.turn_left_s);
            p += self.turn_power_w * share / dt.max(1e-9);
            self.turn_left_s -= share;
        }
        if self.armed {
            p += self.truth.idle_w;
        }
        self.power_w = p;
        self.energy_j += p * dt;
        // A simple battery: 6S sagging a little with load.
        self.battery_v = NOMINAL_V - p / 2000.0;
        let amps = p / self.battery_v.max(1.0);
        let k = if self.monitor.lag_s > 0.0 { (dt / self.monitor.lag_s).min(1.0) } else { 1.0 };
        self.monitor_amps += k * (amps - self.monitor_amps);
    }

    /// Moves towards `target` at up to cruise speed, arriving at `arrive_speed`;
    /// true when within the acceptance radius.
    fn fly_towards(&mut self, target: (f64, f64), arrive_speed: f64, dt: f64, p: &mut f64) -> bool {
        let (dx, dy) = (target.0 - self.pos.0, target.1 - self.pos.1);
        let dist = dx.hypot(dy);
        if dist <= self.kin.accept_m {
            return true;
        }
        // Braking so as to reach the corner speed at the waypoint.
        let brake = (arrive_speed * arrive_speed
            + 2.0 * self.kin.accel_m_s2 * (dist - self.kin.accept_m).max(0.0))
        .sqrt();
        let want = self.kin.cruise_m_s.min(brake);
        let dv =
            (want - self.speed).clamp(-self.kin.accel_m_s2 * dt * 2.0, self.kin.accel_m_s2 * dt);
        self.speed = (self.speed + dv).max(0.3);
        let step = (self.speed * dt).min(dist);
        self.pos.0 += dx / dist * step;
        self.pos.1 += dy / dist * step;
        self.heading_deg = dx.atan2(dy).to_degrees().rem_euclid(360.0);
        *p += 1000.0 * self.truth.lambda_kj_per_m * step / dt.max(1e-9) * self.leg_factor;
        dist - step <= self.kin.accept_m
    }

    /// Arms as ArduCopter does: STABILIZE without a position (it boots in
    /// it), GUIDED and LOITER only with one, AUTO not at all (PX4: any mode
    /// once the position is ready).
    pub fn arm(&mut self) -> Result<(), &'static str> {
        if self.px4 || self.custom_mode != copter_mode::STABILIZE {
            if !self.px4 && self.auto_mode {
                return Err("Arm: AUTO mode not armable");
            }
            if !self.position_ready {
                return Err("PreArm: Need Position Estimate");
            }
        }
        if self.phase == Phase::Landed {
            self.armed = true;
            self.phase = Phase::ArmedOnGround;
            self.armed_on_ground_s = 0.0;
            self.pos = (0.0, 0.0);
            self.alt = 0.0;
        }
        Ok(())
    }

    pub fn disarm(&mut self) -> Result<(), &'static str> {
        if self.alt > 0.5 {
            return Err("Disarm refused: flying");
        }
        self.armed = false;
        self.phase = Phase::Landed;
        Ok(())
    }
}
