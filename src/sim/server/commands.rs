//! Commands (COMMAND_LONG) as ArduCopter and PX4 answer them: arming,
//! modes, mission start, current item, RTL, message intervals and requests.

use super::*;

#[allow(deprecated)]
impl Session {
    pub(super) fn command(&mut self, c: &apm::COMMAND_LONG_DATA) {
        use apm::MavCmd as C;
        use apm::MavResult as R;
        self.shared.advance();
        match c.command {
            C::MAV_CMD_COMPONENT_ARM_DISARM => {
                let arm = c.param1 > 0.5;
                self.change_vehicle(c.command, |v| if arm { v.arm() } else { v.disarm() });
            }
            C::MAV_CMD_DO_SET_MODE => {
                let (custom, auto, rtl) = self.mode_of(c.param2, c.param3);
                self.change_vehicle(c.command, |v| v.set_mode(custom, auto, rtl));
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
            C::MAV_CMD_DO_SET_MISSION_CURRENT => self.set_mission_current(c),
            C::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                let px4 = self.shared.cfg.flavour == Autopilot::Px4;
                let custom = if px4 { (4 << 16) | (5 << 24) } else { copter_mode::RTL };
                let r = self.shared.vehicle.lock().map(|mut v| v.set_mode(custom, false, true));
                self.answer(c.command, r.unwrap_or(Err("internal error")));
            }
            C::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_message_interval(c),
            C::MAV_CMD_REQUEST_MESSAGE => {
                let now = self.shared.clock.now();
                match self.telemetry(c.param1 as u32, now) {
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

    /// Arming, disarming or a mode change: answered (with the reason when
    /// refused); once done, PX4 may start its mission (armed in MISSION).
    fn change_vehicle(
        &mut self,
        command: apm::MavCmd,
        change: impl FnOnce(&mut crate::sim::physics::Vehicle) -> Result<(), &'static str>,
    ) {
        let mut events = Vec::new();
        let r = self.shared.vehicle.lock().map(|mut v| {
            let r = change(&mut v);
            if r.is_ok() {
                v.px4_auto_start(&mut events);
            }
            r
        });
        self.answer(command, r.unwrap_or(Err("internal error")));
        for e in events {
            self.event(e);
        }
    }

    /// DO_SET_MODE's parameters as (custom mode, is AUTO/MISSION, is RTL):
    /// ArduCopter's mode number, or PX4's main and sub mode.
    fn mode_of(&self, param2: f32, param3: f32) -> (u32, bool, bool) {
        if self.shared.cfg.flavour == Autopilot::Px4 {
            let (main, sub) = (param2 as u32, param3 as u32);
            ((main << 16) | (sub << 24), main == 4 && sub == 4, main == 4 && sub == 5)
        } else {
            let m = param2 as u32;
            (m, m == 3, m == 6)
        }
    }

    fn set_mission_current(&mut self, c: &apm::COMMAND_LONG_DATA) {
        use apm::MavResult as R;
        let seq = c.param1 as usize;
        let ok = self
            .shared
            .vehicle
            .lock()
            .map(|mut v| {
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

    /// As ArduCopter 4.5.7 SITL answers: a message it cannot send is
    /// DENIED, -1 stops it, 0 is its default rate (here 1 Hz).
    fn set_message_interval(&mut self, c: &apm::COMMAND_LONG_DATA) {
        use apm::MavResult as R;
        let id = c.param1 as u32;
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

    /// COMMAND_ACK, and when refused the reason after it (as ArduPilot sends them).
    pub(super) fn answer(&self, command: apm::MavCmd, r: Result<(), &'static str>) {
        match r {
            Ok(()) => self.ack(command, apm::MavResult::MAV_RESULT_ACCEPTED),
            Err(why) => {
                self.ack(command, apm::MavResult::MAV_RESULT_FAILED);
                self.text_at(apm::MavSeverity::MAV_SEVERITY_CRITICAL, why);
            }
        }
    }

    /// The older SET_MODE message (Mission Planner, DroneKit): taken as
    /// DO_SET_MODE, and answered with its COMMAND_ACK as ArduPilot does.
    pub(super) fn set_mode_message(&mut self, m: &apm::SET_MODE_DATA) {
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
}
