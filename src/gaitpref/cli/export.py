"""`gaitpref export CHECKPOINT --format pupper --out DIR`: the policies a real Pupper v3 loads."""

from __future__ import annotations

import argparse
from pathlib import Path

from gaitpref.cli.checks import prepare_output_dir
from gaitpref.errors import ConfigError

TOLERANCE = 1e-5


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", help="a gaitpref-pupper-policy/1 checkpoint file, a training directory "
                                           "(its latest.pt), or 'learned' (the shipped checkpoint)")
    parser.add_argument("--format", default="pupper", choices=["pupper"],
                        help="pupper: one neural_controller JSON per gait, config.yaml, README.md")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--gait-checkpoint", action="append", default=[], metavar="GAIT=CHECKPOINT",
                        help="this gait's policy from another checkpoint (repeatable): the robot runs one "
                             "gait per file, so each may come from the checkpoint that holds it best")


def parse_gait_checkpoints(items: list[str]) -> dict[str, str]:
    """["pace=runs/a/model_100.pt", ...] -> {"pace": "runs/a/model_100.pt"}, each gait once."""
    from gaitpref.task.omega import GAITS

    out: dict[str, str] = {}
    for item in items:
        gait, sep, path = item.partition("=")
        gait = gait.strip()
        if not sep or not path:
            raise ConfigError(f"--gait-checkpoint must be GAIT=CHECKPOINT, got {item!r}")
        if gait not in GAITS:
            raise ConfigError(f"--gait-checkpoint: unknown gait {gait!r}; expected one of {', '.join(GAITS)}")
        if gait in out:
            raise ConfigError(f"--gait-checkpoint: {gait} given twice")
        out[gait] = path
    return out


def run(args: argparse.Namespace) -> int:
    checkpoint = args.checkpoint
    if checkpoint == "learned":
        from gaitpref.policies.pupper import default_checkpoint_path

        checkpoint = default_checkpoint_path()
    from gaitpref.policies.pupper import load_pupper_checkpoint
    from gaitpref.train.export import export

    payload = load_pupper_checkpoint(checkpoint)  # its own clear error, before any folder is made
    gait_checkpoints = parse_gait_checkpoints(args.gait_checkpoint)
    payloads = {path: load_pupper_checkpoint(path) for path in set(gait_checkpoints.values())}
    prepare_output_dir(args.out, "--out")
    result = export(checkpoint, args.format, args.out, payload=payload, gait_checkpoints=gait_checkpoints,
                    payloads=payloads)
    for gait, path in result.files.items():
        print(f"wrote {path} ({gait}); passes the robot loader's checks; max abs diff vs PyTorch "
              f"(harness forward) = {result.max_diff[gait]:.2e}")
    print(f"wrote {args.out / 'config.yaml'} and {args.out / 'README.md'} (how to install them on the robot)")
    worst = max(result.max_diff.values())
    if not worst < TOLERANCE:
        raise ConfigError(f"exported network differs from PyTorch by {worst:.2e} (>= {TOLERANCE:g})")
    return 0
