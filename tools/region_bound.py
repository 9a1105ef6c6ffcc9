#!/usr/bin/env python3
"""A lower bound on every closed coverage tour of a large map, by splitting
the passage programme into blocks (Lagrangian decomposition).

The passage formulation (see `passage_optimum.py` and `src/plan/bound.rs`)
is solved as an LP first. Its move-balance rows between cells of different
blocks are then moved into the objective with the LP's row duals as
multipliers, which leaves one independent integer programme per block:
that block's passages (costs shifted by the duals of the block-crossing
moves they use), its own move balances and its coverage rows. For any
multipliers the sum of the blocks' integer optima is at most the integer
optimum of the whole programme, hence at most every tour's energy; with
the LP's duals it is at least the LP bound, and it rises by what
integrality costs inside each block. HiGHS solves each block within a time
limit and its proved dual bound is summed, so a stopped block still gives
a valid (weaker) bound.

    python3 tools/region_bound.py --map config/examples/campus.txt --neighbourhood 8 \
        --block 18 --time-limit 1500 --jobs 2

prints the LP, each block (cells, its LP share, its bound, HiGHS's status)
and the total. Needs `pip install highspy numpy`. Not used by the tests or
at run time.
"""
import argparse
import collections
import multiprocessing
import os
import sys
import time

import highspy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import passage_optimum as po  # noqa: E402


def build(free, start, gamma, neighbourhood):
    """Passages and rows: (kind, key, {passage: coefficient}, lo) for every
    move (kind "move", key (cell, heading), = 0) and cell ("cover", ≥ 1)."""
    passages = po.passages(free, start, gamma, neighbourhood)
    heads = range(0, 8, 2) if neighbourhood == 4 else range(8)
    ends = collections.defaultdict(list)
    by_cell = collections.defaultdict(list)
    for k, (cell, a, b, _) in enumerate(passages):
        ends[(cell, a)].append(k)
        ends[(cell, b)].append(k)
        by_cell[cell].append(k)
    rows = []
    for cell in sorted(free):
        for d in (h for h in heads if h < 4):
            if po.legal(free, cell, d):
                count = collections.Counter(ends[(cell, d)])
                count.subtract(ends[(po.neighbour(cell, d), po.opposite(d))])
                rows.append(("move", (cell, d), {k: v for k, v in count.items() if v}, 0.0))
    for cell in sorted(free):
        rows.append(("cover", cell, {k: 1 for k in by_cell[cell]}, 1.0))
    return passages, rows


def solve(costs, rows, columns, integer, time_limit):
    """min costs·x over `columns` (indices into costs) subject to `rows`
    (only their coefficients on those columns); returns (HiGHS, model
    status, objective, dual bound, row duals)."""
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("threads", 1)
    h.setOptionValue("time_limit", float(time_limit))
    where = {k: i for i, k in enumerate(columns)}
    n = len(columns)
    idx = np.arange(n, dtype=np.int32)
    h.addVars(n, np.zeros(n), np.full(n, highspy.kHighsInf))
    h.changeColsCost(n, idx, np.array([costs[k] for k in columns]))
    if integer:
        h.changeColsIntegrality(n, idx, np.full(n, highspy.HighsVarType.kInteger, dtype=np.uint8))
    for kind, _, coeffs, lo in rows:
        cols = [(where[k], v) for k, v in coeffs.items() if k in where]
        hi = 0.0 if kind == "move" else highspy.kHighsInf
        ci = np.array([c for c, _ in cols], dtype=np.int32)
        h.addRow(lo, hi, len(ci), ci, np.array([float(v) for _, v in cols]))
    h.run()
    status = h.modelStatusToString(h.getModelStatus())
    info = h.getInfo()
    objective = info.objective_function_value
    dual = info.mip_dual_bound if integer else objective
    duals = list(h.getSolution().row_dual) if not integer else []
    return status, objective, dual, duals


# What the block workers need: (shifted costs, rows by block, passages by
# block, passages, time limit); set before the workers are forked.
JOB = None


def solve_block(b):
    shifted, rows_of, blocks, passages, time_limit = JOB
    cols = blocks[b]
    t = time.time()
    _, share, _, _ = solve(shifted, rows_of[b], cols, False, 600)
    status, best, dual, _ = solve(shifted, rows_of[b], cols, True, time_limit)
    cells = len({passages[k][0] for k in cols})
    print(f"  block {b} done: bound {dual:.4f} ({status}, {time.time() - t:.0f} s)", flush=True)
    return cells, share, status, best, dual, time.time() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--map", required=True)
    ap.add_argument("--neighbourhood", type=int, choices=(4, 8), default=8)
    ap.add_argument("--gamma", type=float, default=po.PAPER_GAMMA_KJ_PER_DEG, help="kJ/deg")
    ap.add_argument("--block", type=int, default=18, help="block side, cells")
    ap.add_argument("--time-limit", type=float, default=300.0, help="seconds per block")
    ap.add_argument("--only", help="solve only these blocks, e.g. '0,3;1,1' (the total is then partial)")
    ap.add_argument("--jobs", type=int, default=1, help="blocks solved at once (one core each)")
    args = ap.parse_args()
    free, start = po.read_map(args.map)
    passages, rows = build(free, start, args.gamma, args.neighbourhood)
    costs = [p[3] for p in passages]
    every = list(range(len(passages)))
    t0 = time.time()
    status, lp, _, duals = solve(costs, rows, every, False, 3600)
    if status != "Optimal":
        sys.exit(f"{args.map}: the LP ended {status}")
    print(f"LP {lp:.4f} kJ ({len(passages)} passages, {time.time() - t0:.1f} s)", flush=True)

    block = lambda cell: (cell[0] // args.block, cell[1] // args.block)
    crosses = lambda row: row[0] == "move" and block(row[1][0]) != block(
        po.neighbour(row[1][0], row[1][1]))
    crossing = [(r, y) for r, (row, y) in enumerate(zip(rows, duals)) if crosses(row)]
    # Lagrangian costs: c − Σ y_r · a_r over the crossing rows moved up.
    shifted = list(costs)
    for r, y in crossing:
        for k, v in rows[r][2].items():
            shifted[k] -= y * v
    kept = [row for row in rows if not crosses(row)]
    blocks = collections.defaultdict(list)
    for k, p in enumerate(passages):
        blocks[block(p[0])].append(k)
    rows_of = collections.defaultdict(list)
    for row in kept:
        rows_of[block(row[1][0] if row[0] == "move" else row[1])].append(row)
    print(f"{len(blocks)} blocks of {args.block}×{args.block}, {len(crossing)} crossing moves",
          flush=True)
    wanted = sorted(blocks)
    if args.only:
        wanted = [tuple(int(v) for v in b.split(",")) for b in args.only.split(";")]
    global JOB
    JOB = (shifted, rows_of, blocks, passages, args.time_limit)
    with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
        results = pool.map(solve_block, wanted, chunksize=1)
    total_lp = total = 0.0
    for b, (cells, share, status, best, dual, secs) in zip(wanted, results):
        print(f"block {b}: {cells} cells, LP share {share:.4f}, bound {dual:.4f} "
              f"(+{dual - share:.4f}; best {best:.4f}, {status}, {secs:.0f} s)")
        total_lp += share
        total += dual
    print(f"sum of LP shares {total_lp:.4f} kJ (the LP: {lp:.4f})")
    print(f"bound {total:.4f} kJ ({100 * (total / lp - 1):.2f} % above the LP)")


if __name__ == "__main__":
    main()
