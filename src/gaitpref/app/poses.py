"""Playback data for the browser: the model's primitive geoms (served once) and, per rollout,
the per-frame body positions and orientations computed from the recorded qpos with
mj_kinematics. The page draws them with WebGL, so no video is rendered on the latency path."""

from __future__ import annotations

import threading

import mujoco
import numpy as np

from gaitpref.robot.model import load_model

FPS = 25
GEOM_TYPES = {int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
              int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
              int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
              int(mujoco.mjtGeom.mjGEOM_BOX): "box",
              int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid"}

_lock = threading.Lock()
_model: mujoco.MjModel | None = None


def _shared_model() -> mujoco.MjModel:
    global _model
    with _lock:
        if _model is None:
            _model = load_model()
        return _model


def _drawn(model: mujoco.MjModel, g: int) -> bool:
    """What the offscreen video shows (groups 0-2), plus the feet so footfalls read clearly."""
    if int(model.geom_type[g]) not in GEOM_TYPES or int(model.geom_bodyid[g]) == 0:
        return False
    return int(model.geom_group[g]) <= 2 or model.geom(g).name.endswith("_foot")


def model_geoms() -> dict:
    """{"bodies": [names of bodies 1..nbody-1], "geoms": [{type, size, rgba, body, pos, quat}]}.
    `body` indexes "bodies"; pos/quat (wxyz) are in the body frame; sizes are MuJoCo's
    (box: half extents; capsule/cylinder: radius, half length along local z)."""
    model = _shared_model()
    geoms = []
    for g in range(model.ngeom):
        if not _drawn(model, g):
            continue
        geoms.append({
            "name": model.geom(g).name,
            "type": GEOM_TYPES[int(model.geom_type[g])],
            "size": [round(float(v), 5) for v in model.geom_size[g]],
            "rgba": [round(float(v), 3) for v in model.geom_rgba[g]],
            "body": int(model.geom_bodyid[g]) - 1,
            "pos": [round(float(v), 5) for v in model.geom_pos[g]],
            "quat": [round(float(v), 5) for v in model.geom_quat[g]],
        })
    return {"bodies": [model.body(b).name for b in range(1, model.nbody)], "geoms": geoms,
            "fps": FPS}


def poses_from_qpos(qpos: np.ndarray, dt: float, fps: int = FPS,
                    contacts: np.ndarray | None = None) -> dict:
    """Per-frame xpos (3) and xquat (4, wxyz) of bodies 1..nbody-1 at `fps`, flattened
    frame-major and rounded (0.1 mm, 1e-4), ready for JSON."""
    model = _shared_model()
    data = mujoco.MjData(model)
    every = max(1, int(round(1.0 / (fps * float(dt)))))
    frames = np.asarray(qpos)[::every]
    nb = model.nbody - 1
    pos = np.empty((len(frames), nb, 3))
    quat = np.empty((len(frames), nb, 4))
    for i, q in enumerate(frames):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[i] = data.xpos[1:]
        quat[i] = data.xquat[1:]
    out = {
        "fps": round(1.0 / (every * float(dt)), 6),
        "n_frames": int(len(frames)),
        "n_bodies": int(nb),
        "pos": np.round(pos, 4).reshape(-1).tolist(),
        "quat": np.round(quat, 4).reshape(-1).tolist(),
    }
    if contacts is not None:
        out["contacts"] = np.asarray(contacts)[::every].astype(np.int8).reshape(-1).tolist()
    return out
