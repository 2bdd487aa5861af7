"""The words the page shows: a refine candidate's relation to the last result, and how sure
the learned result is (gaitpref.app.views), plus the learner's gait probabilities as the app
takes them (gaitpref.app.pipeline)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from gaitpref.app.pipeline import gait_probabilities_of
from gaitpref.app.views import confidence, relation_words
from gaitpref.task.omega import Omega

LAST = Omega.make(0.20, 0.10, "trot")


@pytest.mark.parametrize("omega,words", [
    (LAST, "your last result"),
    (Omega.make(0.205, 0.10, "trot"), "almost your last result"),
    (Omega.make(0.25, 0.10, "trot"), "a bit faster"),
    (Omega.make(0.35, 0.10, "trot"), "faster"),
    (Omega.make(0.15, 0.10, "trot"), "a bit slower"),
    (Omega.make(0.20, 0.10 - math.radians(4), "trot"), "head a bit lower"),
    (Omega.make(0.20, 0.10 + math.radians(10), "trot"), "head higher"),
    (Omega.make(0.20, 0.10, "pace"), "pacing instead"),
    (Omega.make(0.30, -0.05, "bound"), "faster, head lower, bounding instead"),
    (Omega.make(-0.20, 0.10, "trot"), "backward instead"),
    (Omega.make(0.0, 0.10, "trot"), "standing instead"),
    # backward: faster means a larger speed backward
    (Omega.make(-0.40, 0.10, "trot"), "backward instead"),
])
def test_relation_to_the_last_result(omega, words):
    assert relation_words(omega, LAST) == words


def test_relation_is_of_the_deployed_gait():
    # a raw omega (weights, not one-hot) runs its largest gait: that is what is compared
    raw_last = Omega(0.2, 0.1, 0.6, 0.4, 0.0)
    assert relation_words(Omega.make(0.2, 0.1, "trot"), raw_last) == "your last result"
    back = Omega.make(-0.2, 0.0, "trot")
    assert relation_words(Omega.make(-0.35, 0.0, "trot"), back) == "faster backward"
    assert relation_words(Omega.make(-0.23, 0.0, "trot"), back) == "a bit faster backward"
    assert relation_words(Omega.make(-0.1, 0.0, "trot"), back) == "slower backward"


@pytest.mark.parametrize("omega,words", [
    # from standing, faster alone would say nothing of the way: the two cards
    (Omega.make(-0.24, 0.1, "trot"), "backward instead of standing, head a bit higher"),
    (Omega.make(0.19, 0.1, "trot"), "forward instead of standing, head a bit higher"),
    (Omega.make(0.07, 0.05, "trot"), "slowly forward instead of standing"),
])
def test_relation_to_a_standing_result_names_the_way(omega, words):
    assert relation_words(omega, Omega.make(0.03, 0.05, "trot")) == words


def test_a_speed_spread_across_zero_is_never_sure():
    """0.05 +- 0.27 m/s includes going backward: the words say so, whatever the width."""
    out = confidence(Omega.make(0.05, 0.0, "trot"), {"velocity": 0.27, "pitch": 0.03}, None)
    speed = out["items"][0]
    assert speed["level"] == "unsure" and speed["certainty"] <= 0.3
    assert "backward" in speed["spread"] and "unsure about the speed" in out["summary"]
    clear = confidence(Omega.make(0.30, 0.0, "trot"), {"velocity": 0.1, "pitch": 0.03}, None)
    assert clear["items"][0]["level"] != "unsure" and "may" not in clear["items"][0]["spread"]


def test_confidence_grows_with_certainty_and_reads_right():
    omega = Omega(0.29, 0.2, 0.8, 0.2, 0.0)
    wide = confidence(omega, {"velocity": 0.48, "pitch": 0.03}, None)
    speed, head, gait = wide["items"]
    assert [i["name"] for i in wide["items"]] == ["speed", "head angle", "gait"]
    # +-0.48 m/s spans nearly the whole range: unsure; +-2 degrees: sure
    assert speed["level"] == "unsure" and speed["certainty"] < 0.1
    assert head["level"] == "sure" and head["certainty"] > 0.85
    assert wide["summary"].startswith("Sure about the head angle") and "unsure about the speed" in wide["summary"]
    narrow = confidence(omega, {"velocity": 0.05, "pitch": 0.03}, None)
    assert narrow["items"][0]["certainty"] > speed["certainty"]  # a smaller spread: a longer bar
    # no gait probabilities: the weights' margin, said without a percentage
    assert gait["probability"] is None and gait["certainty"] == pytest.approx(0.6)
    assert "%" not in gait["spread"] and "over a pace" in gait["spread"]
    # a flat fit says so and counts as unsure
    flat = confidence(omega, {"velocity": None, "pitch": 0.03}, None)
    assert flat["items"][0]["certainty"] == 0 and "says little" in flat["items"][0]["spread"]


def test_confidence_with_gait_probabilities():
    omega = Omega(0.29, 0.2, 0.8, 0.2, 0.0)
    out = confidence(omega, {"velocity": 0.05, "pitch": 0.03}, {"trot": 0.8, "pace": 0.15, "bound": 0.05})
    gait = out["items"][2]
    assert gait["probability"] == 0.8 and gait["certainty"] == pytest.approx(0.7) and gait["level"] == "sure"
    assert gait["spread"] == "80 % likely, else pacing at 15 %"
    # one sentence, no brackets inside brackets (the page puts the spread in brackets)
    assert out["summary"].endswith(" Most likely trotting (80 %), else pacing (15 %).")
    assert "(" not in gait["spread"]
    lone = confidence(omega, {"velocity": 0.05, "pitch": 0.03}, {"trot": 0.95, "pace": 0.03, "bound": 0.02})
    assert lone["items"][2]["spread"] == "95 % likely" and lone["summary"].endswith("trotting (95 %).")


@pytest.mark.parametrize("raw,expected", [
    (None, None),
    ({"trot": 0.7, "pace": 0.2, "bound": 0.1}, {"trot": 0.7, "pace": 0.2, "bound": 0.1}),
    ((0.1, 0.6, 0.3), {"trot": 0.1, "pace": 0.6, "bound": 0.3}),  # GAITS order
    ({"trot": 0.7}, None),  # incomplete
    ((0.5, float("nan"), 0.5), None),
    ("trot", None),
])
def test_gait_probabilities_from_a_learner_result(raw, expected):
    assert gait_probabilities_of(SimpleNamespace(gait_probabilities=raw)) == expected
    assert gait_probabilities_of(SimpleNamespace()) is None  # a learner without them


@pytest.mark.parametrize("p_best,level", [(0.49, "unsure"), (0.65, "fairly sure"), (0.85, "sure")])
def test_gait_confidence_counts_from_chance_not_from_zero(p_best, level):
    """Three gaits: 49 % for the most probable is barely above a guess (33 %), not "fairly sure"."""
    rest = (1.0 - p_best) / 2
    out = confidence(Omega(0.2, 0.0, 1.0, 0.0, 0.0), {"velocity": 0.05, "pitch": 0.03},
                     {"trot": p_best, "pace": rest, "bound": rest})
    assert out["items"][2]["level"] == level
