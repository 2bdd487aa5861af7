"""`gaitpref train`: training of the robot-format gait policy on the batched env: DAgger from
the gait controller, or PPO (rsl-rl-lib) on the reward, as the config's `algorithm` says."""

from __future__ import annotations

import argparse
import math
import shlex
import signal
import sys
from pathlib import Path

from gaitpref.cli.checks import non_negative_int, prepare_output_dir
from gaitpref.errors import ConfigError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="TOML file of TrainConfig fields")
    parser.add_argument("--steps", type=int, help="total env steps (robots x control steps)")
    parser.add_argument("--envs", type=int, help="parallel robots")
    parser.add_argument("--out", type=Path, help="run directory (default runs/train; the resumed one)")
    parser.add_argument("--resume", type=Path, help="continue the run in this directory (or checkpoint); "
                                                    "with --config, continue its weights under that config")
    parser.add_argument("--max-minutes", type=float, help="stop (and checkpoint) after this long")
    parser.add_argument("--seed", type=non_negative_int)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    for name in ("steps", "envs"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ConfigError(f"--{name} must be >= 1, got {value}")
    if args.max_minutes is not None and not 0 < args.max_minutes < math.inf:
        raise ConfigError(f"--max-minutes must be a positive number of minutes, got {args.max_minutes}")
    from gaitpref.train.config import TrainConfig

    if args.resume is not None:
        from gaitpref.train.runner import saved_config

        # the run's own config, or (fine-tuning) a new one with the same network sizes
        config = TrainConfig.from_toml(args.config) if args.config else saved_config(args.resume)
    else:
        config = TrainConfig.from_toml(args.config) if args.config else TrainConfig()
    changes = {}
    if args.steps is not None:
        changes["total_steps"] = args.steps
    if args.envs is not None:
        changes["num_envs"] = args.envs
    if args.seed is not None:
        changes["seed"] = args.seed
    config = config.replace(**changes).validate()
    out = args.out or (_run_dir(args.resume) if args.resume else Path("runs/train"))
    prepare_output_dir(out, "--out")  # before training: it writes there only at its checkpoints
    from threadpoolctl import threadpool_limits

    from gaitpref.train.runner import make_trainer

    # numpy's BLAS single-threaded whatever torch gets (config.torch_threads): the env's small
    # matrix products ran 20x slower with a thread per core on a busy 2-core machine (58 vs 2.5 ms)
    threadpool_limits(limits=1, user_api="blas")

    command = "gaitpref " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    trainer = make_trainer(config, out, resume=args.resume, progress=not args.no_progress, command=command)
    # `kill` (SIGTERM) stops like Ctrl-C: the trainer checkpoints on the way out. A job
    # started with `&` from a script ignores SIGINT, so SIGTERM is how such runs are stopped
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        max_s = args.max_minutes * 60 if args.max_minutes is not None else None
        figures = trainer.learn(max_seconds=max_s)
    finally:
        trainer.close()
    print(f"checkpoint: {out / 'latest.pt'}  policy: {out / 'policy.pt'}")
    print(f"steps={trainer.steps} iterations={trainer.iteration} wall_s={trainer.wall_s:.0f} "
          + " ".join(f"{k}={figures[k]:.4f}" for k in ("reward_per_step", "vel_err", "pitch_err",
                                                        "gait_match", "falls_per_episode", "loss") if k in figures))
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _run_dir(resume: Path) -> Path:
    return resume if resume.is_dir() else resume.parent
