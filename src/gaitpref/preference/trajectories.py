"""Recorded rollouts -> the stacked reward features (n, T) that learning works on."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from gaitpref.errors import TrajectoryError
from gaitpref.task.omega import DIM
from gaitpref.task.reward import RewardFeatures


def features_from_records(records: Sequence[dict[str, np.ndarray]], names: Sequence[str] | None = None
                          ) -> tuple[RewardFeatures, np.ndarray, int]:
    """Stacked features (n, T) of rollouts recorded at one rate, T the longest (a rollout that
    fell ends there: its features carry on as a robot lying still, RewardFeatures.padded),
    their candidate omegas (n, 5), and T."""
    if len(records) < 2:
        raise TrajectoryError(f"learning needs at least 2 rollouts, got {len(records)}")
    names = list(names) if names is not None else [f"rollout {i}" for i in range(len(records))]
    dts = [float(r["dt"]) for r in records]
    for name, dt in zip(names, dts):
        if not math.isclose(dt, dts[0], rel_tol=1e-9, abs_tol=1e-12):
            raise TrajectoryError(f"{name} was recorded every {dt:g} s but {names[0]} every "
                                  f"{dts[0]:g} s; all rollouts must share one rate")
    lengths = [len(r["time"]) for r in records]
    length = max(lengths)
    if length < 2:
        raise TrajectoryError(f"{names[0]} has {length} steps; too short to compare")
    feats = [RewardFeatures.from_record(r) for r in records]
    candidates = np.stack([np.asarray(r["omega"], dtype=np.float64).reshape(DIM) for r in records])
    return RewardFeatures.stack(feats), candidates, length

