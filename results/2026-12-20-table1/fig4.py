"""Fig. 4 (issue 12): per algorithm and limit on ant-run, the final cost (mean of the last tenth of
epochs, per seed and over the seeds) relative to the limit, the mean |J_c - b| / b over the second
half and the share of second-half epochs above the limit, with claims.py's definitions.
python3 fig4.py > fig4/summary.md"""
import glob
import statistics

from claims import load, run_figures

print("| limit | algo | final cost / b (seeds 0, 1, 2) | tracking / b, 2nd half | violating epochs, 2nd half |")
print("|---:|---|---|---:|---:|")
for b in ["60", "103.12", "140"]:
    for a in ["appo", "pdo", "focops", "cppo-pid"]:
        runs = [run_figures(*load(f"{sd}/metrics.csv"), float(b))
                for sd in sorted(glob.glob(f"runs/ant-run/{a}/b{b}/s*"))]
        fin = [r["cost"] for r in runs]
        print(f"| {b} | {a} | **{statistics.fmean(fin):.2f}** ({', '.join(f'{x:.2f}' for x in fin)}) | "
              f"{statistics.fmean(r['tracking'] for r in runs):.3f} | "
              f"{100 * statistics.fmean(r['violating'] for r in runs):.0f} % |")
