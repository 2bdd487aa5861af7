"""Per-step trajectory records: what the reward, the summary and the renderer need.

A record is a dict of arrays with a leading time axis T (one entry per 50 Hz control step),
saved as `trajectory.npz`. Keys:
  time (T,) s since reset; dt () control period
  qpos (T,19) full MuJoCo qpos (for rendering); base_pos (T,3); base_quat (T,4) wxyz
  base_lin_vel (T,3) world frame; base_ang_vel (T,3) base frame
  forward_velocity (T,) world velocity projected on the heading; pitch (T,) rad, + = nose up
  contacts (T,4) feet FR, FL, BR, BL (the robot's order) in {0,1}
  joint_pos, joint_vel, action (joint targets), torque: (T,12)
  omega (5,) the omega the rollout was conditioned on; fell () bool; unstable () bool
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitpref.errors import TrajectoryError

STEP_KEYS = ("time", "qpos", "base_pos", "base_quat", "base_lin_vel", "base_ang_vel",
             "forward_velocity", "pitch", "contacts", "joint_pos", "joint_vel", "action", "torque")
META_KEYS = ("dt", "omega", "fell", "unstable")
# per-step shapes (after T) that load_record checks; the joint arrays share joint_pos's, and
# qpos may have any width (it depends on the model)
_STEP_SHAPES = {"time": (), "forward_velocity": (), "pitch": (), "base_pos": (3,),
                "base_quat": (4,), "base_lin_vel": (3,), "base_ang_vel": (3,), "contacts": (4,)}
_JOINT_KEYS = ("joint_pos", "joint_vel", "action", "torque")


def save_record(record: dict[str, np.ndarray], path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **{k: np.asarray(v) for k, v in record.items()})
    tmp.replace(path)


def load_record(path: Path) -> dict[str, np.ndarray]:
    """Load a trajectory from a rollout directory or a .npz file, checked key by key: shapes,
    numbers, finiteness, contacts in {0, 1}, time increasing, dt one positive number, omega a
    valid Omega. A damaged or foreign file is a TrajectoryError naming it, never a traceback
    (or a NaN) from whatever reads it next."""
    path = Path(path)
    if path.is_dir():
        path = path / "trajectory.npz"
    record = _read(path)
    missing = [k for k in STEP_KEYS + META_KEYS if k not in record]
    if missing:
        raise TrajectoryError(f"trajectory {path} lacks {', '.join(missing)}")

    def bad(message: str) -> TrajectoryError:
        return TrajectoryError(f"trajectory {path}: {message}")

    for key in STEP_KEYS + META_KEYS:
        kind = record[key].dtype.kind
        if kind not in "biuf":
            raise bad(f"{key} is not numeric ({record[key].dtype})")
    n_steps = len(record["time"]) if record["time"].ndim else 0
    if n_steps < 1:
        raise bad("time has no steps")
    _check_steps(record, n_steps, bad)
    _check_meta(record, bad)
    return record


def _read(path: Path) -> dict[str, np.ndarray]:
    from gaitpref.files import open_regular

    if not path.exists():
        raise TrajectoryError(f"no trajectory at {path}")
    fd = open_regular(path, "trajectory", TrajectoryError)  # a FIFO would block np.load
    try:
        with open(fd, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # corrupt or foreign file
        raise TrajectoryError(f"cannot read trajectory {path}: {exc}") from None


def _check_steps(record: dict[str, np.ndarray], n_steps: int, bad) -> None:
    """Every per-step array: its shape, finite, contacts in {0, 1}, time increasing."""
    joints = record["joint_pos"].shape[1:]  # the robot's joint count, whatever the model
    for key in STEP_KEYS:
        arr = record[key]
        want = _STEP_SHAPES.get(key, joints if key in _JOINT_KEYS else None)
        ok = arr.ndim >= 1 and len(arr) == n_steps and (
            arr.shape[1:] == want if want is not None else arr.ndim == 2)
        if not ok:
            dims = ["T", *(map(str, want) if want is not None else ["n"])]
            expected = f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"
            raise bad(f"{key} has shape {arr.shape}, expected {expected} with T = {n_steps}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            step = int(np.argwhere(~np.isfinite(arr))[0][0])
            raise bad(f"{key} is not finite (NaN or inf at step {step})")
    if not np.all(np.isin(record["contacts"], (0, 1))):
        raise bad("contacts must be 0 or 1")
    if n_steps > 1 and not np.all(np.diff(record["time"]) > 0):
        raise bad("time must increase from step to step")


def _check_meta(record: dict[str, np.ndarray], bad) -> None:
    """dt one positive number (made a 0-d array), fell and unstable flags, omega an Omega."""
    from gaitpref.errors import OmegaError
    from gaitpref.task.omega import Omega

    dt = record["dt"]
    if dt.size != 1 or not np.isfinite(dt).all() or not float(dt.reshape(-1)[0]) > 0:
        raise bad(f"dt must be one positive number of seconds, got {dt.tolist()!r}")
    record["dt"] = np.asarray(float(dt.reshape(-1)[0]))
    for key in ("fell", "unstable"):
        if record[key].size != 1 or record[key].reshape(-1)[0] not in (0, 1):  # NaN is neither
            raise bad(f"{key} must be one flag (0 or 1), got {record[key].tolist()!r}")
    try:
        Omega.from_sequence(np.asarray(record["omega"]).reshape(-1))
    except OmegaError as exc:
        raise bad(str(exc)) from None


def slice_record(record: dict[str, np.ndarray], start: int, stop: int | None = None) -> dict:
    out = {k: (v[start:stop] if k in STEP_KEYS else v) for k, v in record.items()}
    return out
