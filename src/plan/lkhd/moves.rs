//! The local moves of LKH-D's descent: 2-opt, Or-opt and sequential 3-opt
//! from one cell, each returning its best improving reconnection. Every
//! candidate passes a lower-bound gain test before the tour evaluates it.

use super::{LONG_SEGMENT_MAX, Search};
use crate::area::CellId;
use crate::plan::candidates::CandidateList;
use crate::plan::reconnect::{Evaluation, Seg, Segs};
#[cfg(doc)]
use crate::plan::tour::Tour;
use smallvec::{SmallVec, smallvec};

/// The link a 3-opt move gives up first: from `a` at position `x` to `t2`.
#[derive(Clone, Copy)]
struct Cut {
    a: CellId,
    x: usize,
    t2: CellId,
}

/// What taking an Or-opt segment out cuts (the links into and out of it
/// and the turns at their ends) and a lower bound on the link closing the
/// gap, turns at both its ends counted.
#[derive(Clone, Copy)]
struct Gap {
    cut: f64,
    bound: f64,
}

/// How far (kJ) the gap's bound must exceed what a move cuts before the
/// move is refused without evaluating it: far above the rounding of the
/// sums, so that only moves [`Tour::or_opt_move`] would refuse are.
const GAP_MARGIN: f64 = 1e-6;

/// The rest of the tour after position `z`, if any.
fn tail(z: usize, n: usize) -> Option<Seg> {
    (z + 1 < n).then(|| Seg::fwd(z + 1, n - 1))
}

impl Search<'_, '_, '_, '_> {
    /// Cost of cutting the links at `cuts` (sorted): their energy plus the
    /// turns at every distinct position they touch.
    fn cut_cost(&self, cuts: &[usize]) -> f64 {
        let mut cost = 0.0;
        let mut last_pos = usize::MAX;
        for &c in cuts {
            cost += self.tour.link(c).cost;
            if c != last_pos {
                cost += self.tour.turn_at(c);
            }
            cost += self.tour.turn_at(c + 1);
            last_pos = c + 1;
        }
        cost
    }

    /// Whether new links between these cells could possibly beat `old`.
    fn may_gain(&self, old: f64, links: &[(CellId, CellId)]) -> bool {
        let lb: f64 = links.iter().map(|&(a, b)| self.oracle.lower_bound(a, b)).sum();
        lb < old - self.eps
    }

    /// What giving up link `i` could save: its cost and the turns at both ends.
    fn removable(&self, i: usize) -> f64 {
        self.tour.link(i).cost + self.tour.turn_at(i) + self.tour.turn_at(i + 1)
    }

    /// 2-opt reversing positions `p+1..=q`.
    fn consider_two_opt(&mut self, p: usize, q: usize, best: &mut Option<(Segs, Evaluation)>) {
        if q < p + 2 {
            return;
        }
        self.stats.evaluations += 1;
        if let Some((segs, e)) = self.tour.two_opt_move(self.oracle, p, q)
            && e.delta < best.as_ref().map_or(-self.eps, |(_, b)| b.delta)
        {
            *best = Some((segs, e));
        }
    }

    fn consider(&mut self, segs: Segs, best: &mut Option<(Segs, Evaluation)>) {
        self.stats.evaluations += 1;
        if let Some(e) = self.tour.evaluate(self.oracle, &segs, true) {
            let bar = best.as_ref().map_or(-self.eps, |(_, b)| b.delta);
            if e.delta < bar {
                *best = Some((segs, e));
            }
        }
    }

    pub(super) fn two_opt(&mut self, a: CellId) -> Option<(Segs, Evaluation)> {
        let i = self.tour.pos(a)?;
        let mut best = None;
        // LK's gain criterion, turn-aware: the link given up (with the turns
        // at its ends) must cost more than the new link to the candidate.
        let out_gain = self.removable(i);
        let in_gain = if i >= 1 { self.removable(i - 1) } else { f64::NEG_INFINITY };
        let cands = CandidateList::from_slice(self.cand.of(a));
        for c in cands {
            let Some(j) = self.tour.pos(c) else { continue };
            let (p, q) = (i.min(j), i.max(j));
            if q < p + 2 {
                continue;
            }
            let lb = self.oracle.lower_bound(a, c);
            // Succ type: new links (a, c) and (a+, c+); removes the link out of
            // a (when a comes first) or out of c.
            let succ_gain = if i < j { out_gain } else { self.removable(j) };
            if succ_gain - lb > self.eps {
                self.consider_two_opt(p, q, &mut best);
            }
            let pred_gain = if i > j { in_gain } else { self.removable(j - 1) };
            if p >= 1 && pred_gain - lb > self.eps {
                self.consider_two_opt(p - 1, q - 1, &mut best);
            }
        }
        best
    }

    /// Or-opt from `a`: the segments of 1 to `or_opt_max` cells that start or
    /// end at `a`, each moved next to a candidate of either of its ends.
    pub(super) fn or_opt(&mut self, a: CellId) -> Option<(Segs, Evaluation)> {
        let n = self.tour.len();
        let i = self.tour.pos(a)?;
        if i == 0 {
            return None;
        }
        let mut best = None;
        for len in 1..=self.or_opt_max {
            let mut spans: SmallVec<[(usize, usize); 2]> = smallvec![(i, i + len - 1)];
            if len > 1 && i + 1 >= len {
                spans.push((i + 1 - len, i));
            }
            for (s, e) in spans {
                if s < 1 || e > n - 1 {
                    continue;
                }
                self.or_opt_segment(s, e, &mut best);
            }
        }
        // A whole straight run through `a` longer than that: where turns
        // dominate, a lane has to move as one piece.
        let runs = self.straight_runs_at(i);
        for &(s, e) in &runs {
            if e + 1 - s > self.or_opt_max && s >= 1 && e < n {
                self.or_opt_segment(s, e, &mut best);
            }
        }
        // A run that ends at a turn is one of these too: tried once.
        for span in self.long_segments_at(i) {
            if !runs.contains(&span) {
                self.or_opt_segment(span.0, span.1, &mut best);
            }
        }
        best
    }

    /// Segments longer than `or_opt_max` from position `i` forwards and
    /// backwards (to at most [`LONG_SEGMENT_MAX`] positions away), ending where the tour
    /// turns: the nearest `long_ends` ends each way whose cut link has a
    /// turn at either end. On large maps a lane with its turns, or two
    /// lanes and the U-turn between them, has to move as one piece; the
    /// straight run alone does not carry its turns along.
    fn long_segments_at(&self, i: usize) -> SmallVec<[(usize, usize); 12]> {
        let n = self.tour.len();
        let mut out = SmallVec::new();
        if self.long_ends == 0 || i == 0 {
            return out;
        }
        let bends = |p: usize| self.tour.turn_at(p) > 0.0;
        let ahead = (i + self.or_opt_max..=(n - 2).min(i + LONG_SEGMENT_MAX))
            .filter(|&e| bends(e) || bends(e + 1))
            .take(self.long_ends)
            .map(|e| (i, e));
        out.extend(ahead);
        if i >= self.or_opt_max {
            let behind = (1.max(i.saturating_sub(LONG_SEGMENT_MAX))..=i - self.or_opt_max)
                .rev()
                .filter(|&s| bends(s) || bends(s - 1))
                .take(self.long_ends)
                .map(|s| (s, i));
            out.extend(behind);
        }
        out
    }

    /// Whether link `k` is a single step in heading `h`.
    fn steps_along(&self, k: usize, h: crate::area::Dir) -> bool {
        k < self.tour.link_count()
            && self
                .oracle
                .direct(self.tour.cell(k), self.tour.link_target(k))
                .is_some_and(|v| v.first == h)
    }

    /// The maximal runs of single steps in one heading through position
    /// `i`: along the link out of `i` and along the link into it (positions
    /// `s..=e`, the last run cell before the terminal at most).
    fn straight_runs_at(&self, i: usize) -> SmallVec<[(usize, usize); 2]> {
        let n = self.tour.len();
        let mut runs = SmallVec::new();
        for k in [Some(i), i.checked_sub(1)].into_iter().flatten() {
            if k >= self.tour.link_count() {
                continue;
            }
            let Some(h) =
                self.oracle.direct(self.tour.cell(k), self.tour.link_target(k)).map(|v| v.first)
            else {
                continue;
            };
            let mut s = k;
            while s >= 1 && self.steps_along(s - 1, h) {
                s -= 1;
            }
            let mut e = k + 1;
            while e < n && self.steps_along(e, h) {
                e += 1;
            }
            let run = (s, e.min(n - 1));
            if !runs.contains(&run) {
                runs.push(run);
            }
        }
        runs
    }

    /// Tries moving the segment at positions `s..=e` next to the candidates
    /// of its end cells.
    fn or_opt_segment(&mut self, s: usize, e: usize, best: &mut Option<(Segs, Evaluation)>) {
        // Taking the segment out must pay for closing the gap.
        let before = self.tour.cell(s - 1);
        let after = self.tour.link_target(e);
        let cut = self.tour.link(s - 1).cost
            + self.tour.link(e).cost
            + self.tour.turn_at(s - 1)
            + self.tour.turn_at(s)
            + if e != s { self.tour.turn_at(e) } else { 0.0 }
            + self.tour.turn_at(e + 1);
        // What taking the segment out can save at most: the closing link
        // bounded by its length, or with the turns at its ends too where
        // `turn_aware_gap` says so.
        let by_length =
            (!self.turn_aware_gap).then(|| cut - self.oracle.lower_bound(before, after));
        if by_length.is_some_and(|t| t <= self.eps) {
            return;
        }
        let gap = Gap { cut, bound: self.tour.or_opt_gap_bound(self.oracle, s, e) };
        let taken_out = by_length.unwrap_or(cut - gap.bound);
        if taken_out <= self.eps {
            return;
        }
        let mut ends: SmallVec<[CellId; 2]> = smallvec![self.tour.cell(s)];
        if e != s {
            ends.push(self.tour.cell(e));
        }
        for x in ends {
            let cands = CandidateList::from_slice(self.cand.of(x));
            for c in cands {
                let Some(j) = self.tour.pos(c) else { continue };
                if (s..=e).contains(&j) {
                    continue;
                }
                let room = self.removable(j).max(if j >= 1 { self.removable(j - 1) } else { 0.0 });
                if taken_out + room - self.oracle.lower_bound(x, c) <= self.eps {
                    continue;
                }
                // Insert right after c (link c → x) or right before it
                // (link x → c); x's end of the segment faces c, which
                // fixes the orientation.
                for (p, x_first) in [(Some(j), true), (j.checked_sub(1), false)] {
                    let Some(p) = p else { continue };
                    if p + 1 >= s && p <= e {
                        continue;
                    }
                    let x_is_head = x == self.tour.cell(s);
                    self.or_opt_insert(s, e, p, x_is_head != x_first, gap, best);
                }
            }
        }
    }

    /// Evaluates the segment `s..=e` (reversed if `rev`) moved to just after
    /// position `p`: by the tour's O(1) move when the segment and `p` are
    /// apart, else as a general reconnection.
    fn or_opt_insert(
        &mut self,
        s: usize,
        e: usize,
        p: usize,
        rev: bool,
        gap: Gap,
        best: &mut Option<(Segs, Evaluation)>,
    ) {
        let n = self.tour.len();
        if p + 3 <= s || p >= e + 2 {
            // The move cuts `gap.cut` and link `p`; when closing the gap
            // alone cannot cost less, `could_gain` would refuse it first.
            if gap.bound >= gap.cut + self.removable(p) - 1e-9 + GAP_MARGIN {
                return;
            }
            self.stats.evaluations += 1;
            if let Some((segs, ev)) =
                self.tour.or_opt_move_given(self.oracle, s, e, p, rev, gap.bound)
                && ev.delta < best.as_ref().map_or(-self.eps, |(_, b)| b.delta)
            {
                *best = Some((segs, ev));
            }
            return;
        }
        let (head, tail) = if rev { (e, s) } else { (s, e) };
        let mut cuts = [s - 1, e, p];
        cuts.sort_unstable();
        let old = self.cut_cost(&cuts);
        let links = [
            (self.at(s - 1), self.at(e + 1)),
            (self.at(p), self.at(head)),
            (self.at(tail), self.at(p + 1)),
        ];
        if !self.may_gain(old, &links) {
            return;
        }
        let moved = Seg { lo: s as u32, hi: e as u32, rev };
        let mut segs: Segs = smallvec![];
        if p + 1 < s {
            segs.push(Seg::fwd(0, p));
            segs.push(moved);
            segs.push(Seg::fwd(p + 1, s - 1));
            if e + 1 < n {
                segs.push(Seg::fwd(e + 1, n - 1));
            }
        } else {
            segs.push(Seg::fwd(0, s - 1));
            segs.push(Seg::fwd(e + 1, p));
            segs.push(moved);
            if p + 1 < n {
                segs.push(Seg::fwd(p + 1, n - 1));
            }
        }
        self.consider(segs, best);
    }

    /// Sequential 3-opt from the link out of `a`: A=[0..x] B=[x+1..y]
    /// C=[y+1..z] D=[z+1..], reconnected as A C B D, A C B' D, A C' B D or
    /// A B' C' D, with the first new link from `a` to one of its candidates.
    pub(super) fn three_opt(&mut self, a: CellId) -> Option<(Segs, Evaluation)> {
        let n = self.tour.len();
        let x = self.tour.pos(a)?;
        if x + 2 >= n {
            return None;
        }
        let t2 = self.tour.cell(x + 1);
        let removed = self.tour.link(x).cost + self.tour.turn_at(x) + self.tour.turn_at(x + 1);
        let mut best = None;
        let cand_a = CandidateList::from_slice(self.cand.of(a));
        let cand_t2 = CandidateList::from_slice(self.cand.of(t2));
        let cut = Cut { a, x, t2 };
        for c in cand_a {
            let Some(y1) = self.tour.pos(c) else { continue };
            if y1 <= x + 1 || self.oracle.lower_bound(a, c) >= removed {
                continue;
            }
            self.three_opt_c_first(cut, y1, &cand_t2, &mut best);
            self.three_opt_c_reversed(cut, y1, &cand_t2, &mut best);
            self.three_opt_b_reversed(cut, y1, &cand_t2, &mut best);
        }
        best
    }

    /// `a` → head of C (C starts at `y1`): A C B D and A C B' D.
    fn three_opt_c_first(
        &mut self,
        Cut { a, x, t2 }: Cut,
        y1: usize,
        cand_t2: &CandidateList,
        best: &mut Option<(Segs, Evaluation)>,
    ) {
        let n = self.tour.len();
        let y = y1 - 1;
        let cand_y = CandidateList::from_slice(self.cand.of(self.tour.cell(y)));
        for (d, reverse_b) in
            cand_t2.iter().map(|&d| (d, false)).chain(cand_y.iter().map(|&d| (d, true)))
        {
            let Some(z) = self.tour.pos(d) else { continue };
            if z < y1 {
                continue;
            }
            let old = self.cut_cost(&[x, y, z]);
            let links = if reverse_b {
                [(a, self.at(y1)), (self.at(z), self.at(y)), (t2, self.at(z + 1))]
            } else {
                [(a, self.at(y1)), (self.at(z), t2), (self.at(y), self.at(z + 1))]
            };
            if !self.may_gain(old, &links) {
                continue;
            }
            let b = if reverse_b { Seg::rev(x + 1, y) } else { Seg::fwd(x + 1, y) };
            let mut segs: Segs = smallvec![Seg::fwd(0, x), Seg::fwd(y1, z), b];
            segs.extend(tail(z, n));
            self.consider(segs, best);
        }
    }

    /// `a` → C' head (C ends at `z`): A C' B D.
    fn three_opt_c_reversed(
        &mut self,
        Cut { a, x, t2 }: Cut,
        z: usize,
        cand_t2: &CandidateList,
        best: &mut Option<(Segs, Evaluation)>,
    ) {
        let n = self.tour.len();
        for &d in cand_t2 {
            let Some(p) = self.tour.pos(d) else { continue };
            if p < x + 2 || p > z {
                continue;
            }
            let y = p - 1;
            let old = self.cut_cost(&[x, y, z]);
            if !self.may_gain(
                old,
                &[(a, self.at(z)), (self.at(y + 1), t2), (self.at(y), self.at(z + 1))],
            ) {
                continue;
            }
            let mut segs: Segs = smallvec![Seg::fwd(0, x), Seg::rev(y + 1, z), Seg::fwd(x + 1, y)];
            segs.extend(tail(z, n));
            self.consider(segs, best);
        }
    }

    /// `a` → B' head (B ends at `y`): A B' C' D.
    fn three_opt_b_reversed(
        &mut self,
        Cut { a, x, t2 }: Cut,
        y: usize,
        cand_t2: &CandidateList,
        best: &mut Option<(Segs, Evaluation)>,
    ) {
        let n = self.tour.len();
        for &d in cand_t2 {
            let Some(z) = self.tour.pos(d) else { continue };
            if z <= y {
                continue;
            }
            let old = self.cut_cost(&[x, y, z]);
            if !self.may_gain(
                old,
                &[(a, self.at(y)), (t2, self.at(z)), (self.at(y + 1), self.at(z + 1))],
            ) {
                continue;
            }
            let mut segs: Segs = smallvec![Seg::fwd(0, x), Seg::rev(x + 1, y), Seg::rev(y + 1, z)];
            segs.extend(tail(z, n));
            self.consider(segs, best);
        }
    }
}
