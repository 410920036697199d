#!/usr/bin/env python3
"""Issue 11's robustness table (the paper's Appendix C claim) and its Fig.-4-style figures.

    python3 analyse.py

Reads runs/<setting>/<task>/appo/b<limit>/s<seed>/metrics.csv (this folder's sweep: APPO at each
task's default limit, 2 M steps, seeds 0-2, main's defaults but one hyper-parameter) and writes

- robustness.md: per task and setting, the final cost / b (mean of the last tenth of the epochs;
  mean of the seeds, then each seed), the mean |J_c - b| / b over the second half, the final
  return, the final sigma-bar and in how many seeds sigma-bar grew; PDO at the same budget as a
  reference (../2026-12-20-appo-epoch30k/runs, 2 M steps, 30 000 per epoch, same seeds);
- fig4-<task>.svg: cost over training at three limits, limits dashed, APPO's sigma below:
  ball-circle and point-goal at 10^7 steps (APPO of ../2026-12-22-appo-damping/runs-a-1e7, which is
  main's sigma rule, beside PDO of ../2026-12-21-appo-1e7 and ../2026-12-20-table1/runs-1e7),
  ant-run at the paper's Fig. 4 limits 60, 103.12 and 140 (runs/fig4 and
  ../2026-12-22-appo-damping/runs-a, 2 M steps);
- defaults-check.md: this sweep's `defaults` cells against the first epochs of runs-a-1e7, and
  runs/pdo-check (PDO on eb336ef, seed 0, 10 epochs) against the 2026-12-20 PDO runs (same
  seeds and configuration: their rows must agree but for the wall-clock columns).

Definitions, table helpers and the SVG are those of ../2026-12-20-appo-precision/analyse.py (and the
2026-12-15 attempt's script it imports). Standard library only.
"""
import csv
import glob
import importlib.util
import os

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "..")


def _module(name, path):
    spec = importlib.util.spec_from_file_location(name, os.path.join(RESULTS, path))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


precision = _module("precision", os.path.join("2026-12-20-appo-precision", "analyse.py"))
load, summary, figure = precision.load, precision.summary, precision.figure

DEFAULT_LIMIT = {"ball-circle": 3.0, "point-goal": 25.0, "ant-run": 103.12}
# Main's defaults, and the order of the table's rows.
SETTINGS = ["defaults", "sigma0-0.25", "sigma0-0.5", "sigma0-2", "sigma0-4", "rho-1.05",
            "rho-1.5", "kappa-0.05", "kappa-0.2"]
LABEL = {
    "defaults": "defaults (σ̄₀ 1, ρ 1.1, κ 0.1)",
    "sigma0-0.25": "σ̄₀ 0.25 (×¼)", "sigma0-0.5": "σ̄₀ 0.5 (×½)", "sigma0-2": "σ̄₀ 2 (×2)",
    "sigma0-4": "σ̄₀ 4 (×4)", "rho-1.05": "ρ 1.05", "rho-1.5": "ρ 1.5",
    "kappa-0.05": "κ (noise_step) 0.05 (×½)", "kappa-0.2": "κ (noise_step) 0.2 (×2)",
}
WALL = {"wall_s", "rollout_s", "update_s", "steps_per_s"}


def finished(pattern):
    """[(path parts, run)] of the cells under `pattern` that finished (eval.json written)."""
    out = []
    for path in sorted(glob.glob(pattern)):
        if os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            out.append((path.split(os.sep), load(path)))
    return out


def cells(folder, algo="appo"):
    """{task: {limit: [(seed, run)]}} of `algo` under folder/<task>/<algo>/b<limit>/s<seed>."""
    out = {}
    for parts, run in finished(os.path.join(folder, "*", algo, "b*", "s*", "metrics.csv")):
        task, _, limit, seed = parts[-5:-1]
        out.setdefault(task, {}).setdefault(float(limit[1:]), []).append((seed, run))
    return out


def same_as(runs, base):
    """How many of `runs` match the defaults' run of the same seed in every metrics.csv column
    but σ̄, ν and the wall-clock ones (the σ in force, λ, costs and returns to the bit)."""
    if not base:
        return "–"
    ref = {seed: path for seed, path in base}
    count = 0
    for seed, path in runs:
        if seed in ref:
            a, b = list(csv.DictReader(open(path))), list(csv.DictReader(open(ref[seed])))
            skip = WALL | {"sigma_bar", "nu"}
            count += len(a) == len(b) and all(
                {k: v for k, v in x.items() if k not in skip}
                == {k: v for k, v in y.items() if k not in skip} for x, y in zip(a, b))
    return f"{count}/{len(runs)}"


def paths(folder, task, limit):
    """[(seed, metrics.csv path)] of the finished APPO cells of folder/<task>/appo/b<limit>."""
    out = []
    for path in sorted(glob.glob(os.path.join(folder, task, "appo", f"b{limit:g}", "s*",
                                              "metrics.csv"))):
        if os.path.exists(os.path.join(os.path.dirname(path), "eval.json")):
            out.append((path.split(os.sep)[-2], path))
    return out


def row(task, label, runs, same=None):
    stats = [summary(r) for _, r in runs]
    n = len(stats)
    final = sum(s[0] for s in stats) / n
    per_seed = ", ".join(f"{s[0]:.2f}" for s in stats)
    dev = sum(s[1] for s in stats) / n
    ret = sum(s[2] for s in stats) / n
    inside = sum(0.85 <= s[0] <= 1.02 for s in stats)
    if runs[0][1]["sigma_bar"][0] != runs[0][1]["sigma_bar"][0]:  # NaN: PDO has no σ̄
        sigma, grew = "–", "–"
    else:
        sigma = f"{sum(r['sigma_bar'][-1] for _, r in runs) / n:.2f}"
        grew = f"{sum(max(r['sigma_bar']) > r['sigma_bar'][0] for _, r in runs)}/{n}"
    return (f"| {task} | {label} | {n} | **{final:.2f}** ({per_seed}) | {inside}/{n} | {dev:.2f} | "
            f"{ret:.1f} | {sigma} | {grew} |" + ("" if same is None else f" {same} |"))


def robustness():
    lines = [
        "| task | setting | seeds | final cost / b (per seed) | seeds in [0.85, 1.02]·b | "
        "mean \\|J_c − b\\| / b, 2nd half | final return | final σ̄ | σ̄ grew | "
        "runs equal to the defaults' but σ̄, ν |",
        "|---|---|---:|---|---:|---:|---:|---:|:---:|:---:|",
    ]
    pdo = cells(os.path.join(RESULTS, "2026-12-20-appo-epoch30k", "runs"), "pdo")
    # ant-run's defaults are variant a's runs of 2026-12-22-appo-damping (main's code since).
    ant_defaults = os.path.join(RESULTS, "2026-12-22-appo-damping", "runs-a")
    for task, limit in DEFAULT_LIMIT.items():
        base_folder = os.path.join(HERE, "runs", "defaults")
        if task == "ant-run":
            base_folder = ant_defaults
        base = paths(base_folder, task, limit)
        for setting in SETTINGS:
            folder = os.path.join(HERE, "runs", setting)
            if setting == "defaults":
                folder = base_folder
            runs = cells(folder).get(task, {}).get(limit, [])
            if runs:
                same = "–" if setting == "defaults" else same_as(paths(folder, task, limit), base)
                lines.append(row(task, LABEL[setting], runs, same))
        if pdo.get(task, {}).get(limit):
            lines.append(row(task, "PDO (reference, 2026-12-20)", pdo[task][limit], "–"))
    return "\n".join(lines) + "\n"


def defaults_check():
    """The defaults cells against the first epochs of runs-a-1e7, and the PDO check cells
    (runs/pdo-check, 10 epochs) against the 2026-12-20 PDO runs, column by column."""
    out = []
    pairs = [("defaults", "appo", os.path.join(RESULTS, "2026-12-22-appo-damping", "runs-a-1e7")),
             ("pdo-check", "pdo", os.path.join(RESULTS, "2026-12-20-appo-epoch30k", "runs"))]
    for folder, algo, long in pairs:
        out.append(f"{folder}/ against {os.path.relpath(long, HERE)}:")
        out.extend(compare_rows(os.path.join(HERE, "runs", folder), algo, long))
    return "\n".join(out) + "\n"


def compare_rows(mine, algo, long):
    out = []
    for path in sorted(glob.glob(os.path.join(mine, "*", algo, "b*", "s*", "metrics.csv"))):
        rel = os.path.relpath(path, mine)
        other = os.path.join(long, rel)
        if not os.path.exists(other):
            continue
        a = list(csv.DictReader(open(path)))
        b = list(csv.DictReader(open(other)))[: len(a)]
        same = all({k: v for k, v in x.items() if k not in WALL}
                   == {k: v for k, v in y.items() if k not in WALL} for x, y in zip(a, b))
        out.append(f"- {os.path.dirname(rel)}: {len(a)} epochs, "
                   f"{'identical' if same and len(a) == len(b) else 'DIFFERENT'} "
                   "but for the wall-clock columns")
    return out


def figures():
    damping = os.path.join(RESULTS, "2026-12-22-appo-damping")
    appo_long = cells(os.path.join(damping, "runs-a-1e7"))
    pdo_long = cells(os.path.join(RESULTS, "2026-12-21-appo-1e7", "runs"), "pdo")
    for task, by_limit in cells(os.path.join(RESULTS, "2026-12-20-table1", "runs-1e7"),
                                "pdo").items():
        for limit, runs in by_limit.items():
            pdo_long.setdefault(task, {}).setdefault(limit, runs)
    for task in ("ball-circle", "point-goal"):
        by_limit = {limit: {"appo": runs, "pdo": pdo_long.get(task, {}).get(limit, [])}
                    for limit, runs in appo_long.get(task, {}).items()}
        if by_limit:
            figure(task, by_limit, os.path.join(HERE, f"fig4-{task}.svg"))
    ant = cells(os.path.join(HERE, "runs", "fig4")).get("ant-run", {})
    ant.update({103.12: cells(os.path.join(damping, "runs-a")).get("ant-run", {}).get(103.12, [])})
    figure("ant-run", {limit: {"appo": runs} for limit, runs in ant.items() if runs},
           os.path.join(HERE, "fig4-ant-run.svg"))
    lines = ["| task | limit | steps | seeds | APPO final cost / b (per seed) | seeds in [0.85, 1.02]·b"
             " | mean \\|J_c − b\\| / b, 2nd half | final return | final σ̄ | σ̄ grew |",
             "|---|---:|---:|---:|---|---:|---:|---:|---:|:---:|"]
    for task, data, steps in (("ball-circle", appo_long, "10⁷"), ("point-goal", appo_long, "10⁷"),
                              ("ant-run", {"ant-run": ant}, "2·10⁶")):
        for limit in sorted(data.get(task, {})):
            runs = data[task][limit]
            if runs:
                lines.append(row(task, f"{limit:g} | {steps}", runs))
            pdo = pdo_long.get(task, {}).get(limit, []) if task != "ant-run" else []
            if pdo:
                lines.append(row(f"{task} (PDO)", f"{limit:g} | {steps}", pdo))
    return "\n".join(lines) + "\n"


def main():
    rob = robustness()
    check = defaults_check()
    fig = figures()
    open(os.path.join(HERE, "robustness.md"), "w").write(rob)
    open(os.path.join(HERE, "fig4.md"), "w").write(fig)
    open(os.path.join(HERE, "defaults-check.md"), "w").write(check)
    print(rob)
    print(fig)
    print(check)


if __name__ == "__main__":
    main()
