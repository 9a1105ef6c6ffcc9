#!/usr/bin/env python3
"""Side by side: eecpp's tour of a map and HiGHS's best passages of it, as
written by `tools/passage_optimum.py --incumbent --passages-out DIR`.

    python3 tools/plot_passages.py MAP DIR/NAME_highs.csv DIR/NAME_eecpp.csv out.png

MAP is the map file the passages were solved on (`eecpp gen-map --seed S
--rows N --cols N --out MAP` for the bound benchmark's maps). Each title
counts steps and quarter turns (4-neighbourhood); a passage used twice is
drawn twice as thick, a U-turn as a dead end. Needs matplotlib (`pip
install matplotlib`). Not used by the tests or at run time.
"""

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Headings in eecpp's order (E, NE, N, NW, W, SW, S, SE) as (row, column) steps.
STEPS = [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)]


def draw_map(ax, rows, title):
    for r, line in enumerate(rows):
        for c, ch in enumerate(line):
            if ch == "#":
                ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, color="0.3"))
            elif ch == "S":
                ax.plot(c, r, "go", ms=8)
    ax.set_xlim(-1, len(rows[0]))
    ax.set_ylim(len(rows), -1)
    ax.set_aspect("equal")
    ax.set_title(title)


def quarter_turns(walk):
    n, turns = len(walk), 0
    for i in range(n):
        (ar, ac), (br, bc), (cr, cc) = walk[i - 1], walk[i], walk[(i + 1) % n]
        d1, d2 = (br - ar, bc - ac), (cr - br, cc - bc)
        if d1 != d2:
            turns += 1 if d1[0] * d2[0] + d1[1] * d2[1] == 0 else 2
    return turns


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    map_path, highs_path, eecpp_path, out = sys.argv[1:]
    rows = [l.rstrip("\n") for l in open(map_path) if l.strip() and not l.startswith(";")]
    walk = [(int(r["row"]), int(r["col"])) for r in csv.DictReader(open(eecpp_path))]
    passages = [{k: int(v) for k, v in p.items()} for p in csv.DictReader(open(highs_path))]
    fig, (ours, best) = plt.subplots(1, 2, figsize=(16, 8))
    draw_map(ours, rows, f"eecpp: {len(walk)} steps, {quarter_turns(walk)} quarter turns")
    ours.plot([c for _, c in walk + walk[:1]], [r for r, _ in walk + walk[:1]], "b-", lw=1.2)
    steps = sum(p["count"] for p in passages)
    turns = 0
    for p in passages:
        steps_apart = abs(p["a"] - p["b"]) % 8
        angle = min(steps_apart, 8 - steps_apart)  # 4: straight on, 0: back the same way
        turns += p["count"] * {4: 0, 2: 1, 0: 2}.get(angle, 0)
    draw_map(best, rows, f"HiGHS: {steps} passages, {turns} quarter turns")
    for p in passages:
        for d in (p["a"], p["b"]):
            dr, dc = STEPS[d]
            best.plot([p["col"], p["col"] + dc / 2], [p["row"], p["row"] + dr / 2], "r-",
                      lw=1.2 * p["count"])
    plt.tight_layout()
    plt.savefig(out, dpi=70)


if __name__ == "__main__":
    main()
