"""The grid contract every policy must meet (issue #2), judged as gaitpref.policies.contract
states it: each cell over CONTRACT_SEEDS (five 10 s rollouts, one batch per gait and seed), a
fall on any seed fails it, the other figures are medians. Each cell is its own test so a report
names exactly what misses; tools/contract_margins.py --statistic prints how far each clears."""

import functools

import pytest

from gaitpref.policies.contract import CONTRACT_SEEDS, GRIDS, contract_problems, grid_omegas, seed_statistic
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.omega import Omega

# Cells the gait controller is known to miss (none at present). Strict: a listed cell that
# starts passing fails here, so this list always says exactly where the controller stands.
KNOWN_GAPS: dict = {}


@functools.lru_cache(maxsize=None)
def grid_results(gait: str, policy: str = "controller") -> dict[tuple[float, float], dict]:
    omegas = grid_omegas(gait)
    runs: dict[tuple[float, float], list[dict]] = {(o.velocity, o.pitch): [] for o in omegas}
    for seed in CONTRACT_SEEDS:
        records = rollout_batch(omegas, RolloutSpec(seconds=10.0, seed=seed, policy=policy))
        for omega, record in zip(omegas, records):
            runs[(omega.velocity, omega.pitch)].append(summarize(record, omega))
    return {cell: seed_statistic(summaries) for cell, summaries in runs.items()}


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


def test_seed_statistic_fails_a_cell_on_any_fall_and_takes_medians():
    def run(v, fell=False):
        return {"fell": fell, "mean_velocity": v, "mean_pitch": 0.0, "yaw_rate": v / 10,
                "gait_match": {"trot": v, "pace": 0.5, "bound": 0.5}, "gait_margin": v - 0.5}

    stat = seed_statistic([run(0.1), run(0.9), run(0.2), run(0.3, fell=True), run(0.25)])
    assert stat["fell"] is True
    assert stat["mean_velocity"] == pytest.approx(0.25) and stat["gait_match"]["trot"] == pytest.approx(0.25)
    assert stat["yaw_rate"] == pytest.approx(0.025) and stat["gait_margin"] == pytest.approx(-0.25)
    assert seed_statistic([run(0.1), run(0.2)])["fell"] is False
