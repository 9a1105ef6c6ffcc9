//! Cuts a flight into legs between consecutive MISSION_ITEM_REACHED events:
//! each leg's energy (from the running energy integral, interpolated at the
//! leg's ends), its flown distance (a horizontal odometer over the reported
//! positions), the exterior turn at its start waypoint (from the positions
//! of the waypoints actually reached, so it stays right across in-flight
//! mission changes), duration and speed.
//!
//! **Where a leg ends.** MISSION_ITEM_REACHED carries no time, and it may be
//! read late or ahead of the positions around it. So the end of a leg is
//! placed at the vehicle's closest approach to the reached waypoint along
//! the position track (positions carry the autopilot's own timestamps, see
//! `boot_clock`), time and odometer interpolated there. The vehicle itself
//! cuts the corner inside its acceptance radius, so the track — not the
//! waypoint — is the distance flown. Only when no track passes within
//! [`MATCH_M`] of the waypoint (no positions) is the event's receipt time
//! used.
//!
//! Two more records frame the legs: `climb`, from the first sample of the
//! flight (arming) to the end of the take-off, and `landing`, from the last
//! waypoint to the end of the flight (RTL or LAND and the descent), each
//! with its height change — the energy the paper's model leaves out, which
//! a prediction of a whole flight needs.
//!
//! Legs that cannot be trusted are kept but tagged and left out of fits:
//! `replan` (the mission changed during the leg), `gap` (samples were lost,
//! the sampler stalled, or no position came for over [`TRACK_HOLE_US`] and
//! four usual intervals: the track across the hole is a chord, and where
//! the vehicle passed a waypoint in it is unknown),
//! `short` (start and end coincide), `takeoff` (the first leg after the
//! take-off item, or after a waypoint right above the take-off point: it
//! starts from a hover and carries the end of the climb). The climb to the first waypoint's
//! altitude and the return home are not legs.

use crate::energy::exterior_angle_deg;
use crate::store::{EnergySource, SegmentRecord};
use std::collections::VecDeque;

/// Whether a stored segment may be used to fit λ and γ.
pub fn usable_for_fit(s: &SegmentRecord) -> bool {
    match &s.tag {
        None => true,
        Some(t) => t.starts_with("cal"),
    }
}

/// One reported position with the odometer reading there.
#[derive(Clone, Copy, Debug)]
struct TrackPoint {
    t_us: u64,
    pos: (f64, f64),
    odo_m: f64,
    /// Height above home, m (NaN when not reported).
    alt_m: f64,
}

/// Where a reached event was placed on the track.
#[derive(Clone, Copy, Debug)]
struct Fix {
    t_us: u64,
    odo_m: f64,
}

/// A reached waypoint whose energy is known.
#[derive(Clone, Copy, Debug)]
struct Mark {
    seq: Option<u16>,
    t_us: u64,
    energy_kj: f64,
    odo_m: f64,
    pos: (f64, f64),
    /// The waypoint reached before this one (for the turn), if it belongs to the same chain.
    prev: Option<(f64, f64)>,
    takeoff: bool,
    /// Still hovering where the take-off ended (a waypoint right above the
    /// take-off point): the leg from here starts from a standstill too.
    at_takeoff: bool,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    seq: Option<u16>,
    /// When the event was received.
    t_us: u64,
    pos: (f64, f64),
    takeoff: bool,
    /// The mission's end (RTL or LAND passed): the legs stop here.
    end: bool,
}

/// The segmenter of one flight.
#[derive(Default)]
pub struct Segmenter {
    /// (t, cumulative kJ) of recent samples.
    energy: VecDeque<(u64, f64)>,
    odo_m: f64,
    track: VecDeque<TrackPoint>,
    pending: VecDeque<Pending>,
    last: Option<Mark>,
    changes: Vec<u64>,
    gaps: Vec<u64>,
    /// Stretches of the track without positions (from, to).
    holes: Vec<(u64, u64)>,
    /// The usual time between positions (a running mean), µs.
    position_interval_us: f64,
    /// Energy source changes (time, source), oldest first.
    sources: VecDeque<(u64, EnergySource)>,
    next_seq: u32,
    /// The flight's first energy sample (time, kJ) and whether its climb was recorded.
    start: Option<(u64, f64)>,
    climb_done: bool,
    /// The last waypoint before the mission's end: the landing starts there.
    landing_from: Option<Mark>,
    /// Tag for the legs flown (e.g. a calibration pattern name).
    pub tag: Option<String>,
    /// Tags of particular legs, by the sequence numbers of the waypoints
    /// they join (a calibration flight's leg table); these win over `tag`.
    pub leg_tags: Option<std::sync::Arc<std::collections::HashMap<(u16, u16), String>>>,
}

const KEEP_US: u64 = 120_000_000;
const MAX_PENDING: usize = 256;
const MAX_TRACK: usize = 256;
/// Turns smaller than this (degrees) are recorded as straight on.
pub const MIN_TURN_DEG: f64 = 0.5;
/// A waypoint is placed on the track only where the track passes this close (m).
pub const MATCH_M: f64 = 3.0;
/// The closest approach is looked for this far before the event's receipt.
const LOOKBACK_US: u64 = 3_000_000;
/// Positions stamped this much after an event's receipt may still place it
/// (the two clocks are matched only to within the link's latency).
const AFTER_EVENT_US: u64 = 250_000;
/// Positions further apart than this leave a hole in the track: ten
/// periods of the 10 Hz stream the daemon asks for, five of PX4's 5 Hz —
/// or four of the usual intervals, on a link that streams them slower.
pub const TRACK_HOLE_US: u64 = 1_000_000;
/// Without a position after an event for this long, the receipt time is used.
const POSITION_WAIT_US: u64 = 2_000_000;

impl Segmenter {
    pub fn new() -> Self {
        Self::default()
    }

    /// One sample of the running energy integral.
    pub fn energy(&mut self, t_us: u64, cumulative_kj: f64) {
        if self.energy.back().is_some_and(|&(t, _)| t_us <= t) {
            return;
        }
        self.energy.push_back((t_us, cumulative_kj));
        if self.start.is_none() {
            self.start = Some((t_us, cumulative_kj));
        }
        let oldest_needed = self.pending.front().map_or(t_us, |p| p.t_us);
        let cutoff = oldest_needed.min(t_us).saturating_sub(KEEP_US);
        while self.energy.len() > 2 && self.energy.front().is_some_and(|&(t, _)| t < cutoff) {
            self.energy.pop_front();
        }
    }

    /// A horizontal position (local metres) the autopilot reported for `t_us`.
    pub fn position(&mut self, t_us: u64, pos: (f64, f64)) {
        self.position_alt(t_us, pos, f64::NAN);
    }

    /// [`Segmenter::position`] with the height above home (m).
    pub fn position_alt(&mut self, t_us: u64, pos: (f64, f64), alt_m: f64) {
        if let Some(last) = self.track.back() {
            if t_us <= last.t_us {
                return;
            }
            self.odo_m += (pos.0 - last.pos.0).hypot(pos.1 - last.pos.1);
            let dt = (t_us - last.t_us) as f64;
            let usual = self.position_interval_us;
            if usual > 0.0 && dt > (TRACK_HOLE_US as f64).max(4.0 * usual) {
                self.holes.push((last.t_us, t_us));
            } else {
                let mean = &mut self.position_interval_us;
                *mean = if *mean > 0.0 { 0.9 * *mean + 0.1 * dt } else { dt };
            }
        }
        self.track.push_back(TrackPoint { t_us, pos, odo_m: self.odo_m, alt_m });
        if self.track.len() > MAX_TRACK {
            self.track.pop_front();
        }
    }

    /// A waypoint was reported reached; the event arrived at `t_us`; `pos`
    /// is the waypoint's position (for the take-off item, the vehicle's).
    pub fn reached(&mut self, t_us: u64, pos: (f64, f64), takeoff: bool) {
        self.reached_item(t_us, None, pos, takeoff);
    }

    /// [`Segmenter::reached`] for mission item `seq`, so that the leg table can tag the leg.
    pub fn reached_item(&mut self, t_us: u64, seq: Option<u16>, pos: (f64, f64), takeoff: bool) {
        if takeoff {
            // The climb is not a leg: start counting from here.
            self.last = None;
            self.pending.clear();
        }
        if self.pending.len() >= MAX_PENDING {
            self.pending.pop_front();
        }
        self.pending.push_back(Pending { seq, t_us, pos, takeoff, end: false });
    }

    /// The mission ended (its RTL or LAND was passed) at `t_us`: no more
    /// legs; the landing is recorded from the last waypoint at [`Segmenter::finish`].
    pub fn end_of_mission(&mut self, t_us: u64) {
        self.pending.push_back(Pending {
            seq: None,
            t_us,
            pos: (0.0, 0.0),
            takeoff: false,
            end: true,
        });
    }

    /// The height above home at `t_us`, from the track (NaN when unknown).
    fn alt_at(&self, t_us: u64) -> f64 {
        let k = self.track.partition_point(|p| p.t_us <= t_us);
        let pick = |i: usize| self.track.get(i).map_or(f64::NAN, |p| p.alt_m);
        match k {
            0 => pick(0),
            k if k >= self.track.len() => pick(self.track.len() - 1),
            k => {
                let (a, b) = (self.track[k - 1], self.track[k]);
                let f = (t_us - a.t_us) as f64 / (b.t_us - a.t_us).max(1) as f64;
                a.alt_m + f * (b.alt_m - a.alt_m)
            }
        }
    }

    /// A record between two moments: the climb or the landing.
    fn phase(
        &mut self,
        tag: &str,
        from: (u64, f64, f64),
        to: (u64, f64, f64),
        alt: (f64, f64),
    ) -> SegmentRecord {
        self.next_seq += 1;
        let dt = to.0.saturating_sub(from.0) as f64 / 1e6;
        let climb = alt.1 - alt.0;
        SegmentRecord {
            seq: self.next_seq,
            t_start_us: from.0,
            t_end_us: to.0,
            energy_kj: to.1 - from.1,
            distance_m: (to.2 - from.2).max(0.0),
            turn_deg: 0.0,
            speed_m_s: if dt > 0.0 { (to.2 - from.2).max(0.0) / dt } else { 0.0 },
            tag: Some(tag.to_string()),
            source: self.source_at(to.0),
            climb_m: climb.is_finite().then_some(climb),
        }
    }

    /// The flight ended: the legs still waiting, then the landing (from
    /// the last waypoint to the last sample).
    pub fn finish(&mut self) -> Vec<SegmentRecord> {
        let mut out = self.poll();
        let from = self.landing_from.take().or(self.last.take());
        let (Some(m), Some(&(t_end, e_end))) = (from, self.energy.back()) else { return out };
        if t_end > m.t_us {
            let (a0, a1) = (self.alt_at(m.t_us), self.alt_at(t_end));
            let odo = self.odo_at(t_end);
            out.push(self.phase(
                "landing",
                (m.t_us, m.energy_kj, m.odo_m),
                (t_end, e_end, odo),
                (a0, a1),
            ));
        }
        out
    }

    /// The odometer at `t_us`, interpolated along the track.
    fn odo_at(&self, t_us: u64) -> f64 {
        let Some(last) = self.track.back() else { return self.odo_m };
        if t_us >= last.t_us {
            return last.odo_m;
        }
        match self.track.iter().position(|p| p.t_us >= t_us) {
            Some(k) if k > 0 => {
                let (a, b) = (self.track[k - 1], self.track[k]);
                let f = (t_us - a.t_us) as f64 / (b.t_us - a.t_us).max(1) as f64;
                a.odo_m + f * (b.odo_m - a.odo_m)
            }
            _ => self.track[0].odo_m,
        }
    }

    /// Places a pending event on the track; `None` while positions after it may still come.
    fn locate(&self, p: &Pending) -> Option<Fix> {
        let fallback = Fix { t_us: p.t_us, odo_m: self.odo_at(p.t_us) };
        if p.takeoff {
            return Some(fallback);
        }
        let newest_pos = self.track.back().map_or(0, |q| q.t_us);
        let newest_energy = self.energy.back().map_or(0, |e| e.0);
        if newest_pos < p.t_us {
            return (newest_energy >= p.t_us + POSITION_WAIT_US).then_some(fallback);
        }
        // Not before the previous waypoint: a waypoint straight above the
        // take-off point is passed by the whole climb, but reached after it.
        let from = p.t_us.saturating_sub(LOOKBACK_US).max(self.last.map_or(0, |m| m.t_us));
        let mut best: Option<(f64, usize, f64)> = None; // (distance, index, fraction)
        for k in 0..self.track.len().saturating_sub(1) {
            let (a, b) = (self.track[k], self.track[k + 1]);
            if b.t_us < from {
                continue;
            }
            if a.t_us > p.t_us + AFTER_EVENT_US {
                // Measured after the event was sent: it was reached before.
                break;
            }
            let (dx, dy) = (b.pos.0 - a.pos.0, b.pos.1 - a.pos.1);
            let len2 = dx * dx + dy * dy;
            let f = if len2 > 0.0 {
                (((p.pos.0 - a.pos.0) * dx + (p.pos.1 - a.pos.1) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = (a.pos.0 + f * dx, a.pos.1 + f * dy);
            let d = (p.pos.0 - q.0).hypot(p.pos.1 - q.1);
            // Of equally close points the first: the vehicle reached it on arrival.
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, k, f));
            }
        }
        let Some((_, k, f)) = best.filter(|b| b.0 <= MATCH_M) else {
            return Some(fallback);
        };
        let (a, b) = (self.track[k], self.track[k + 1]);
        Some(Fix {
            t_us: a.t_us + (f * (b.t_us - a.t_us) as f64).round() as u64,
            odo_m: a.odo_m + f * (b.odo_m - a.odo_m),
        })
    }

    /// The mission was changed (uploaded) at `t_us`.
    pub fn mission_changed(&mut self, t_us: u64) {
        self.changes.push(t_us);
    }

    /// Samples were lost just before `t_us`.
    pub fn gap(&mut self, t_us: u64) {
        self.gaps.push(t_us);
    }

    /// The energy from `t_us` on comes from `source` (a switch is also a gap).
    pub fn source(&mut self, t_us: u64, source: EnergySource) {
        if self.sources.back().is_some_and(|&(_, s)| s == source) {
            return;
        }
        if !self.sources.is_empty() {
            self.gaps.push(t_us);
        }
        self.sources.push_back((t_us, source));
        while self.sources.len() > 64 {
            self.sources.pop_front();
        }
    }

    fn source_at(&self, t_us: u64) -> Option<EnergySource> {
        self.sources
            .iter()
            .rev()
            .find(|&&(t, _)| t <= t_us)
            .or(self.sources.front())
            .map(|&(_, s)| s)
    }

    /// The vehicle left the mission (mode change, landing): the next event starts a new chain.
    pub fn break_chain(&mut self) {
        self.last = None;
        self.pending.clear();
    }

    fn energy_at(&self, t_us: u64) -> Option<f64> {
        let after = self.energy.iter().position(|&(t, _)| t >= t_us)?;
        let (t1, e1) = self.energy[after];
        if after == 0 {
            return (t1 == t_us).then_some(e1);
        }
        let (t0, e0) = self.energy[after - 1];
        let f = (t_us - t0) as f64 / (t1 - t0).max(1) as f64;
        Some(e0 + f * (e1 - e0))
    }

    /// Legs completed since the last call (events resolve once a sample after them arrived).
    pub fn poll(&mut self) -> Vec<SegmentRecord> {
        let mut out = Vec::new();
        while let Some(&p) = self.pending.front() {
            if p.end {
                // The mission's end (every waypoint before it is placed by
                // now): the last one reached starts the landing.
                self.pending.pop_front();
                if let Some(m) = self.last.take() {
                    self.landing_from = Some(m);
                }
                continue;
            }
            let Some(mut fix) = self.locate(&p) else { break };
            // Legs never run backwards in time.
            fix.t_us = fix.t_us.max(self.last.map_or(0, |m| m.t_us));
            let Some(e) = self.energy_at(fix.t_us) else {
                // Either no sample after the event yet (wait), or none before it (lost).
                if self.energy.front().is_some_and(|&(t, _)| t > fix.t_us) {
                    self.pending.pop_front();
                    self.last = None;
                    continue;
                }
                break;
            };
            self.pending.pop_front();
            let at_takeoff = self.last.is_some_and(|m| {
                (m.takeoff || m.at_takeoff)
                    && (m.pos.0 - p.pos.0).hypot(m.pos.1 - p.pos.1) <= MATCH_M
            });
            let mark = Mark {
                seq: p.seq,
                t_us: fix.t_us,
                energy_kj: e,
                odo_m: fix.odo_m,
                pos: p.pos,
                prev: self.last.map(|m| m.pos),
                takeoff: p.takeoff,
                at_takeoff,
            };
            if mark.takeoff
                && !self.climb_done
                && let Some((t0, e0)) = self.start
            {
                self.climb_done = true;
                let (a0, a1) = (self.alt_at(t0), self.alt_at(mark.t_us));
                let odo0 = self.track.front().map_or(0.0, |p| p.odo_m);
                out.push(self.phase("climb", (t0, e0, odo0), (mark.t_us, e, mark.odo_m), (a0, a1)));
            }
            if let Some(a) = self.last {
                out.push(self.leg(&a, &mark));
            }
            self.last = Some(mark);
        }
        let horizon = self.last.map_or(0, |m| m.t_us);
        self.changes.retain(|&t| t > horizon);
        self.gaps.retain(|&t| t > horizon);
        self.holes.retain(|&(_, to)| to > horizon);
        out
    }

    fn leg(&mut self, a: &Mark, b: &Mark) -> SegmentRecord {
        let distance = (b.odo_m - a.odo_m).max(0.0);
        let turn = match (a.takeoff, a.prev) {
            (false, Some(prev)) => exterior_angle_deg(prev, a.pos, b.pos),
            _ => 0.0,
        };
        // Waypoints on a line come back a few thousandths of a degree off
        // (lat/lon rounding); a fit must see them as no turn at all.
        let turn = if turn < MIN_TURN_DEG { 0.0 } else { turn };
        let within = |v: &[u64]| v.iter().any(|&t| t > a.t_us && t <= b.t_us);
        let tag = if within(&self.changes) {
            Some("replan".to_string())
        } else if within(&self.gaps)
            || self.holes.iter().any(|&(from, to)| from < b.t_us && to > a.t_us)
        {
            Some("gap".to_string())
        } else if (b.pos.0 - a.pos.0).hypot(b.pos.1 - a.pos.1) < 0.5 {
            Some("short".to_string())
        } else if let Some(t) =
            a.seq.zip(b.seq).and_then(|k| self.leg_tags.as_ref().and_then(|m| m.get(&k)))
        {
            Some(t.clone())
        } else if a.takeoff || a.at_takeoff {
            Some("takeoff".to_string())
        } else {
            self.tag.clone()
        };
        let dt = b.t_us.saturating_sub(a.t_us) as f64 / 1e6;
        self.next_seq += 1;
        SegmentRecord {
            seq: self.next_seq,
            t_start_us: a.t_us,
            t_end_us: b.t_us,
            energy_kj: b.energy_kj - a.energy_kj,
            distance_m: distance,
            turn_deg: turn,
            speed_m_s: if dt > 0.0 { distance / dt } else { 0.0 },
            tag,
            source: self.source_at(b.t_us),
            climb_m: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn us(t: f64) -> u64 {
        (t * 1e6).round() as u64
    }

    /// The legs between waypoints, without the climb and landing records.
    fn legs_only(v: Vec<SegmentRecord>) -> Vec<SegmentRecord> {
        v.into_iter().filter(|s| !matches!(s.tag.as_deref(), Some("climb" | "landing"))).collect()
    }

    /// A drone flying `corners` at 5 m/s drawing 500 W, plus 1 kJ over the
    /// second after each corner; positions every 0.2 s that never fall on a
    /// corner; each MISSION_ITEM_REACHED read `late_s` after the corner.
    fn fly(seg: &mut Segmenter, corners: &[(f64, f64)], start_t: f64, late_s: f64) -> f64 {
        let dt = 0.1;
        let (mut t, mut e, mut step) = (start_t, 0.0, 0usize);
        seg.energy(us(t), 0.0);
        seg.position(us(t), corners[0]);
        seg.reached(us(t), corners[0], true);
        let mut due: VecDeque<(f64, (f64, f64))> = VecDeque::new();
        let n = corners.len();
        // Fly on 10 m past the last corner so it, too, is passed.
        let (p, q) = (corners[n - 2], corners[n - 1]);
        let l = (q.0 - p.0).hypot(q.1 - p.1);
        let beyond = (q.0 + 10.0 * (q.0 - p.0) / l, q.1 + 10.0 * (q.1 - p.1) / l);
        let mut path = corners.to_vec();
        path.push(beyond);
        for (leg, w) in path.windows(2).enumerate() {
            let (a, b) = (w[0], w[1]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let steps = (len / 5.0 / dt).round() as usize;
            for k in 1..=steps {
                t += dt;
                step += 1;
                let f = k as f64 / steps as f64;
                e += 0.05;
                if k <= 10 && leg > 0 {
                    e += 0.1; // the turn
                }
                seg.energy(us(t), e);
                if step % 2 == 1 {
                    seg.position(us(t), (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1)));
                }
                while due.front().is_some_and(|d| d.0 <= t + 1e-9) {
                    if let Some((at, wp)) = due.pop_front() {
                        seg.reached(us(at), wp, false);
                    }
                }
            }
            if leg + 1 < path.len() - 1 {
                due.push_back((t + late_s, b));
            }
        }
        t
    }

    fn check_square(late_s: f64) {
        let mut s = Segmenter::new();
        let sq = [(0.0, 0.0), (50.0, 0.0), (50.0, 50.0), (0.0, 50.0), (0.0, 0.0)];
        fly(&mut s, &sq, 10.0, late_s);
        let legs = legs_only(s.poll());
        assert_eq!(legs.len(), 4, "late by {late_s} s");
        for (k, l) in legs.iter().enumerate() {
            // The track cuts each corner by the chord between the reports
            // 0.5 m either side of it: 0.15 m per corner (the path goes
            // straight on past the last one).
            let cut = 0.5 - 0.5f64.hypot(0.5) / 2.0;
            let corners = usize::from(k > 0) + usize::from(k < 3);
            let want_d = 50.0 - cut * corners as f64;
            assert!((l.distance_m - want_d).abs() < 1e-6, "{l:?}");
            assert!((l.speed_m_s - 5.0).abs() < 0.05);
            let want_turn = if k == 0 { 0.0 } else { 90.0 };
            assert!((l.turn_deg - want_turn).abs() < 1e-9);
            let want_e = 5.0 + if k == 0 { 0.0 } else { 1.0 };
            assert!((l.energy_kj - want_e).abs() < 1e-6, "late by {late_s} s: {l:?}");
            // The leg out of the take-off starts from a hover: kept, not fitted.
            assert_eq!(usable_for_fit(l), k > 0, "{l:?}");
        }
    }

    #[test]
    fn legs_of_a_square() {
        check_square(0.0);
    }

    #[test]
    fn late_events_still_cut_legs_at_the_corners() {
        // 0.3 s late: the next position report (0.1 s after the corner) and
        // 0.2 s of turn energy arrive before the event.
        check_square(0.3);
        check_square(1.1);
    }

    #[test]
    fn events_wait_for_samples_and_changes_tag_legs() {
        // No positions at all: legs are cut at the events' receipt times.
        let mut s = Segmenter::new();
        s.energy(1_000_000, 0.0);
        s.reached(1_500_000, (0.0, 0.0), true);
        s.energy(2_000_000, 1.0);
        s.reached(3_000_000, (10.0, 0.0), false);
        assert!(legs_only(s.poll()).is_empty(), "the second event has no sample after it yet");
        s.mission_changed(3_500_000);
        s.energy(4_000_000, 3.0);
        s.reached(5_000_000, (20.0, 0.0), false);
        s.energy(6_000_000, 5.0);
        s.energy(7_000_000, 6.0);
        let legs = legs_only(s.poll());
        assert_eq!(legs.len(), 2);
        assert!((legs[0].energy_kj - 1.5).abs() < 1e-9, "{:?}", legs[0]);
        assert_eq!(legs[0].tag.as_deref(), Some("takeoff"));
        assert_eq!(legs[1].tag.as_deref(), Some("replan"));
        assert!(!usable_for_fit(&legs[1]));
    }

    #[test]
    fn a_waypoint_above_the_takeoff_point_is_reached_after_the_climb() {
        // Climb at (0,0) from 0 to 4 s, take-off reported at 4 s, a waypoint
        // right above it reported at 4.2 s, then 30 m east at 5 m/s.
        let mut s = Segmenter::new();
        let mut e = 0.0;
        for k in 0..=120 {
            let t = k as f64 * 0.1;
            let x = if t <= 4.2 { 0.0 } else { (t - 4.2) * 5.0 };
            e += 0.05;
            s.energy(us(t), e);
            s.position(us(t), (x.min(30.0), 0.0));
            if k == 40 {
                s.reached(us(t), (0.0, 0.0), true);
            }
            if k == 42 {
                s.reached(us(t), (0.0, 0.0), false);
            }
            if k == 103 {
                s.reached(us(t), (30.0, 0.0), false);
            }
        }
        let legs = legs_only(s.poll());
        assert_eq!(legs.len(), 2, "{legs:?}");
        assert_eq!(legs[0].tag.as_deref(), Some("short"));
        assert!(legs[0].t_end_us >= legs[0].t_start_us);
        // The first real leg starts from a hover: kept, not fitted.
        assert_eq!(legs[1].tag.as_deref(), Some("takeoff"));
        assert!((legs[1].distance_m - 30.0).abs() < 1e-6, "{:?}", legs[1]);
    }

    #[test]
    fn the_climb_and_the_landing_are_recorded_with_their_heights() {
        // Armed at 0 s, climbs to 10 m by 4 s (take-off reported then), flies
        // 20 m east to a waypoint, the mission ends (RTL), lands by 12 s.
        let mut s = Segmenter::new();
        for k in 0..=120 {
            let t = k as f64 * 0.1;
            let (x, alt) = match t {
                t if t <= 4.0 => (0.0, 2.5 * t),
                t if t <= 8.0 => (5.0 * (t - 4.0), 10.0),
                t => (20.0, (10.0 - 2.5 * (t - 8.0)).max(0.0)),
            };
            s.energy(us(t), 0.1 * k as f64);
            s.position_alt(us(t), (x, 0.0), alt);
            if k == 40 {
                s.reached(us(t), (0.0, 0.0), true);
            }
            if k == 81 {
                s.reached_item(us(t), Some(4), (20.0, 0.0), false);
            }
            if k == 82 {
                s.end_of_mission(us(t));
            }
        }
        let mut all = s.poll();
        all.extend(s.finish());
        let climb = all.iter().find(|r| r.tag.as_deref() == Some("climb")).expect("a climb");
        assert!((climb.climb_m.unwrap() - 10.0).abs() < 1e-6, "{climb:?}");
        assert!((climb.energy_kj - 4.0).abs() < 1e-6);
        let landing = all.iter().find(|r| r.tag.as_deref() == Some("landing")).expect("a landing");
        assert!((landing.climb_m.unwrap() + 10.0).abs() < 1e-6, "{landing:?}");
        assert!((landing.energy_kj - 4.0).abs() < 1e-6, "{landing:?}");
        assert!(!usable_for_fit(climb) && !usable_for_fit(landing));
        assert_eq!(legs_only(all).len(), 1);
    }

    #[test]
    fn a_broken_chain_starts_again() {
        let mut s = Segmenter::new();
        let mut t = 0.0;
        let mut step = |s: &mut Segmenter, x: f64, y: f64| {
            t += 0.5;
            s.energy(us(t), t);
            s.position(us(t), (x, y));
            t
        };
        step(&mut s, 0.0, 0.0);
        s.reached(us(0.5), (0.0, 0.0), true);
        step(&mut s, 5.0, 0.0);
        let at = step(&mut s, 10.0, 0.0);
        s.reached(us(at), (10.0, 0.0), false);
        step(&mut s, 10.0, 5.0);
        assert_eq!(legs_only(s.poll()).len(), 1);
        s.break_chain();
        let at = step(&mut s, 10.0, 10.0);
        s.reached(us(at), (10.0, 10.0), false);
        step(&mut s, 15.0, 10.0);
        assert!(legs_only(s.poll()).is_empty());
        let at = step(&mut s, 20.0, 10.0);
        s.reached(us(at), (20.0, 10.0), false);
        step(&mut s, 25.0, 10.0);
        let legs = legs_only(s.poll());
        assert_eq!(legs.len(), 1);
        // No turn is known at the start of a new chain.
        assert_eq!(legs[0].turn_deg, 0.0);
        assert!((legs[0].distance_m - 10.0).abs() < 1e-9, "{:?}", legs[0]);
    }
    #[test]
    fn legs_across_a_hole_in_the_track_are_gaps() {
        // East at 5 m/s past waypoints every 20 m; no position for 3.6 s
        // around the one at 40 m (a frozen companion, a link dropout).
        let mut s = Segmenter::new();
        s.reached(0, (0.0, 0.0), true);
        for k in 0..=180 {
            let t = k as f64 * 0.1;
            s.energy(us(t), 0.5 * t);
            if k % 2 == 0 && !(5.5..9.1).contains(&t) {
                s.position(us(t), (5.0 * t, 0.0));
            }
            if k > 0 && k % 40 == 0 {
                s.reached(us(t), (5.0 * t, 0.0), false);
            }
        }
        let legs = legs_only(s.poll());
        let tags: Vec<Option<&str>> = legs.iter().map(|l| l.tag.as_deref()).collect();
        assert_eq!(tags, [Some("takeoff"), Some("gap"), Some("gap"), None], "{legs:?}");
        assert!((legs[3].distance_m - 20.0).abs() < 1e-6, "{:?}", legs[3]);
        // A link that streams positions every 1.5 s has no holes.
        let mut s = Segmenter::new();
        s.reached(0, (0.0, 0.0), true);
        for k in 0..=180 {
            let t = k as f64 * 0.1;
            s.energy(us(t), 0.5 * t);
            if k % 15 == 0 {
                s.position(us(t), (5.0 * t, 0.0));
            }
            if k > 0 && k % 40 == 0 {
                s.reached(us(t), (5.0 * t, 0.0), false);
            }
        }
        let legs = legs_only(s.poll());
        assert!(legs.iter().all(|l| l.tag.as_deref() != Some("gap")), "{legs:?}");
    }
}
