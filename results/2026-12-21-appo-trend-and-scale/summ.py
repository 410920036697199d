import csv, sys, glob, os, statistics as st
# usage: summ.py RUNS_DIR  -> per limit: final cost/b per seed (mean of last tenth), 2nd-half |J-b|/b, final return, last lambda
root = sys.argv[1]
for lim_dir in sorted(glob.glob(f"{root}/*/appo/b*")):
    b = float(os.path.basename(lim_dir)[1:])
    fin, trk, ret, lam = [], [], [], []
    for sd in sorted(glob.glob(f"{lim_dir}/s*")):
        f = f"{sd}/metrics.csv"
        if not os.path.exists(f): continue
        rows = list(csv.DictReader(open(f)))
        if len(rows) < 60: continue
        n = len(rows); k = max(1, n // 10)
        c = [float(r['ep_cost']) for r in rows]
        fin.append(st.mean(c[-k:]) / b)
        trk.append(st.mean(abs(x - b) for x in c[n // 2:]) / b)
        ret.append(st.mean(float(r['ep_return']) for r in rows[-k:]))
        lam.append(float(rows[-1]['lambda']))
    if fin:
        print(f"{lim_dir}: final {st.mean(fin):.2f} ({', '.join(f'{x:.2f}' for x in fin)})  track {st.mean(trk):.2f}  return {st.mean(ret):.1f}  lambda {', '.join(f'{x:.2f}' for x in lam)}")
