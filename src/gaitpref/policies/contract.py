"""The grid contract every policy must meet (issue #2): which omegas, and what each rollout's
summary must show: no fall; mean velocity and pitch within tolerance; the commanded gait's
contact agreement above its floor and MIN_MARGIN above every other gait's; the heading held
(|yaw_rate|, the mean drift, within YAW_TOLERANCE: omega asks for no turn). Used by the
contract test and by tools/controller_grid.py and tools/contract_margins.py.

Each cell is judged on CONTRACT_SEEDS, five 10 s rollouts with their own initial-pose noise:
a fall on any of them fails the cell; every other figure is the median over the five
(`seed_statistic`). One rollout per cell sat within 0.01 of a threshold at the fastest cells,
where the gait's own step-to-step variation moves a 10 s mean by a few hundredths from seed to
seed, so a single seed's pass on one CPU did not mean a pass on another; the median of five
keeps that variation out of the verdict while a fall still counts wherever it happens."""

from __future__ import annotations

import numpy as np

from gaitpref.task import envelope
from gaitpref.task.envelope import ENVELOPES
from gaitpref.task.omega import GAITS, Omega

AGREEMENT_FLOORS = {"trot": 0.75, "pace": 0.75, "bound": 0.65}
GRIDS: dict[str, tuple[tuple[float, ...], tuple[float, ...], float]] = {
    # gait: (velocities, pitches, contact-agreement floor): each gait's envelope grid
    gait: (*ENVELOPES[gait].grid(), AGREEMENT_FLOORS[gait]) for gait in GAITS
}
PITCH_TOLERANCE = 0.06
MIN_MARGIN = 0.1
YAW_TOLERANCE = 0.03  # rad/s; the robot's own published policy holds 0.004-0.016 in this model
CONTRACT_SEEDS = (0, 1, 2, 3, 4)


def grid_omegas(gait: str) -> list[Omega]:
    return envelope.grid_omegas((gait,))


def velocity_tolerance(gait: str, velocity: float) -> float:
    if gait == "bound":
        return 0.12
    return 0.12 if gait == "pace" and abs(velocity) == 0.5 else 0.08


def seed_statistic(summaries: list[dict]) -> dict:
    """One summary for a cell from its rollouts over seeds: fell if any fell, every other
    contract figure the median (the module docstring says why)."""
    def median(key: str) -> float:
        return float(np.median([s[key] for s in summaries]))

    return {
        "fell": any(s["fell"] for s in summaries),
        "mean_velocity": median("mean_velocity"),
        "mean_pitch": median("mean_pitch"),
        "yaw_rate": median("yaw_rate"),
        "gait_match": {g: float(np.median([s["gait_match"][g] for s in summaries])) for g in GAITS},
        "gait_margin": median("gait_margin"),
        "seeds": len(summaries),
    }


def contract_problems(omega: Omega, summary: dict) -> list[str]:
    """What a rollout summary of `omega` misses of the contract; empty when it passes."""
    gait = omega.gait
    problems = []
    if summary["fell"]:
        problems.append("fell")
    if abs(summary["mean_velocity"] - omega.velocity) > velocity_tolerance(gait, omega.velocity):
        problems.append(f"velocity {summary['mean_velocity']:+.3f}")
    if abs(summary["mean_pitch"] - omega.pitch) > PITCH_TOLERANCE:
        problems.append(f"pitch {summary['mean_pitch']:+.3f}")
    if summary["gait_match"][gait] < GRIDS[gait][2] or summary["gait_margin"] < MIN_MARGIN:
        problems.append(f"agreement {summary['gait_match'][gait]:.2f} margin {summary['gait_margin']:.2f}")
    if abs(summary["yaw_rate"]) > YAW_TOLERANCE:
        problems.append(f"yaw rate {summary['yaw_rate']:+.3f}")
    return problems


def threshold_margins(omega: Omega, summary: dict) -> dict[str, float]:
    """How far a rollout clears each threshold (negative: misses it), in the threshold's units."""
    gait = omega.gait
    return {
        "velocity": velocity_tolerance(gait, omega.velocity) - abs(summary["mean_velocity"] - omega.velocity),
        "pitch": PITCH_TOLERANCE - abs(summary["mean_pitch"] - omega.pitch),
        "agreement": summary["gait_match"][gait] - GRIDS[gait][2],
        "gait_margin": summary["gait_margin"] - MIN_MARGIN,
        "yaw": YAW_TOLERANCE - abs(summary["yaw_rate"]),
    }
