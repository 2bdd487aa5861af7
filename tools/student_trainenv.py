"""A trained checkpoint's actor (its mean action, as exported) in its own training env, on the
contract's envelope grid: the training's conditions (the run's [env]: latency draws,
observation noise, randomisation) less pushes and mid-episode command changes, one 10 s
episode per cell and seed. Beside `gaitpref eval-policy --pupper-json` (the robot's
controller loop) it tells a behaviour the training rewards apart from one only the harness
shows: `--nominal` drops the randomisation (the harness's "nominal" condition), `--quiet`
the observation noise, `--no-latency` the latency draws.

usage: tools/student_trainenv.py CHECKPOINT CONFIG.toml [--gaits trot,pace,bound] [--seeds 3]
       [--nominal] [--quiet] [--no-latency]
Per gait: falls, then mean |yaw drift| (rad/s), velocity and pitch errors over the cells
(figures after the first second); per cell each seed's signed drift."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

from gaitpref.policies.pupper import load_pupper_checkpoint, net_from_checkpoint
from gaitpref.rollout import mean_yaw_rate
from gaitpref.sim.vec_env import Randomisation
from gaitpref.task.envelope import ROLLOUT_SECONDS, grid_omegas
from gaitpref.task.omega import GAITS
from gaitpref.train.config import TrainConfig
from gaitpref.train.env import SETTLE_S, PupperTrainEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("config")
    parser.add_argument("--gaits", default=",".join(GAITS))
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--nominal", action="store_true", help="no randomisation")
    parser.add_argument("--quiet", action="store_true", help="no observation noise")
    parser.add_argument("--no-latency", action="store_true", help="no action or IMU latency draws")
    args = parser.parse_args()

    gaits = tuple(args.gaits.split(","))
    cells = grid_omegas(gaits)
    omegas = np.array([o.to_array() for o in cells] * args.seeds)
    config = TrainConfig.from_toml(args.config)
    env_settings = dataclasses.replace(config.env, push_interval_s=0.0, omega_resample_s=0.0,
                                       episode_seconds=ROLLOUT_SECONDS)
    if args.nominal:
        env_settings = dataclasses.replace(env_settings, randomisation=Randomisation())
    if args.quiet:
        env_settings = dataclasses.replace(env_settings, obs_noise=0.0)
    if args.no_latency:
        env_settings = dataclasses.replace(env_settings, action_latency_p=0.0, imu_latency_p=0.0)
    config = dataclasses.replace(config, env=env_settings, num_envs=len(omegas))

    class GridEnv(PupperTrainEnv):
        def sample_omega(self, n, gait=None):  # every robot on its own cell, also at its reset
            return omegas[:n].copy()

    env = GridEnv(config, seed=0)
    net = net_from_checkpoint(load_pupper_checkpoint(args.checkpoint)).eval()
    quats, times, vel, pitch = [], [], [], []
    fell = np.zeros(len(omegas), dtype=bool)
    alive = np.ones(len(omegas), dtype=bool)
    for _ in range(env.max_episode_length):
        with torch.no_grad():
            u = net(torch.from_numpy(env.actor_input()).float()).double().numpy()
        _, terminated, _, info = env.step_u(u)
        fell |= terminated & alive
        alive &= ~terminated  # a robot that fell is reset; its figures stop at the fall
        record, features = info["record"], info["features"]
        quats.append(np.where(alive[:, None], record["base_quat"], np.nan))
        times.append(record["time"])
        vel.append(np.where(alive, features.forward_velocity[:, 0].numpy(), np.nan))
        pitch.append(np.where(alive, features.pitch[:, 0].numpy(), np.nan))
    time_s = np.stack(times, axis=1)[0]
    settled = time_s > SETTLE_S + 1e-9
    quat = np.stack(quats, axis=1)[:, settled]
    drift = np.array([mean_yaw_rate(q[np.isfinite(q[:, 0])], time_s[settled][np.isfinite(q[:, 0])])
                      if np.isfinite(q[:, 0]).sum() > 1 else np.nan for q in quat])
    vel_err = np.abs(np.nanmean(np.stack(vel, axis=1)[:, settled], axis=1) - omegas[:, 0])
    pitch_err = np.abs(np.nanmean(np.stack(pitch, axis=1)[:, settled], axis=1) - omegas[:, 1])
    n = len(cells)
    for gait in gaits:
        idx = [i for i, o in enumerate(cells) if o.gait == gait]
        every = [i + s * n for s in range(args.seeds) for i in idx]
        print(f"{gait}: falls {int(fell[every].sum())} of {len(every)}, |yaw| {np.nanmean(np.abs(drift[every])):.3f} "
              f"vel_err {np.nanmean(vel_err[every]):.3f} pitch_err {np.nanmean(pitch_err[every]):.3f}")
        for i in idx:
            seeds = [i + s * n for s in range(args.seeds)]
            print(f"  v {cells[i].velocity:+.2f} pitch {cells[i].pitch:+.2f}  yaw "
                  + " ".join(f"{drift[j]:+.3f}{'F' if fell[j] else ' '}" for j in seeds)
                  + "  vel_err " + " ".join(f"{vel_err[j]:.3f}" for j in seeds))


if __name__ == "__main__":
    main()
