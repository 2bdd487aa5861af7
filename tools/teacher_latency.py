"""The gait controller (the DAgger teacher) as the student runs: in the training env at the
robot's 52 Hz tick, through each gait's action space and the board's soft limits, with the
robot's one-tick action delay drawn at every step (p = --action-latency) and the IMU a step
old with p = 0.5; no noise, pushes or randomisation. Per gait over its envelope grid: falls,
the mean contact agreement (whole-run best shift, after the first second), the worst cell's,
the velocity and pitch errors and the heading's drift (|mean yaw rate|).

usage: tools/teacher_latency.py [--action-latency P] [--seed N] [--config FILE.json] [--feet]
(--config: ControllerConfig overrides, as tools/tune_controller.py writes them)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from gaitpref.policies.controller import ControllerConfig, GaitController
from gaitpref.policies.pupper import gait_index
from gaitpref.robot import model as robot
from gaitpref.rollout import mean_yaw_rate
from gaitpref.sim.vec_env import Randomisation
from gaitpref.task.gaits import PATTERNS, best_shift, gait_margin, gait_match
from gaitpref.task.omega import GAITS
from gaitpref.train.config import EnvSettings, TrainConfig
from gaitpref.train.env import SETTLE_S, PupperTrainEnv
from gaitpref.train.evaluate import grid_omegas


class GroupedController:
    """One GaitController per config over consecutive slices of the batch (`group` robots each)."""

    name = "grouped"

    def __init__(self, configs: list[ControllerConfig], group: int, control_dt: float = robot.CONTROL_DT):
        self.controllers = [GaitController(c, control_dt=control_dt) for c in configs]
        self.group = group

    def act(self, observation, omega):
        parts = []
        for i, controller in enumerate(self.controllers):
            rows = slice(i * self.group, (i + 1) * self.group)
            parts.append(controller.act({k: v[rows] for k, v in observation.items()}, omega[rows]))
        return np.concatenate(parts)


def run(configs: list[ControllerConfig], gaits=GAITS, seed: int = 0, action_latency: float = 0.8,
        seconds: float = 10.0) -> list[list[dict | None]]:
    """Per config, per grid cell of `gaits`: None if it fell, else its figures."""
    omegas = grid_omegas(tuple(gaits))
    per, n = len(omegas), len(omegas) * len(configs)
    env_settings = EnvSettings(action_latency_p=action_latency, latency_draw="step", push_interval_s=0.0,
                               obs_noise=0.0, randomisation=Randomisation(), omega_resample_s=0.0,
                               episode_seconds=seconds + SETTLE_S + 1.0)
    config = TrainConfig(num_envs=n, seed=seed).replace(env=env_settings)
    env = PupperTrainEnv(config, teacher=GroupedController(configs, per, config.env.control_dt))
    try:
        env.omega[:] = np.array([o.to_array() for o in omegas] * len(configs))
        env.env.set_omega(env.omega)
        commanded = env.omega.copy()
        first_fall = np.full(n, np.iinfo(np.int64).max)
        steps = {"contacts": [], "time": [], "forward_velocity": [], "pitch": [], "base_quat": []}
        for k in range(int(round((seconds + SETTLE_S) / env.dt))):
            _, fell, _, info = env.step_u(env.targets_to_u(env.teacher_targets()))
            for key, values in steps.items():
                values.append(info["record"][key].copy())
            first_fall = np.where(fell & (first_fall > k), k, first_fall)
    finally:
        env.close()
    arrays = {key: np.array(values) for key, values in steps.items()}
    start = int(round(SETTLE_S / env.dt))
    cells: list[dict | None] = []
    for i in range(n):
        gait = GAITS[int(gait_index(commanded[i:i + 1])[0])]
        if first_fall[i] < len(arrays["time"]):
            cells.append(None)
            continue
        contacts, time_s = arrays["contacts"][start:, i], arrays["time"][start:, i]
        match = gait_match(contacts, time_s)
        pattern = PATTERNS[gait]
        desired = pattern.contacts(pattern.phase_at(time_s) + best_shift(contacts, time_s, gait))
        cells.append({"gait": gait, "agreement": match[gait], "margin": gait_margin(match, gait),
                      "duty": contacts.mean(axis=0), "extra": ((contacts == 1) & (desired == 0)).mean(axis=0),
                      "missed": ((contacts == 0) & (desired == 1)).mean(axis=0),
                      "vel_err": abs(arrays["forward_velocity"][start:, i].mean() - commanded[i, 0]),
                      "pitch_err": abs(arrays["pitch"][start:, i].mean() - commanded[i, 1]),
                      "yaw": abs(mean_yaw_rate(arrays["base_quat"][start:, i], time_s))})
    return [cells[c * per:(c + 1) * per] for c in range(len(configs))]


def summary(cells: list[dict | None]) -> str:
    ok = [c for c in cells if c is not None]
    if not ok:
        return f"falls {len(cells)} of {len(cells)}"
    return (f"falls {len(cells) - len(ok)} of {len(cells)}, agreement {np.mean([c['agreement'] for c in ok]):.3f} "
            f"(worst {min(c['agreement'] for c in ok):.3f}), vel_err {np.mean([c['vel_err'] for c in ok]):.3f} "
            f"(worst {max(c['vel_err'] for c in ok):.3f}), pitch_err worst {max(c['pitch_err'] for c in ok):.3f}, "
            f"|yaw| {np.mean([c['yaw'] for c in ok]):.3f} (worst {max(c['yaw'] for c in ok):.3f}) rad/s")


def load_overrides(path: str | None) -> ControllerConfig:
    overrides = json.load(open(path)) if path else {}
    return dataclasses.replace(ControllerConfig(), **{k: tuple(v) if isinstance(v, list) else v
                                                      for k, v in overrides.items()})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--action-latency", type=float, default=0.8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", help="JSON ControllerConfig overrides")
    ap.add_argument("--feet", action="store_true",
                    help="also each cell's per-foot (FR FL BR BL) stance share, and the shares of the run a foot "
                         "was down where the pattern (at its best shift) has it up (extra) and up where it has it "
                         "down (missed)")
    args = ap.parse_args()
    cells = run([load_overrides(args.config)], seed=args.seed, action_latency=args.action_latency)[0]
    for gait in GAITS:
        mine = [(c, o) for c, o in zip(cells, grid_omegas()) if o.gait == gait]
        print(f"{gait}: {summary([c for c, _ in mine])}")
        for cell, omega in mine if args.feet else ():
            figures = "fell" if cell is None else (
                f"agreement {cell['agreement']:.3f}  " + "  ".join(
                    f"{key} {np.array2string(cell[key], precision=2)}" for key in ("duty", "extra", "missed")))
            print(f"  v {omega.velocity:+.2f} pitch {omega.pitch:+.2f}: {figures}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
