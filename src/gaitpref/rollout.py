"""Rollouts: run a policy for a batch of omegas, record every step, and summarise.

Data flows one way: omega -> policy + env -> record -> summary (+ video)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from gaitpref.policies.base import Policy, make_policy
from gaitpref.robot import kinematics as kin
from gaitpref.sim.physics import assemble_records
from gaitpref.sim.record import save_record
from gaitpref.sim.vec_env import EnvConfig, PupperVecEnv
from gaitpref.task.envelope import ROLLOUT_SECONDS
from gaitpref.task.gaits import gait_margin, gait_match
from gaitpref.task.omega import Omega
from gaitpref.task.reward import RewardFeatures, trajectory_return

SETTLE_S = 1.0  # summary figures skip the ramp-in after reset


@dataclass(frozen=True)
class RolloutSpec:
    seconds: float = ROLLOUT_SECONDS
    seed: int = 0
    policy: str = "controller"
    env: EnvConfig = EnvConfig(episode_seconds=1e9, compute_reward=False)


def rollout_batch(omegas: Sequence[Omega], spec: RolloutSpec = RolloutSpec(),
                  policy: Policy | None = None) -> list[dict[str, np.ndarray]]:
    """Roll out each omega (deployed: the policy sees the one-hot gait) in one batched env.
    A robot's record ends at the step it fell (or went unstable): the env resets it there."""
    policy = policy or make_policy(spec.policy)
    deployed = np.stack([o.deployed().to_array() for o in omegas])
    env = PupperVecEnv(len(omegas), dataclasses.replace(spec.env, record=True), seed=spec.seed)
    n_steps = int(round(spec.seconds / env.control_dt))
    n = len(omegas)
    steps: list[dict[str, np.ndarray]] = []
    length = np.full(n, n_steps)
    fell = np.zeros(n, dtype=bool)
    unstable = np.zeros(n, dtype=bool)
    try:
        env.set_omega(deployed)
        obs, _ = env.reset(seed=spec.seed)
        alive = np.ones(n, dtype=bool)
        for k in range(n_steps):
            obs, _, terminated, _, info = env.step(policy.act(obs, deployed))
            steps.append(info["record"])
            ended = terminated & alive
            fell |= info["fell"] & ended
            unstable |= info["unstable"] & ended
            length[ended] = k + 1
            alive &= ~terminated
            if not alive.any():
                break
    finally:
        env.close()
    return assemble_records(steps, np.zeros(n, dtype=np.int64), length, env.control_dt, omegas, fell, unstable)


def summarize(record: dict[str, np.ndarray], omega: Omega | None = None) -> dict:
    """Figures a person (and the language re-ranker) reads; `return` is r_omega summed."""
    omega = omega or Omega.from_sequence(record["omega"])
    start = min(int(SETTLE_S / float(record["dt"])), max(len(record["time"]) - 1, 0))
    settled = {k: record[k][start:] for k in ("time", "forward_velocity", "pitch", "contacts", "base_quat")}
    match = gait_match(settled["contacts"], settled["time"])
    feats = RewardFeatures.from_record(record)
    with torch.no_grad():
        ret = float(trajectory_return(feats, torch.as_tensor(omega.to_array())))
    return {
        "omega": omega.to_list(),
        "omega_deployed": omega.deployed().to_list(),
        "gait": omega.gait,
        "seconds": float(len(record["time"]) * float(record["dt"])),
        "mean_velocity": float(np.mean(settled["forward_velocity"])),
        "mean_pitch": float(np.mean(settled["pitch"])),
        "yaw_rate": mean_yaw_rate(settled["base_quat"], settled["time"]),
        "gait_match": match,
        "gait_margin": gait_margin(match, omega.gait),
        "fell": bool(record["fell"]),
        "unstable": bool(record["unstable"]),
        "return": ret,
    }


def mean_yaw_rate(base_quat: np.ndarray, time_s: np.ndarray) -> float:
    """The heading's drift (rad/s, + = turning left) of a robot told to go straight: the
    least-squares slope of the unwrapped heading over time. Not the net change between the
    first and last sample: the heading wobbles about its trend (0.03 rad rms in a fast trot,
    0.06-0.1 in a fast pace), so the two ends alone moved an 8 s figure by up to 0.03 rad/s
    depending on where in its swing each fell (measured, pace at 0.5 m/s)."""
    if len(time_s) < 2:
        return 0.0
    heading = np.unwrap(kin.heading(base_quat))
    t = time_s - time_s.mean()
    return float(np.dot(t, heading - heading.mean()) / max(np.dot(t, t), 1e-12))


def write_rollout(record: dict[str, np.ndarray], out_dir: Path, video: bool = True,
                  omega: Omega | None = None) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    save_record(record, out_dir / "trajectory.npz")
    summary = summarize(record, omega)
    if video:
        from gaitpref.sim.render import render_video

        render_video(record, out_dir / "video.mp4")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
