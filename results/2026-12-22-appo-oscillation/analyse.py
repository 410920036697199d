"""Second-half dynamics of the 10^7-step APPO and PDO runs of results/2026-12-21-appo-1e7.

For each run: the final-tenth mean cost / b, the second half's per-epoch cost estimate / b (its
standard deviation), the multiplier's range, the epoch-to-epoch noise of the cost estimate
against its slow part (a 15-epoch moving average), and the lag at which the autocorrelation of
the slow part first crosses zero (a quarter of an oscillation's period, if it oscillates).
Usage: python3 analyse.py [RUNS]  (default ../2026-12-21-appo-1e7/runs)
"""
import csv
import math
import statistics
import sys
from pathlib import Path

runs = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent / '../2026-12-21-appo-1e7/runs')


def moving_average(xs, w):
    out = []
    for i in range(len(xs)):
        lo, hi = max(0, i - w // 2), min(len(xs), i + w // 2 + 1)
        out.append(sum(xs[lo:hi]) / (hi - lo))
    return out


def first_zero_crossing(xs):
    m = statistics.fmean(xs)
    d = [x - m for x in xs]
    var = sum(v * v for v in d)
    if var == 0:
        return None
    for lag in range(1, len(d) // 2):
        r = sum(d[i] * d[i + lag] for i in range(len(d) - lag)) / var
        if r <= 0:
            return lag
    return None


print('| task | b | algo | seed | final cost / b | 2nd-half cost / b: mean, sd | fast sd | slow sd | slow-part zero crossing (epochs) | λ range, 2nd half |')
print('|---|---:|---|---:|---:|---|---:|---:|---:|---|')
for metrics in sorted(runs.glob('*/*/b*/s*/metrics.csv')):
    task, algo, b, seed = metrics.parts[-5], metrics.parts[-4], metrics.parts[-3][1:], metrics.parts[-2][1:]
    rows = list(csv.DictReader(open(metrics)))
    limit = float(b)
    cost = [float(r['ep_cost']) / limit for r in rows if r['ep_cost'] not in ('', 'nan')]
    lam = [float(r['lambda']) for r in rows]
    n = len(cost)
    half, tenth = cost[n // 2:], cost[n - n // 10:]
    slow = moving_average(half, 15)
    fast = [c - s for c, s in zip(half, slow)]
    lag = first_zero_crossing(slow)
    lh = lam[len(lam) // 2:]
    print(f'| {task} | {b} | {algo} | {seed} | {statistics.fmean(tenth):.2f} | '
          f'{statistics.fmean(half):.2f}, {statistics.pstdev(half):.2f} | {statistics.pstdev(fast):.2f} | '
          f'{statistics.pstdev(slow):.2f} | {lag if lag else "–"} | {min(lh):.2f}–{max(lh):.2f} |')
