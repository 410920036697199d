#!/usr/bin/env python3
"""The mechanism behind variant a, on a toy closed loop (no RL): does the σ in force bias the
integrator when it folds in the very measurement it steps with?

Each "epoch" measures a cost c_k = m_k·X_k relative to the limit, X_k a gamma variate of mean 1
(shape < 4: skewed to the right, as episode costs made of rare bursts are); the mean m_k follows
λ through a first-order lag (λ* = 5 gives m = 1). λ moves by APPO's rule, σ·min(e, 1/σ) with
σ = min(10, κ/SE), κ = 0.1, SE from the running mean (β = 0.8) of half the squared successive
differences of e = c − 1: either including this epoch's e (main until 2026-12-22) or from the
earlier epochs only (variant a). Prints the mean of c over the second half of 20 000 epochs.

    python3 toy-loop.py
"""
import math
import random
import statistics


def run(prior, seed, n=20000, shape=1.5):
    rnd = random.Random(seed)
    lam, m, var, prev, costs = 0.0, 2.0, None, None, []
    for k in range(n):
        m += 0.1 * (math.exp(-(lam - 5.0) * 0.15) - m)
        c = rnd.gammavariate(shape, m / shape)
        e = c - 1.0
        var_new = max(e * e, 1.0) if var is None else 0.8 * var + 0.2 * 0.5 * (e - prev) ** 2
        v = var if (prior and var is not None) else var_new
        sigma = min(10.0, 0.1 / math.sqrt(v))
        lam = max(lam + sigma * min(e, 1 / sigma), 0.0)
        var, prev = var_new, e
        if k > n // 2:
            costs.append(c)
    return statistics.fmean(costs)


for shape in (0.7, 1.0, 1.5, 4.0):
    own = [run(False, s, shape=shape) for s in range(5)]
    earlier = [run(True, s, shape=shape) for s in range(5)]
    print(f"gamma shape {shape}: SE with this epoch's e: mean cost {statistics.fmean(own):.3f}·b "
          f"(seeds {min(own):.3f}-{max(own):.3f}); SE of the earlier epochs: "
          f"{statistics.fmean(earlier):.3f}·b ({min(earlier):.3f}-{max(earlier):.3f})")
