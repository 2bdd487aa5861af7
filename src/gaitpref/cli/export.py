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


def run(args: argparse.Namespace) -> int:
    checkpoint = args.checkpoint
    if checkpoint == "learned":
        from gaitpref.policies.pupper import default_checkpoint_path

        checkpoint = default_checkpoint_path()
    from gaitpref.policies.pupper import load_pupper_checkpoint
    from gaitpref.train.export import export

    payload = load_pupper_checkpoint(checkpoint)  # its own clear error, before any folder is made
    prepare_output_dir(args.out, "--out")
    result = export(checkpoint, args.format, args.out, payload=payload)
    for gait, path in result.files.items():
        print(f"wrote {path} ({gait}); passes the robot loader's checks; max abs diff vs PyTorch "
              f"(harness forward) = {result.max_diff[gait]:.2e}")
    print(f"wrote {args.out / 'config.yaml'} and {args.out / 'README.md'} (how to install them on the robot)")
    worst = max(result.max_diff.values())
    if not worst < TOLERANCE:
        raise ConfigError(f"exported network differs from PyTorch by {worst:.2e} (>= {TOLERANCE:g})")
    return 0
