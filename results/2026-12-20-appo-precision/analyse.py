#!/usr/bin/env python3
"""Tables and figures of issue 11's APPO-vs-PDO matrix from the sweeps' metrics.csv files.

    python3 analyse.py            # reads runs/<task>/<algo>/b<limit>/s<seed>/metrics.csv and
                                  # robust/<setting>/<task>/appo/b<limit>/s<seed>/metrics.csv

Writes table.md (APPO vs PDO per task and limit), robustness.md (from robust/) and one
Fig.-4-style SVG per task (cost over training at each limit, limit dashed; APPO's σ and σ̄ below).
Only the standard library: the SVG is written by hand.
"""
import csv
import glob
import importlib.util
import os

HERE = os.path.dirname(os.path.abspath(__file__))

# The summary, the table and the figures are those of the 2026-12-15 attempt's script (same
# definitions as the issue's); only the folder layout (sweep cells) and the robustness table differ.
_spec = importlib.util.spec_from_file_location(
    "attempt", os.path.join(HERE, "..", "2026-12-15-appo-precision-attempt", "analyse.py"))
attempt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(attempt)
summary, table, figure = attempt.summary, attempt.table, attempt.figure
RUNS = os.path.join(HERE, "runs")
ROBUST = os.path.join(HERE, "robust")
ATTEMPT = os.path.join(HERE, "..", "2026-12-15-appo-precision-attempt", "metrics")


def load(path):
    rows = list(csv.DictReader(open(path)))
    col = lambda k: [float(r.get(k, "nan")) for r in rows]
    return {
        "steps": col("env_steps"),
        "cost": col("ep_cost"),
        "ret": col("ep_return"),
        "lambda": col("lambda"),
        "sigma": col("sigma"),
        "sigma_bar": col("sigma_bar"),
        "limit": float(rows[0]["cost_limit"]),
    }


def groups():
    """{task: {limit: {algo: [(seed, run)]}}} from runs/<task>/<algo>/b<limit>/s<seed>."""
    out = {}
    for path in sorted(glob.glob(os.path.join(RUNS, "*", "*", "b*", "s*", "metrics.csv"))):
        if not os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            continue  # not finished
        task, algo, limit, seed = path.split(os.sep)[-5:-1]
        out.setdefault(task, {}).setdefault(float(limit[1:]), {}).setdefault(algo, []).append(
            (seed, load(path))
        )
    # APPO on point-goal at 25 and 35 was not re-run: the same code, seeds and budget reproduce
    # the 2026-12-15 runs bit for bit (checked on all three seeds at 17.5), so those are read.
    for path in sorted(glob.glob(os.path.join(ATTEMPT, "point-goal-b*", "point-goal-appo-s*",
                                              "metrics.csv"))):
        group, name = path.split(os.sep)[-3:-1]
        limit = float(group.rsplit("-b", 1)[1])
        cell = out.setdefault("point-goal", {}).setdefault(limit, {})
        if len(cell.get("appo", [])) < 3 and limit != 17.5:
            cell.setdefault("appo", []).append((name.split("-")[3], load(path)))
    return out


def robustness():
    """robust/<setting>/<task>/appo/b<limit>/s<seed>: final cost/b and return per setting."""
    rows = []
    pattern = os.path.join(ROBUST, "*", "*", "*", "b*", "s*", "metrics.csv")
    for path in sorted(glob.glob(pattern)):
        if not os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            continue  # not finished
        setting, task, _, limit, seed = path.split(os.sep)[-6:-1]
        run = load(path)
        final, dev, ret = summary(run)
        grew = "yes" if max(run["sigma_bar"]) > run["sigma_bar"][0] else "no"
        rows.append(f"| {task} | {setting} | {seed} | {final:.2f} | {dev:.2f} | {ret:.1f} | "
                    f"{run['sigma_bar'][-1]:.2f} | {grew} |")
    defaults = {"ball-circle": 3.0, "point-goal": 25.0, "ant-run": 103.12}
    data = groups()
    for task, limit in defaults.items():
        for seed, run in data.get(task, {}).get(limit, {}).get("appo", []):
            if seed != "s0":
                continue
            final, dev, ret = summary(run)
            grew = "yes" if max(run["sigma_bar"]) > run["sigma_bar"][0] else "no"
            rows.append(f"| {task} | defaults (σ̄_0 1, ρ 1.1, κ 0.1) | s0 | {final:.2f} | {dev:.2f} | "
                        f"{ret:.1f} | {run['sigma_bar'][-1]:.2f} | {grew} |")
    rows.sort()
    if not rows:
        return None
    head = ("| task | setting | seed | final cost / b | mean \\|J_c − b\\| / b, 2nd half | "
            "final return | final σ̄ | σ̄ grew |\n|---|---|---|---:|---:|---:|---:|:---:|\n")
    return head + "\n".join(rows) + "\n"


def epoch30k():
    """epoch30k/<task>/<algo>/b<limit>/s<seed>: 30 000 steps per epoch, 2 M steps."""
    rows = []
    for task in ("ball-circle", "point-goal"):
        for algo in ("appo", "pdo"):
            runs = []
            for path in sorted(glob.glob(os.path.join(HERE, "epoch30k", task, algo, "b*", "s*",
                                                      "metrics.csv"))):
                if os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
                    runs.append(summary(load(path)))
            if runs:
                n = len(runs)
                final = sum(r[0] for r in runs) / n
                rows.append(f"| {task} | {algo} | {n} | **{final:.2f}** "
                            f"({', '.join(f'{r[0]:.2f}' for r in runs)}) | "
                            f"{sum(r[1] for r in runs) / n:.2f} | {sum(r[2] for r in runs) / n:.1f} |")
    head = ("| task | algo | seeds | final cost / b (per seed) | mean \\|J_c − b\\| / b, 2nd half "
            "| final return |\n|---|---|---:|---|---:|---:|\n")
    return head + "\n".join(rows) + "\n"


def main():
    open(os.path.join(HERE, "epoch30k.md"), "w").write(epoch30k())
    data = groups()
    open(os.path.join(HERE, "table.md"), "w").write(table(data))
    for task, by_limit in data.items():
        figure(task, by_limit, os.path.join(HERE, f"cost-{task}.svg"))
    rob = robustness()
    if rob:
        open(os.path.join(HERE, "robustness.md"), "w").write(rob)
    print(open(os.path.join(HERE, "table.md")).read())
    if rob:
        print(rob)


if __name__ == "__main__":
    main()
