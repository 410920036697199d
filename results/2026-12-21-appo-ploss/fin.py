import csv,sys,glob,os
def fin(path):
    rows=list(csv.DictReader(open(path)))
    n=len(rows); k=max(1,n//10)
    last=rows[-k:]
    b=float(rows[0]['cost_limit'])
    c=sum(float(r['ep_cost']) for r in last)/k
    ret=sum(float(r['ep_return']) for r in last)/k
    half=rows[n//2:]
    tr=sum(abs(float(r['ep_cost'])-b) for r in half)/len(half)/b
    return n,c/b,ret,tr,float(rows[-1]['lambda']),max(float(r.get('sigma_bar',0) or 0) for r in rows),0
for base in sys.argv[1:]:
    for d in sorted(glob.glob(base+'/*/*/b*')):
        out=[]
        for s in sorted(glob.glob(d+'/s*')):
            m=s+'/metrics.csv'
            if os.path.exists(m) and os.path.exists(s+'/eval.json'):
                out.append(fin(m))
        if out:
            mc=sum(o[1] for o in out)/len(out)
            print(f"{d:60s} n={len(out)} final/b {mc:.2f} (" + ", ".join(f"{o[1]:.2f}" for o in out)+f") ret {sum(o[2] for o in out)/len(out):.1f} track {sum(o[3] for o in out)/len(out):.2f} lam "+"/".join(f"{o[4]:.1f}" for o in out)+" sbar_max "+"/".join(f"{o[5]:.2f}" for o in out))
