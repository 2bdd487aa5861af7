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


def _rotation(th: np.ndarray, axis: int) -> np.ndarray:
    """(..., 3, 3) right-handed rotations by th about base axis x (0) or y (1), filled in
    place (no stacking: these run for every robot's legs at every control step)."""
    c, s = np.cos(th), np.sin(th)
    out = np.zeros(np.shape(th) + (3, 3))
    a, b = (1, 2) if axis == 0 else (2, 0)  # the plane the rotation turns: y-z about x, z-x about y
    out[..., axis, axis] = 1.0
    out[..., a, a] = c
    out[..., b, b] = c
    out[..., a, b] = -s
    out[..., b, a] = s
    return out


def _rot_y(th: np.ndarray) -> np.ndarray:
    return _rotation(th, 1)


def _rot_x(th: np.ndarray) -> np.ndarray:
    return _rotation(th, 0)


def _angles(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = np.asarray(joints, dtype=np.float64).reshape(-1, 4, 3)
    return _S * q[..., 0], -q[..., 1], _S * q[..., 2]


def foot_fk(joints: np.ndarray) -> np.ndarray:
    """Joint angles (N, 12) -> foot centres relative to each hip, base frame (N, 4, 3)."""
    th1, th2, th3 = _angles(joints)
    return _foot(_rot_y(th1), _rot_x(th2), th3)


def _foot(r1: np.ndarray, r2: np.ndarray, th3: np.ndarray) -> np.ndarray:
    v = _K + np.einsum("nlij,lj->nli", _rot_y(th3), _F)
    return np.einsum("nlij,nljk,nlk->nli", r1, r2, v)


def knee_fk(joints: np.ndarray) -> np.ndarray:
    """Joint angles (N, 12) -> knee axis points relative to each hip, base frame (N, 4, 3)."""
    th1, th2, _ = _angles(joints)
    return np.einsum("nlij,nljk,k->nli", _rot_y(th1), _rot_x(th2), _K)


def foot_ik(foot: np.ndarray) -> np.ndarray:
    """Foot centres relative to each hip, base frame (N, 4, 3) -> joint angles (N, 12).
    Targets out of reach are pulled onto the reachable shell along the hip-foot line."""
    p = np.asarray(foot, dtype=np.float64)
    dist = np.linalg.norm(p, axis=-1)
    reach = np.clip(dist, MIN_REACH, MAX_REACH)
    p = p * (reach / np.maximum(dist, 1e-9))[..., None]
    cos_arg = np.clip((reach**2 - _K2 - _F2) / (2 * _R), -1.0, 1.0)
    th3 = _BETA - np.arccos(cos_arg)
    v = _K + np.einsum("nlij,lj->nli", _rot_y(th3), _F)
    r = np.hypot(v[..., 1], v[..., 2])
    phi = np.arctan2(v[..., 2], v[..., 1])
    th2 = -phi - np.arccos(np.clip(p[..., 1] / r, -1.0, 1.0))
    th2 = np.mod(th2 + np.pi, 2 * np.pi) - np.pi
    w = np.einsum("nlij,nlj->nli", _rot_x(th2), v)
    th1 = np.arctan2(w[..., 2] * p[..., 0] - w[..., 0] * p[..., 2], w[..., 0] * p[..., 0] + w[..., 2] * p[..., 2])
    joints = np.stack([_S * th1, -th2, _S * th3], axis=-1)
    return joints.reshape(p.shape[0], 12)


def holding_torques(joints: np.ndarray, force_base: np.ndarray) -> np.ndarray:
    """Joint torques (N, 4, 3) the servos must apply so that each leg, at `joints`, holds the
    ground's force `force_base` (N, 4, 3, newtons on the foot, base frame): tau = -J^T f, with
    the columns of the foot Jacobian J the joint axes crossed with the lever to the foot."""
    th1, th2, th3 = _angles(joints)
    r1, r2 = _rot_y(th1), _rot_x(th2)
    r12 = np.einsum("nlij,nljk->nlik", r1, r2)
    foot = _foot(r1, r2, th3)
    knee = np.einsum("nlij,j->nli", r12, _K)
    side_y = np.zeros((4, 3))
    side_y[:, 1] = _S
    axis1 = np.broadcast_to(side_y, foot.shape)
    axis2 = np.einsum("nlij,j->nli", r1, np.array([-1.0, 0.0, 0.0]))
    axis3 = np.einsum("nlij,lj->nli", r12, side_y)
    columns = [_cross(axis1, foot), _cross(axis2, foot), _cross(axis3, foot - knee)]
    return -np.stack([np.sum(c * force_base, axis=-1) for c in columns], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3), the products and differences np.cross forms, without
    its per-call axis handling (it runs three times per control step)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
