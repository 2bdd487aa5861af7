import time, numpy as np, sys, json
from gaitpref.rollout import rollout_batch, summarize, RolloutSpec
from gaitpref.policies.controller import GaitController, ControllerConfig
from gaitpref.task.omega import Omega
gait = sys.argv[1]
over = json.loads(sys.argv[2]) if len(sys.argv)>2 else {}
seed = int(sys.argv[3]) if len(sys.argv)>3 else 0
for k,v in list(over.items()):
    if isinstance(v,list): over[k]=tuple(v)
vs=[-0.5,-0.25,0,0.25,0.5] if gait!="bound" else [-0.25,0,0.25]
ps=[-0.3,0,0.3] if gait!="bound" else [-0.15,0,0.15]
oms=[Omega.make(v,p,gait) for v in vs for p in ps]
t=time.time(); recs=rollout_batch(oms, RolloutSpec(seconds=10, seed=seed), policy=GaitController(ControllerConfig(**over))); 
worst_v=worst_p=0; minm=1; minmar=1; falls=0; misses=0
for o,r in zip(oms,recs):
    s=summarize(r)
    ev=abs(s['mean_velocity']-o.velocity); ep=abs(s['mean_pitch']-o.pitch)
    worst_v=max(worst_v,ev); worst_p=max(worst_p,ep); minm=min(minm,s['gait_match'][gait]); minmar=min(minmar,s['gait_margin']); falls+=s['fell']
    # the contract's thresholds (tests/core/test_controller_contract.py)
    vtol = 0.12 if gait == "bound" or (gait == "pace" and abs(o.velocity) == 0.5) else 0.08
    floor = 0.65 if gait == "bound" else 0.75
    flag = "*" if ev>vtol or ep>0.06 or s['fell'] or s['gait_match'][gait]<floor or s['gait_margin']<0.1 else ""
    misses += bool(flag)
    print(f"v={o.velocity:+.2f} p={o.pitch:+.2f} mv={s['mean_velocity']:+.3f} mp={s['mean_pitch']:+.3f} fell={s['fell']} match={s['gait_match'][gait]:.2f} margin={s['gait_margin']:.2f} {flag}")
print(f"WORST v={worst_v:.3f} p={worst_p:.3f} match={minm:.2f} margin={minmar:.2f} falls={falls} misses={misses} time={time.time()-t:.1f}")
