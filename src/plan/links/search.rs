//! The A* searches behind the link oracle: the bounded cheapest-cost search,
//! the per-first-heading variant search, and the open-ground shortcuts that
//! need none.

use super::scratch::NO_PARENT;
use super::variant::keep_useful;
use super::{LinkOracle, Variant, Variants};
use crate::area::{CellId, Dir};

impl LinkOracle<'_> {
    /// The cheapest path cost from `a` to `b` if at most `budget`: A* from
    /// all first steps at once, stopping at the first arrival.
    pub(super) fn cheapest_search(&mut self, a: CellId, b: CellId, budget: f64) -> Option<f64> {
        self.stats.searches += 1;
        self.scratch.reset();
        let h = self.state_heuristic(b);
        let moves = self.moves[a as usize];
        for k in 0..8usize {
            if moves & (1 << k) != 0 {
                let nc = (i64::from(a) + self.offsets[k]) as CellId;
                let g = self.step_cost[k];
                let f = g + h(self.rc[nc as usize], k);
                let st = nc * 8 + k as u32;
                if f <= budget && self.scratch.relax(st, g, NO_PARENT) {
                    self.scratch.push(f, g, st);
                }
            }
        }
        while let Some((_, s)) = self.scratch.pop() {
            if self.scratch.is_closed(s) {
                continue;
            }
            let g = self.scratch.close(s);
            self.stats.pops += 1;
            let cell = s / 8;
            if cell == b {
                return Some(g);
            }
            let d = Dir::from_index((s % 8) as usize);
            let moves = self.moves[cell as usize];
            for k in 0..8usize {
                if moves & (1 << k) == 0 {
                    continue;
                }
                let nc = (i64::from(cell) + self.offsets[k]) as CellId;
                let ng = g + self.step_cost[k] + self.turns.between(d, Dir::from_index(k));
                let nf = ng + h(self.rc[nc as usize], k);
                if nf > budget {
                    continue;
                }
                let ns = nc * 8 + k as u32;
                if self.scratch.relax(ns, ng, s) {
                    self.scratch.push(nf, ng, ns);
                }
            }
        }
        None
    }

    /// A consistent A* estimate for reaching `target` from a cell entered in
    /// heading `d`: the octile length at the cheapest step, plus the turning
    /// no path can avoid. Every heading a path uses lies within its total
    /// turning T of `d`, so the way to the target does too: T is at least
    /// the angle between `d` and the target's bearing, rounded up to the
    /// 45° turn step. Straight steps never shrink that angle and a turn
    /// shrinks it by at most itself, hence consistent. In the
    /// 4-neighbourhood the same turning (at 90° steps) is read off
    /// [`ArrivalTurning::unavoidable`](super::arrival_turning::ArrivalTurning::unavoidable).
    fn state_heuristic(&self, target: CellId) -> impl Fn((u32, u32), usize) -> f64 + use<> {
        let parts = self.heuristic_parts(target);
        move |rc, d| {
            let (length, turning) = parts(rc, d);
            length + turning
        }
    }

    /// [`Self::state_heuristic`]'s two terms: (length, unavoidable turning).
    fn heuristic_parts(&self, target: CellId) -> impl Fn((u32, u32), usize) -> (f64, f64) + use<> {
        let (tr, tc) = self.rc[target as usize];
        let (lb_cell, diag_extra) = (self.lb_per_cell, self.diag_extra);
        let turns = self.turns;
        let arrival = self.arrival.clone();
        move |rc: (u32, u32), d: usize| {
            let (vr, vc) = (i64::from(tr) - i64::from(rc.0), i64::from(tc) - i64::from(rc.1));
            let (dr, dc) = (vr.unsigned_abs() as f64, vc.unsigned_abs() as f64);
            let length = lb_cell * (dr.max(dc) + diag_extra * dr.min(dc));
            if vr == 0 && vc == 0 {
                return (length, 0.0);
            }
            if let Some(at) = &arrival {
                return (length, at.unavoidable(d, vr, vc));
            }
            let (ur, uc) = Dir::from_index(d).delta();
            let dot = (i64::from(ur) * vr + i64::from(uc) * vc) as f64;
            let cos = dot / ((f64::from(ur * ur + uc * uc) * (dr * dr + dc * dc)).sqrt());
            const SLACK: f64 = 1e-9;
            let steps: usize = if cos >= 1.0 - SLACK {
                0
            } else if cos >= std::f64::consts::FRAC_1_SQRT_2 - SLACK {
                1
            } else if cos >= -SLACK {
                2
            } else if cos >= -std::f64::consts::FRAC_1_SQRT_2 - SLACK {
                3
            } else {
                4
            };
            (length, turns.0[steps])
        }
    }

    fn first_dirs_toward(&self, a: CellId, b: CellId) -> [Dir; 8] {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let dy = f64::from(ra) - f64::from(rb);
        let dx = f64::from(cb) - f64::from(ca);
        let octant = ((dy.atan2(dx).to_degrees() / 45.0).round() as i64).rem_euclid(8) as usize;
        let toward = Dir::from_index(octant);
        let mut dirs = Dir::ALL;
        dirs.sort_by_key(|d| (d.turn_steps(toward), d.index()));
        dirs
    }

    /// Runs A* from the state after the first step `f` out of `a`; calls
    /// `on_target(last, g)` for each heading in which `b` is first reached,
    /// and stops once every open state costs more than `bound(found)`.
    ///
    /// With `arrivals` (per last heading: the cost at which an arrival in
    /// that heading would be dominated by a variant already known), each
    /// arrival found lowers them (`g` plus the turn to each heading), and a
    /// state is dropped when, for every last heading, its estimate — with
    /// at least the turn from its heading to that one — reaches that
    /// heading's limit: it could only lead to dominated variants.
    pub(super) fn search<F>(
        &mut self,
        a: CellId,
        b: CellId,
        f: Dir,
        initial_bound: f64,
        arrivals: Option<[f64; 8]>,
        mut on_target: F,
    ) -> Option<()>
    where
        F: FnMut(Dir, f64) -> f64,
    {
        let n0 = self.step(a, f)?;
        self.stats.searches += 1;
        self.scratch.reset();
        let s0 = n0 * 8 + f.index() as u32;
        let g0 = self.step_cost[f.index()];
        self.scratch.relax(s0, g0, NO_PARENT);
        let h0 = self.state_heuristic(b)(self.rc[n0 as usize], f.index());
        self.scratch.push(g0 + h0, g0, s0);
        let mut bound = initial_bound;
        let mut found = [false; 8];
        let parts = self.heuristic_parts(b);
        let turns = self.turns;
        let mut limit = arrivals.unwrap_or([f64::INFINITY; 8]);
        let useless = self.only_dominated(b);
        while let Some((fb, s)) = self.scratch.pop() {
            if self.scratch.is_closed(s) {
                continue;
            }
            if f64::from_bits(fb) > bound {
                break;
            }
            let g = self.scratch.close(s);
            self.stats.pops += 1;
            let cell = s / 8;
            let d = Dir::from_index((s % 8) as usize);
            if cell == b && !found[d.index()] {
                found[d.index()] = true;
                bound = bound.min(on_target(d, g));
                if found.iter().all(|&x| x) {
                    break;
                }
                if arrivals.is_some() {
                    for (l, x) in limit.iter_mut().enumerate() {
                        *x = x.min(g + turns.between(d, Dir::from_index(l)));
                    }
                    bound = bound.min(limit.iter().copied().fold(f64::NEG_INFINITY, f64::max));
                }
            }
            let moves = self.moves[cell as usize];
            for k in 0..8usize {
                if moves & (1 << k) == 0 {
                    continue;
                }
                let nd = Dir::from_index(k);
                let nc = (i64::from(cell) + self.offsets[k]) as CellId;
                let ng = g + self.step_cost[k] + self.turns.between(d, nd);
                let rc = self.rc[nc as usize];
                let (length, turning) = parts(rc, k);
                let nf = ng + length + turning;
                if nf > bound || (arrivals.is_some() && useless(&limit, ng, rc, nd)) {
                    continue;
                }
                let ns = nc * 8 + k as u32;
                if self.scratch.relax(ns, ng, s) {
                    self.scratch.push(nf, ng, ns);
                }
            }
        }
        Some(())
    }

    /// Whether a state — cost so far `g`, at `rc` in heading `d` — can only
    /// reach `target` in last headings whose arrivals are already dominated
    /// (`limit`, per last heading): its estimate plus the least turning
    /// into each heading reaches that heading's limit. In the
    /// 4-neighbourhood the turning is [`ArrivalTurning`](super::arrival_turning::ArrivalTurning)'s,
    /// in the 8-neighbourhood the larger of [`ConeTurning`](super::cone_turning::ConeTurning)'s
    /// and the plain turn.
    fn only_dominated(
        &self,
        target: CellId,
    ) -> impl Fn(&[f64; 8], f64, (u32, u32), Dir) -> bool + use<> {
        let parts = self.heuristic_parts(target);
        let turns = self.turns;
        let arrival = self.arrival.clone();
        let cone = self.cone.clone();
        let (tr, tc) = self.rc[target as usize];
        move |limit: &[f64; 8], g: f64, rc: (u32, u32), d: Dir| {
            let (length, turning) = parts(rc, d.index());
            let (dr, dc) = (i64::from(tr) - i64::from(rc.0), i64::from(tc) - i64::from(rc.1));
            match (&arrival, &cone) {
                (Some(at), _) => {
                    // Diagonal last headings cannot happen here.
                    (0..8).step_by(2).all(|l| {
                        g + length + at.at_least(d, Dir::from_index(l), dr, dc) >= limit[l]
                    })
                }
                (None, Some(cone)) => (0..8).all(|l| {
                    let l_turning = cone.arriving(d, Dir::from_index(l), dr, dc);
                    g + length + l_turning.max(turns.between(d, Dir::from_index(l))) >= limit[l]
                }),
                (None, None) => (0..8).all(|l| {
                    g + length + turning.max(turns.between(d, Dir::from_index(l))) >= limit[l]
                }),
            }
        }
    }

    /// Walks `k` steps in heading `d` from `c`; the end cell if every step is legal.
    fn walk(&self, mut c: CellId, d: Dir, k: u32) -> Option<CellId> {
        for _ in 0..k {
            c = self.step(c, d)?;
        }
        Some(c)
    }

    /// Links across open ground, without a search. When the straight line
    /// between the cells is clear, it is the only useful variant; when the
    /// cells are not on one line and both two-leg paths (straight then
    /// diagonal, diagonal then straight — or the two L-shapes in the
    /// 4-neighbourhood) are clear, those two are. Any other path is longer or
    /// turns more by at least what it could save at its ends, so it is
    /// dominated. `None` sends the pair to the full search.
    pub(super) fn open_ground(&self, a: CellId, b: CellId) -> Option<Variants> {
        let (ra, ca) = self.rc[a as usize];
        let (rb, cb) = self.rc[b as usize];
        let (dr, dc) = (i64::from(rb) - i64::from(ra), i64::from(cb) - i64::from(ca));
        let (adr, adc) = (dr.unsigned_abs() as u32, dc.unsigned_abs() as u32);
        let sign = |x: i64| x.signum() as i32;
        let eight = self.diag_extra < 1.0;
        let straight = |v: i32, h: i32| Dir::from_delta(v, h).expect("unit step");
        if adr == 0 || adc == 0 || (eight && adr == adc) {
            let d = straight(sign(dr), sign(dc));
            let k = adr.max(adc);
            return (self.walk(a, d, k)? == b).then(|| {
                Variants::one(Variant {
                    first: d,
                    last: d,
                    cost: self.step_cost[d.index()] * f64::from(k),
                })
            });
        }
        let (d1, k1, d2, k2) = if eight {
            // Straight along the major axis, diagonal for the minor one.
            let diag = straight(sign(dr), sign(dc));
            if adr > adc {
                (straight(sign(dr), 0), adr - adc, diag, adc)
            } else {
                (straight(0, sign(dc)), adc - adr, diag, adr)
            }
        } else {
            (straight(sign(dr), 0), adr, straight(0, sign(dc)), adc)
        };
        let cost = self.step_cost[d1.index()] * f64::from(k1)
            + self.step_cost[d2.index()] * f64::from(k2)
            + self.turns.between(d1, d2);
        let first_leg = self.walk(a, d1, k1).and_then(|m| self.walk(m, d2, k2))? == b;
        let second_leg = self.walk(a, d2, k2).and_then(|m| self.walk(m, d1, k1))? == b;
        if !(first_leg && second_leg) {
            return None;
        }
        let mut v = Variants::one(Variant { first: d1, last: d2, cost });
        v.push(Variant { first: d2, last: d1, cost });
        Some(v)
    }

    /// All non-dominated variants from `a` to `b` by A* (`a < b`).
    pub(super) fn search_variants(&mut self, a: CellId, b: CellId) -> Variants {
        let mut found: Vec<Variant> = Vec::new();
        let turns = self.turns;
        for f in self.first_dirs_toward(a, b) {
            // Anything dearer than this is dominated by a variant already found.
            let start_bound = found
                .iter()
                .map(|w| w.cost + turns.between(f, w.first) + turns.max())
                .fold(f64::INFINITY, f64::min);
            let arrivals: [f64; 8] = std::array::from_fn(|l| {
                found
                    .iter()
                    .map(|w| {
                        w.cost
                            + turns.between(f, w.first)
                            + turns.between(w.last, Dir::from_index(l))
                    })
                    .fold(f64::INFINITY, f64::min)
            });
            let mut local: Vec<Variant> = Vec::new();
            self.search(a, b, f, start_bound, Some(arrivals), |last, g| {
                local.push(Variant { first: f, last, cost: g });
                // A variant of this same first heading dominates everything
                // dearer than it by more than the largest end turn.
                start_bound.min(g + turns.max())
            });
            found.extend(local);
        }
        keep_useful(found, &turns)
    }
}
