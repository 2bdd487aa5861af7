"""`gaitpref bench env`: control steps per second of the batched env with the controller, at
batch 1, 64 and 256, against Gymnasium's Ant-v5 in a SyncVectorEnv of 16 measured in the
same run, and at batch 256 against raw `mujoco.rollout` replaying the very same controls
from the same states in one call (the physics alone: `raw_ratio` is the share of the
physics' own speed the env and the controller keep; the issue 23 target is >= 0.85)."""

from __future__ import annotations

import time

import numpy as np


def _controller_env(batch: int):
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
    return env, lambda obs: env.step(policy.act(obs, omegas))[0], obs


def ours(batch: int, seconds: float) -> float:
    env, step, obs = _controller_env(batch)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        obs = step(obs)
        steps += batch
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def ours_and_raw(batch: int, n_steps: int, chunks: int = 8) -> tuple[float, float, float]:
    """Control steps/s of the env with the controller, and of raw mujoco.rollout replaying the
    controls those steps sent (from the same start, one call per chunk of `n_steps`), over
    `chunks` alternating chunks; and the median of the chunks' ratios, which a machine whose
    load changes from second to second moves least."""
    import mujoco
    from mujoco import rollout as mj_rollout

    env, step, obs = _controller_env(batch)
    controls: list[np.ndarray] = []
    physics_step = env.physics.step
    env.physics.step = lambda control: (controls.append(control.copy()), physics_step(control))[1]
    datas = [mujoco.MjData(env.model) for _ in range(env.physics.nthread)]
    ours_s = raw_s = 0.0
    ratios = []
    try:
        with mj_rollout.Rollout(nthread=env.physics.nthread) as runner:
            for _ in range(chunks):
                start_state, controls[:] = env.state.copy(), []
                t0 = time.perf_counter()
                for _ in range(n_steps):
                    obs = step(obs)
                t1 = time.perf_counter()
                control = np.concatenate(controls, axis=1)
                runner.rollout(env.models, datas, start_state, control, nstep=control.shape[1])
                t2 = time.perf_counter()
                ours_s, raw_s = ours_s + t1 - t0, raw_s + t2 - t1
                ratios.append((t2 - t1) / (t1 - t0))
    finally:
        env.close()
    steps = batch * n_steps * chunks
    return steps / ours_s, steps / raw_s, float(np.median(ratios))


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
    n_steps = max(25, int(figures[256] * args.seconds / 256 / 8))
    with_controller, raw, ratio = ours_and_raw(256, n_steps)
    print(f"pupper batch=256, 8 chunks of {n_steps} steps: env+controller control_steps_per_s={with_controller:.0f} "
          f"raw mujoco.rollout of the same controls steps_per_s={raw:.0f} raw_ratio={ratio:.2f} "
          f"(median of the chunks)", flush=True)
    ant_rate = ant(16, args.seconds)
    print(f"gymnasium Ant-v5 SyncVectorEnv(16) steps_per_s={ant_rate:.0f}", flush=True)
    print(f"env_steps_per_s={figures[256]:.0f} ant_ratio={figures[256] / ant_rate:.2f} "
          f"raw_ratio={ratio:.2f}")
    return 0
