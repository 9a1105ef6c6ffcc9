#!/usr/bin/env python3
"""Proved optima (or proved lower bounds) of closed coverage tours on the
bound benchmark's generated maps, for `cargo bench --bench bound`.

The model is the passage formulation of `src/plan/bound.rs` in the
4-neighbourhood, solved as an integer programme by HiGHS (`pip install
highspy`): every visit of a cell is a passage (in along one move, out along
another, the same one back for a U-turn) costing half of each move and the
turn between them, free at the start cell; each cell gets at least one
passage; the passages at the two ends of every move balance. A solution whose
used moves fall apart into several pieces gets a cut (at least two crossings
of each piece's boundary) and is solved again.

The integer optimum is a lower bound on every tour. It is a tour itself when
its passages chain into one closed walk, which the script checks ("optimal");
otherwise, or when the time limit stops HiGHS first, it reports HiGHS's
proved lower bound ("bound").

With `--incumbent` HiGHS starts from eecpp's own tour of each map (`eecpp
plan --json`, its passages counted along the walk; their cost is printed
and equals the tour's energy): a feasible solution lets branch-and-bound
prune from the first node, so the proved bound rises faster under a time
limit. `--ratios` picks the turn costs solved.

Run from the repository root after `cargo build --release`:

    python3 tools/passage_optimum.py --sides 12,20 --seeds 1,2,3,4 \
        --time-limit 300 > benches/data/passage_optima.csv

Not used by the tests or at run time: its output is committed.
"""
import argparse
import os
import collections
import json
import subprocess
import sys
import tempfile

import highspy
import numpy as np

LAMBDA_KJ_PER_M = 0.1164
PAPER_GAMMA_KJ_PER_DEG = 0.0173
CELL_M = 10.0
# Headings in eecpp's order (E, NE, N, NW, W, SW, S, SE) as (row, column)
# steps; rows grow southwards. The 4-neighbourhood uses the even ones.
STEPS = [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)]
RATIOS = [("paper", 90.0 * PAPER_GAMMA_KJ_PER_DEG / (LAMBDA_KJ_PER_M * CELL_M)), ("5", 5.0), ("50", 50.0)]


def read_map(path):
    rows = [l.rstrip("\n") for l in open(path) if l.strip() and not l.startswith(";")]
    free = {(r, c) for r, line in enumerate(rows) for c, ch in enumerate(line) if ch != "#"}
    start = next((r, c) for r, line in enumerate(rows) for c, ch in enumerate(line) if ch == "S")
    return free, start


def neighbour(cell, d):
    return (cell[0] + STEPS[d][0], cell[1] + STEPS[d][1])


def opposite(d):
    return (d + 4) % 8


def legal(free, cell, d):
    """A step as eecpp's grid allows it: into a free cell, and a diagonal
    only between two free cells (no corner cutting)."""
    if neighbour(cell, d) not in free:
        return False
    return d % 2 == 0 or (neighbour(cell, (d + 7) % 8) in free and neighbour(cell, (d + 1) % 8) in free)


def passages(free, start, gamma, neighbourhood):
    move = LAMBDA_KJ_PER_M * CELL_M
    out = []
    heads = range(0, 8, 2) if neighbourhood == 4 else range(8)
    for cell in sorted(free):
        ways = [d for d in heads if legal(free, cell, d)]
        for i, a in enumerate(ways):
            for b in ways[i:]:
                steps = (b - opposite(a)) % 8
                deg = 45.0 * min(steps, 8 - steps)
                turn = 0.0 if cell == start else gamma * deg
                half = lambda d: 0.5 * move * (2 ** 0.5 if d % 2 else 1.0)
                out.append((cell, a, b, half(a) + half(b) + turn))
    return out


# Set from --highs-log: HiGHS's own log (the dual bound as the search goes) goes there.
HIGHS_LOG = None


class Model:
    def __init__(self, free, start, gamma, neighbourhood, integer, time_limit):
        self.free, self.start = free, start
        self.heads = range(0, 8, 2) if neighbourhood == 4 else range(8)
        self.vars = passages(free, start, gamma, neighbourhood)
        self.h = highspy.Highs()
        self.h.setOptionValue("output_flag", HIGHS_LOG is not None)
        if HIGHS_LOG is not None:
            self.h.setOptionValue("log_to_console", False)
            self.h.setOptionValue("log_file", HIGHS_LOG)
        self.h.setOptionValue("threads", 1)
        self.h.setOptionValue("time_limit", float(time_limit))
        n = len(self.vars)
        idx = np.arange(n, dtype=np.int32)
        self.h.addVars(n, np.zeros(n), np.full(n, highspy.kHighsInf))
        self.h.changeColsCost(n, idx, np.array([v[3] for v in self.vars]))
        if integer:
            kinds = np.full(n, highspy.HighsVarType.kInteger, dtype=np.uint8)
            self.h.changeColsIntegrality(n, idx, kinds)
        self.ends = collections.defaultdict(list)  # (cell, heading) -> passages using it
        by_cell = collections.defaultdict(list)
        for k, (cell, a, b, _) in enumerate(self.vars):
            self.ends[(cell, a)].append(k)
            self.ends[(cell, b)].append(k)
            by_cell[cell].append(k)
        for cell in free:
            for d in (h for h in self.heads if h < 4):  # each move once
                if legal(free, cell, d):
                    count = collections.Counter(self.ends[(cell, d)])
                    count.subtract(self.ends[(neighbour(cell, d), opposite(d))])
                    self.row(0.0, 0.0, {k: v for k, v in count.items() if v})
        for cell in free:
            self.row(1.0, highspy.kHighsInf, {k: 1 for k in by_cell[cell]})

    def row(self, lo, hi, coeffs):
        idx = np.array(list(coeffs), dtype=np.int32)
        self.h.addRow(lo, hi, len(idx), idx, np.array([float(v) for v in coeffs.values()]))

    def pieces(self, x):
        joined = collections.defaultdict(set)
        for k in np.nonzero(x > 1e-6)[0]:
            cell, a, b, _ = self.vars[k]
            for d in (a, b):
                joined[cell].add(neighbour(cell, d))
                joined[neighbour(cell, d)].add(cell)
        seen, out = set(), []
        for s in self.free:
            if s in seen:
                continue
            piece, stack = {s}, [s]
            seen.add(s)
            while stack:
                for w in joined[stack.pop()]:
                    if w not in seen:
                        seen.add(w)
                        piece.add(w)
                        stack.append(w)
            out.append(piece)
        return out

    def cut(self, piece):
        count = collections.Counter()
        for cell in piece:
            for d in self.heads:
                if legal(self.free, cell, d) and neighbour(cell, d) not in piece:
                    count.update(self.ends[(cell, d)])
        self.row(2.0, highspy.kHighsInf, dict(count))

    def used(self, x):
        """The passages of a solution: (row, col, heading in, heading out, count)."""
        return [(self.vars[k][0][0], self.vars[k][0][1], self.vars[k][1], self.vars[k][2],
                 int(round(x[k]))) for k in np.nonzero(x > 0.5)[0]]

    def closed_walks(self, x):
        """Closed walks the passages chain into (greedily)."""
        items = []
        for k in np.nonzero(x > 0.5)[0]:
            cell, a, b, _ = self.vars[k]
            items += [(cell, a, b)] * int(round(x[k]))
        used = [False] * len(items)
        at = collections.defaultdict(list)
        for i, (cell, _, _) in enumerate(items):
            at[cell].append(i)
        walks = 0
        for i in range(len(items)):
            if used[i]:
                continue
            walks += 1
            used[i] = True
            cell, _, d = items[i]
            while True:
                cell, back = neighbour(cell, d), opposite(d)
                nxt = next((j for j in at[cell] if not used[j] and back in items[j][1:]), None)
                if nxt is None:
                    break
                used[nxt] = True
                _, a, b = items[nxt]
                d = b if a == back else a
        return walks


def tour_walk(eecpp, path, gamma, neighbourhood):
    """eecpp's own tour of the map as a closed walk of cells (its waypoints
    joined by straight steps) and its energy, from `eecpp plan --json`."""
    out = subprocess.run(
        [eecpp, "plan", "--map", path, "--neighbourhood", str(neighbourhood),
         "--gamma", repr(gamma), "--json"], check=True, capture_output=True, text=True).stdout
    drone = json.loads(out)["drones"][0]
    corners = [(w["row"], w["col"]) for w in drone["waypoints"]]
    walk = [corners[0]]
    for (r, c) in corners[1:] + corners[:1]:
        while walk[-1] != (r, c):
            pr, pc = walk[-1]
            walk.append((pr + (r > pr) - (r < pr), pc + (c > pc) - (c < pc)))
    return walk[:-1], drone["energy_kj"]


def heading(a, b):
    return STEPS.index((b[0] - a[0], b[1] - a[1]))


def incumbent(model, walk):
    """The passage counts of a closed walk: a feasible integer solution."""
    index = {(cell, a, b): k for k, (cell, a, b, _) in enumerate(model.vars)}
    x = np.zeros(len(model.vars))
    n = len(walk)
    for i, cell in enumerate(walk):
        back = heading(cell, walk[i - 1])
        on = heading(cell, walk[(i + 1) % n])
        x[index[(cell, min(back, on), max(back, on))]] += 1
    return x


def solve(free, start, gamma, neighbourhood, time_limit, walk=None, max_solves=None):
    lp = Model(free, start, gamma, neighbourhood, False, time_limit)
    lp.h.run()
    lp_kj = lp.h.getInfo().objective_function_value
    m = Model(free, start, gamma, neighbourhood, True, time_limit)
    start_x = None
    if walk is not None:
        start_x = incumbent(m, walk)
        kj = float(start_x @ np.array([v[3] for v in m.vars]))
        print(f"  its passages cost {kj:.4f} kJ", file=sys.stderr, flush=True)
    cuts = 0
    # Every solve's optimum or dual bound is a lower bound on every tour (each
    # model relaxes the tour problem); a later solve stopped by the time limit
    # may prove less than an earlier one did, so the highest is kept.
    proved = -np.inf
    solves = 0
    while True:
        solves += 1
        if start_x is not None:
            # Our tour is connected, so it satisfies every cut: each solve starts from it.
            sol = highspy.HighsSolution()
            sol.col_value = list(start_x)
            sol.value_valid = True
            m.h.setSolution(sol)
        m.h.run()
        info = m.h.getInfo()
        status = m.h.getModelStatus()
        x = np.array(m.h.getSolution().col_value)
        print(f"  solve {cuts and 'after ' + str(cuts) + ' cuts' or 'without cuts'}: "
              f"{status}, bound {info.mip_dual_bound:.4f}, best {info.objective_function_value:.4f} kJ",
              file=sys.stderr, flush=True)
        proved = max(proved, info.mip_dual_bound)
        if status != highspy.HighsModelStatus.kOptimal:
            return lp_kj, proved, "bound", cuts, m.used(x)
        pieces = m.pieces(x)
        if len(pieces) == 1:
            kind = "optimal" if m.closed_walks(x) == 1 else "bound"
            return lp_kj, proved, kind, cuts, m.used(x)
        if max_solves is not None and solves >= max_solves:
            # Still in pieces: the optimum of this relaxation is the bound.
            return lp_kj, proved, "bound", cuts, m.used(x)
        for p in pieces:
            m.cut(p)
            cuts += 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--eecpp", default="target/release/eecpp")
    ap.add_argument("--sides", default="12,20")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--incumbent", action="store_true",
                    help="start HiGHS from eecpp's own tour (a feasible solution prunes early)")
    ap.add_argument("--ratios", default="paper,5,50", help="turn costs to solve, of paper,5,50")
    ap.add_argument("--time-limit", type=float, default=300.0, help="seconds per integer solve")
    ap.add_argument("--max-solves", type=int, metavar="N",
                    help="stop after N integer solves even if the best is still in pieces "
                         "(the row is then a bound: the last relaxation's optimum)")
    ap.add_argument("--map", help="one map file instead of generated ones (10 m cells)")
    ap.add_argument("--neighbourhood", type=int, choices=(4, 8), default=4)
    ap.add_argument("--gamma", type=float, default=PAPER_GAMMA_KJ_PER_DEG, help="with --map, kJ/deg")
    ap.add_argument("--passages-out", metavar="DIR",
                    help="write HiGHS's best passages of each map (row,col,a,b,count: the headings "
                         "towards the two neighbours a passage joins, 0 E .. 7 SE) and, with "
                         "--incumbent, eecpp's walk (row,col) to DIR")
    ap.add_argument("--highs-log", metavar="FILE",
                    help="append HiGHS's log (dual bound and best value as it searches) to FILE")
    args = ap.parse_args()
    global HIGHS_LOG
    HIGHS_LOG = args.highs_log

    def dump(name, used, walk):
        if not args.passages_out:
            return
        os.makedirs(args.passages_out, exist_ok=True)
        with open(os.path.join(args.passages_out, f"{name}_highs.csv"), "w") as f:
            f.write("row,col,a,b,count\n")
            f.writelines(f"{r},{c},{a},{b},{n}\n" for r, c, a, b, n in used)
        if walk is not None:
            with open(os.path.join(args.passages_out, f"{name}_eecpp.csv"), "w") as f:
                f.write("row,col\n")
                f.writelines(f"{r},{c}\n" for r, c in walk)
    if args.map:
        free, start = read_map(args.map)
        walk = None
        if args.incumbent:
            walk, tour_kj = tour_walk(args.eecpp, args.map, args.gamma, args.neighbourhood)
            print(f"{args.map}: eecpp's tour {tour_kj:.2f} kJ", file=sys.stderr, flush=True)
        lp_kj, best, kind, cuts, used = solve(free, start, args.gamma, args.neighbourhood,
                                              args.time_limit, walk, args.max_solves)
        dump(os.path.splitext(os.path.basename(args.map))[0], used, walk)
        print("map,neighbourhood,gamma_kj_per_deg,free_cells,lp_kj,best_bound_kj,kind,cuts")
        print(f"{args.map},{args.neighbourhood},{args.gamma},{len(free)},{lp_kj:.4f},{best:.4f},{kind},{cuts}")
        return
    print("side,seed,moves_per_90,free_cells,lp_kj,best_bound_kj,kind,cuts")
    with tempfile.TemporaryDirectory() as tmp:
        for side in [int(s) for s in args.sides.split(",")]:
            for seed in [int(s) for s in args.seeds.split(",")]:
                path = f"{tmp}/m{side}s{seed}.txt"
                subprocess.run(
                    [args.eecpp, "gen-map", "--seed", str(seed), "--rows", str(side),
                     "--cols", str(side), "--out", path], check=True, capture_output=True)
                free, start = read_map(path)
                for label, ratio in (r for r in RATIOS if r[0] in args.ratios.split(",")):
                    gamma = ratio * LAMBDA_KJ_PER_M * CELL_M / 90.0
                    walk = None
                    if args.incumbent:
                        walk, tour_kj = tour_walk(args.eecpp, path, gamma, 4)
                        print(f"{side}x{side} seed {seed} {label}: eecpp's tour {tour_kj:.2f} kJ",
                              file=sys.stderr, flush=True)
                    lp_kj, best, kind, cuts, used = solve(free, start, gamma, 4, args.time_limit,
                                                          walk, args.max_solves)
                    dump(f"{side}x{side}_s{seed}_{label}", used, walk)
                    print(f"{side},{seed},{label},{len(free)},{lp_kj:.4f},{best:.4f},{kind},{cuts}",
                          flush=True)
                    print(f"{side}x{side} seed {seed} {label}: LP {lp_kj:.2f}, {kind} {best:.2f} kJ",
                          file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
