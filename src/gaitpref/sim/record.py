"""Per-step trajectory records: what the reward, the summary and the renderer need.

A record is a dict of arrays with a leading time axis T (one entry per 50 Hz control step),
saved as `trajectory.npz`. Keys:
  time (T,) s since reset; dt () control period
  qpos (T,19) full MuJoCo qpos (for rendering); base_pos (T,3); base_quat (T,4) wxyz
  base_lin_vel (T,3) world frame; base_ang_vel (T,3) base frame
  forward_velocity (T,) world velocity projected on the heading; pitch (T,) rad, + = nose up
  contacts (T,4) feet FR, FL, RR, RL in {0,1}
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


def save_record(record: dict[str, np.ndarray], path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **{k: np.asarray(v) for k, v in record.items()})
    tmp.replace(path)


def load_record(path: Path) -> dict[str, np.ndarray]:
    """Load a trajectory from a rollout directory or a .npz file."""
    path = Path(path)
    if path.is_dir():
        path = path / "trajectory.npz"
    if not path.exists():
        raise TrajectoryError(f"no trajectory at {path}")
    try:
        with np.load(path) as data:
            record = {k: data[k] for k in data.files}
    except Exception as exc:  # corrupt or foreign file
        raise TrajectoryError(f"cannot read trajectory {path}: {exc}") from None
    missing = [k for k in STEP_KEYS + META_KEYS if k not in record]
    if missing:
        raise TrajectoryError(f"trajectory {path} lacks {', '.join(missing)}")
    lengths = {len(record[k]) for k in STEP_KEYS}
    if len(lengths) != 1:
        raise TrajectoryError(f"trajectory {path} has steps of different lengths")
    return record


def slice_record(record: dict[str, np.ndarray], start: int, stop: int | None = None) -> dict:
    out = {k: (v[start:stop] if k in STEP_KEYS else v) for k, v in record.items()}
    return out
