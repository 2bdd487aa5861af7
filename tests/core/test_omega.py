import math

import numpy as np
import pytest

from gaitpref.errors import OmegaError
from gaitpref.task.omega import Omega, describe


def test_parse_and_views():
    o = Omega.parse("0.25,0.15,1,0,0")
    assert o.to_list() == [0.25, 0.15, 1.0, 0.0, 0.0]
    assert o.gait == "trot" and o.is_deployed()
    assert Omega.parse("0.1 -0.2 0 0.3 0.9").gait == "bound"


@pytest.mark.parametrize("text,fragment", [
    ("0.25,0.15,1,0", "needs 5 numbers"),
    ("0.25,0.15,1,0,0,0", "needs 5 numbers"),
    ("0.25,nan,1,0,0", "finite"),
    ("0.25,inf,1,0,0", "finite"),
    ("0.6,0,1,0,0", "velocity=0.6 is outside"),
    ("0,-0.31,1,0,0", "pitch=-0.31 is outside"),
    ("0,0,1.2,0,0", "trot=1.2 is outside"),
    ("0,0,-0.1,0,0", "trot=-0.1 is outside"),
    ("a,0,1,0,0", "not a number"),
    ("", "empty"),
])
def test_bad_input_names_the_problem(text, fragment):
    with pytest.raises(OmegaError, match=fragment):
        Omega.parse(text)


def test_deployment_projection_is_argmax_one_hot():
    raw = Omega(0.1, -0.2, 0.4, 0.7, 0.2)
    dep = raw.deployed()
    assert dep.to_list() == [0.1, -0.2, 0.0, 1.0, 0.0]
    assert not raw.is_deployed()
    assert np.allclose(raw.gait_weights, [0.4, 0.7, 0.2])


def test_describe_in_plain_words():
    text = describe(Omega.make(-0.3, 0.2, "pace"))
    assert "backward" in text and "head up" in text and "pacing" in text
    assert "standing" in describe(Omega.make(0.0, 0.0, "trot"))


def test_clipped_is_for_our_own_numbers():
    assert Omega.clipped([0.7, -0.5, 2, -1, 0.5]).to_list() == [0.5, -0.3, 1.0, 0.0, 0.5]
    with pytest.raises(OmegaError):
        Omega.clipped([math.nan] * 5)
