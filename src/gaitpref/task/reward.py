"""The reward r_omega(s, a) = sum_j alpha_j phi_j(s, a, omega_j).

One differentiable implementation (PyTorch), used by the RL environment, the oracle and
preference learning. It reads per-step features recorded from a rollout
(`RewardFeatures`), so it can be evaluated for any omega after the fact.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from gaitpref.task.gaits import gait_agreement_features


@dataclass(frozen=True)
class RewardWeights:
    velocity: float = 4.0  # 0.5 m/s error costs 1 per step
    pitch: float = 11.0  # 0.3 rad error costs 1 per step
    gait: float = 2.0  # the gait term: weighted up so few rankings can still decide the gait
    action_rate: float = 0.02
    torque: float = 0.002
    body_rate: float = 0.01  # roll and yaw rates: wobble


@dataclass
class RewardFeatures:
    """Per-step features of one or more trajectories, leading dims (..., T)."""

    forward_velocity: torch.Tensor  # (..., T) m/s along the heading
    pitch: torch.Tensor  # (..., T) rad, + = nose up
    gait_agreement: torch.Tensor  # (..., T, 3) trot, pace, bound in [0, 1]
    action_rate: torch.Tensor  # (..., T) sum of squared action changes
    torque: torch.Tensor  # (..., T) sum of squared joint torques
    body_rate: torch.Tensor  # (..., T) roll^2 + yaw^2 rate

    @classmethod
    def from_record(cls, record: dict[str, np.ndarray], gait_shifts: dict[str, float] | None = None,
                    dtype: torch.dtype = torch.float64) -> "RewardFeatures":
        """Build from a trajectory record (see `gaitpref.sim.record`)."""
        actions = np.asarray(record["action"], dtype=np.float64)
        prev = np.concatenate([actions[:1], actions[:-1]], axis=0)
        ang = np.asarray(record["base_ang_vel"], dtype=np.float64)
        agreement = gait_agreement_features(record["contacts"], record["time"], gait_shifts)
        as_t = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype)  # noqa: E731
        return cls(
            forward_velocity=as_t(record["forward_velocity"]),
            pitch=as_t(record["pitch"]),
            gait_agreement=as_t(agreement),
            action_rate=as_t(np.sum((actions - prev) ** 2, axis=-1)),
            torque=as_t(np.sum(np.asarray(record["torque"], dtype=np.float64) ** 2, axis=-1)),
            body_rate=as_t(ang[..., 0] ** 2 + ang[..., 2] ** 2),
        )

    @classmethod
    def stack(cls, items: list["RewardFeatures"]) -> "RewardFeatures":
        return cls(**{f.name: torch.stack([getattr(i, f.name) for i in items]) for f in fields(cls)})

    @property
    def length(self) -> int:
        return int(self.forward_velocity.shape[-1])


def reward(features: RewardFeatures, omega: torch.Tensor,
           weights: RewardWeights = RewardWeights()) -> torch.Tensor:
    """Per-step reward (..., T) for omega (..., 5); differentiable in omega."""
    omega = torch.as_tensor(omega, dtype=features.forward_velocity.dtype)
    v_target = omega[..., 0:1]
    pitch_target = omega[..., 1:2]
    gait_w = omega[..., 2:5]
    tracking = (-weights.velocity * (features.forward_velocity - v_target) ** 2
                - weights.pitch * (features.pitch - pitch_target) ** 2)
    gait = weights.gait * torch.sum(features.gait_agreement * gait_w.unsqueeze(-2), dim=-1)
    regularizer = (weights.action_rate * features.action_rate + weights.torque * features.torque
                   + weights.body_rate * features.body_rate)
    return tracking + gait - regularizer


def trajectory_return(features: RewardFeatures, omega: torch.Tensor,
                      weights: RewardWeights = RewardWeights()) -> torch.Tensor:
    return reward(features, omega, weights).sum(dim=-1)
