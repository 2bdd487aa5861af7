import math

import numpy as np
import pytest

from gaitpref.preference.refine import Belief, RefineSettings, next_candidates
from gaitpref.task.omega import LOWER, UPPER, Omega


def _belief(v=0.2, p=0.1, gait="trot", probs=(0.9, 0.06, 0.04), sd_v=0.08, sd_p=0.05):
    return Belief(Omega.make(v, p, gait), probs, sd_v, sd_p)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 9])
def test_candidates_are_distinct_valid_and_lead_with_the_learned_omega(n):
    out = next_candidates(_belief(), n, seed=3)
    omegas = [o for o, _ in out]
    assert len(omegas) == n and len(set(omegas)) == n
    assert omegas[0] == Omega.make(0.2, 0.1, "trot")
    for o, why in out:
        assert o.is_deployed() and why
        assert np.all(o.to_array() >= LOWER) and np.all(o.to_array() <= UPPER)
    assert next_candidates(_belief(), n, seed=3) == out  # seeded


def test_uncertain_gaits_get_their_own_candidate_at_the_learned_speed_and_pitch():
    out = [o for o, _ in next_candidates(_belief(probs=(0.55, 0.05, 0.40)), 4, seed=0)]
    assert out[1] == Omega.make(0.2, 0.1, "bound")  # the runner-up, only the gait differs
    assert sum(o.gait == "pace" for o in out) == 0  # 5 %: below min_gait_probability
    wide = RefineSettings(min_gait_probability=0.05, max_gait_alternatives=2)
    out = [o for o, _ in next_candidates(_belief(probs=(0.55, 0.05, 0.40)), 4, seed=0, settings=wide)]
    assert sum(o.gait == "pace" for o in out) == 1
    # a sure gait leaves every slot to velocity and pitch
    sure = [o for o, _ in next_candidates(_belief(probs=(0.98, 0.01, 0.01)), 4, seed=0)]
    assert all(o.gait == "trot" for o in sure)
    # with three or more slots one always explores velocity and pitch
    spread = [o for o, _ in next_candidates(_belief(probs=(0.4, 0.3, 0.3)), 3, seed=0, settings=wide)]
    assert sorted(o.gait for o in spread) == ["pace", "trot", "trot"]


def test_spread_follows_the_uncertainty_within_limits():
    s = RefineSettings(radius=1.5, max_velocity_step=0.25, max_pitch_step=0.15)  # inside the box

    def on_ellipse(sd_v, sd_p, step_v, step_p):
        out = next_candidates(_belief(v=0.0, p=0.0, probs=(1.0, 0.0, 0.0), sd_v=sd_v, sd_p=sd_p), 7,
                              seed=1, settings=s)
        radius = [math.hypot(o.velocity / step_v, o.pitch / step_p) for o, _ in out[1:]]
        assert radius == pytest.approx([1.0] * 6, abs=0.03)  # 3 decimals of rounding

    on_ellipse(0.1, 0.06, s.radius * 0.1, s.radius * 0.06)  # `radius` sds each way
    on_ellipse(1e-4, 1e-4, s.min_velocity_step, s.min_pitch_step)  # sure: still tell-apart far
    on_ellipse(5.0, None, s.max_velocity_step, s.radius * s.unknown_pitch_sd)  # capped; unknown: default


def test_candidates_at_a_bound_fold_back_inside():
    out = next_candidates(_belief(v=0.5, p=-0.3, probs=(1.0, 0.0, 0.0), sd_v=0.2, sd_p=0.1), 6, seed=2)
    assert len({o for o, _ in out}) == 6
    assert all(o.velocity <= 0.5 and o.pitch >= -0.3 for o, _ in out)
    assert any(o.velocity < 0.45 for o, _ in out[1:])


def test_belief_from_what_the_app_stores():
    raw = Omega(0.1, -0.05, 0.2, 0.7, 0.1)
    belief = Belief.from_stored(raw, {"velocity": 0.05, "pitch": None, "trot": 0.4})
    assert belief.omega == Omega.make(0.1, -0.05, "pace")
    assert belief.gait_probabilities == pytest.approx((0.2, 0.7, 0.1))
    assert belief.velocity_sd == 0.05 and belief.pitch_sd is None
    flat = Belief.from_stored(Omega(0.1, 0.0, 0.0, 0.0, 0.0), {"velocity": math.inf})
    assert flat.gait_probabilities == pytest.approx((1 / 3,) * 3) and flat.velocity_sd is None


def test_belief_prefers_the_learners_gait_probabilities_where_stored():
    raw = Omega(0.1, -0.05, 0.6, 0.3, 0.1)  # weights say trot; the stored P(gait) says pace
    belief = Belief.from_stored(raw, {"velocity": 0.05, "pitch": 0.02},
                                {"trot": 0.2, "pace": 0.7, "bound": 0.1})
    assert belief.omega == Omega.make(0.1, -0.05, "pace")
    assert belief.gait_probabilities == pytest.approx((0.2, 0.7, 0.1))
    assert Belief.from_stored(raw, {}, None).omega.gait == "trot"


def test_at_most_max_gait_alternatives_other_gaits():
    belief = _belief(probs=(0.5, 0.3, 0.2))
    wide = RefineSettings(min_gait_probability=0.1, max_gait_alternatives=2)
    two = [o.gait for o, _ in next_candidates(belief, 5, seed=0, settings=wide)]
    one = [o.gait for o, _ in next_candidates(belief, 5, seed=0)]  # default: the runner-up only
    assert two[:3] == ["trot", "pace", "bound"] and two[3:] == ["trot", "trot"]
    assert one[:2] == ["trot", "pace"] and one[2:] == ["trot"] * 3  # the runner-up only


def test_every_gait_not_shown_yet_gets_a_probe_at_the_learned_speed_and_pitch():
    sure = _belief(v=0.4, probs=(0.98, 0.01, 0.01))  # the prior's belief alone: no evidence
    out = [o for o, _ in next_candidates(sure, 4, seed=0, seen_gaits={"trot"})]
    assert out[:3] == [Omega.make(0.4, 0.1, "trot"), Omega.make(0.4, 0.1, "pace"),
                       Omega.make(0.25, 0.1, "bound")]  # the bound as fast as its envelope goes
    assert out[3].gait == "trot"  # one slot still explores speed and pitch
    # a gait shown and ranked low is ruled out by that ranking: no probe of it
    out = [o.gait for o, _ in next_candidates(sure, 4, seed=0, seen_gaits={"trot", "pace"})]
    assert out == ["trot", "bound", "trot", "trot"]
    # fewer slots than unseen gaits: the probes take them all
    two = next_candidates(sure, 2, seed=0, seen_gaits={"trot"})
    assert [o.gait for o, _ in two] == ["pace", "bound"]
    off = RefineSettings(probe_unseen_gaits=False)
    assert next_candidates(sure, 4, seed=0, settings=off, seen_gaits={"trot"}) == next_candidates(sure, 4, seed=0)
