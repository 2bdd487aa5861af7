"""`gaitpref eval-policy CHECKPOINT|controller|learned`: the full-grid evaluation table."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gaitpref.errors import ConfigError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("policy", help="a checkpoint file or training directory, 'controller', "
                                       "or 'learned' (the shipped checkpoint)")
    parser.add_argument("--conditions", default="nominal,pushes",
                        help="comma list of nominal, pushes (pushes + friction 0.6-1.4), randomised "
                             "(friction, mass, CoM, kp and kd as the shipped policy was trained)")
    parser.add_argument("--gaits", default="trot,pace,bound", help="comma list of gaits")
    parser.add_argument("--random", type=int, default=15, help="random omegas besides the grid")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write every result here")


def policy_factory(name: str):
    """A zero-argument factory of fresh Policy objects; checks the checkpoint up front."""
    if name == "controller":
        from gaitpref.policies.controller import GaitController

        return GaitController
    from gaitpref.policies.pupper import PupperPolicy

    if name == "learned":
        PupperPolicy.load_default()
        return PupperPolicy.load_default
    PupperPolicy.load(name)
    return lambda: PupperPolicy.load(name)


def run(args: argparse.Namespace) -> int:
    from gaitpref.task.omega import GAITS

    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    gaits = tuple(g.strip() for g in args.gaits.split(",") if g.strip())
    from gaitpref.train.evaluate import CONDITIONS, evaluate, falls, final_line, table

    bad = [c for c in conditions if c not in CONDITIONS] or [g for g in gaits if g not in GAITS]
    if bad or not conditions or not gaits:
        raise ConfigError(f"unknown condition or gait {bad[0] if bad else ''!r}")
    if args.random < 0 or not 0.5 <= args.seconds <= 600:
        raise ConfigError("--random must be >= 0 and --seconds between 0.5 and 600")
    factory = policy_factory(args.policy)
    results = evaluate(factory, conditions, args.random, args.seconds, args.seed, gaits)
    print(table(results, f"policy: {args.policy}"))
    for line in falls(results):
        print(f"fell: {line}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([{"condition": r.condition, "set": r.set, "omega": r.omega.to_list(),
                                          "vel_err": r.vel_err, "pitch_err": r.pitch_err,
                                          "gait_match": r.gait_match, "fell": r.fell} for r in results],
                                        indent=1) + "\n")
    print(final_line(results))
    return 0
