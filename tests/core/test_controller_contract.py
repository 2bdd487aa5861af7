"""The grid contract every policy must meet (issue #2). 10 s rollouts, seed 0, one batch per
gait; each cell is its own test so a report names exactly what misses."""

import functools

import pytest

from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.omega import Omega

GRIDS = {
    # gait: (velocities, pitches, agreement floor)
    "trot": ((-0.5, -0.25, 0.0, 0.25, 0.5), (-0.3, 0.0, 0.3), 0.75),
    "pace": ((-0.5, -0.25, 0.0, 0.25, 0.5), (-0.3, 0.0, 0.3), 0.75),
    "bound": ((-0.25, 0.0, 0.25), (-0.15, 0.0, 0.15), 0.65),
}
# Cells the gait controller is known to miss (none at present). Strict: a listed cell that
# starts passing fails here, so this list always says exactly where the controller stands.
KNOWN_GAPS: dict = {}


def velocity_tolerance(gait: str, velocity: float) -> float:
    if gait == "bound":
        return 0.12
    return 0.12 if gait == "pace" and abs(velocity) == 0.5 else 0.08


@functools.lru_cache(maxsize=None)
def grid_results(gait: str, policy: str = "controller") -> dict[tuple[float, float], dict]:
    velocities, pitches, _ = GRIDS[gait]
    omegas = [Omega.make(v, p, gait) for v in velocities for p in pitches]
    records = rollout_batch(omegas, RolloutSpec(seconds=10.0, seed=0, policy=policy))
    return {(o.velocity, o.pitch): summarize(r) for o, r in zip(omegas, records)}


def contract_problems(gait: str, velocity: float, pitch: float, s: dict) -> list[str]:
    problems = []
    if s["fell"]:
        problems.append("fell")
    if abs(s["mean_velocity"] - velocity) > velocity_tolerance(gait, velocity):
        problems.append(f"velocity {s['mean_velocity']:+.3f}")
    if abs(s["mean_pitch"] - pitch) > 0.06:
        problems.append(f"pitch {s['mean_pitch']:+.3f}")
    if s["gait_match"][gait] < GRIDS[gait][2] or s["gait_margin"] < 0.1:
        problems.append(f"agreement {s['gait_match'][gait]:.2f} margin {s['gait_margin']:.2f}")
    return problems


def _cells():
    for gait, (velocities, pitches, _) in GRIDS.items():
        for v in velocities:
            for p in pitches:
                marks = []
                if (gait, v, p) in KNOWN_GAPS:
                    marks.append(pytest.mark.xfail(strict=True, reason=KNOWN_GAPS[(gait, v, p)]))
                yield pytest.param(gait, v, p, id=f"{gait}-v{v:+}-p{p:+}", marks=marks)


@pytest.mark.parametrize("gait,velocity,pitch", list(_cells()))
def test_controller_meets_the_grid_contract(gait, velocity, pitch):
    summary = grid_results(gait)[(velocity, pitch)]
    problems = contract_problems(gait, velocity, pitch, summary)
    assert not problems, f"{gait} v={velocity:+} pitch={pitch:+}: {', '.join(problems)}"
