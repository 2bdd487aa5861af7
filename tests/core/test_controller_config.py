"""ControllerConfig is validated, resolves its per-gait settings into one table, and each of
its settings is documented in docs/controller.md (the page its field comments link to)."""

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from gaitpref.errors import ConfigError
from gaitpref.policies.controller import ControllerConfig, GaitController
from gaitpref.robot import model as robot

DOC = Path(__file__).resolve().parents[2] / "docs" / "controller.md"


@pytest.mark.parametrize("changes", [{"lift": float("nan")}, {"sway": (0.1, 0.2)}, {"height": True},
                                     {"drive_force": "8"}, {"ramp_s": 0.0}, {"ramp_s": (0.5, 0.5, 0.5)}])
def test_bad_settings_are_refused_by_name(changes):
    config = dataclasses.replace(ControllerConfig(), **changes)
    with pytest.raises(ConfigError, match=next(iter(changes))):
        GaitController(config)


def test_settings_resolve_per_robot_from_one_table():
    config = dataclasses.replace(ControllerConfig(), lift=0.03, sway=(0.0, 0.4, 0.5))
    s = GaitController(config).settings(np.array([2, 0, 1, 2]))
    np.testing.assert_array_equal(s.lift, [0.03] * 4)
    np.testing.assert_array_equal(s.sway, [0.5, 0.0, 0.4, 0.5])
    assert not hasattr(s, "ramp_s")  # one value for every robot, read from the config


def test_every_setting_has_its_section_in_the_doc():
    sections = set(re.findall(r"^### (\w+)$", DOC.read_text(), flags=re.M))
    assert {f.name for f in dataclasses.fields(ControllerConfig)} <= sections


def test_gravity_is_the_model_s():
    assert robot.load_model().opt.gravity[2] == -robot.GRAVITY
