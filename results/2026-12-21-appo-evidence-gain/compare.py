import csv,sys,statistics as st
def summ(path,b):
    rows=list(csv.DictReader(open(path)))
    n=len(rows); tail=rows[-max(1,n//10):]; half=rows[n//2:]
    fc=st.mean(float(r['ep_cost']) for r in tail)/b
    fr=st.mean(float(r['ep_return']) for r in tail)
    tr=st.mean(abs(float(r['ep_cost'])-b) for r in half)/b
    return fc,fr,tr,float(rows[-1]['lambda']),max(float(r['sigma']) for r in rows),n
task,lim,new,old=sys.argv[1],float(sys.argv[2]),sys.argv[3],sys.argv[4]
for lab,root in (("old",old),("new",new)):
    res=[]
    for s in (0,1,2):
        p=root.format(s=s)
        try: res.append(summ(p,lim))
        except Exception as e: pass
    if not res: continue
    print(lab, "final cost/b", [round(r[0],2) for r in res], "mean", round(st.mean(r[0] for r in res),2),
          "| return", round(st.mean(r[1] for r in res),1), "| |J-b|/b 2nd half", round(st.mean(r[2] for r in res),2),
          "| lambda end", [round(r[3],1) for r in res], "| max sigma", [round(r[4],2) for r in res], "| epochs", [r[5] for r in res])
