"""The Pupper v3 model: path to the MJCF data file and the robot's figures that controllers,
environments and exports need. Every figure is the real robot's (shared/reference/pupper-v3.md,
sections 1-3); tests/core/test_kinematics.py checks them against the MJCF's own kinematics.

Joint order is the robot's everywhere: legs FR, FL, BR, BL (`LEGS`), per leg _1 hip pitch
(axis lateral), _2 abduction (axis longitudinal at the zero pose, after _1 in the chain), _3
knee. Left joints are mirrored (opposite sign for the same motion), except _2 whose axis is -x
on both sides."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

LEGS = ("front_r", "front_l", "back_r", "back_l")
LEG_LABELS = ("FR", "FL", "BR", "BL")
JOINT_NAMES = tuple(f"leg_{leg}_{j}" for leg in LEGS for j in (1, 2, 3))
FOOT_SITES = tuple(f"leg_{leg}_3_foot_site" for leg in LEGS)
TOUCH_SENSORS = tuple(f"leg_{leg}_3_touch" for leg in LEGS)
BASE_BODY = "base_link"
NUM_JOINTS = len(JOINT_NAMES)

CONTROL_DT = 0.02  # 50 Hz, as the robot's training
# the robot's own policy tick: its controller manager runs at 520 Hz and the neural controller
# repeats each action for 10 ticks (config.yaml update_rate, repeat_action; pupper-v3.md 4.1)
ROBOT_POLICY_DT = 10 / 520
PHYSICS_DT = 0.004
SUBSTEPS = round(CONTROL_DT / PHYSICS_DT)

KP = 5.0  # N m / rad, the policy JSON's kp
KD = 0.25  # N m s / rad, the policy JSON's kd (an actuator bias term, not joint damping)
TORQUE_LIMIT = 3.0  # N m: effort_max (components.xacro) and the model's forcerange
# the published policy's action scale (rad per unit of its tanh output); each policy declares
# its own (gaitpref.policies.action_space)
LEGACY_ACTION_SCALE = 0.75
# the motor board clamps the gains it is sent to these (pupper-v3.md section 1, components.xacro)
BOARD_KP_MAX = 10.0
BOARD_KD_MAX = 1.0
# with kp > 0 the board also clamps each target to its soft limits, this far inside the
# model's joint ranges (components.xacro position_min / position_max)
BOARD_SOFT_MARGIN = 0.1

# +1 for left legs, -1 for right legs (left joints _1 and _3 are mirrored)
SIDE = np.array([-1.0, 1.0, -1.0, 1.0])
DEFAULT_POSE = np.array([0.26, 0.0, -0.52, -0.26, 0.0, 0.52] * 2)
# hip (joint _1 and _2) origins in the base frame, legs FR, FL, BR, BL
HIP_POSITIONS = np.array([[0.075, -0.0835, 0.0], [0.075, 0.0835, 0.0],
                          [-0.075, -0.0725, 0.0], [-0.075, 0.0725, 0.0]])
# zero pose, base axes: hip to knee axis, and knee to foot centre (y: outboard, -/+ right/left)
KNEE_OFFSET = np.array([-0.0685, 0.0, -0.0494])
FOOT_OFFSET_SAGITTAL = np.array([0.06231, 0.0, -0.06216])
FOOT_OUTBOARD = 0.018
FOOT_RADIUS = 0.01995
STAND_HEIGHT = 0.1614  # base origin height in the default pose with the feet just touching
MASS = 3.17
GRAVITY = 9.81  # m/s^2: MuJoCo's default, which the MJCF keeps


def foot_offsets() -> np.ndarray:
    """(4, 3) knee-to-foot vectors at the zero pose, base axes."""
    out = np.tile(FOOT_OFFSET_SAGITTAL, (4, 1))
    out[:, 1] = SIDE * FOOT_OUTBOARD
    return out


def model_path() -> Path:
    return Path(str(resources.files("gaitpref.robot").joinpath("pupper_v3.xml")))


def load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_path()))


def joint_limits(model: mujoco.MjModel | None = None) -> tuple[np.ndarray, np.ndarray]:
    model = model or load_model()
    ranges = np.array([model.joint(name).range for name in JOINT_NAMES])
    return ranges[:, 0].copy(), ranges[:, 1].copy()
