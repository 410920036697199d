#!/usr/bin/env python3
"""Issue 11: APPO variants a and b (README.md) against main's APPO and PDO, all cut at one epoch.

    python3 analyse.py [EPOCHS]     # default 167 (5 * 10^6 steps at 30 000 steps per epoch)

Main's runs are the 10^7-step runs of ../2026-12-21-appo-1e7/runs (point-goal at 25:
../2026-12-20-table1/runs-1e7); with a constant learning rate the first EPOCHS epochs of a 10^7
run are the run of EPOCHS epochs (checked: identical metrics rows). Per cell and algorithm, over
seeds 0-2: final cost = mean episode cost / b over the last tenth of the epochs; tracking = mean
|J_c - b| / b over the second half; final return over the last tenth; lambda at the end; sigma
in force at epochs 10, 50 and the end. ant-run: 2 * 10^6 steps (67 epochs) against main's runs of
../2026-12-20-appo-epoch30k/runs. Writes table.md. Standard library only.
"""
import csv
import statistics
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
EPOCHS = int(sys.argv[1]) if len(sys.argv) > 1 else 167
LIMITS = {"ball-circle": [2.1, 3.0, 4.2], "point-goal": [17.5, 25.0, 35.0],
          "ant-run": [72.184, 103.12, 144.368]}
# ant-run: 2 * 10^6 steps (67 epochs), main's runs are ../2026-12-20-appo-epoch30k/runs.
ANT_EPOCHS = 67
SOURCES = {
    "main appo": ("appo", HERE / "../2026-12-21-appo-1e7/runs"),
    "main pdo": ("pdo", HERE / "../2026-12-21-appo-1e7/runs"),
    "variant a": ("appo", HERE / "runs-a"),
    "variant b": ("appo", HERE / "runs-b"),
    "variant a, 10^7 run": ("appo", HERE / "runs-a-1e7"),
}


def run_dir(root, task, algo, b, seed):
    name = f"b{b:g}"
    d = root / task / algo / name / f"s{seed}"
    if task == "ant-run" and "appo-1e7" in str(root):
        d = HERE / "../2026-12-20-appo-epoch30k/runs" / task / algo / name / f"s{seed}"
    if not d.exists() and task == "point-goal" and b == 25.0 and "appo-1e7" in str(root):
        d = HERE / "../2026-12-20-table1/runs-1e7" / task / algo / name / f"s{seed}"
    return d


def summary(path, b, epochs):
    rows = list(csv.DictReader(open(path)))[:epochs]
    if len(rows) < epochs:
        return None
    cost = [float(r["ep_cost"]) / b for r in rows]
    ret = [float(r["ep_return"]) for r in rows]
    n = len(rows)
    tenth, half = slice(n - n // 10, n), slice(n // 2, n)
    sig = [float(r.get("sigma") or "nan") for r in rows]
    return {
        "final": statistics.fmean(cost[tenth]),
        "track": statistics.fmean(abs(c - 1.0) for c in cost[half]),
        "half": statistics.fmean(cost[half]),
        "ret": statistics.fmean(ret[tenth]),
        "lam": float(rows[-1]["lambda"]),
        "sig": (sig[9], sig[49], sig[-1]),
    }


def main():
    out = [f"Cut at {EPOCHS} epochs ({EPOCHS * 30_000:,} steps; ant-run: {ANT_EPOCHS} epochs, 2 M steps). final = last tenth's mean cost / b "
           "(seeds), tracking = second half's mean |J_c − b| / b, return = last tenth.", "",
           "| task | b | source | final / b (seeds) | in [0.85, 1.02] | tracking | below PDO | return | λ end | σ at 10, 50, end |",
           "|---|---:|---|---|:---:|---:|:---:|---:|---|---|"]
    count, count_ant = {}, {}
    for task, limits in LIMITS.items():
        for b in limits:
            res = {}
            for name, (algo, root) in SOURCES.items():
                if "10^7" in name and EPOCHS <= 167:
                    continue  # its first 167 epochs are variant a's 5 * 10^6 run
                epochs = ANT_EPOCHS if task == "ant-run" else EPOCHS
                s = [summary(run_dir(root, task, algo, b, seed) / "metrics.csv", b, epochs)
                     if (run_dir(root, task, algo, b, seed) / "metrics.csv").exists() else None
                     for seed in range(3)]
                if any(x is None for x in s):
                    continue
                res[name] = s
            pdo_track = statistics.fmean(x["track"] for x in res["main pdo"]) if "main pdo" in res else None
            for name, s in res.items():
                final = statistics.fmean(x["final"] for x in s)
                track = statistics.fmean(x["track"] for x in s)
                band = 0.85 <= final <= 1.02
                below = "" if name == "main pdo" or pdo_track is None else ("yes" if track < pdo_track else "no")
                c = (count_ant if task == "ant-run" else count).setdefault(name, [0, 0, 0])
                c[0] += band
                c[1] += below == "yes"
                c[2] += 1
                seeds = ", ".join(f"{x['final']:.2f}" for x in s)
                lams = ", ".join(f"{x['lam']:.1f}" for x in s)
                sig = "; ".join(", ".join(f"{v:.2f}" for v in x["sig"]) for x in s)
                out.append(f"| {task} | {b:g} | {name} | **{final:.2f}** ({seeds}) | {'yes' if band else 'no'} | "
                           f"{track:.2f} | {below} | {statistics.fmean(x['ret'] for x in s):.1f} | "
                           f"{lams} | {sig} |")
    out += ["", "| source | cells in band | tracking below PDO | cells |", "|---|---:|---:|---:|"]
    out += [f"| {k} | {v[0]} | {v[1]} | {v[2]} |" for k, v in count.items()]
    out += ["", "ant-run (2 M steps):", "", "| source | cells in band | tracking below PDO | cells |", "|---|---:|---:|---:|"]
    out += [f"| {k} | {v[0]} | {v[1]} | {v[2]} |" for k, v in count_ant.items()]
    (HERE / "table.md").write_text("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
