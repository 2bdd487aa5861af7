"""The grid contract every policy must meet (issue #2): which omegas, and what each rollout's
summary must show. Used by the contract test and by tools/controller_grid.py."""

from __future__ import annotations

from gaitpref.task.omega import Omega

GRIDS: dict[str, tuple[tuple[float, ...], tuple[float, ...], float]] = {
    # gait: (velocities, pitches, contact-agreement floor)
    "trot": ((-0.5, -0.25, 0.0, 0.25, 0.5), (-0.3, 0.0, 0.3), 0.75),
    "pace": ((-0.5, -0.25, 0.0, 0.25, 0.5), (-0.3, 0.0, 0.3), 0.75),
    "bound": ((-0.25, 0.0, 0.25), (-0.15, 0.0, 0.15), 0.65),
}
PITCH_TOLERANCE = 0.06
MIN_MARGIN = 0.1


def grid_omegas(gait: str) -> list[Omega]:
    velocities, pitches, _ = GRIDS[gait]
    return [Omega.make(v, p, gait) for v in velocities for p in pitches]


def velocity_tolerance(gait: str, velocity: float) -> float:
    if gait == "bound":
        return 0.12
    return 0.12 if gait == "pace" and abs(velocity) == 0.5 else 0.08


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
    return problems
