"""Analytic inverse kinematics and load compensation for Pupper v3's 3-joint legs (batched).

Angles in the leg's sagittal plane: alpha is the thigh's angle from straight down and gamma
the shank's, both positive when the lower end swings backward. In the default pose
(foot 0.14 m under the hip) alpha0 = 0.641, gamma0 = -0.615 (knees point back).
Raw joint angles relate by the side sign s (+1 left, -1 right, whose joints are mirrored).
"""

from __future__ import annotations

import numpy as np

from gaitpref.robot import model as robot

L1, L2 = robot.UPPER_LEG, robot.LOWER_LEG
_BEND0 = np.arccos((robot.NOMINAL_FOOT_DEPTH**2 - L1**2 - L2**2) / (2 * L1 * L2))
ALPHA0 = np.arctan2(L2 * np.sin(_BEND0), L1 + L2 * np.cos(_BEND0))
GAMMA0 = ALPHA0 - _BEND0
_DEFAULT = robot.DEFAULT_POSE.reshape(4, 3)
_SIDE = robot.SIDE
MAX_REACH = L1 + L2 - 1e-3


def foot_ik(foot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Foot positions (N, 4, 3) relative to each hip, base frame -> raw joint angles (N, 12),
    and the planar angles alpha, gamma (N, 4) for load compensation."""
    x, y, z = foot[..., 0], foot[..., 1], foot[..., 2]
    roll = np.arctan2(y, -z)  # abduction rotation about +x that puts the foot at (y, z)
    depth = np.sqrt(y * y + z * z)
    reach = np.clip(np.sqrt(x * x + depth * depth), 0.06, MAX_REACH)
    bend = np.arccos(np.clip((reach**2 - L1**2 - L2**2) / (2 * L1 * L2), -1.0, 1.0))
    direction = np.arctan2(-x, depth)
    alpha = direction + np.arctan2(L2 * np.sin(bend), L1 + L2 * np.cos(bend))
    gamma = alpha - bend
    # raw: right legs (s = -1) turn positive about +y, left about -y
    abduction = _DEFAULT[:, 0] + roll
    hip = -_SIDE * (alpha - ALPHA0)
    knee = _DEFAULT[:, 2] + _SIDE * (bend - _BEND0)
    joints = np.stack([abduction, hip, knee], axis=-1)
    return joints.reshape(foot.shape[0], 12), alpha, gamma


def load_compensation(alpha: np.ndarray, gamma: np.ndarray, force_base: np.ndarray) -> np.ndarray:
    """Joint target offsets (N, 4, 3) that cancel the sag of a stance leg pushed by the ground
    with `force_base` (N, 4, 3) newtons in the base frame, for servos of stiffness KP."""
    fx, fz = force_base[..., 0], force_base[..., 2]
    # foot (x, z) = (-L1 sin a - L2 sin g, -L1 cos a - L2 cos g): generalized forces J^T F
    q_alpha = fx * (-L1 * np.cos(alpha)) + fz * (L1 * np.sin(alpha))
    q_gamma = fx * (-L2 * np.cos(gamma)) + fz * (L2 * np.sin(gamma))
    # alpha = alpha0 - s*hip and gamma = alpha - bend with bend = bend0 + s*(knee - knee0), so
    # d(alpha)/d(hip) = d(gamma)/d(hip) = d(gamma)/d(knee) = -s
    q_hip = -_SIDE * (q_alpha + q_gamma)
    q_knee = -_SIDE * q_gamma
    # the servo must supply -Q: offset the target by -Q / kp
    offsets = np.zeros(alpha.shape + (3,))
    offsets[..., 1] = -q_hip / robot.KP
    offsets[..., 2] = -q_knee / robot.KP
    return offsets
