"""The grid contract every policy must meet (issue #2): which omegas, and what each rollout's
summary must show: no fall; mean velocity and pitch within tolerance; the commanded gait's
contact agreement above its floor and MIN_MARGIN above every other gait's; the heading held
(|yaw_rate|, the mean drift, within YAW_TOLERANCE: omega asks for no turn). Used by the
contract test and by tools/controller_grid.py and tools/contract_margins.py."""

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
YAW_TOLERANCE = 0.03  # rad/s; the robot's own published policy holds 0.004-0.016 in this model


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
