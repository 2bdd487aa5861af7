"""The grid contract every policy must meet (issue #2). 10 s rollouts, seed 0, one batch per
gait; each cell is its own test so a report names exactly what misses."""

import functools

import pytest

from gaitpref.policies.contract import GRIDS, contract_problems, grid_omegas
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.omega import Omega

# Cells the gait controller is known to miss (none at present). Strict: a listed cell that
# starts passing fails here, so this list always says exactly where the controller stands.
KNOWN_GAPS: dict = {}


@functools.lru_cache(maxsize=None)
def grid_results(gait: str, policy: str = "controller") -> dict[tuple[float, float], dict]:
    omegas = grid_omegas(gait)
    records = rollout_batch(omegas, RolloutSpec(seconds=10.0, seed=0, policy=policy))
    return {(o.velocity, o.pitch): summarize(r) for o, r in zip(omegas, records)}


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
    problems = contract_problems(Omega.make(velocity, pitch, gait), summary)
    assert not problems, f"{gait} v={velocity:+} pitch={pitch:+}: {', '.join(problems)}"
