//! The two most frequent moves evaluated in O(1) in general position:
//! 2-opt and or-opt whose new links do not share a cell whose turn they
//! would both change.

use super::{Evaluation, MAX_SEGS, Seg, Segs, could_gain, could_gain_given};
use crate::area::Dir;
use crate::plan::links::{LinkOracle, LinkRef, Variant};
use crate::plan::tour::Tour;
use smallvec::SmallVec;

/// Fast exact evaluation of the two most frequent moves in general
/// position, where the new links do not share a cell whose turn they would
/// both change: each new link then picks its best variant on its own. They
/// agree with [`Tour::evaluate`] (checked by the property tests) and, like
/// it, return `None` early when a lower bound shows no gain, or when a link
/// is impossible.
impl Tour {
    /// The heading arriving at position `i` (the tour's heading at 0).
    pub(crate) fn turn_into(&self, i: usize) -> Option<Dir> {
        if i == 0 { self.heading() } else { Some(self.link(i - 1).last) }
    }

    /// The heading leaving position `i`; none at the end.
    pub(crate) fn turn_out_of(&self, i: usize) -> Option<Dir> {
        (i < self.len()).then(|| self.link(i).first)
    }

    /// 2-opt reversing positions `p+1..=q` (`q ≥ p + 2`).
    pub fn two_opt_move(
        &self,
        oracle: &mut LinkOracle,
        p: usize,
        q: usize,
    ) -> Option<(Segs, Evaluation)> {
        let n = self.len();
        debug_assert!(q >= p + 2 && q < n);
        let (a, b, c, d) = (self.cell(p), self.cell(q), self.cell(p + 1), self.link_target(q));
        let old = self.link(p).cost
            + self.link(q).cost
            + self.turn_at(p)
            + self.turn_at(p + 1)
            + self.turn_at(q)
            + self.turn_at(q + 1);
        let (into_b, out_of_c) =
            (Some(self.link(q - 1).last.opposite()), Some(self.link(p + 1).first.opposite()));
        let (tin, tout) = (self.turn_into(p), self.turn_out_of(q + 1));
        if !could_gain(oracle, old, &[(a, b, tin, into_b), (c, d, out_of_c, tout)]) {
            return None;
        }
        let (r1, r2) = (oracle.link(a, b), oracle.link(c, d));
        let (v1, c1) = oracle.best_between(&r1, tin, into_b);
        let (v2, c2) = oracle.best_between(&r2, out_of_c, tout);
        let mut segs: Segs = smallvec::smallvec![Seg::fwd(0, p), Seg::rev(p + 1, q)];
        let mut choices: SmallVec<[Variant; MAX_SEGS]> = smallvec::smallvec![v1, v2];
        if q + 1 < n {
            segs.push(Seg::fwd(q + 1, n - 1));
            choices.push(self.link(n - 1));
        }
        Some((segs, Evaluation { delta: c1 + c2 - old, choices }))
    }

    /// The best pair of links into and out of a single moved cell, whose
    /// turn couples them: (in, out, their cost with every turn).
    #[inline]
    fn single_cell_links(
        &self,
        oracle: &LinkOracle,
        ri: &LinkRef,
        ro: &LinkRef,
        tin: Option<Dir>,
        tout: Option<Dir>,
    ) -> (Variant, Variant, f64) {
        let t = self.turns();
        let mut best = (oracle.get(ri, 0), oracle.get(ro, 0), f64::INFINITY);
        for k in 0..ri.len() {
            let vi = oracle.get(ri, k);
            let ci = tin.map_or(0.0, |d| t.between(d, vi.first)) + vi.cost;
            for l in 0..ro.len() {
                let vo = oracle.get(ro, l);
                let c = ci
                    + t.between(vi.last, vo.first)
                    + vo.cost
                    + tout.map_or(0.0, |d| t.between(vo.last, d));
                if c < best.2 {
                    best = (vi, vo, c);
                }
            }
        }
        best
    }

    /// A lower bound on the link that closes the gap moving positions
    /// `s..=e` away leaves (from `s − 1` to the cell after `e`), the turns
    /// at both its ends counted: the same wherever the segment goes.
    pub fn or_opt_gap_bound(&self, oracle: &LinkOracle, s: usize, e: usize) -> f64 {
        oracle.lower_bound_between(
            self.cell(s - 1),
            self.link_target(e),
            self.turn_into(s - 1),
            self.turn_out_of(e + 1),
        )
    }

    /// Or-opt moving positions `s..=e` (`s ≥ 1`) to just after position `p`,
    /// reversed when `rev`, for `p ≤ s − 3` or `p ≥ e + 2`.
    pub fn or_opt_move(
        &self,
        oracle: &mut LinkOracle,
        s: usize,
        e: usize,
        p: usize,
        rev: bool,
    ) -> Option<(Segs, Evaluation)> {
        let gap = self.or_opt_gap_bound(oracle, s, e);
        self.or_opt_move_given(oracle, s, e, p, rev, gap)
    }

    /// [`Self::or_opt_move`] with the gap's bound already known
    /// ([`Self::or_opt_gap_bound`]): a search tries each segment at many
    /// places.
    pub fn or_opt_move_given(
        &self,
        oracle: &mut LinkOracle,
        s: usize,
        e: usize,
        p: usize,
        rev: bool,
        gap_bound: f64,
    ) -> Option<(Segs, Evaluation)> {
        let n = self.len();
        debug_assert!(s >= 1 && e < n && s <= e && (p + 3 <= s || p >= e + 2) && p < n);
        let (head, tail) =
            if rev { (self.cell(e), self.cell(s)) } else { (self.cell(s), self.cell(e)) };
        let (gap_from, gap_to) = (self.cell(s - 1), self.link_target(e));
        let (ins_from, ins_to) = (self.cell(p), self.link_target(p));
        let mut old = self.link(s - 1).cost
            + self.link(e).cost
            + self.link(p).cost
            + self.turn_at(s - 1)
            + self.turn_at(s)
            + self.turn_at(e + 1)
            + self.turn_at(p)
            + self.turn_at(p + 1);
        if e != s {
            old += self.turn_at(e);
        }
        let (gap_in, gap_out) = (self.turn_into(s - 1), self.turn_out_of(e + 1));
        let tin = self.turn_into(p);
        let tout = self.turn_out_of(p + 1);
        // The headings leaving the moved segment's head and entering its tail.
        let (inner_out, inner_in) = match (e > s, rev) {
            (false, _) => (None, None),
            (true, true) => {
                (Some(self.link(e - 1).last.opposite()), Some(self.link(s).first.opposite()))
            }
            (true, false) => (Some(self.link(s).first), Some(self.link(e - 1).last)),
        };
        let new_links = [
            (gap_from, gap_to, gap_in, gap_out),
            (ins_from, head, tin, inner_out),
            (tail, ins_to, inner_in, tout),
        ];
        if !could_gain_given(oracle, old, &new_links, Some(gap_bound)) {
            return None;
        }
        let rc = oracle.link(gap_from, gap_to);
        let ri = oracle.link(ins_from, head);
        let ro = oracle.link(tail, ins_to);
        let (vc, cc) = oracle.best_between(&rc, gap_in, gap_out);
        let (vi, vo, cio) = if e > s {
            let (vi, ci) = oracle.best_between(&ri, tin, inner_out);
            let (vo, co) = oracle.best_between(&ro, inner_in, tout);
            (vi, vo, ci + co)
        } else {
            self.single_cell_links(oracle, &ri, &ro, tin, tout)
        };
        let moved = Seg { lo: s as u32, hi: e as u32, rev };
        let mut segs: Segs = SmallVec::new();
        let mut choices: SmallVec<[Variant; MAX_SEGS]> = SmallVec::new();
        if p + 3 <= s {
            segs.extend([Seg::fwd(0, p), moved, Seg::fwd(p + 1, s - 1)]);
            choices.extend([vi, vo, vc]);
            if e + 1 < n {
                segs.push(Seg::fwd(e + 1, n - 1));
                choices.push(self.link(n - 1));
            }
        } else {
            segs.extend([Seg::fwd(0, s - 1), Seg::fwd(e + 1, p), moved]);
            choices.extend([vc, vi, vo]);
            if p + 1 < n {
                segs.push(Seg::fwd(p + 1, n - 1));
                choices.push(self.link(n - 1));
            }
        }
        Some((segs, Evaluation { delta: cc + cio - old, choices }))
    }
}
