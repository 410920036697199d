#!/usr/bin/env python3
"""Figures for the paper's claims, per task and algorithm, from the finished cells of a sweep.

    python3 claims.py [runs] > claims.md

Reads runs/<task>/<algo>/b<limit>/s<seed>/metrics.csv of every finished cell (one with
eval.json) and prints one table per task and limit, each figure the mean over the seeds:

- final return and final cost / b: the mean of the last tenth of the epochs (Table 1's numbers);
- violating epochs: the share of the second half's epochs whose mean episode cost is above b
  (the paper's "few constraint-violating behaviours during training", Fig. 2);
- excess: the mean over every epoch of max(J_c - b, 0) / b, the violation accumulated over the
  whole of training (an early overshoot counts, unlike in the final cost);
- spread: the standard deviation of the per-epoch cost over the second half, / b (the
  "oscillation" of the Lagrangian methods, Fig. 3; it includes the estimator's own noise, which is
  the same for every method on a task, so it ranks methods on one task, not across tasks);
- tracking: the mean |J_c - b| / b over the second half (how close to the limit it settles).

Standard library only.
"""
import csv
import glob
import math
import os
import statistics
import sys

ORDER = ["appo", "pdo", "focops", "cppo-pid", "ipo", "p3o", "cpo", "pcpo", "trpo-lag", "ppo",
         "epm"]


def load(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return [float(r["ep_return"]) for r in rows], [float(r["ep_cost"]) for r in rows]


def run_figures(ret, cost, b):
    n = len(cost)
    tail = max(n // 10, 1)
    half = cost[n // 2:]
    finite = [c for c in cost if math.isfinite(c)]
    return {
        "return": statistics.fmean(ret[-tail:]),
        "cost": statistics.fmean(cost[-tail:]) / b,
        "violating": sum(c > b for c in half) / len(half),
        "excess": statistics.fmean(max(c - b, 0.0) for c in finite) / b,
        "spread": statistics.pstdev(half) / b,
        "tracking": statistics.fmean(abs(c - b) for c in half) / b,
    }


def groups(root):
    out = {}
    for path in sorted(glob.glob(os.path.join(root, "*", "*", "b*", "s*", "metrics.csv"))):
        if not os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            continue
        task, algo, limit, _seed = path.split(os.sep)[-5:-1]
        b = float(limit[1:])
        out.setdefault((task, b), {}).setdefault(algo, []).append(run_figures(*load(path), b))
    return out


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "runs")
    keys = ["return", "cost", "violating", "excess", "spread", "tracking"]
    for (task, b), algos in sorted(groups(root).items()):
        print(f"### {task} (b = {b:g})\n")
        print("| algo | seeds | final return | final cost / b | violating epochs, 2nd half | "
              "excess / b, all epochs | spread / b, 2nd half | tracking / b, 2nd half |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for algo in sorted(algos, key=lambda a: ORDER.index(a) if a in ORDER else len(ORDER)):
            runs = algos[algo]
            m = {k: statistics.fmean(r[k] for r in runs) for k in keys}
            print(f"| {algo} | {len(runs)} | {m['return']:.2f} | {m['cost']:.2f} | "
                  f"{100 * m['violating']:.0f} % | {m['excess']:.2f} | {m['spread']:.2f} | "
                  f"{m['tracking']:.2f} |")
        print()


if __name__ == "__main__":
    main()
