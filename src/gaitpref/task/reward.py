"""The reward r_omega(s, a) = sum_j alpha_j phi_j(s, a, omega_j).

One differentiable implementation (PyTorch), used by the RL environment, the oracle and
preference learning. It reads per-step features of a rollout (`RewardFeatures`, built in one
place: `RewardFeatures.from_record`, from a recorded trajectory or from the environment's
step), so it can be evaluated for any omega after the fact.

Each term phi_j is a small named function in `TERMS`; its scale alpha_j is the field of the
same name in `RewardWeights`, and `reward_terms` returns every scaled term by name (training
logs them as reward/<name>). With v the forward velocity along the heading, theta the pitch
(+ nose up), c_g in [0, 1] the agreement of the feet's contacts with gait g's pattern, a the
joint targets, tau the joint torques, w the body rates and psi the heading:

    velocity     -(v - omega_v)^2                 pitch       -(theta - omega_pitch)^2
    gait         sum_g omega_g c_g                action_rate -|a_t - a_{t-1}|^2
    torque       -|tau|^2                         body_rate   -(w_roll^2 + w_yaw^2)
    heading      -(psi - psi_ref)^2: omega asks for no turn; psi_ref follows psi with a 2 s time
                 constant (gaitpref.robot.kinematics.follow_heading), so the term measures the
                 drift of the last seconds and stays bounded by the drift rate

Only the first three depend on omega, linearly in the gait weights and quadratically in
velocity and pitch.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Callable

import numpy as np
import torch

from gaitpref.robot import kinematics as kin
from gaitpref.robot import model as robot
from gaitpref.task.gaits import gait_agreement_features


@dataclass(frozen=True)
class RewardWeights:
    """Scale alpha_j of each term (see the module docstring), per 50 Hz step."""

    velocity: float = 4.0  # 0.5 m/s error costs 1 per step
    pitch: float = 11.0  # 0.3 rad error costs 1 per step
    gait: float = 2.0  # weighted up so few rankings can still decide the gait
    action_rate: float = 0.02
    torque: float = 0.002
    body_rate: float = 0.01  # roll and yaw rates: wobble
    heading: float = 4.0  # a 0.03 rad/s drift (0.06 rad off the reference) costs 0.014 per step


@dataclass
class RewardFeatures:
    """Per-step features of one or more trajectories, leading dims (..., T)."""

    forward_velocity: torch.Tensor  # (..., T) m/s along the heading
    pitch: torch.Tensor  # (..., T) rad, + = nose up
    gait_agreement: torch.Tensor  # (..., T, 3) trot, pace, bound in [0, 1]
    action_rate: torch.Tensor  # (..., T) sum of squared joint-target changes, rad^2
    torque: torch.Tensor  # (..., T) sum of squared joint torques, (N m)^2
    body_rate: torch.Tensor  # (..., T) roll^2 + yaw^2 rate, (rad/s)^2
    heading_error: torch.Tensor  # (..., T) rad from the course reference, wrapped to +-pi

    @classmethod
    def from_record(cls, record: dict[str, np.ndarray], gait_shifts: dict[str, float] | None = None,
                    prev_action: np.ndarray | None = None, heading_ref: np.ndarray | None = None,
                    dtype: torch.dtype = torch.float64, heading: np.ndarray | None = None) -> "RewardFeatures":
        """From a trajectory record (see `gaitpref.sim.record`), arrays (..., T, ...).

        A whole recording scores each gait at its best phase shift and takes the previous
        action and the course reference (kinematics.course_references) from its own steps; the
        environment passes its steps (T = 1) with the gait patterns on its own clock
        (`gait_shifts` all 0), the targets before the step, its course reference and the
        heading it has computed already (kinematics.heading of the record's base_quat)."""
        actions = np.asarray(record["action"], dtype=np.float64)
        if prev_action is None:
            prev = np.concatenate([actions[..., :1, :], actions[..., :-1, :]], axis=-2)
        else:
            prev = np.asarray(prev_action, dtype=np.float64).reshape(actions.shape)
        ang = np.asarray(record["base_ang_vel"], dtype=np.float64)
        if heading is None:
            heading = kin.heading(np.asarray(record["base_quat"], dtype=np.float64))
        if heading_ref is None:
            dt = float(np.mean(np.diff(np.asarray(record["time"], dtype=np.float64), axis=-1))) if heading.shape[-1] > 1 else robot.CONTROL_DT
            ref = kin.course_references(heading, dt)
        else:
            ref = np.asarray(heading_ref, dtype=np.float64)[..., None]
        agreement = gait_agreement_features(record["contacts"], record["time"], gait_shifts)
        as_t = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype)  # noqa: E731
        return cls(
            forward_velocity=as_t(record["forward_velocity"]),
            pitch=as_t(record["pitch"]),
            gait_agreement=as_t(agreement),
            action_rate=as_t(np.sum((actions - prev) ** 2, axis=-1)),
            torque=as_t(np.sum(np.asarray(record["torque"], dtype=np.float64) ** 2, axis=-1)),
            body_rate=as_t(ang[..., 0] ** 2 + ang[..., 2] ** 2),
            heading_error=as_t(kin.wrap(heading - ref)),
        )

    def padded(self, length: int) -> "RewardFeatures":
        """The features of a trajectory that ended early (a record ends at a fall) carried on
        to `length` steps as a robot lying still: no velocity, no gait, no action, torque or
        body rate, pitch and heading as they were last. Scored so, a fall costs what the
        remaining steps would have earned."""
        missing = length - self.length
        if missing <= 0:
            return self

        def extend(x: torch.Tensor, hold: bool) -> torch.Tensor:
            time_axis = x.dim() - (2 if x is self.gait_agreement else 1)
            shape = list(x.shape)
            shape[time_axis] = missing
            if hold:
                last = x.narrow(time_axis, x.shape[time_axis] - 1, 1)
                return torch.cat([x, last.expand(*shape)], dim=time_axis)
            return torch.cat([x, x.new_zeros(shape)], dim=time_axis)

        return RewardFeatures(**{f.name: extend(getattr(self, f.name), f.name in ("pitch", "heading_error"))
                                 for f in fields(self)})

    @classmethod
    def stack(cls, items: list["RewardFeatures"]) -> "RewardFeatures":
        """Stacked along a new leading axis; shorter trajectories padded as fallen (`padded`)."""
        length = max(i.length for i in items)
        items = [i.padded(length) for i in items]
        return cls(**{f.name: torch.stack([getattr(i, f.name) for i in items]) for f in fields(cls)})

    @property
    def length(self) -> int:
        return int(self.forward_velocity.shape[-1])


# the terms phi_j(features, omega (..., 1, 5)) -> (..., T) --------------------------------------
def velocity(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    return -(f.forward_velocity - omega[..., 0]) ** 2


def pitch(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    return -(f.pitch - omega[..., 1]) ** 2


def gait(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    # einsum, not (x * w).sum(-1): a reduction over a last axis of 3 is torch's slow case
    # (7x slower for (3, 12, 500) steps)
    return torch.einsum("...g,...g->...", f.gait_agreement, omega[..., 2:5])


def action_rate(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    return -f.action_rate


def torque(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    return -f.torque


def body_rate(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    return -f.body_rate


def heading(f: RewardFeatures, omega: torch.Tensor) -> torch.Tensor:
    return -f.heading_error ** 2


TERMS: dict[str, Callable[[RewardFeatures, torch.Tensor], torch.Tensor]] = {
    "velocity": velocity, "pitch": pitch, "gait": gait, "action_rate": action_rate,
    "torque": torque, "body_rate": body_rate, "heading": heading,
}
assert set(TERMS) == {f.name for f in fields(RewardWeights)}


def reward_terms(features: RewardFeatures, omega: torch.Tensor,
                 weights: RewardWeights = RewardWeights()) -> dict[str, torch.Tensor]:
    """Each scaled term alpha_j phi_j, (..., T), by name; omega is (..., 5)."""
    omega = torch.as_tensor(omega, dtype=features.forward_velocity.dtype)[..., None, :]
    return {name: getattr(weights, name) * term(features, omega) for name, term in TERMS.items()
            if getattr(weights, name)}


def reward(features: RewardFeatures, omega: torch.Tensor,
           weights: RewardWeights = RewardWeights()) -> torch.Tensor:
    """Per-step reward (..., T) for omega (..., 5); differentiable in omega."""
    return sum(reward_terms(features, omega, weights).values())


def trajectory_return(features: RewardFeatures, omega: torch.Tensor,
                      weights: RewardWeights = RewardWeights()) -> torch.Tensor:
    return reward(features, omega, weights).sum(dim=-1)
