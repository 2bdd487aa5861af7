"""`gaitpref rollout`: roll out a policy for one omega and write trajectory, video, summary."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gaitpref.cli.checks import non_negative_int, prepare_output_dir
from gaitpref.errors import ConfigError
from gaitpref.task.envelope import ROLLOUT_SECONDS


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--omega", required=True,
                        help="velocity,pitch,trot,pace,bound e.g. 0.25,0.15,1,0,0")
    parser.add_argument("--policy", default="controller", choices=["controller", "learned"])
    parser.add_argument("--seconds", type=float, default=ROLLOUT_SECONDS)
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--no-video", action="store_true", help="skip video.mp4")
    parser.add_argument("--out", required=True, type=Path, help="output directory")


def run(args: argparse.Namespace) -> int:
    from gaitpref.task.omega import Omega

    omega = Omega.parse(args.omega).check_gait()  # validate before loading anything heavy
    if not 0.1 <= args.seconds <= 600:
        raise ConfigError(f"--seconds must be between 0.1 and 600, got {args.seconds:g}")
    prepare_output_dir(args.out, "--out")
    from gaitpref.rollout import RolloutSpec, rollout_batch, write_rollout

    spec = RolloutSpec(seconds=args.seconds, seed=args.seed, policy=args.policy)
    record = rollout_batch([omega], spec)[0]
    summary = write_rollout(record, args.out, video=not args.no_video, omega=omega)
    print(json.dumps(summary, indent=2))
    return 0
