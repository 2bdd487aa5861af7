"""Batched orientation helpers (quaternions are MuJoCo's w, x, y, z).

Each quantity is computed from the quaternion's entries directly (rows and columns of the
rotation matrix as needed), not from a full matrix: these run several times per control step
for every robot."""

from __future__ import annotations

import numpy as np


def _wxyz(quat: np.ndarray):
    quat = np.asarray(quat)
    return quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]


def gravity_in_base(quat: np.ndarray) -> np.ndarray:
    """The unit gravity direction (0, 0, -1) expressed in the base frame: minus R's last row."""
    w, x, y, z = _wxyz(quat)
    return -np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def up_axis_z(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = _wxyz(quat)
    return 1 - 2 * (x * x + y * y)


def pitch(quat: np.ndarray) -> np.ndarray:
    """Nose-up positive pitch: the elevation of the body's forward axis."""
    w, x, y, z = _wxyz(quat)
    return np.arcsin(np.clip(2 * (x * z - w * y), -1.0, 1.0))


def roll(quat: np.ndarray) -> np.ndarray:
    """Left side up positive: the elevation of the body's left axis."""
    w, x, y, z = _wxyz(quat)
    return np.arcsin(np.clip(2 * (y * z + w * x), -1.0, 1.0))


def heading(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = _wxyz(quat)
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def forward_velocity(quat: np.ndarray, lin_vel_world: np.ndarray, heading_: np.ndarray | None = None) -> np.ndarray:
    """World-frame velocity projected on the horizontal heading (`heading_`: heading(quat),
    where the caller has it already)."""
    h = heading(quat) if heading_ is None else heading_
    return lin_vel_world[..., 0] * np.cos(h) + lin_vel_world[..., 1] * np.sin(h)


def lateral_velocity(quat: np.ndarray, lin_vel_world: np.ndarray, heading_: np.ndarray | None = None) -> np.ndarray:
    h = heading(quat) if heading_ is None else heading_
    return -lin_vel_world[..., 0] * np.sin(h) + lin_vel_world[..., 1] * np.cos(h)


def wrap(angle: np.ndarray) -> np.ndarray:
    """Angles to [-pi, pi). A Python float stays one (float % is np.mod's rule, bit for bit):
    course_references steps through a 1-D sequence in floats, where numpy's per-call
    overhead would be most of the cost."""
    if not isinstance(angle, float):
        angle = np.asarray(angle)
    return (angle + np.pi) % (2 * np.pi) - np.pi


HEADING_MEMORY_S = 2.0  # the course reference follows the heading with this time constant


def follow_heading(reference: np.ndarray, heading_now: np.ndarray, dt: float,
                   memory_s: float = HEADING_MEMORY_S) -> np.ndarray:
    """The course reference one step on: it follows the heading with time constant
    `memory_s`, so its gap to the heading measures recent drift (about the drift rate times
    `memory_s` for a steady turn) rather than every turn since the start."""
    return wrap(reference + wrap(heading_now - reference) * (dt / memory_s))


def course_references(heading_seq: np.ndarray, dt: float, memory_s: float = HEADING_MEMORY_S) -> np.ndarray:
    """The reference before each step of a heading sequence (..., T), from the first heading."""
    heading_seq = np.asarray(heading_seq, dtype=np.float64)
    # a single sequence steps in Python floats (about 10x faster than numpy scalars, same bits)
    steps = heading_seq.tolist() if heading_seq.ndim == 1 else np.moveaxis(heading_seq, -1, 0)
    refs = []
    ref = steps[0]
    for heading_now in steps:
        refs.append(ref)
        ref = follow_heading(ref, heading_now, dt, memory_s)
    return np.moveaxis(np.array(refs, dtype=np.float64), 0, -1)
