"""`gaitpref bench train`: env steps per second of PPO training of the robot-format gait
policy (rollout collection in the robot's observation, plus the PPO update) for a short run;
last line `train_steps_per_s=<x>`."""

from __future__ import annotations

import tempfile
import time


def main(argv: list[str] | None = None) -> int:
    from gaitpref.cli.checks import bounded
    from gaitpref.cli.main import Parser

    parser = Parser(prog="gaitpref bench train")
    parser.add_argument("--envs", type=bounded(int, 1, 8192), default=256)
    parser.add_argument("--iterations", type=bounded(int, 1, 1000), default=4, help="measured PPO iterations")
    parser.add_argument("--steps-per-env", type=bounded(int, 1, 1000), default=24)
    args = parser.parse_args(argv or [])
    from threadpoolctl import threadpool_limits

    from gaitpref.train.config import PPOSettings, TrainConfig
    from gaitpref.train.runner import Trainer

    threadpool_limits(limits=1, user_api="blas")  # as `gaitpref train` runs

    n = args.envs * args.steps_per_env
    cfg = TrainConfig(algorithm="ppo", total_steps=n, num_envs=args.envs, save_interval=10**9,
                      ppo=PPOSettings(num_steps_per_env=args.steps_per_env)).validate()
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, tmp, progress=False)
        try:
            trainer.learn()  # one warm-up iteration
            trainer.config = cfg.replace(total_steps=n * (1 + args.iterations))
            start, steps0, wall0 = time.perf_counter(), trainer.steps, trainer.wall_s
            figures = trainer.learn()
            elapsed = time.perf_counter() - start
            loop_s = trainer.wall_s - wall0
            rate = (trainer.steps - steps0) / loop_s
        finally:
            trainer.close()
    print(f"envs={args.envs} steps_per_env={args.steps_per_env} iterations={args.iterations} "
          f"collect_s={figures['collect_s']:.2f} learn_s={figures['learn_s']:.2f} "
          f"wall_s_with_checkpoints={elapsed:.1f}")
    print(f"train_steps_per_s={rate:.0f}")
    return 0
