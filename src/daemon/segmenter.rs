//! Cuts a flight into legs between consecutive MISSION_ITEM_REACHED events:
//! each leg's energy (from the running energy integral, interpolated at the
//! event times), its flown distance (a horizontal odometer over the reported
//! positions, with each reached waypoint inserted so corners are not cut),
//! the exterior turn at its start waypoint (from the positions of the
//! waypoints actually reached, so it stays right across in-flight mission
//! changes), duration and speed.
//!
//! Legs that cannot be trusted are kept but tagged and left out of fits:
//! `replan` (the mission changed during the leg), `gap` (samples were lost),
//! `short` (start and end coincide). The climb to the first waypoint's
//! altitude and the return home are not legs.

use crate::energy::exterior_angle_deg;
use crate::store::SegmentRecord;
use std::collections::VecDeque;

/// Whether a stored segment may be used to fit λ and γ.
pub fn usable_for_fit(s: &SegmentRecord) -> bool {
    match &s.tag {
        None => true,
        Some(t) => t.starts_with("cal"),
    }
}

/// A reached waypoint whose energy is known.
#[derive(Clone, Copy, Debug)]
struct Mark {
    t_us: u64,
    energy_kj: f64,
    odo_m: f64,
    pos: (f64, f64),
    /// The waypoint reached before this one (for the turn), if it belongs to the same chain.
    prev: Option<(f64, f64)>,
    takeoff: bool,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    t_us: u64,
    odo_m: f64,
    pos: (f64, f64),
    takeoff: bool,
}

/// The segmenter of one flight.
#[derive(Default)]
pub struct Segmenter {
    /// (t, cumulative kJ) of recent samples.
    energy: VecDeque<(u64, f64)>,
    odo_m: f64,
    last_pos: Option<(f64, f64)>,
    pending: VecDeque<Pending>,
    last: Option<Mark>,
    changes: Vec<u64>,
    gaps: Vec<u64>,
    next_seq: u32,
    /// Tag for the legs flown (e.g. a calibration pattern name).
    pub tag: Option<String>,
}

const KEEP_US: u64 = 120_000_000;
const MAX_PENDING: usize = 256;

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
        let oldest_needed = self.pending.front().map_or(t_us, |p| p.t_us);
        let cutoff = oldest_needed.min(t_us).saturating_sub(KEEP_US);
        while self.energy.len() > 2 && self.energy.front().is_some_and(|&(t, _)| t < cutoff) {
            self.energy.pop_front();
        }
    }

    /// A reported horizontal position (local metres).
    pub fn position(&mut self, pos: (f64, f64)) {
        if let Some(p) = self.last_pos {
            self.odo_m += (pos.0 - p.0).hypot(pos.1 - p.1);
        }
        self.last_pos = Some(pos);
    }

    /// A waypoint was reached at `t_us`; `pos` is the waypoint's position.
    pub fn reached(&mut self, t_us: u64, pos: (f64, f64), takeoff: bool) {
        if takeoff {
            // The climb is not a leg: start counting from here.
            self.last = None;
            self.pending.clear();
            self.last_pos = Some(pos);
        } else {
            self.position(pos);
        }
        if self.pending.len() >= MAX_PENDING {
            self.pending.pop_front();
        }
        self.pending.push_back(Pending { t_us, odo_m: self.odo_m, pos, takeoff });
    }

    /// The mission was changed (uploaded) at `t_us`.
    pub fn mission_changed(&mut self, t_us: u64) {
        self.changes.push(t_us);
    }

    /// Samples were lost just before `t_us`.
    pub fn gap(&mut self, t_us: u64) {
        self.gaps.push(t_us);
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
            let Some(e) = self.energy_at(p.t_us) else {
                // Either no sample after the event yet (wait), or none before it (lost).
                if self.energy.front().is_some_and(|&(t, _)| t > p.t_us) {
                    self.pending.pop_front();
                    self.last = None;
                    continue;
                }
                break;
            };
            self.pending.pop_front();
            let mark = Mark {
                t_us: p.t_us,
                energy_kj: e,
                odo_m: p.odo_m,
                pos: p.pos,
                prev: self.last.map(|m| m.pos),
                takeoff: p.takeoff,
            };
            if let Some(a) = self.last {
                out.push(self.leg(&a, &mark));
            }
            self.last = Some(mark);
        }
        let horizon = self.last.map_or(0, |m| m.t_us);
        self.changes.retain(|&t| t > horizon);
        self.gaps.retain(|&t| t > horizon);
        out
    }

    fn leg(&mut self, a: &Mark, b: &Mark) -> SegmentRecord {
        let distance = (b.odo_m - a.odo_m).max(0.0);
        let turn = match (a.takeoff, a.prev) {
            (false, Some(prev)) => exterior_angle_deg(prev, a.pos, b.pos),
            _ => 0.0,
        };
        let within = |v: &[u64]| v.iter().any(|&t| t > a.t_us && t <= b.t_us);
        let tag = if within(&self.changes) {
            Some("replan".to_string())
        } else if within(&self.gaps) {
            Some("gap".to_string())
        } else if (b.pos.0 - a.pos.0).hypot(b.pos.1 - a.pos.1) < 0.5 {
            Some("short".to_string())
        } else {
            self.tag.clone()
        };
        let dt = (b.t_us - a.t_us) as f64 / 1e6;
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A drone flying a square at 5 m/s drawing 500 W, plus 1 kJ after each corner.
    fn fly(seg: &mut Segmenter, corners: &[(f64, f64)], start_t: f64) -> f64 {
        let mut t = start_t;
        let mut e = 0.0;
        let dt = 0.1;
        seg.energy((t * 1e6) as u64, 0.0);
        seg.reached((t * 1e6) as u64, corners[0], true);
        for w in corners.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let steps = (len / 5.0 / dt).round() as usize;
            for k in 1..=steps {
                t += dt;
                let f = k as f64 / steps as f64;
                e += 0.5 * dt * 100.0 / 100.0;
                if k <= 10 && a != corners[0] {
                    e += 0.1; // the turn
                }
                seg.energy((t * 1e6) as u64, e);
                if k < steps {
                    seg.position((a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1)));
                }
            }
            seg.reached((t * 1e6) as u64, b, false);
        }
        t += dt;
        seg.energy((t * 1e6) as u64, e);
        t
    }

    #[test]
    fn legs_of_a_square() {
        let mut s = Segmenter::new();
        let sq = [(0.0, 0.0), (50.0, 0.0), (50.0, 50.0), (0.0, 50.0), (0.0, 0.0)];
        fly(&mut s, &sq, 10.0);
        let legs = s.poll();
        assert_eq!(legs.len(), 4);
        for (k, l) in legs.iter().enumerate() {
            assert!((l.distance_m - 50.0).abs() < 1e-6, "{l:?}");
            assert!((l.speed_m_s - 5.0).abs() < 0.05);
            let want_turn = if k == 0 { 0.0 } else { 90.0 };
            assert!((l.turn_deg - want_turn).abs() < 1e-9);
            let want_e = 5.0 + if k == 0 { 0.0 } else { 1.0 };
            assert!((l.energy_kj - want_e).abs() < 1e-6, "{l:?}");
            assert!(usable_for_fit(l));
        }
    }

    #[test]
    fn events_wait_for_samples_and_changes_tag_legs() {
        let mut s = Segmenter::new();
        s.energy(1_000_000, 0.0);
        s.reached(1_500_000, (0.0, 0.0), true);
        s.energy(2_000_000, 1.0);
        s.reached(3_000_000, (10.0, 0.0), false);
        assert!(s.poll().is_empty(), "the second event has no sample after it yet");
        s.mission_changed(3_500_000);
        s.energy(4_000_000, 3.0);
        s.reached(5_000_000, (20.0, 0.0), false);
        s.energy(6_000_000, 5.0);
        let legs = s.poll();
        assert_eq!(legs.len(), 2);
        assert!((legs[0].energy_kj - 1.5).abs() < 1e-9, "{:?}", legs[0]);
        assert_eq!(legs[0].tag, None);
        assert_eq!(legs[1].tag.as_deref(), Some("replan"));
        assert!(!usable_for_fit(&legs[1]));
    }

    #[test]
    fn a_broken_chain_starts_again() {
        let mut s = Segmenter::new();
        s.energy(0, 0.0);
        s.reached(0, (0.0, 0.0), true);
        s.energy(1, 0.0);
        s.reached(1_000_000, (10.0, 0.0), false);
        s.energy(2_000_000, 1.0);
        assert_eq!(s.poll().len(), 1);
        s.break_chain();
        s.reached(3_000_000, (10.0, 10.0), false);
        s.energy(4_000_000, 2.0);
        assert!(s.poll().is_empty());
        s.reached(5_000_000, (20.0, 10.0), false);
        s.energy(6_000_000, 3.0);
        let legs = s.poll();
        assert_eq!(legs.len(), 1);
        // No turn is known at the start of a new chain.
        assert_eq!(legs[0].turn_deg, 0.0);
    }
}
