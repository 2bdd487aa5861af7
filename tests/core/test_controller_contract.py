"""The grid contract every policy must meet (issue: foundation). 10 s rollouts, batched."""

import pytest

from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.omega import Omega

GRIDS = {
    # gait: (velocities, pitches, agreement floor, velocity tolerance(v))
    "trot": ((-0.5, -0.25, 0.0, 0.25, 0.5), (-0.3, 0.0, 0.3), 0.75, lambda v: 0.08),
    "pace": ((-0.5, -0.25, 0.0, 0.25, 0.5), (-0.3, 0.0, 0.3), 0.75,
             lambda v: 0.12 if abs(v) == 0.5 else 0.08),
    "bound": ((-0.25, 0.0, 0.25), (-0.15, 0.0, 0.15), 0.65, lambda v: 0.12),
}


def grid_results(gait, policy="controller"):
    velocities, pitches, *_ = GRIDS[gait]
    omegas = [Omega.make(v, p, gait) for v in velocities for p in pitches]
    records = rollout_batch(omegas, RolloutSpec(seconds=10.0, seed=0, policy=policy))
    return [(o, summarize(r)) for o, r in zip(omegas, records)]


@pytest.mark.parametrize("gait", list(GRIDS))
def test_controller_meets_the_grid_contract(gait):
    floor, tolerance = GRIDS[gait][2], GRIDS[gait][3]
    failures = []
    for omega, s in grid_results(gait):
        problems = []
        if s["fell"]:
            problems.append("fell")
        if abs(s["mean_velocity"] - omega.velocity) > tolerance(omega.velocity):
            problems.append(f"velocity {s['mean_velocity']:+.3f}")
        if abs(s["mean_pitch"] - omega.pitch) > 0.06:
            problems.append(f"pitch {s['mean_pitch']:+.3f}")
        if s["gait_match"][gait] < floor or s["gait_margin"] < 0.1:
            problems.append(f"agreement {s['gait_match'][gait]:.2f} margin {s['gait_margin']:.2f}")
        if problems:
            failures.append(f"{omega}: {', '.join(problems)}")
    assert not failures, "\n".join(failures)
