#!/usr/bin/env python3
"""Issue 11's APPO-vs-PDO matrix at 30 000 steps per epoch, 2 M steps, from the sweeps' metrics.

    python3 analyse.py     # reads runs/<task>/<algo>/b<limit>/s<seed>/metrics.csv and kappa0.3/

Writes table.md (APPO vs PDO per task and limit: final cost = mean of the last tenth of the
epochs over 3 seeds, mean |J_c - b| over the second half, final return) and one Fig.-4-style SVG
per task (cost over training per limit, limit dashed; APPO's σ in force and σ̄ below), and
kappa0.3.md (APPO with [appo] noise_step = 0.3 beside the same PDO runs) and long.md (APPO,
5 M steps, at the 0.7x limits of ball-circle and point-goal). The
definitions, the table and the figure are those of ../2026-12-20-appo-precision/analyse.py (and
of the 2026-12-15 attempt's script it imports); only the folder differs. Standard library only.
"""
import glob
import importlib.util
import os

HERE = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location(
    "precision", os.path.join(HERE, "..", "2026-12-20-appo-precision", "analyse.py"))
precision = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(precision)
load, table, figure = precision.load, precision.table, precision.figure


def groups(folder="runs"):
    """{task: {limit: {algo: [(seed, run)]}}} from the finished cells under `folder`."""
    out = {}
    for path in sorted(glob.glob(os.path.join(HERE, folder, "*", "*", "b*", "s*", "metrics.csv"))):
        if not os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            continue  # not finished
        task, algo, limit, seed = path.split(os.sep)[-5:-1]
        out.setdefault(task, {}).setdefault(float(limit[1:]), {}).setdefault(algo, []).append(
            (seed, load(path)))
    return out


def main():
    data = groups()
    open(os.path.join(HERE, "table.md"), "w").write(table(data))
    for task, by_limit in data.items():
        figure(task, by_limit, os.path.join(HERE, f"cost-{task}.svg"))
    # κ = 0.3 (kappa0.3/, APPO only) beside the same PDO runs.
    kappa = groups("kappa0.3")
    for task, by_limit in kappa.items():
        for limit, algos in by_limit.items():
            algos["pdo"] = data.get(task, {}).get(limit, {}).get("pdo", [])
    open(os.path.join(HERE, "kappa0.3.md"), "w").write(table(kappa))
    # 5 M steps at the tightest limits (long/, APPO only).
    open(os.path.join(HERE, "long.md"), "w").write(table(groups("long")))
    for name in ("table.md", "kappa0.3.md", "long.md"):
        print(open(os.path.join(HERE, name)).read())


if __name__ == "__main__":
    main()
