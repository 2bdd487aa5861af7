"""Rollouts: run a policy for a batch of omegas, record every step, and summarise.

Data flows one way: omega -> policy + env -> record -> summary (+ video)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from gaitpref.policies.base import Policy, make_policy
from gaitpref.sim.record import STEP_KEYS, save_record
from gaitpref.sim.vec_env import EnvConfig, PupperVecEnv
from gaitpref.task.gaits import gait_margin, gait_match
from gaitpref.task.omega import Omega
from gaitpref.task.reward import RewardFeatures, trajectory_return

SETTLE_S = 1.0  # summary figures skip the ramp-in after reset


@dataclass(frozen=True)
class RolloutSpec:
    seconds: float = 10.0
    seed: int = 0
    policy: str = "controller"
    env: EnvConfig = EnvConfig(episode_seconds=1e9, compute_reward=False)


def rollout_batch(omegas: Sequence[Omega], spec: RolloutSpec = RolloutSpec(),
                  policy: Policy | None = None) -> list[dict[str, np.ndarray]]:
    """Roll out each omega (deployed: the policy sees the one-hot gait) in one batched env."""
    policy = policy or make_policy(spec.policy)
    deployed = np.stack([o.deployed().to_array() for o in omegas])
    n_steps = int(round(spec.seconds / 0.02))
    env = PupperVecEnv(len(omegas), spec.env, seed=spec.seed)
    try:
        env.set_omega(deployed)
        obs, _ = env.reset(seed=spec.seed)
        steps: list[dict[str, np.ndarray]] = []
        fell = np.zeros(len(omegas), dtype=bool)
        unstable = np.zeros(len(omegas), dtype=bool)
        alive = np.ones(len(omegas), dtype=bool)
        for _ in range(n_steps):
            action = policy.act(obs, deployed)
            obs, _, terminated, _, info = env.step(action)
            fell |= info["fell"] & alive
            unstable |= info["unstable"] & alive
            alive &= ~terminated
            steps.append(env.step_record(obs))
            if not alive.any():
                break
    finally:
        env.close()
    records = []
    for i, omega in enumerate(omegas):
        rec = {k: np.stack([s[k][i] for s in steps]) for k in STEP_KEYS}
        rec.update(dt=np.float64(0.02), omega=omega.to_array(), fell=np.bool_(fell[i]),
                   unstable=np.bool_(unstable[i]))
        records.append(rec)
    return records


def summarize(record: dict[str, np.ndarray], omega: Omega | None = None) -> dict:
    """Figures a person (and the language re-ranker) reads; `return` is r_omega summed."""
    omega = omega or Omega.from_sequence(record["omega"])
    start = min(int(SETTLE_S / float(record["dt"])), max(len(record["time"]) - 1, 0))
    settled = {k: record[k][start:] for k in ("time", "forward_velocity", "pitch", "contacts")}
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
        "gait_match": match,
        "gait_margin": gait_margin(match, omega.gait),
        "fell": bool(record["fell"]),
        "unstable": bool(record["unstable"]),
        "return": ret,
    }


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
