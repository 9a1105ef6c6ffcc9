//! The monitor's view of mission progress: positions in local metres, the
//! navigation items passed (in order, whichever message proved them), the
//! covered-cell mask the replanner reads.

use super::super::coverage::Coverage;
use super::super::ingest::ToIngest;
use super::super::shared::CoverageView;
use super::Monitor;
use super::legs::{LegEvent, leg_event};
use crate::area::{LatLon, LocalFrame};
use crate::mav::dialect as apm;
use crate::mav::progress::Passed;
use std::sync::Arc;

impl Monitor {
    pub(super) fn on_position(&mut self, g: &apm::GLOBAL_POSITION_INT_DATA) {
        if self.last_pos_ms == Some(g.time_boot_ms) {
            return;
        }
        self.last_pos_ms = Some(g.time_boot_ms);
        let p = LatLon { lat: f64::from(g.lat) / 1e7, lon: f64::from(g.lon) / 1e7 };
        if self.frame.is_none() {
            self.frame = Some(LocalFrame::new(p));
        }
        let Some(pos) = self.local(p) else { return };
        let t = self.boot_clock.map(g.time_boot_ms, self.now());
        self.last_pos_at = Some(t);
        if self.armed == Some(true) {
            self.send(ToIngest::Position { t, pos, alt_m: f64::from(g.relative_alt) / 1000.0 });
        }
        // Coverage, over the assignment's cells, at survey height.
        let assignment = self.p.assignment.borrow().clone();
        let Some((version, a)) = assignment else { return };
        let cov = match &mut self.coverage {
            Some((v, c)) if *v == version => c,
            _ => {
                self.coverage = Some((version, Coverage::new(&a.grid, &a.region)));
                match &mut self.coverage {
                    Some((_, c)) => c,
                    None => return,
                }
            }
        };
        let flying =
            self.armed == Some(true) && f64::from(g.relative_alt) / 1000.0 >= self.p.min_alt_m;
        if !flying {
            cov.lift();
            return;
        }
        if cov.observe(&a.grid, pos) > 0 {
            self.publish_coverage();
        }
    }

    pub(super) fn publish_coverage(&self) {
        let mut view = match &self.coverage {
            Some((v, c)) => CoverageView {
                mask: Arc::new(c.mask().to_vec()),
                count: c.count(),
                assignment_version: *v,
                mission_next: None,
            },
            None => CoverageView::default(),
        };
        view.mission_next = self.progress.as_ref().map(|p| p.next_item());
        self.p.coverage.send_replace(view);
    }

    /// The mission changed (downloaded at arming, or replanned): progress
    /// goes on over the new items (a continuation keeps what was flown at
    /// its sequence numbers).
    pub(super) fn sync_mission(&mut self) {
        let km = self.p.mission.borrow().clone();
        if km.version == self.mission_version {
            return;
        }
        self.mission_version = km.version;
        if let Some(p) = self.progress.as_mut() {
            p.replace_items(&km.items);
        }
    }

    fn vehicle_local(&self) -> Option<(f64, f64)> {
        let p = self.p.link.telemetry().borrow().position?;
        self.local(LatLon { lat: p.lat, lon: p.lon })
    }

    pub(super) fn on_reached(&mut self, seq: u16) {
        let known = self.progress.as_ref().is_some_and(|p| !p.nav_items().is_empty());
        if known {
            if let Some(p) = self.progress.as_mut() {
                let passed = p.reached(seq);
                self.on_passed(&passed);
            }
            return;
        }
        // The mission is not known (not downloaded yet): the first report
        // is the take-off, every other one a waypoint where the vehicle is.
        let t = self.event_time();
        let takeoff = self.reached_this_flight == 0;
        self.reached_this_flight += 1;
        if let Some(pos) = self.vehicle_local() {
            self.send(ToIngest::Reached { t, seq, pos, takeoff });
        }
    }

    /// Navigation items passed: the take-off starts the legs, each waypoint
    /// ends one (at its own position), anything else (RTL, LAND) ends them.
    pub(super) fn on_passed(&mut self, passed: &[Passed]) {
        if passed.is_empty() {
            return;
        }
        let t = self.event_time();
        let items = self.p.mission.borrow().items.clone();
        for p in passed {
            self.reached_this_flight += 1;
            let item = items.get(usize::from(p.seq)).copied();
            match leg_event(item.as_ref(), self.vehicle_local(), |q| self.local(q)) {
                Some(LegEvent::Start(pos)) => {
                    self.send(ToIngest::Reached { t, seq: p.seq, pos, takeoff: true })
                }
                Some(LegEvent::Waypoint(pos)) => {
                    self.send(ToIngest::Reached { t, seq: p.seq, pos, takeoff: false })
                }
                Some(LegEvent::End) => self.send(ToIngest::MissionEnd { t }),
                None => {}
            }
        }
        self.publish_coverage();
    }
}
