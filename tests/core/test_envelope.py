"""Each gait's reachable envelope (gaitpref.task.envelope) is what everything that proposes,
learns or judges an omega keeps to (the language backends: tests/language/test_offline.py)."""

import numpy as np
import pytest

from gaitpref.errors import ConfigError
from gaitpref.policies.contract import GRIDS
from gaitpref.task.envelope import ENVELOPES, clip_into, outside, scale_into
from gaitpref.task.omega import GAITS
from gaitpref.train.evaluate import grid_omegas, random_omegas


def inside(omega) -> bool:
    return ENVELOPES[omega.gait].contains(omega.velocity, omega.pitch)


def test_the_bound_holds_less_than_the_task_space_and_the_grids_cover_each_envelope():
    assert ENVELOPES["trot"].max_speed == ENVELOPES["pace"].max_speed == 0.5
    assert (ENVELOPES["bound"].max_speed, ENVELOPES["bound"].max_pitch) == (0.25, 0.15)
    for gait in GAITS:
        velocities, pitches, _ = GRIDS[gait]
        reach = ENVELOPES[gait]
        assert len(velocities) == 5 and len(pitches) == 3
        assert max(velocities) == reach.max_speed and min(pitches) == -reach.max_pitch
    omegas = grid_omegas() + random_omegas(200, 3)
    assert all(inside(o) for o in omegas) and any(abs(o.velocity) > 0.25 for o in omegas if o.gait == "pace")
    assert clip_into(0.5, -0.3, "bound") == (0.25, -0.15) and scale_into(0.5, -0.3, "bound") == (0.25, -0.15)
    assert outside(0.2, 0.1, "bound") is None and "a bound holds" in outside(0.3, 0.0, "bound")


def test_a_study_task_outside_its_gaits_envelope_is_refused(tmp_path):
    from gaitpref.study.tasks import load_tasks

    path = tmp_path / "tasks.toml"
    path.write_text('[[task]]\nname = "zoomies"\ndescription = "flat out"\nomega = [0.5, 0.1, 0, 0, 1]\n')
    with pytest.raises(ConfigError, match="outside its gait's reachable envelope: a bound holds"):
        load_tasks(path)
    assert all(inside(t.omega) for t in load_tasks("dev") + load_tasks("paper"))


def test_training_draws_commands_inside_each_gaits_envelope():
    from gaitpref.train.config import TrainConfig
    from gaitpref.train.env import PupperTrainEnv

    env = PupperTrainEnv(TrainConfig(num_envs=4))
    try:
        omega = env.sample_omega(3000)
        gait = np.argmax(omega[:, 2:5], axis=1)
        for g, name in enumerate(GAITS):
            reach = ENVELOPES[name]
            mine = omega[gait == g]
            assert np.abs(mine[:, 0]).max() <= reach.max_speed + 1e-12
            assert np.abs(mine[:, 1]).max() <= reach.max_pitch + 1e-12
            assert np.abs(mine[:, 0]).max() > 0.9 * reach.max_speed  # and cover it
    finally:
        env.close()
