#!/usr/bin/env python3
"""Per seed, main's APPO (and PDO) against variant a at 10^7 steps (334 epochs), for the seeds
variant a's runs-a-1e7 holds so far: final cost / b (last tenth), second-half mean cost / b,
tracking (second half's mean |J_c - b| / b), final return.  python3 per-seed.py"""
import statistics
import analyse

analyse.EPOCHS = 334
rows, pairs = [], []
for task, limits in analyse.LIMITS.items():
    if task == "ant-run":
        continue
    for b in limits:
        for seed in range(3):
            got = {}
            for name in ("main appo", "main pdo", "variant a, 10^7 run"):
                algo, root = analyse.SOURCES[name]
                p = analyse.run_dir(root, task, algo, b, seed) / "metrics.csv"
                got[name] = analyse.summary(p, b, 334) if p.exists() else None
            if got["variant a, 10^7 run"] is None:
                continue
            m, a, d = got["main appo"], got["variant a, 10^7 run"], got["main pdo"]
            pairs.append((m, a, d))
            rows.append(f"| {task} | {b:g} | {seed} | {m['final']:.2f} → {a['final']:.2f} | "
                        f"{m['half']:.3f} → {a['half']:.3f} | "
                        f"{m['track']:.2f} → {a['track']:.2f} (PDO {d['track']:.2f}) | "
                        f"{m['ret']:.1f} → {a['ret']:.1f} |")
print("| task | b | seed | final / b, main → a | second-half mean / b, main → a | tracking, main → a | return, main → a |")
print("|---|---:|---:|---|---|---|---|")
print("\n".join(rows))
if pairs:
    inband = lambda x: 0.85 <= x["final"] <= 1.02
    print(f"\n{len(pairs)} runs: in [0.85, 1.02] main {sum(inband(m) for m, _, _ in pairs)}, "
          f"a {sum(inband(a) for _, a, _ in pairs)}; mean tracking main "
          f"{statistics.fmean(m['track'] for m, _, _ in pairs):.3f}, a "
          f"{statistics.fmean(a['track'] for _, a, _ in pairs):.3f}, PDO "
          f"{statistics.fmean(d['track'] for _, _, d in pairs):.3f}; mean |final − 1| main "
          f"{statistics.fmean(abs(m['final'] - 1) for m, _, _ in pairs):.3f}, a "
          f"{statistics.fmean(abs(a['final'] - 1) for _, a, _ in pairs):.3f}; second-half mean / b, "
          f"median main {statistics.median(m['half'] for m, _, _ in pairs):.3f}, a "
          f"{statistics.median(a['half'] for _, a, _ in pairs):.3f}")
