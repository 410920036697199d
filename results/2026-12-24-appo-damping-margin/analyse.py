#!/usr/bin/env python3
"""Issue 11: APPO with the damping (d = 1) and the noise margin (c = 0.15) together, against the
damping alone (main's default), the paper's rule (d = 0, c = 0) and PDO, at the issue's nine
cells (seeds 0-2) and at the two held-out cells (ball-circle 2.5, point-goal 30; seeds 3-5).

    python3 analyse.py          # writes table.md and fig4-<task>.svg

Sources (every run finished, eval.json written):
- d = 1, c = 0.15: runs/ and runs-heldout/ (this folder).
- d = 1 and d = 0: ../2026-12-22-appo-damping-1e7/ (runs/, runs-heldout-d1/, runs-heldout-d0/;
  d = 0 at the nine cells as that folder's analyse.py, ../2026-12-22-appo-damping/runs-a*).
- PDO: as ../2026-12-22-appo-margin/analyse.py.
final = mean cost / b over the last tenth of the epochs; tracking = mean |J_c - b| / b over the
second half; return over the last tenth. Standard library only.
"""
import csv
import glob
import importlib.util
import os
import statistics

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "..")

# The damping folder's helpers (and through it the margin folder's merged(), stats(), figure()).
_spec = importlib.util.spec_from_file_location(
    "damping", os.path.join(RESULTS, "2026-12-22-appo-damping-1e7", "analyse.py"))
damping = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(damping)
merged, stats, figure, TARGET = damping.merged, damping.stats, damping.figure, damping.TARGET
HEADER, row, by_budget, robustness = damping.HEADER, damping.row, damping.by_budget, damping.robustness

THIS = "d = 1, c = 0.15"


def margins(folder, task, limit):
    """Mean margin m over the second half, per seed."""
    out = []
    for path in sorted(glob.glob(os.path.join(HERE, folder, task, "appo", f"b{limit:g}", "s*",
                                              "metrics.csv"))):
        m = [float(r["margin"]) for r in csv.DictReader(open(path))]
        out.append(statistics.fmean(m[len(m) // 2:]))
    return out


def heldout():
    lines = ["", "Held out (limits and seeds outside the tuning set: ball-circle 2.5, point-goal "
             "30, seeds 3–5; 10⁷ steps):", ""] + HEADER
    sources = ((THIS, "2026-12-24-appo-damping-margin/runs-heldout"),
               ("d = 1", "2026-12-22-appo-damping-1e7/runs-heldout-d1"),
               ("d = 0", "2026-12-22-appo-damping-1e7/runs-heldout-d0"))
    score = {name: [0, 0] for name, _ in sources}
    for task, b in (("ball-circle", 2.5), ("point-goal", 30.0)):
        for name, folder in sources:
            runs = merged((folder, "appo")).get(task, {}).get(b, [])
            if len(runs) == 3:
                lines.append(row(f"{task} {b:g}, {name}", runs))
                score[name][0] += 0.85 <= stats(runs)["final"] <= 1.02
                score[name][1] += 1
    lines += ["", "Held-out cells in the band: " + ", ".join(
        f"{name} {band} of {n}" for name, (band, n) in score.items())]
    return lines


def block_tracking(sources, block=10):
    """Tracking on means of `block` epochs: the second half's mean |mean_block(J_c) − b| / b,
    which leaves out most of the white noise of one epoch's J_c (not the issue's measure)."""
    lines = ["", f"Tracking on {block}-epoch means of J_c (second half; 3-seed mean), ball-circle "
             "and point-goal, against the per-epoch tracking of the issue:", "",
             "| task | b | " + " | ".join(sources) + " |", "|---|---:|" + "---|" * len(sources)]
    for task in ("ball-circle", "point-goal"):
        for b in TARGET[task]:
            cells = []
            for data in sources.values():
                runs = data.get(task, {}).get(b, [])
                per_run = []
                for _, run in runs:
                    half = run["cost"][len(run["cost"]) // 2:]
                    means = [statistics.fmean(half[i:i + block])
                             for i in range(0, len(half) - block + 1, block)]
                    per_run.append(statistics.fmean(abs(m - b) for m in means) / b)
                cells.append(f"{statistics.fmean(per_run):.2f} (per epoch "
                             f"{stats(runs)['track']:.2f})" if len(runs) == 3 else "–")
            lines.append(f"| {task} | {b:g} | " + " | ".join(cells) + " |")
    return lines


def main():
    sources = {
        THIS: merged(("2026-12-24-appo-damping-margin/runs", "appo")),
        "d = 1": merged(("2026-12-22-appo-damping-1e7/runs", "appo")),
        "d = 0": merged(("2026-12-22-appo-damping/runs-a-1e7", "appo"),
                        ("2026-12-22-appo-damping/runs-a", "appo")),
        "pdo": merged(("2026-12-21-appo-1e7/runs", "pdo"), ("2026-12-20-table1/runs-1e7", "pdo"),
                      ("2026-12-20-appo-epoch30k/runs", "pdo")),
    }
    lines = ["final = last tenth's mean cost / b (per seed), band = the 3 seeds' mean in "
             "[0.85, 1.02], sd = standard deviation of the seeds' finals, tracking = second "
             "half's mean |J_c − b| / b, return = last tenth, m = mean margin / b over the second "
             "half (per seed, this rule). ball-circle, point-goal: 10⁷ steps; ant-run: 2·10⁶.", "",
             "| task | b | rule | final / b (seeds) | sd | band | tracking | below PDO | return "
             "| m |", "|---|---:|---|---|---:|:---:|---:|:---:|---:|---|"]
    rows, score = damping.cells_and_scores(sources)
    for task, b, name, runs, s, sd, band, below in rows:
        m = ", ".join(f"{x:.3f}" for x in margins("runs", task, b)) if name == THIS else ""
        seeds = ", ".join(f"{x:.2f}" for x in s["seeds"])
        lines.append(f"| {task} | {b:g} | {name} | **{s['final']:.2f}** ({seeds}) | "
                     f"{sd:.2f} | {'yes' if band else 'no'} | {s['track']:.2f} | "
                     f"{below} | {s['ret']:.1f} | {m} |")
    lines += ["", "Over the issue's nine cells; the medians, the mean sd and the mean return over "
              "the six ball-circle and point-goal cells (18 runs):", "",
              "| rule | cells in band | tracking below PDO | cells | second-half median / b | "
              "final median / b | seeds' sd, mean | return, mean |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, sc in score.items():
        below = sc["below"] if name != "pdo" else "–"
        half = statistics.median(sc["half"]) if sc["half"] else float("nan")
        final = statistics.median(sc["final"]) if sc["final"] else float("nan")
        sd = statistics.fmean(sc["sd"]) if sc["sd"] else float("nan")
        ret = statistics.fmean(sc["ret"]) if sc["ret"] else float("nan")
        lines.append(f"| {name} | {sc['band']} | {below} | {sc['n']} | {half:.3f} | "
                     f"{final:.3f} | {sd:.3f} | {ret:.1f} |")
    lines += by_budget(sources) + block_tracking(sources) + heldout()
    lines += robustness(sources[THIS], "2026-12-24-appo-damping-margin/runs-robust")
    open(os.path.join(HERE, "table.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    for task in TARGET:
        by_limit = {b: {"appo": runs, "pdo": sources["pdo"].get(task, {}).get(b, [])}
                    for b, runs in sources[THIS].get(task, {}).items()
                    if b in TARGET[task] and len(runs) == 3}
        if by_limit:
            figure(task, by_limit, os.path.join(HERE, f"fig4-{task}.svg"))


if __name__ == "__main__":
    main()
