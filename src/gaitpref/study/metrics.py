"""Per-cell metrics of the simulation study."""

from __future__ import annotations

import numpy as np

from gaitpref.task.omega import Omega


def omega_metrics(learned_raw: Omega, truth: Omega) -> dict[str, float]:
    raw, deployed, star = learned_raw.to_array(), learned_raw.deployed().to_array(), truth.to_array()
    return {
        "mse_raw": float(np.mean((raw - star) ** 2)),  # the paper's metric
        "mse_deployed": float(np.mean((deployed - star) ** 2)),
        "mse_vel_pitch": float(np.mean((raw[:2] - star[:2]) ** 2)),
        "gait_correct": float(learned_raw.gait == truth.gait),
        "vel_error": float(abs(raw[0] - star[0])),
        "pitch_error": float(abs(raw[1] - star[1])),
    }


def normalised_regret(return_of_truth: float, return_of_deployed: float) -> float:
    """(R(omega*) - R(deployed)) / |R(omega*)|, both rollouts scored under omega*."""
    return float((return_of_truth - return_of_deployed) / max(abs(return_of_truth), 1e-9))
