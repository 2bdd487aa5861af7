"""The gait controller's margin to every contract threshold, worst cell per gait, over seeds.

usage: contract_margins.py [SEEDS=0-7] [GAIT ...]
Prints, per gait and threshold, the smallest margin over all cells and seeds (and where it
occurs), and the falls. Issue 11 asks for no margin below 0.03 on seeds 0-7."""

import sys

from gaitpref.policies.contract import GRIDS, grid_omegas, threshold_margins
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize

args = sys.argv[1:]
seeds = range(0, 8)
if args and "-" in args[0] and args[0][0].isdigit():
    lo, hi = args.pop(0).split("-")
    seeds = range(int(lo), int(hi) + 1)
gaits = args or list(GRIDS)
for gait in gaits:
    worst: dict[str, tuple[float, str]] = {}
    falls = 0
    for seed in seeds:
        omegas = grid_omegas(gait)
        for omega, rec in zip(omegas, rollout_batch(omegas, RolloutSpec(seconds=10.0, seed=seed))):
            s = summarize(rec, omega)
            falls += s["fell"]
            for name, m in threshold_margins(omega, s).items():
                if name not in worst or m < worst[name][0]:
                    worst[name] = (m, f"v={omega.velocity:+.2f} p={omega.pitch:+.2f} seed {seed}")
    cells = ", ".join(f"{k} {v[0]:+.3f} ({v[1]})" for k, v in worst.items())
    print(f"{gait:5s} seeds {seeds.start}-{seeds.stop - 1}: falls {falls}; worst margins: {cells}", flush=True)
