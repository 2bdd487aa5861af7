"""`gaitpref bench env`: control steps per second of the batched env with the controller, at
batch 1, 64 and 256, against Gymnasium's Ant-v5 in a SyncVectorEnv of 16 measured in the
same run."""

from __future__ import annotations

import time

import numpy as np


def ours(batch: int, seconds: float) -> float:
    from gaitpref.policies.controller import GaitController
    from gaitpref.sim.vec_env import EnvConfig, PupperVecEnv

    rng = np.random.default_rng(0)
    omegas = np.column_stack([rng.uniform(-0.5, 0.5, batch), rng.uniform(-0.3, 0.3, batch),
                              np.eye(3)[rng.integers(0, 3, batch)]])
    env = PupperVecEnv(batch, EnvConfig())
    policy = GaitController()
    env.set_omega(omegas)
    obs, _ = env.reset(seed=0)
    for _ in range(5):  # warm up
        obs, *_ = env.step(policy.act(obs, omegas))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        obs, *_ = env.step(policy.act(obs, omegas))
        steps += batch
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def ant(num_envs: int, seconds: float) -> float:
    import gymnasium as gym

    envs = gym.vector.SyncVectorEnv([lambda: gym.make("Ant-v5") for _ in range(num_envs)])
    envs.reset(seed=0)
    envs.action_space.seed(0)
    actions = [envs.action_space.sample() for _ in range(64)]
    steps, start, i = 0, time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        envs.step(actions[i % 64])
        steps += num_envs
        i += 1
    rate = steps / (time.perf_counter() - start)
    envs.close()
    return rate


def main(argv: list[str] | None = None) -> int:
    from gaitpref.cli.checks import bounded
    from gaitpref.cli.main import Parser

    parser = Parser(prog="gaitpref bench env")
    parser.add_argument("--seconds", type=bounded(float, 0.1, 600), default=5.0, help="time per measurement")
    args = parser.parse_args(argv or [])
    figures = {}
    for batch in (1, 64, 256):
        figures[batch] = ours(batch, args.seconds)
        print(f"pupper batch={batch:<4d} control_steps_per_s={figures[batch]:.0f}", flush=True)
    ant_rate = ant(16, args.seconds)
    print(f"gymnasium Ant-v5 SyncVectorEnv(16) steps_per_s={ant_rate:.0f}", flush=True)
    print(f"env_steps_per_s={figures[256]:.0f} ant_ratio={figures[256] / ant_rate:.2f}")
    return 0
