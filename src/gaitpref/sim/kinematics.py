"""Batched orientation helpers (quaternions are MuJoCo's w, x, y, z)."""

from __future__ import annotations

import numpy as np


def rotation_matrices(quat: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz -> (N, 3, 3) body-to-world rotations."""
    w, x, y, z = (quat[..., i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def gravity_in_base(quat: np.ndarray) -> np.ndarray:
    """The unit gravity direction (0, 0, -1) expressed in the base frame."""
    rot = rotation_matrices(quat)
    return -rot[..., 2, :]


def up_axis_z(quat: np.ndarray) -> np.ndarray:
    return rotation_matrices(quat)[..., 2, 2]


def pitch(quat: np.ndarray) -> np.ndarray:
    """Nose-up positive pitch: the elevation of the body's forward axis."""
    forward = rotation_matrices(quat)[..., :, 0]
    return np.arcsin(np.clip(forward[..., 2], -1.0, 1.0))


def roll(quat: np.ndarray) -> np.ndarray:
    """Left side up positive: the elevation of the body's left axis."""
    left = rotation_matrices(quat)[..., :, 1]
    return np.arcsin(np.clip(left[..., 2], -1.0, 1.0))


def heading(quat: np.ndarray) -> np.ndarray:
    forward = rotation_matrices(quat)[..., :, 0]
    return np.arctan2(forward[..., 1], forward[..., 0])


def forward_velocity(quat: np.ndarray, lin_vel_world: np.ndarray) -> np.ndarray:
    """World-frame velocity projected on the horizontal heading."""
    h = heading(quat)
    return lin_vel_world[..., 0] * np.cos(h) + lin_vel_world[..., 1] * np.sin(h)


def lateral_velocity(quat: np.ndarray, lin_vel_world: np.ndarray) -> np.ndarray:
    h = heading(quat)
    return -lin_vel_world[..., 0] * np.sin(h) + lin_vel_world[..., 1] * np.cos(h)
