"""Tune the gait controller's per-gait settings on the contract with CMA-ES (the `cma` package:
`pip install cma`; a tool for developers, not a dependency of gaitpref).

usage: tune_controller.py GAIT PARAM[,PARAM...] [--gens N] [--pop N] [--reps N] [--sigma F]
                          [--start FILE.json] [--out FILE.json]

Each candidate setting is scored on the gait's contract grid (gaitpref.policies.contract),
every cell `--reps` times with its own initial-pose noise, all candidates in one batched
environment. The score is a sum of hinge deficits that asks for 0.03 of margin on every
threshold (velocity, pitch, contact agreement, agreement margin), a heading drift of at most
0.015 rad/s, and no falls (10 each); bound also scores the policy grid's faster, steeper cells
for falls and rough tracking, since the learned policy is taught from this controller there.
With --median, each cell's figures are the contract's seed statistic over the `--reps`
rollouts (median; a fall on any counts) and every generation is scored on the same seeds
(`--seeds`, default 0; each seed's statistic scored and summed), so the search sees the
contract test's verdict, not one noisy draw. One seed's draws missed falls that other seeds
showed (pace, v = +0.5: none in seed 0's ten, one in each block of five seeds 0-14). Prints the best setting per
generation; --out writes it as JSON ControllerConfig overrides
(tuple fields with only this gait's entry changed).

With --robot-latency P the candidates run as the DAgger teacher runs for the robot
(tools/teacher_latency.py: the training env at 52 Hz, each gait's action space, the board's
soft limits, a one-tick action delay with probability P at every step, the IMU a step old with
p = 0.5; one seed, `--seeds`' first), scored against the learned policy's acceptance: a fall
costs 10, and each cell's agreement under 0.88, margin under 0.15, velocity and pitch errors
over 0.04 cost their shortfall in units of 0.03, a heading drift over 0.015 rad/s its excess in
units of 0.015. This is how
src/gaitpref/train/teachers/robot_latency.json was made (see its README)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from gaitpref.policies.contract import (GRIDS, MIN_MARGIN, PITCH_TOLERANCE, grid_omegas, seed_statistic,
                                       velocity_tolerance)
from gaitpref.policies.controller import ControllerConfig
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.envelope import ROLLOUT_SECONDS, TASK_SPACE
from gaitpref.task.omega import GAITS, Omega
from teacher_latency import GroupedController  # tools/, the script's own folder

MARGIN = 0.04  # issue 11 asks for 0.03; a little more so the verdict holds on other seeds
YAW_LIMIT = 0.015
EXTRA_VELOCITIES, EXTRA_PITCHES = TASK_SPACE.grid()  # bound's policy grid: the task space's
# the search moves each setting in units of its size, at least these (settings that start at 0)
SCALE_FLOOR = {"swing_overshoot": 0.3, "swing_overshoot_backward": 0.3, "stance_width": 0.01,
               "lead_s": 0.02, "stroke_shift_per_speed": 0.03, "touchdown_early": 0.1,
               "duty_drop_at_max_speed": 0.05, "pitch_rate_feedback": 0.002, "roll_rate_feedback": 0.002,
               "velocity_feedforward": 0.2, "yaw_torque_gain": 0.3, "crouch_at_max_pitch": 0.01,
               "crouch_at_max_nose_down": 0.01, "pitch_wave": 0.02, "rear_push": 0.3,
               "drive_force_nose_down": 5.0, "foot_offset_x": 0.01,
               "rear_touchdown_extra": 0.1, "rear_lead": 0.03}


def cells(gait: str) -> list[tuple[Omega, bool]]:
    """(omega, in_contract) for the contract grid and, for bound, the policy grid's rest."""
    contract = [(o, True) for o in grid_omegas(gait)]
    if gait != "bound":
        return contract
    inside = {(o.velocity, o.pitch) for o, _ in contract}
    extra = [(Omega.make(v, p, gait), False) for v in EXTRA_VELOCITIES for p in EXTRA_PITCHES
             if (v, p) not in inside]
    return contract + extra


def deficit(omega: Omega, s: dict, in_contract: bool) -> float:
    gait = omega.gait
    if s["fell"]:
        return 10.0
    dv = abs(s["mean_velocity"] - omega.velocity)
    dp = abs(s["mean_pitch"] - omega.pitch)
    yaw = max(0.0, abs(s["yaw_rate"]) - YAW_LIMIT) / YAW_LIMIT
    if not in_contract:  # rough tracking and the gait recognisable
        return 0.3 * (max(0.0, dv - 0.15) / 0.05 + max(0.0, dp - 0.08) / 0.03
                      + max(0.0, 0.1 - s["gait_margin"]) / 0.03 + yaw)
    floor = GRIDS[gait][2]
    return (max(0.0, dv - (velocity_tolerance(gait, omega.velocity) - MARGIN)) / MARGIN
            + max(0.0, dp - (PITCH_TOLERANCE - MARGIN)) / MARGIN
            + max(0.0, floor + MARGIN - s["gait_match"][gait]) / MARGIN
            + max(0.0, MIN_MARGIN + MARGIN - s["gait_margin"]) / MARGIN + yaw)


def with_values(base: ControllerConfig, gait: str, names: list[str], values) -> ControllerConfig:
    gi = GAITS.index(gait)
    changes = {}
    for name, value in zip(names, values):
        current = getattr(base, name)
        per_gait = list(current) if isinstance(current, tuple) else [float(current)] * 3
        per_gait[gi] = float(value)
        changes[name] = tuple(per_gait)
    return dataclasses.replace(base, **changes)


def score(configs: list[ControllerConfig], gait: str, reps: int, seed: int, median: bool = False) -> list[float]:
    grid = cells(gait)
    omegas = [o for o, _ in grid for _ in range(reps)] * len(configs)
    records = rollout_batch(omegas, RolloutSpec(seconds=ROLLOUT_SECONDS, seed=seed),
                            policy=GroupedController(configs, len(grid) * reps))
    per = len(grid) * reps
    out = []
    for c in range(len(configs)):
        total = 0.0
        mine = records[c * per:(c + 1) * per]
        if median:
            for k, (omega, in_contract) in enumerate(grid):
                stat = seed_statistic([summarize(r, omega) for r in mine[k * reps:(k + 1) * reps]])
                total += deficit(omega, stat, in_contract)
            out.append(total)
            continue
        for j, rec in enumerate(mine):
            omega, in_contract = grid[j // reps]
            total += deficit(omega, summarize(rec, omega), in_contract)
        out.append(total / reps)
    return out


def latency_deficit(cell: dict | None) -> float:
    """A cell of tools/teacher_latency.run against the learned policy's acceptance."""
    if cell is None:
        return 10.0
    return ((max(0.0, 0.88 - cell["agreement"]) + max(0.0, 0.15 - cell["margin"])
             + max(0.0, cell["vel_err"] - 0.04) + max(0.0, cell["pitch_err"] - 0.04)) / 0.03
            + max(0.0, cell["yaw"] - YAW_LIMIT) / YAW_LIMIT)


def latency_score(configs: list[ControllerConfig], gait: str, seed: int, probability: float) -> list[float]:
    from teacher_latency import run

    return [float(sum(map(latency_deficit, cells))) for cells in run(configs, (gait,), seed, probability)]


def main() -> int:
    import cma

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("gait", choices=GAITS)
    ap.add_argument("params")
    ap.add_argument("--gens", type=int, default=30)
    ap.add_argument("--pop", type=int, default=10)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--sigma", type=float, default=0.3, help="initial step, as a fraction of each value")
    ap.add_argument("--median", action="store_true", help="score the seed statistic on fixed seeds")
    ap.add_argument("--seeds", default="0", help="with --median: comma list of seeds, each scored")
    ap.add_argument("--start", help="JSON ControllerConfig overrides to start from")
    ap.add_argument("--out")
    ap.add_argument("--robot-latency", type=float, metavar="P",
                    help="score as the DAgger teacher for the robot, with a one-tick action delay of probability P")
    args = ap.parse_args()
    overrides = json.load(open(args.start)) if args.start else {}
    base = ControllerConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    names = args.params.split(",")
    gi = GAITS.index(args.gait)
    x0 = np.array([float(np.asarray(getattr(base, n), dtype=float).reshape(-1)[gi if np.ndim(getattr(base, n)) else 0])
                   for n in names])
    scale = np.maximum(np.abs(x0), [SCALE_FLOOR.get(n, 0.02) for n in names])  # in units of each value's size
    es = cma.CMAEvolutionStrategy(np.zeros(len(names)), args.sigma, {"popsize": args.pop, "seed": 1, "verbose": -9})
    fixed = [int(x) for x in args.seeds.split(",")]

    def scored(configs: list[ControllerConfig], gen: int) -> list[float]:
        if args.robot_latency is not None:
            return latency_score(configs, args.gait, fixed[0], args.robot_latency)
        if not args.median:
            return score(configs, args.gait, args.reps, gen + 1)
        per_seed = [score(configs, args.gait, args.reps, seed, True) for seed in fixed]
        return [float(sum(values)) for values in zip(*per_seed)]

    best = (scored([base], -1)[0], x0)
    print(f"start score {best[0]:.3f} {dict(zip(names, np.round(x0, 4).tolist()))}", flush=True)
    for gen in range(args.gens):
        t0 = time.time()
        zs = es.ask()
        configs = [with_values(base, args.gait, names, x0 + scale * z) for z in zs]
        scores = scored(configs, gen)
        es.tell(zs, scores)
        i = int(np.argmin(scores))
        if scores[i] < best[0]:
            best = (scores[i], x0 + scale * zs[i])
        print(f"gen {gen:3d} min {min(scores):.3f} median {np.median(scores):.3f} best {best[0]:.3f} "
              f"{dict(zip(names, np.round(best[1], 4).tolist()))} {time.time() - t0:.0f}s", flush=True)
        if args.out:
            cfg = with_values(base, args.gait, names, best[1])
            json.dump({**overrides, **{n: list(getattr(cfg, n)) for n in names}}, open(args.out, "w"), indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
