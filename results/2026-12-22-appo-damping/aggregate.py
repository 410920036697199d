#!/usr/bin/env python3
"""Aggregates over the 18 runs (2 tasks x 3 limits x 3 seeds) per source, cut at EPOCHS epochs:
median and mean of the second half's mean cost / b, mean tracking error, the final tenth's
spread across seeds (mean over cells of the seeds' standard deviation), and the share of the
second half's epochs above 1.5 b (bursts). python3 aggregate.py [EPOCHS]"""
import csv, statistics, sys
from pathlib import Path
import analyse
E = analyse.EPOCHS
for name, (algo, root) in analyse.SOURCES.items():
    if "10^7" in name and E <= 167:
        continue
    halves, tracks, spreads, bursts = [], [], [], []
    for task, limits in analyse.LIMITS.items():
        if task == "ant-run":
            continue
        for b in limits:
            finals = []
            for s in range(3):
                p = analyse.run_dir(root, task, algo, b, s) / "metrics.csv"
                rows = list(csv.DictReader(open(p)))[:E] if p.exists() else []
                if len(rows) < E:
                    continue
                c = [float(r["ep_cost"]) / b for r in rows]
                n = len(c)
                half = c[n // 2:]
                halves.append(statistics.fmean(half))
                tracks.append(statistics.fmean(abs(x - 1) for x in half))
                bursts.append(sum(x > 1.5 for x in half) / len(half))
                finals.append(statistics.fmean(c[n - n // 10:]))
            if len(finals) > 1:
                spreads.append(statistics.stdev(finals))
    if not halves:
        continue
    print(f"{name} ({len(halves)} runs): 2nd-half mean cost/b median {statistics.median(halves):.3f} mean {statistics.fmean(halves):.3f}; "
          f"tracking {statistics.fmean(tracks):.3f}; final-tenth sd across seeds {statistics.fmean(spreads):.3f}; "
          f"epochs > 1.5 b {100 * statistics.fmean(bursts):.1f} %")
