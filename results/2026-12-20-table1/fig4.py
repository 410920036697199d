"""Fig. 4 (issue 12): per algorithm and limit on ant-run, the final cost (mean of the last tenth of
epochs, per seed and over the seeds) relative to the limit, the mean |J_c - b| / b over the second
half and the share of second-half epochs above the limit.  python3 fig4.py > fig4/summary.md"""
import csv, glob, statistics as st

print("| limit | algo | final cost / b (seeds 0, 1, 2) | tracking / b, 2nd half | violating epochs, 2nd half |")
print("|---:|---|---|---:|---:|")
for b in ["60", "103.12", "140"]:
    for a in ["appo", "pdo", "focops", "cppo-pid"]:
        fin, trk, viol = [], [], []
        for sd in sorted(glob.glob(f"runs/ant-run/{a}/b{b}/s*")):
            rows = list(csv.DictReader(open(f"{sd}/metrics.csv")))
            n, lim = len(rows), float(b)
            c = [float(r["ep_cost"]) for r in rows]
            fin.append(st.mean(c[-max(1, n // 10):]) / lim)
            half = c[n // 2:]
            trk.append(st.mean(abs(x - lim) for x in half) / lim)
            viol.append(sum(x > lim for x in half) / len(half))
        print(f"| {b} | {a} | **{st.mean(fin):.2f}** ({', '.join(f'{x:.2f}' for x in fin)}) | "
              f"{st.mean(trk):.3f} | {100 * st.mean(viol):.0f} % |")
