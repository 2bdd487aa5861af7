"""Pupper v3 leg kinematics, batched: forward kinematics, analytic inverse kinematics and the
joint torques that hold a foot force, from the robot's own figures (gaitpref.robot.model).

Per leg, with s = +1 for a left leg and -1 for a right one, in base axes at the zero pose:
joint _1 (hip pitch) turns about a1 = (0, s, 0) through the hip, joint _2 (abduction) about
a2 = (-1, 0, 0) through the hip, after _1, and joint _3 (knee) about a3 = (0, s, 0) through the
knee, K = (-0.0685, 0, -0.0494) from the hip. The foot centre is F = (0.06231, 0.018 s, -0.06216)
from the knee. With R(a, q) the rotation by q about a, the foot relative to its hip is

    p = R(a1, q1) R(a2, q2) (K + R(a3, q3) F).

Inverse: with th1 = s q1, th2 = -q2, th3 = s q3 (right-handed angles about +y, +x, +y),
|p| = |K + Ry(th3) F| fixes th3 (two branches; the knee-back one, th3 = beta - acos(.) = 0.52 at the default
pose); then the y component of Rx(th2) v, v = K + Ry(th3) F, must equal p_y, which fixes th2
(the branch through 0), and th1 is the angle about +y from Rx(th2) v to p.
"""

from __future__ import annotations

import numpy as np

from gaitpref.robot import model as robot

_S = robot.SIDE  # (4,)
_K = robot.KNEE_OFFSET
_F = robot.foot_offsets()  # (4, 3)
_K2 = float(_K @ _K)
_F2 = np.sum(_F * _F, axis=1)  # (4,)
# K . Ry(th) F = A cos th + B sin th = R cos(th - beta)
_A = _K[0] * _F[:, 0] + _K[2] * _F[:, 2]
_B = _K[0] * _F[:, 2] - _K[2] * _F[:, 0]
_R = np.hypot(_A, _B)
_BETA = np.arctan2(_B, _A)
MAX_REACH = np.sqrt(_K2 + _F2 + 2 * _R) - 1e-4
MIN_REACH = np.sqrt(_K2 + _F2 - 2 * _R) + 0.02


# The rotations below are written out, component by component, rather than as (..., 3, 3)
# matrices through einsum: these run for every robot's legs at every control step, where ten
# small einsums were a third of the controller's time. Each component is the same products,
# summed in the same order as the matrix product's, so the results are bit-identical.
_V1 = _K[1] + _F[:, 1]  # (4,): the y of K + Ry(th) F, whatever th


def _knee_to_foot(th3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """v = K + Ry(th3) F, (N, 4) per component (y: (4,), the same for every robot)."""
    c3, s3 = np.cos(th3), np.sin(th3)
    return _K[0] + (c3 * _F[:, 0] + s3 * _F[:, 2]), _V1, _K[2] + (-s3 * _F[:, 0] + c3 * _F[:, 2])


def _hip_frame(c1, s1, c2, s2, v0, v1, v2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ry(th1) Rx(th2) v from the angles' cosines and sines."""
    return ((c1 * v0 + (s1 * s2) * v1) + (s1 * c2) * v2,
            c2 * v1 + (-s2) * v2,
            (-s1 * v0 + (c1 * s2) * v1) + (c1 * c2) * v2)


def _trig(th1: np.ndarray, th2: np.ndarray) -> tuple[np.ndarray, ...]:
    return np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2)


def _angles(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = np.asarray(joints, dtype=np.float64).reshape(-1, 4, 3)
    return _S * q[..., 0], -q[..., 1], _S * q[..., 2]


def foot_fk(joints: np.ndarray) -> np.ndarray:
    """Joint angles (N, 12) -> foot centres relative to each hip, base frame (N, 4, 3)."""
    th1, th2, th3 = _angles(joints)
    return np.stack(_hip_frame(*_trig(th1, th2), *_knee_to_foot(th3)), axis=-1)


def _knee(c1, s1, c2, s2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ry(th1) Rx(th2) K, K's y component being 0."""
    return c1 * _K[0] + (s1 * c2) * _K[2], -s2 * _K[2], -s1 * _K[0] + (c1 * c2) * _K[2]


def knee_fk(joints: np.ndarray) -> np.ndarray:
    """Joint angles (N, 12) -> knee axis points relative to each hip, base frame (N, 4, 3)."""
    th1, th2, _ = _angles(joints)
    return np.stack(_knee(*_trig(th1, th2)), axis=-1)


def foot_ik(foot: np.ndarray) -> np.ndarray:
    """Foot centres relative to each hip, base frame (N, 4, 3) -> joint angles (N, 12).
    Targets out of reach are pulled onto the reachable shell along the hip-foot line."""
    p = np.asarray(foot, dtype=np.float64)
    dist = np.linalg.norm(p, axis=-1)
    reach = np.clip(dist, MIN_REACH, MAX_REACH)
    p = p * (reach / np.maximum(dist, 1e-9))[..., None]
    cos_arg = np.clip((reach**2 - _K2 - _F2) / (2 * _R), -1.0, 1.0)
    th3 = _BETA - np.arccos(cos_arg)
    v0, v1, v2 = _knee_to_foot(th3)
    r = np.hypot(v1, v2)
    phi = np.arctan2(v2, v1)
    th2 = -phi - np.arccos(np.clip(p[..., 1] / r, -1.0, 1.0))
    th2 = np.mod(th2 + np.pi, 2 * np.pi) - np.pi
    c2, s2 = np.cos(th2), np.sin(th2)
    w0, w2 = v0, s2 * v1 + c2 * v2  # Rx(th2) v, its x and z
    th1 = np.arctan2(w2 * p[..., 0] - w0 * p[..., 2], w0 * p[..., 0] + w2 * p[..., 2])
    joints = np.stack([_S * th1, -th2, _S * th3], axis=-1)
    return joints.reshape(p.shape[0], 12)


def holding_torques(joints: np.ndarray, force_base: np.ndarray) -> np.ndarray:
    """Joint torques (N, 4, 3) the servos must apply so that each leg, at `joints`, holds the
    ground's force `force_base` (N, 4, 3, newtons on the foot, base frame): tau = -J^T f, with
    the columns of the foot Jacobian J the joint axes crossed with the lever to the foot."""
    th1, th2, th3 = _angles(joints)
    c1, s1, c2, s2 = _trig(th1, th2)
    f0, f1, f2 = _hip_frame(c1, s1, c2, s2, *_knee_to_foot(th3))
    k0, k1, k2 = _knee(c1, s1, c2, s2)
    d0, d1, d2 = f0 - k0, f1 - k1, f2 - k2  # knee to foot
    # joint axes in the base frame: hip pitch (0, s, 0); abduction Ry(th1) (-1, 0, 0); knee
    # Ry(th1) Rx(th2) (0, s, 0)
    a0, a1, a2 = (s1 * s2) * _S, c2 * _S, (c1 * s2) * _S
    b0, b1, b2 = force_base[..., 0], force_base[..., 1], force_base[..., 2]
    # tau_j = -(axis_j x lever_j) . f
    hip = (_S * f2) * b0 + -(_S * f0) * b2
    abduction = (-(s1 * f1) * b0 + (s1 * f0 + c1 * f2) * b1) + -(c1 * f1) * b2
    knee = ((a1 * d2 - a2 * d1) * b0 + (a2 * d0 - a0 * d2) * b1) + (a0 * d1 - a1 * d0) * b2
    return -np.stack([hip, abduction, knee], axis=-1)
