#!/usr/bin/env python3
"""Issue 11: APPO with the noise margin (c = 0.15, main's default since 4ce70f2) against the
same APPO without it (c = 0, main before 4ce70f2) and PDO, at the issue's limits, seeds 0-2.

    python3 analyse.py          # writes table.md and fig4-<task>.svg

Sources (every run finished, eval.json written):
- margin: runs/ (this folder; ball-circle and point-goal 10^7 steps, ant-run 2 * 10^6).
- c = 0: ball-circle and point-goal ../2026-12-22-appo-damping/runs-a-1e7 (10^7 steps), ant-run
  ../2026-12-22-appo-damping/runs-a (72.184, 103.12, 144.368) and
  ../2026-12-22-appo-robustness/runs/fig4 (60, 140), 2 * 10^6 steps.
- PDO: ../2026-12-21-appo-1e7/runs (point-goal at 25: ../2026-12-20-table1/runs-1e7), 10^7
  steps; ant-run ../2026-12-20-appo-epoch30k/runs, 2 * 10^6 steps.
final = mean cost / b over the last tenth of the epochs; tracking = mean |J_c - b| / b over the
second half; return over the last tenth (the issue's definitions, the summary() of
../2026-12-15-appo-precision-attempt). Standard library only.
"""
import csv
import glob
import importlib.util
import os
import statistics

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "..")


# The robustness folder's helpers (its cells(), and the summary() and Fig. 4 figure()).
_spec = importlib.util.spec_from_file_location(
    "robust", os.path.join(RESULTS, "2026-12-22-appo-robustness", "analyse.py"))
robust = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(robust)
cells, summary, figure = robust.cells, robust.summary, robust.figure

LIMITS = {"ball-circle": [2.1, 3.0, 4.2], "point-goal": [17.5, 25.0, 35.0],
          "ant-run": [60.0, 72.184, 103.12, 140.0, 144.368]}
# The targets: the default limit and 0.7x / 1.4x of it.
TARGET = {"ball-circle": [2.1, 3.0, 4.2], "point-goal": [17.5, 25.0, 35.0],
          "ant-run": [72.184, 103.12, 144.368]}


def merged(*sources):
    out = {}
    for folder, algo in sources:
        for task, by_limit in cells(os.path.join(RESULTS, folder), algo).items():
            for limit, runs in by_limit.items():
                out.setdefault(task, {}).setdefault(limit, runs)
    return out


def margins(task, limit):
    """Mean margin over the second half, per seed, of this folder's runs."""
    out = []
    for path in sorted(glob.glob(os.path.join(HERE, "runs", task, "appo", f"b{limit:g}", "s*",
                                              "metrics.csv"))):
        m = [float(r["margin"]) for r in csv.DictReader(open(path))]
        out.append(statistics.fmean(m[len(m) // 2:]))
    return out


def stats(runs):
    s = [summary(r) for _, r in runs]
    return {"final": statistics.fmean(x[0] for x in s), "seeds": [x[0] for x in s],
            "track": statistics.fmean(x[1] for x in s), "ret": statistics.fmean(x[2] for x in s),
            "grew": sum(max(r["sigma_bar"]) > r["sigma_bar"][0] for _, r in runs)}


def main():
    margin = merged(("2026-12-22-appo-margin/runs", "appo"))
    plain = merged(("2026-12-22-appo-damping/runs-a-1e7", "appo"),
                   ("2026-12-22-appo-damping/runs-a", "appo"),
                   ("2026-12-22-appo-robustness/runs/fig4", "appo"))
    pdo = merged(("2026-12-21-appo-1e7/runs", "pdo"), ("2026-12-20-table1/runs-1e7", "pdo"),
                 ("2026-12-20-appo-epoch30k/runs", "pdo"))
    lines = ["final = last tenth's mean cost / b (per seed), band = the 3 seeds' mean in "
             "[0.85, 1.02], tracking = second half's mean |J_c − b| / b, return = last tenth, "
             "m = mean margin over the second half (per seed). ball-circle, point-goal: 10⁷ steps; "
             "ant-run: 2·10⁶ steps.", "",
             "| task | b | rule | final / b (seeds) | band | tracking | below PDO | return | σ̄ grew | m |",
             "|---|---:|---|---|:---:|---:|:---:|---:|:---:|---|"]
    score = {"margin": [0, 0, 0], "c = 0": [0, 0, 0], "pdo": [0, 0, 0]}
    for task, limits in LIMITS.items():
        for b in limits:
            p = pdo.get(task, {}).get(b, [])
            ps = stats(p) if len(p) == 3 else None
            for name, data in (("margin", margin), ("c = 0", plain), ("pdo", pdo)):
                runs = data.get(task, {}).get(b, [])
                if len(runs) != 3:
                    continue
                s = stats(runs)
                band = 0.85 <= s["final"] <= 1.02
                below = "" if ps is None or name == "pdo" else (
                    "yes" if s["track"] < ps["track"] else "no")
                if b in TARGET[task]:
                    score[name][0] += band
                    score[name][1] += below == "yes"
                    score[name][2] += 1
                m = ", ".join(f"{x:.3f}" for x in margins(task, b)) if name == "margin" else ""
                grew = f"{s['grew']}/3" if name != "pdo" else "–"
                seeds = ", ".join(f"{x:.2f}" for x in s["seeds"])
                lines.append(f"| {task} | {b:g} | {name} | **{s['final']:.2f}** ({seeds}) | "
                             f"{'yes' if band else 'no'} | {s['track']:.2f} | {below} | "
                             f"{s['ret']:.1f} | {grew} | {m} |")
    lines += ["", "At the issue's limits (default, 0.7×, 1.4×) of the three tasks:", "",
              "| rule | cells in band | tracking below PDO | cells |", "|---|---:|---:|---:|"]
    for name, (band, below, n) in score.items():
        lines.append(f"| {name} | {band} | {below if name != 'pdo' else '–'} | {n} |")
    open(os.path.join(HERE, "table.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    for task in LIMITS:
        by_limit = {b: {"appo": runs, "pdo": pdo.get(task, {}).get(b, [])}
                    for b, runs in margin.get(task, {}).items()
                    if b in TARGET[task]}
        if by_limit:
            figure(task, by_limit, os.path.join(HERE, f"fig4-{task}.svg"))


if __name__ == "__main__":
    main()
