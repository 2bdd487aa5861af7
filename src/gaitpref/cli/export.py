"""`gaitpref export CHECKPOINT --format onnx|rtneural --out FILE`: the policy for the robot."""

from __future__ import annotations

import argparse
from pathlib import Path

from gaitpref.cli.checks import prepare_output_file
from gaitpref.errors import ConfigError

TOLERANCE = 1e-5


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", help="a checkpoint file, a training directory, or 'learned'")
    parser.add_argument("--format", required=True, choices=["onnx", "rtneural"])
    parser.add_argument("--out", required=True, type=Path)


def run(args: argparse.Namespace) -> int:
    prepare_output_file(args.out, "--out")
    checkpoint = args.checkpoint
    if checkpoint == "learned":
        from gaitpref.policies.learned import default_checkpoint_path

        checkpoint = default_checkpoint_path()
    from gaitpref.train.export import export

    diff = export(checkpoint, args.format, args.out)
    checked = "onnxruntime" if args.format == "onnx" else "numpy rebuild"
    print(f"wrote {args.out} ({args.format}); max abs diff vs PyTorch ({checked}) = {diff:.2e}")
    if not diff < TOLERANCE:
        raise ConfigError(f"exported network differs from PyTorch by {diff:.2e} (>= {TOLERANCE:g})")
    return 0
