"""Print the gait controller's figures on the contract grid (gaitpref.policies.contract).

usage: controller_grid.py GAIT ['{json ControllerConfig overrides}'] [SEED]
One line per omega (`*` marks a contract miss) and a WORST line; for tuning sweeps."""

import json
import sys
import time

from gaitpref.policies.contract import contract_problems, grid_omegas
from gaitpref.policies.controller import ControllerConfig, GaitController
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize

gait = sys.argv[1]
overrides = {k: tuple(v) if isinstance(v, list) else v
             for k, v in (json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}).items()}
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
omegas = grid_omegas(gait)
start = time.time()
records = rollout_batch(omegas, RolloutSpec(seconds=10, seed=seed),
                        policy=GaitController(ControllerConfig(**overrides)))
worst_v = worst_p = worst_yaw = 0.0
min_match = min_margin = 1.0
falls = misses = 0
for omega, record in zip(omegas, records):
    s = summarize(record)
    worst_v = max(worst_v, abs(s["mean_velocity"] - omega.velocity))
    worst_p = max(worst_p, abs(s["mean_pitch"] - omega.pitch))
    worst_yaw = max(worst_yaw, abs(s["yaw_rate"]))
    min_match = min(min_match, s["gait_match"][gait])
    min_margin = min(min_margin, s["gait_margin"])
    falls += s["fell"]
    flag = "*" if contract_problems(omega, s) else ""
    misses += bool(flag)
    print(f"v={omega.velocity:+.2f} p={omega.pitch:+.2f} mv={s['mean_velocity']:+.3f} "
          f"mp={s['mean_pitch']:+.3f} yaw={s['yaw_rate']:+.3f} fell={s['fell']} match={s['gait_match'][gait]:.2f} "
          f"margin={s['gait_margin']:.2f} {flag}")
print(f"WORST v={worst_v:.3f} p={worst_p:.3f} yaw={worst_yaw:.3f} match={min_match:.2f} margin={min_margin:.2f} "
      f"falls={falls} misses={misses} time={time.time() - start:.1f}")
