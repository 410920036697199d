#!/usr/bin/env python3
"""The σ̄-in-the-loss variant's runs beside main's PDO at the same limits (2 M steps).

    python3 analyse.py     # reads runs/ and ../2026-12-20-appo-epoch30k/runs/, writes table.md

The grouping, the definitions and the table are ../2026-12-20-appo-epoch30k/analyse.py's (and
../2026-12-20-appo-precision/analyse.py's); main's APPO rows are that folder's table.md.
"""
import importlib.util
import os

HERE = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location(
    "epoch30k", os.path.join(HERE, "..", "2026-12-20-appo-epoch30k", "analyse.py"))
epoch30k = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(epoch30k)


def main():
    main_runs = epoch30k.groups()  # its own folder's runs/ (HERE is still epoch30k's)
    epoch30k.HERE = HERE
    data = epoch30k.groups("runs")
    for task, by_limit in data.items():
        for limit, algos in by_limit.items():
            algos["pdo"] = main_runs.get(task, {}).get(limit, {}).get("pdo", [])
    open(os.path.join(HERE, "table.md"), "w").write(epoch30k.table(data))


if __name__ == "__main__":
    main()
