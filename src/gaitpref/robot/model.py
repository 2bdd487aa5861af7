"""The Pupper v3 model: path to the MJCF data file and the figures the controllers need."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

LEGS = ("FR", "FL", "RR", "RL")
JOINTS_PER_LEG = ("abduction", "hip", "knee")
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEGS for j in JOINTS_PER_LEG)
NUM_JOINTS = len(JOINT_NAMES)

CONTROL_DT = 0.02  # 50 Hz
PHYSICS_DT = 0.004
SUBSTEPS = round(CONTROL_DT / PHYSICS_DT)

KP = 5.0
KD = 0.25
TORQUE_LIMIT = 3.0

UPPER_LEG = 0.085
LOWER_LEG = 0.088
NOMINAL_FOOT_DEPTH = 0.14  # foot centre below the hip in the default pose
FOOT_RADIUS = 0.02
STAND_HEIGHT = 0.16
# Hip positions (x forward, y left) in the base frame, legs FR, FL, RR, RL.
HIP_POSITIONS = np.array([[0.075, -0.0835, 0.0], [0.075, 0.0835, 0.0],
                          [-0.075, -0.0725, 0.0], [-0.075, 0.0725, 0.0]])
# +1 for left legs, -1 for right legs: left joints are mirrored (hip and knee axes flipped).
SIDE = np.array([-1.0, 1.0, -1.0, 1.0])
DEFAULT_POSE = np.array([[0.26 * -s, 0.0, -0.52 * -s] for s in SIDE]).reshape(-1)
MASS = 3.18


def model_path() -> Path:
    return Path(str(resources.files("gaitpref.robot").joinpath("pupper_v3.xml")))


def load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_path()))


def joint_limits(model: mujoco.MjModel | None = None) -> tuple[np.ndarray, np.ndarray]:
    model = model or load_model()
    ranges = np.array([model.joint(name).range for name in JOINT_NAMES])
    return ranges[:, 0].copy(), ranges[:, 1].copy()
