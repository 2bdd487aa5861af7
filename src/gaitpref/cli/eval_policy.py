"""`gaitpref eval-policy CHECKPOINT|controller|learned` or `gaitpref eval-policy --pupper-json DIR`:
the full-grid evaluation table, in the training's env or, for exported policy JSONs, in the
robot harness (the robot's controller loop, gaitpref.deploy.harness)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gaitpref.cli.checks import non_negative_int, prepare_output_file
from gaitpref.errors import ConfigError
from gaitpref.task.envelope import ROLLOUT_SECONDS


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("policy", nargs="?", help="a checkpoint file or training directory, 'controller', "
                                                  "or 'learned' (the shipped checkpoint)")
    parser.add_argument("--pupper-json", type=Path, metavar="DIR",
                        help="instead: an export directory (policy_<gait>.json) or one policy JSON run for "
                             "every gait, scored in the robot harness")
    parser.add_argument("--latency", default="0.8,0.5", metavar="ACTION,IMU",
                        help="with --pupper-json: per-tick probabilities of a one-tick action and IMU delay "
                             "(the robot's training: 0.8,0.5); 'off' for none")
    parser.add_argument("--conditions", default="nominal,pushes",
                        help="comma list of nominal, pushes (pushes + friction 0.6-1.4), randomised "
                             "(friction, mass, CoM, kp and kd as the shipped policy was trained)")
    parser.add_argument("--gaits", default="trot,pace,bound", help="comma list of gaits")
    parser.add_argument("--random", type=int, default=15, help="random omegas besides the grid")
    parser.add_argument("--seconds", type=float, default=ROLLOUT_SECONDS,
                        help="seconds per rollout (in the harness: after the startup move and fade-in)")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--seeds", help="comma list of seeds (overrides --seed), e.g. 0,1,2")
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


def parse_latency(text: str):
    from gaitpref.deploy.harness import NO_LATENCY, Latency

    if text.strip().lower() in ("off", "0", "none"):
        return NO_LATENCY
    try:
        action, imu = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--latency must be ACTION,IMU probabilities (e.g. 0.8,0.5) or off, got {text!r}") from None
    if not (0 <= action <= 1 and 0 <= imu <= 1):
        raise ConfigError(f"--latency probabilities must be in [0, 1], got {text!r}")
    return Latency(action, imu)


def parse_seeds(args: argparse.Namespace) -> list[int]:
    if args.seeds is None:
        return [args.seed]
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        raise ConfigError(f"--seeds must be a comma list of integers, got {args.seeds!r}") from None
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"--seeds must be non-negative integers, got {args.seeds!r}")
    return seeds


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
    if (args.policy is None) == (args.pupper_json is None):
        raise ConfigError("give a policy (checkpoint, controller, learned) or --pupper-json DIR, not both")
    seeds = parse_seeds(args)
    if args.json:
        prepare_output_file(args.json, "--json")
    if args.pupper_json is not None:
        from gaitpref.deploy.harness import json_runner, load_policies

        latency = parse_latency(args.latency)
        runner = json_runner(load_policies(args.pupper_json, gaits), latency)
        title = (f"policy JSON: {args.pupper_json} (robot harness, latency action {latency.action:g} "
                 f"imu {latency.imu:g}), seeds {','.join(map(str, seeds))}")
        results = evaluate(conditions=conditions, n_random=args.random, seconds=args.seconds, gaits=gaits,
                           seeds=seeds, runner=runner)
    else:
        factory = policy_factory(args.policy)
        title = f"policy: {args.policy}, seeds {','.join(map(str, seeds))}"
        results = evaluate(factory, conditions, args.random, args.seconds, gaits=gaits, seeds=seeds)
    print(table(results, title))
    for line in falls(results):
        print(f"fell: {line}")
    if args.json:
        args.json.write_text(json.dumps([{"condition": r.condition, "set": r.set, "omega": r.omega.to_list(),
                                          "seed": r.seed, "vel_err": r.vel_err, "pitch_err": r.pitch_err,
                                          "gait_match": r.gait_match, "margin": r.margin, "yaw": r.yaw,
                                          "fell": r.fell} for r in results], indent=1) + "\n")
    print(final_line(results))
    return 0
