#!/usr/bin/env python3
"""What the sweep costs: cell wall times per task and family of method, from the finished cells.

    python3 timing.py [runs] > timing.md

A cell's time is the `wall_s` of its last epoch in metrics.csv (the trainer's clock for the whole
run, resumed parts included). These are the times of cells run one thread each, two at a time,
at nice 19 on a 2-core machine shared with other work, so they are loaded times, not a
benchmark; they are what the sweep took here. From them: the compute of the whole plan
(the sum of the cells' times, finished ones measured and missing ones estimated by the mean of
the finished cells of the same task and method), its wall time here at two cells at a time, and
on a cluster of 100 cores at one core per cell (cells x mean cell time / cores, the issue's
rule; the slowest cell bounds it from below). Standard library only.
"""
import csv
import glob
import os
import statistics
import sys

TRUST_REGION = {"cpo", "pcpo", "trpo-lag"}
TASKS = ["ant-run", "humanoid-run", "ball-circle", "car-circle", "point-goal", "car-goal",
         "point-button", "car-button"]
ALGOS = 11
SEEDS = 3


def cell_times(runs):
    """{(task, algo): [seconds]} over finished cells at the plans' default limits and others."""
    out = {}
    for path in sorted(glob.glob(os.path.join(runs, "*", "*", "b*", "s*", "metrics.csv"))):
        if not os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            continue
        task, algo = path.split(os.sep)[-5:-3]
        rows = list(csv.DictReader(open(path)))
        if rows:
            out.setdefault((task, algo), []).append(float(rows[-1]["wall_s"]))
    return out


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    runs = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "runs")
    times = cell_times(runs)
    print("| task | cells timed | proximal: mean s (min–max) | trust region: mean s (min–max) |")
    print("|---|---:|---:|---:|")
    total_known, total_cells, estimated = 0.0, 0, 0.0
    slowest = 0.0
    for task in TASKS:
        prox = [t for (k, a), ts in times.items() if k == task and a not in TRUST_REGION for t in ts]
        trust = [t for (k, a), ts in times.items() if k == task and a in TRUST_REGION for t in ts]
        n = len(prox) + len(trust)

        def fmt(ts):
            if not ts:
                return "–"
            return f"{statistics.mean(ts):.0f} ({min(ts):.0f}–{max(ts):.0f})"

        print(f"| {task} | {n} | {fmt(prox)} | {fmt(trust)} |")
        total_known += sum(prox) + sum(trust)
        total_cells += n
        slowest = max([slowest] + prox + trust)
        # Missing cells of the Table 1 plan (11 algorithms x 3 seeds), by the task's family means.
        if n:
            for family, ts, count in (("prox", prox, 8 * SEEDS), ("trust", trust, 3 * SEEDS)):
                if ts and len(ts) < count:
                    estimated += (count - len(ts)) * statistics.mean(ts)
    print()
    print(f"{total_cells} cells timed, {total_known / 3600:.1f} core-hours; mean cell "
          f"{total_known / max(total_cells, 1):.0f} s, slowest {slowest:.0f} s.")
    print(f"At two cells at a time here: {total_known / 2 / 3600:.1f} h of wall time for these "
          f"cells ({2 * 3600 * total_cells / max(total_known, 1):.0f} cells per hour).")
    print(f"On 100 cores at one core a cell: {total_known / 100 / 60:.0f} min for these cells "
          f"(at least the slowest cell, {slowest / 60:.0f} min).")
    if estimated:
        print(f"Missing cells of tasks begun, estimated from their task's means: "
              f"{estimated / 3600:.1f} core-hours more.")


if __name__ == "__main__":
    main()
