//! The mission protocol as the autopilot serves it: uploads (MISSION_ITEM_INT
//! and the legacy MISSION_ITEM), downloads, clear, the current item.

use super::*;

#[allow(deprecated)]
impl Session {
    pub(super) fn mission_type() -> apm::MavMissionType {
        apm::MavMissionType::MAV_MISSION_TYPE_MISSION
    }

    pub(super) fn mission_ack(&self, r: apm::MavMissionResult) {
        self.send(MavMessage::MISSION_ACK(apm::MISSION_ACK_DATA {
            target_system: self.client.0,
            target_component: self.client.1,
            mavtype: r,
            mission_type: Self::mission_type(),
            opaque_id: 0,
        }));
    }

    pub(super) fn request(&self, seq: u16) {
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

    pub(super) fn item(&self, seq: u16) -> Option<MavMessage> {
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

    /// One uploaded item (MISSION_ITEM_INT, or a legacy item converted).
    pub(super) fn receive_item(&mut self, m: &apm::MISSION_ITEM_INT_DATA) {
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
                // Item 0 is home: the vehicle keeps its own. Commands
                // without a position are kept (and given back) in frame 0,
                // as ArduPilot's storage does.
                let item = if seq == 0 {
                    v.home_item()
                } else if crate::mav::mission::carries_position(item.command) {
                    item
                } else {
                    crate::mission::MissionItem { frame: crate::mission::frame::GLOBAL, ..item }
                };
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

    pub(super) fn upload_timeouts(&mut self) {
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

    pub(super) fn mission_current(&self) -> MavMessage {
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

    pub(super) fn current(&self) {
        self.send(self.mission_current());
    }

    /// MISSION_COUNT: an empty mission clears at once; otherwise the upload
    /// begins with a request for item 0 (ArduPilot cuts its mission to the
    /// new length at once and then writes each item as it arrives).
    fn begin_upload(&mut self, count: u16) {
        if count == 0 {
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
            let n = usize::from(count);
            if v.items.len() > n {
                v.items.truncate(n);
            }
        }
        self.receiving = Some(Receiving {
            count,
            next: 0,
            items: Vec::new(),
            asked_at: Instant::now(),
            asks: 1,
        });
        self.request(0);
    }

    /// MISSION_CLEAR_ALL: refused while flying AUTO, as ArduCopter does.
    fn clear_all(&mut self) {
        let flying = self.shared.vehicle.lock().map(|v| v.armed && v.auto_mode).unwrap_or(false);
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

    /// The mission protocol's messages (uploads, downloads, clear, current).
    pub(super) fn handle_mission(&mut self, msg: &MavMessage) {
        match msg {
            MavMessage::MISSION_COUNT(c) if c.mission_type == Self::mission_type() => {
                self.begin_upload(c.count)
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
                self.clear_all()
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
}

/// A legacy MISSION_ITEM as MISSION_ITEM_INT: positions of global frames in
/// degrees × 10⁷, other frames' x and y as they are. (Deprecated in MAVLink,
/// still sent by MAVProxy and older ground stations.)
#[allow(deprecated)]
pub(super) fn legacy_item(m: &apm::MISSION_ITEM_DATA) -> apm::MISSION_ITEM_INT_DATA {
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
