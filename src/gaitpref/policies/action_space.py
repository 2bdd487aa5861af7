"""The robot policies' action space, declared once: how an output u becomes joint targets.

On the robot (pupper-v3.md section 4.4) each policy JSON carries its own `action_scale` (a
number or one per joint) and gains, and the controller sends

    target = clamp(default + scale * u, lower, upper),    |u| < 1 (the network's tanh),

with kp and kd the JSON's scalars (the motor board clamps kp to [0, 10], kd to [0, 1]). 0.75
is the published policy's choice, not the robot's: the gait controller's settled targets
reach the joint ranges (hips up to 1.8 rad from default, knees 2.1), which default +- 0.75 u
cannot express (12-19 % of its settled commands saturated there). So each gait's policy has
the per-joint scale that holds its teacher's settled targets within |u| <= SETTLED_U, as
measured by `tools/action_scale.py` on the contract grid (seeds 0-4, nominal; the largest
settled offset over SETTLED_U, rounded up to 0.05 rad and made equal for mirrored joints).

Everything that acts on the robot goes through this one mapping: training and its labels
(`to_u`), the learned policy in simulation (`targets`), the gait controller everywhere it runs
(`through`: its targets as the robot mapping would carry them), the export (it writes the
scale and gains into each JSON) and the harness (it reads them back from the JSON).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaitpref.errors import ConfigError
from gaitpref.robot import model as robot
from gaitpref.task.omega import GAITS

# the largest |u| a label or the controller is given: tanh reaches it at 2.65, never 1
U_LIMIT = 0.99
# a teacher's settled targets fit within this much of the range, leaving room to correct
SETTLED_U = 0.95


@dataclass(frozen=True)
class ActionSpace:
    """One policy's mapping: rad of target offset per unit u for each of the 12 joints (the
    robot's order), and the servo gains sent with it (N m / rad, N m s / rad)."""

    scale: tuple[float, ...]
    kp: float = robot.KP
    kd: float = robot.KD

    def validate(self, where: str = "action space") -> "ActionSpace":
        if len(self.scale) != robot.NUM_JOINTS:
            raise ConfigError(f"{where}: scale needs {robot.NUM_JOINTS} joint values, got {len(self.scale)}")
        if not all(math.isfinite(s) and s > 0 for s in self.scale):
            raise ConfigError(f"{where}: every scale must be a positive number, got {list(self.scale)}")
        if not (math.isfinite(self.kp) and 0 < self.kp <= robot.BOARD_KP_MAX):
            raise ConfigError(f"{where}: kp must be in (0, {robot.BOARD_KP_MAX}] (the motor board's range), got {self.kp}")
        if not (math.isfinite(self.kd) and 0 <= self.kd <= robot.BOARD_KD_MAX):
            raise ConfigError(f"{where}: kd must be in [0, {robot.BOARD_KD_MAX}], got {self.kd}")
        return self

    def to_dict(self) -> dict:
        return {"scale": [float(s) for s in self.scale], "kp": float(self.kp), "kd": float(self.kd)}

    @classmethod
    def from_dict(cls, doc: dict, where: str = "action space") -> "ActionSpace":
        try:
            space = cls(tuple(float(s) for s in doc["scale"]), float(doc["kp"]), float(doc["kd"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: needs scale (12 numbers), kp and kd ({type(exc).__name__})") from None
        return space.validate(where)


def _mirrored(front_hip: float, front_abduction: float, front_knee: float,
              back_hip: float, back_abduction: float, back_knee: float) -> tuple[float, ...]:
    """Per-joint scales, FR FL BR BL x (_1 hip, _2 abduction, _3 knee); left and right alike."""
    front, back = (front_hip, front_abduction, front_knee), (back_hip, back_abduction, back_knee)
    return front + front + back + back


# tools/action_scale.py --seeds 0-4 (largest settled |offset| / 0.95, rad):
ACTION_SPACES: dict[str, ActionSpace] = {
    "trot": ActionSpace(_mirrored(1.15, 0.30, 1.30, 1.60, 0.35, 1.30)),
    "pace": ActionSpace(_mirrored(1.90, 0.80, 1.30, 1.60, 0.80, 2.25)),
    "bound": ActionSpace(_mirrored(1.90, 0.25, 2.25, 1.60, 0.40, 2.05)),
}
# the action space of checkpoints written before it was declared: the published policy's
LEGACY = ActionSpace((robot.LEGACY_ACTION_SCALE,) * robot.NUM_JOINTS)


def scale_table(spaces: dict[str, ActionSpace], gait_index: np.ndarray) -> np.ndarray:
    """(N, 12): each robot's per-joint scale, by its gait's index (0 trot, 1 pace, 2 bound)."""
    table = np.array([spaces[g].scale for g in GAITS])
    return table[np.asarray(gait_index, dtype=np.int64)]


def targets(u: np.ndarray, gait_index: np.ndarray, lower: np.ndarray, upper: np.ndarray,
            spaces: dict[str, ActionSpace] = ACTION_SPACES) -> np.ndarray:
    """The robot's joint targets clamp(default + scale u, lower, upper), (N, 12)."""
    return np.clip(robot.DEFAULT_POSE + scale_table(spaces, gait_index) * u, lower, upper)


def to_u(joint_targets: np.ndarray, gait_index: np.ndarray, lower: np.ndarray, upper: np.ndarray,
         spaces: dict[str, ActionSpace] = ACTION_SPACES, limit: float = U_LIMIT) -> np.ndarray:
    """The u (|u| <= limit) whose mapped target is nearest `joint_targets` (clamped to the ranges first)."""
    offset = np.clip(joint_targets, lower, upper) - robot.DEFAULT_POSE
    return np.clip(offset / scale_table(spaces, gait_index), -limit, limit)


def through(joint_targets: np.ndarray, gait_index: np.ndarray, lower: np.ndarray, upper: np.ndarray,
            spaces: dict[str, ActionSpace] = ACTION_SPACES) -> np.ndarray:
    """`joint_targets` as the robot mapping carries them: what a policy in this action space
    that wanted them would send."""
    return targets(to_u(joint_targets, gait_index, lower, upper, spaces), gait_index, lower, upper, spaces)
