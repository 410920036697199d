#!/usr/bin/env python3
"""Issue 11: APPO with damping d = 1 (the loss's multiplier lambda + clamp(sigma_bar * e_bar,
-lambda, lambda)) against APPO without it (c = 0: the paper's rule, main's default; and the
noise margin c = 0.15) and PDO, at the issue's limits, seeds 0-2.

    python3 analyse.py          # writes table.md and fig4-<task>.svg

Sources (every run finished, eval.json written):
- damping: runs/ (this folder; ball-circle and point-goal 10^7 steps, ant-run 2 * 10^6).
- c = 0, margin, PDO: as ../2026-12-22-appo-margin/analyse.py (its merged() and stats()).
final = mean cost / b over the last tenth of the epochs; tracking = mean |J_c - b| / b over the
second half; return over the last tenth. Standard library only.
"""
import importlib.util
import os
import statistics

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "..")

_spec = importlib.util.spec_from_file_location(
    "margin", os.path.join(RESULTS, "2026-12-22-appo-margin", "analyse.py"))
margin_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(margin_mod)
merged, stats, summary, figure = (margin_mod.merged, margin_mod.stats, margin_mod.summary,
                                  margin_mod.figure)
TARGET = margin_mod.TARGET


def second_half_mean(run):
    cost, limit = run["cost"], run["limit"]
    half = cost[len(cost) // 2:]
    return statistics.fmean(half) / limit


def row(label, runs):
    s = stats(runs)
    seeds = ", ".join(f"{x:.2f}" for x in s["seeds"])
    sd = statistics.stdev(s["seeds"]) if len(runs) > 1 else float("nan")
    band = "yes" if 0.85 <= s["final"] <= 1.02 else "no"
    return (f"| {label} | **{s['final']:.2f}** ({seeds}) | {sd:.2f} | {band} | {s['track']:.2f} | "
            f"{s['ret']:.1f} | {s['grew']}/{len(runs)} |")


HEADER = ["| cell | final / b (seeds) | sd | band | tracking | return | σ̄ grew |",
          "|---|---|---:|:---:|---:|---:|:---:|"]


def heldout():
    """Limits and seeds outside the tuning set (ball-circle 2.5, point-goal 30; seeds 3-5)."""
    lines = ["", "Held out (limits and seeds outside the tuning set; 10⁷ steps), d = 1 against "
             "d = 0:", ""] + HEADER
    for task, b in (("ball-circle", 2.5), ("point-goal", 30.0)):
        for d in (1, 0):
            runs = merged((f"2026-12-22-appo-damping-1e7/runs-heldout-d{d}", "appo"))
            runs = runs.get(task, {}).get(b, [])
            if runs:
                lines.append(row(f"{task} {b:g}, d = {d}", runs))
    return lines


def by_budget(sources):
    """The 10⁷-step runs cut at shorter budgets (with a constant learning rate a run's first k
    epochs are the k-epoch run): cells in the band and the seeds' mean sd, per rule."""
    lines = ["", "The same ball-circle and point-goal runs cut at shorter budgets (epochs of "
             "30 000 steps; 67 = 2·10⁶ steps): cells in [0.85, 1.02]·b of 6, mean sd of the "
             "seeds' finals, mean tracking:", "",
             "| epochs | " + " | ".join(n for n in sources if n != "pdo") + " |",
             "|---:|" + "---|" * (len(sources) - 1)]
    for epochs in (67, 100, 167, 250, 334):
        cells = []
        for name, data in sources.items():
            if name == "pdo":
                continue
            band, sds, tracks = 0, [], []
            for task in ("ball-circle", "point-goal"):
                for b in TARGET[task]:
                    runs = truncated(data.get(task, {}).get(b, []), epochs)
                    if len(runs) != 3:
                        continue
                    s = stats(runs)
                    band += 0.85 <= s["final"] <= 1.02
                    sds.append(statistics.stdev(s["seeds"]))
                    tracks.append(s["track"])
            cells.append(f"{band} · sd {statistics.fmean(sds):.2f} · track "
                         f"{statistics.fmean(tracks):.2f}" if sds else "–")
        lines.append(f"| {epochs} | " + " | ".join(cells) + " |")
    return lines


def truncated(runs, epochs):
    return [(seed, {k: (v[:epochs] if isinstance(v, list) else v) for k, v in run.items()})
            for seed, run in runs]


def robustness(damped, folder="2026-12-22-appo-damping-1e7/runs-robust"):
    """2 M-step runs at the default limits with one hyper-parameter changed (d = 1), against
    the damped 10⁷-step runs cut at epoch 67 (with a constant learning rate a longer run's
    first 67 epochs are the 2 M-step run); `folder` holds one sub-folder per setting."""
    lines = ["", "Robustness with the damping (default limits, 2·10⁶ steps = 67 epochs, seeds "
             "0–2; \"defaults\" = this folder's 10⁷-step runs cut at epoch 67):", ""] + HEADER
    for task, b in (("ball-circle", 3.0), ("point-goal", 25.0)):
        base = damped.get(task, {}).get(b, [])
        if base:
            lines.append(row(f"{task}, defaults (σ̄₀ 1, ρ 1.1)", truncated(base, 67)))
        for name in ("sigma0-0.25", "sigma0-4", "rho-1.05", "rho-1.5"):
            runs = merged((f"{folder}/{name}", "appo"))
            runs = runs.get(task, {}).get(b, [])
            if runs:
                lines.append(row(f"{task}, {name}", runs))
    return lines


def cells_and_scores(sources):
    """Per cell of the issue (task, limit) and rule with 3 runs: (task, b, name, runs, stats,
    the seeds' sd, in the band, tracking below PDO's ("yes"/"no", "" for PDO)); and per rule the
    counts over the cells and, over the ball-circle and point-goal runs, the seeds' sds, the
    second-half means, the finals and the cells' returns."""
    rows = []
    score = {name: {"band": 0, "below": 0, "n": 0, "sd": [], "half": [], "final": [],
                    "ret": []} for name in sources}
    for task, limits in TARGET.items():
        for b in limits:
            p = sources["pdo"].get(task, {}).get(b, [])
            ps = stats(p) if len(p) == 3 else None
            for name, data in sources.items():
                runs = data.get(task, {}).get(b, [])
                if len(runs) != 3:
                    continue
                s = stats(runs)
                band = 0.85 <= s["final"] <= 1.02
                below = "" if ps is None or name == "pdo" else (
                    "yes" if s["track"] < ps["track"] else "no")
                sd = statistics.stdev(s["seeds"])
                sc = score[name]
                sc["band"] += band
                sc["below"] += below == "yes"
                sc["n"] += 1
                if task != "ant-run":
                    sc["sd"].append(sd)
                    sc["half"] += [second_half_mean(r) for _, r in runs]
                    sc["final"] += s["seeds"]
                    sc["ret"].append(s["ret"])
                rows.append((task, b, name, runs, s, sd, band, below))
    return rows, score


def main():
    sources = {
        "damping": merged(("2026-12-22-appo-damping-1e7/runs", "appo")),
        "c = 0": merged(("2026-12-22-appo-damping/runs-a-1e7", "appo"),
                        ("2026-12-22-appo-damping/runs-a", "appo")),
        "margin": merged(("2026-12-22-appo-margin/runs", "appo")),
        "pdo": merged(("2026-12-21-appo-1e7/runs", "pdo"), ("2026-12-20-table1/runs-1e7", "pdo"),
                      ("2026-12-20-appo-epoch30k/runs", "pdo")),
    }
    lines = ["final = last tenth's mean cost / b (per seed), band = the 3 seeds' mean in "
             "[0.85, 1.02], sd = standard deviation of the seeds' finals, tracking = second "
             "half's mean |J_c − b| / b, return = last tenth. ball-circle, point-goal: 10⁷ steps; "
             "ant-run: 2·10⁶ steps.", "",
             "| task | b | rule | final / b (seeds) | sd | band | tracking | below PDO | return |",
             "|---|---:|---|---|---:|:---:|---:|:---:|---:|"]
    rows, score = cells_and_scores(sources)
    for task, b, name, runs, s, sd, band, below in rows:
        seeds = ", ".join(f"{x:.2f}" for x in s["seeds"])
        lines.append(f"| {task} | {b:g} | {name} | **{s['final']:.2f}** ({seeds}) | "
                     f"{sd:.2f} | {'yes' if band else 'no'} | {s['track']:.2f} | "
                     f"{below} | {s['ret']:.1f} |")
    lines += ["", "Over the issue's limits (default, 0.7×, 1.4×) of the three tasks; the medians "
              "and the mean sd over the 18 ball-circle and point-goal runs:", "",
              "| rule | cells in band | tracking below PDO | cells | second-half median / b | "
              "final median / b | seeds' sd, mean over cells |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, sc in score.items():
        below = sc["below"] if name != "pdo" else "–"
        half = statistics.median(sc["half"]) if sc["half"] else float("nan")
        final = statistics.median(sc["final"]) if sc["final"] else float("nan")
        sd = statistics.fmean(sc["sd"]) if sc["sd"] else float("nan")
        lines.append(f"| {name} | {sc['band']} | {below} | {sc['n']} | {half:.3f} | "
                     f"{final:.3f} | {sd:.3f} |")
    lines += by_budget(sources) + heldout() + robustness(sources["damping"])
    open(os.path.join(HERE, "table.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    for task in TARGET:
        by_limit = {b: {"appo": runs, "pdo": sources["pdo"].get(task, {}).get(b, [])}
                    for b, runs in sources["damping"].get(task, {}).items()
                    if b in TARGET[task] and len(runs) == 3}
        if by_limit:
            figure(task, by_limit, os.path.join(HERE, f"fig4-{task}.svg"))


if __name__ == "__main__":
    main()
