"""The gait controller's margin to every contract threshold, worst cell per gait, over seeds.

usage: contract_margins.py [SEEDS=0-7] [GAIT ...] [NAME=V[,V,V] ...] [--statistic]
Prints, per gait and threshold, the smallest margin over all cells and seeds (and where it
occurs), and the falls. With --statistic, the seeds are taken in blocks of
len(CONTRACT_SEEDS) and each block's cell figure is the contract's seed statistic (median,
fall on any): the worst cell per block, i.e. how the contract test would see that block.
NAME=V sets a ControllerConfig field (three values: per gait) for trying a setting without
editing the source. Issue 11 asks for no margin below 0.03."""

import dataclasses
import sys

from gaitpref.policies.contract import CONTRACT_SEEDS, GRIDS, grid_omegas, seed_statistic, threshold_margins
from gaitpref.policies.controller import ControllerConfig, GaitController
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.envelope import ROLLOUT_SECONDS

args = sys.argv[1:]
if {"-h", "--help"} & set(args):
    print(__doc__)
    sys.exit(0)
unknown = [a for a in args if "=" not in a and a != "--statistic" and a not in GRIDS
           and not (a[:1].isdigit() and "-" in a)]
if unknown:
    sys.exit(f"contract_margins.py: {unknown[0]!r} is neither SEEDS (e.g. 0-7), a gait ({', '.join(GRIDS)}), "
             f"NAME=V nor --statistic")
statistic = "--statistic" in args
args = [a for a in args if a != "--statistic"]
seeds = range(0, 8)
if args and "-" in args[0] and args[0][0].isdigit():
    lo, hi = args.pop(0).split("-")
    seeds = range(int(lo), int(hi) + 1)
changes = {}
for arg in [a for a in args if "=" in a]:
    name, values = arg.split("=")
    numbers = tuple(float(x) for x in values.split(","))
    changes[name] = numbers if len(numbers) > 1 else numbers[0]
config = dataclasses.replace(ControllerConfig(), **changes)
gaits = [a for a in args if "=" not in a] or list(GRIDS)
block = len(CONTRACT_SEEDS) if statistic else 1
for gait in gaits:
    omegas = grid_omegas(gait)
    per_seed = {seed: [summarize(r, o) for o, r in zip(omegas, rollout_batch(
        omegas, RolloutSpec(seconds=ROLLOUT_SECONDS, seed=seed), policy=GaitController(config)))] for seed in seeds}
    blocks = [list(seeds)[i:i + block] for i in range(0, len(seeds) - block + 1, block)]
    for members in ([list(seeds)] if not statistic else blocks):
        worst: dict[str, tuple[float, str]] = {}
        falls = 0
        groups = [[s] for s in members] if not statistic else [members]
        for group in groups:
            for i, omega in enumerate(omegas):
                s = seed_statistic([per_seed[seed][i] for seed in group])
                falls += s["fell"]
                where = f"seed {group[0]}" if len(group) == 1 else f"seeds {group[0]}-{group[-1]}"
                for name, m in threshold_margins(omega, s).items():
                    if name not in worst or m < worst[name][0]:
                        worst[name] = (m, f"v={omega.velocity:+.2f} p={omega.pitch:+.2f} {where}")
        cells = ", ".join(f"{k} {v[0]:+.3f} ({v[1]})" for k, v in worst.items())
        label = f"seeds {members[0]}-{members[-1]}" + (" median" if statistic else "")
        print(f"{gait:5s} {label}: falls {falls}; worst margins: {cells}", flush=True)
