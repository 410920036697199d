#!/usr/bin/env python3
"""Issue 11's APPO-vs-PDO matrix at the paper's budget, 10⁷ steps (30 000 steps per epoch).

    python3 analyse.py     # reads runs/ and ../2026-12-20-table1/runs-1e7/ (point-goal at 25)

Writes table.md and one Fig.-4-style SVG per task (cost over training per limit, limit dashed;
APPO's σ in force and σ̄ below), with the definitions, table and figure of
../2026-12-20-appo-precision/analyse.py (final cost = mean of the last tenth of the epochs over
the seeds; mean |J_c − b| over the second half; final return). Standard library only.
"""
import importlib.util
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def _module(name, path):
    spec = importlib.util.spec_from_file_location(name, os.path.join(HERE, "..", path))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


precision = _module("precision", os.path.join("2026-12-20-appo-precision", "analyse.py"))
epoch30k = _module("epoch30k", os.path.join("2026-12-20-appo-epoch30k", "analyse.py"))


def groups(folder):
    """epoch30k's grouping of the finished cells, for a folder relative to this one."""
    epoch30k.HERE = HERE
    return epoch30k.groups(folder)


def main():
    data = groups("runs")
    table1 = groups(os.path.join("..", "2026-12-20-table1", "runs-1e7"))
    for algo, runs in table1.get("point-goal", {}).get(25.0, {}).items():
        if algo in ("appo", "pdo"):
            data.setdefault("point-goal", {}).setdefault(25.0, {})[algo] = runs
    open(os.path.join(HERE, "table.md"), "w").write(precision.table(data))
    for task, by_limit in data.items():
        precision.figure(task, by_limit, os.path.join(HERE, f"cost-{task}.svg"))


if __name__ == "__main__":
    main()
