//! Which mission items the vehicle has passed, from evidence a real
//! ArduCopter gives: MISSION_ITEM_REACHED is coalesced per channel (the
//! take-off's and a waypoint's are lost when a DO item follows at once, and
//! DO items are reported too), and MISSION_CURRENT names the navigation
//! item being flown at its stream rate. Any of them proves every navigation
//! item before it passed; each item is reported passed once, in order, and
//! says whether the autopilot reported it itself.

use crate::mission::MissionItem;

/// One navigation item the vehicle has passed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Passed {
    pub seq: u16,
    pub command: u16,
    /// Its own MISSION_ITEM_REACHED arrived (else it was inferred).
    pub reported: bool,
}

/// Whether a command is one the vehicle navigates to (not a DO or
/// condition item): MAV_CMD numbers up to MAV_CMD_NAV_LAST (95), as
/// ArduPilot's `is_nav_cmd` has it.
pub fn is_nav(command: u16) -> bool {
    command <= 95
}

/// Progress through one mission (as the autopilot numbers it).
#[derive(Clone, Debug, Default)]
pub struct MissionProgress {
    /// Commands by sequence number.
    commands: Vec<u16>,
    /// Items before this sequence number have all been accounted for.
    next: u16,
    /// The first sequence number that can be a navigation item (1 on
    /// ArduPilot, whose seq 0 is home; 0 on PX4).
    first: u16,
}

impl MissionProgress {
    /// A mission about to be flown from its start; `first` is the first
    /// sequence number that is a real item (1 when seq 0 is home).
    pub fn new(items: &[MissionItem], first: u16) -> Self {
        MissionProgress { commands: items.iter().map(|i| i.command).collect(), next: first, first }
    }

    /// The mission changed in flight (an upload that keeps the items
    /// already flown at their sequence numbers): progress is kept.
    pub fn replace_items(&mut self, items: &[MissionItem]) {
        self.commands = items.iter().map(|i| i.command).collect();
    }

    /// Sequence numbers of the navigation items, in order.
    pub fn nav_items(&self) -> Vec<u16> {
        (self.first..u16::try_from(self.commands.len()).unwrap_or(u16::MAX))
            .filter(|&s| is_nav(self.commands[s as usize]))
            .collect()
    }

    /// Every navigation item is behind the vehicle.
    pub fn complete(&self) -> bool {
        usize::from(self.next) >= self.commands.len()
    }

    /// Everything but a final LAND or RTL is behind the vehicle: at
    /// touchdown that one is done too (ArduPilot reports no REACHED for a
    /// final LAND).
    pub fn complete_on_landing(&self) -> bool {
        let left: Vec<u16> = self.nav_items().into_iter().filter(|&s| s >= self.next).collect();
        match left.as_slice() {
            [] => true,
            [only] => matches!(
                self.commands[*only as usize],
                crate::mission::cmd::NAV_LAND | crate::mission::cmd::NAV_RETURN_TO_LAUNCH
            ),
            _ => false,
        }
    }

    /// Carries on from item `next` (what an earlier process had seen passed).
    pub fn skip_to(&mut self, next: u16) {
        self.next = self.next.max(next);
    }

    /// The next item not yet passed.
    pub fn next_item(&self) -> u16 {
        self.next
    }

    fn pass_until(&mut self, end: u16, reported: Option<u16>) -> Vec<Passed> {
        let mut out = Vec::new();
        let end = end.min(u16::try_from(self.commands.len()).unwrap_or(u16::MAX));
        while self.next < end {
            let seq = self.next;
            let command = self.commands[seq as usize];
            if is_nav(command) {
                out.push(Passed { seq, command, reported: reported == Some(seq) });
            }
            self.next += 1;
        }
        out
    }

    /// MISSION_ITEM_REACHED `seq`: it and every item before it are passed.
    pub fn reached(&mut self, seq: u16) -> Vec<Passed> {
        if seq < self.first {
            return Vec::new();
        }
        self.pass_until(seq.saturating_add(1), Some(seq))
    }

    /// MISSION_CURRENT `seq`: every item before it is passed. (After the
    /// last item ArduPilot reports 0: that is no step back.)
    pub fn current(&mut self, seq: u16) -> Vec<Passed> {
        self.pass_until(seq, None)
    }
}

#[cfg(test)]
#[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // test data
mod tests {
    use super::*;
    use crate::area::LatLon;
    use crate::mission::{Mission, MissionSettings, cmd};

    #[test]
    fn coalesced_reports_still_pass_every_item_once_in_order() {
        let home = LatLon { lat: 43.0, lon: -78.79 };
        let wps = [LatLon { lat: 43.0001, lon: -78.79 }, LatLon { lat: 43.0001, lon: -78.7899 }];
        let m = Mission::survey(home, &wps, &MissionSettings::default());
        // As ArduPilot numbers it: 0 home, then the mission's items.
        let mut items = vec![m.items[0]];
        items.extend_from_slice(&m.items);
        let mut p = MissionProgress::new(&items, 1);
        let navs = p.nav_items();
        assert!(!navs.is_empty());
        // The take-off's REACHED is overwritten by the DO item right after it.
        let first_do = items.iter().position(|i| i.command == cmd::DO_CHANGE_SPEED).unwrap() as u16;
        let got = p.reached(first_do);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].command, cmd::NAV_TAKEOFF);
        assert!(!got[0].reported);
        // A repeat, or an older report, passes nothing.
        assert!(p.reached(first_do).is_empty());
        assert!(p.reached(1).is_empty());
        // MISSION_CURRENT naming a later waypoint passes the ones before it.
        let last_wp = items.iter().rposition(|i| i.command == cmd::NAV_WAYPOINT).unwrap() as u16;
        let got = p.current(last_wp);
        assert!(got.iter().all(|x| x.command == cmd::NAV_WAYPOINT && !x.reported));
        let got = p.reached(last_wp);
        assert_eq!(got, vec![Passed { seq: last_wp, command: cmd::NAV_WAYPOINT, reported: true }]);
        assert!(!p.complete());
        // ArduPilot reports the final RTL at touchdown, then current 0.
        assert_eq!(p.reached(items.len() as u16 - 1).len(), 1);
        assert!(p.current(0).is_empty());
        assert!(p.complete());
    }
}
