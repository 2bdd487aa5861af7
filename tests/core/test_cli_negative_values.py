"""Values that start with a minus (a negative omega, a comma list) are taken as values by every
flag that takes one, with a space as with '=' (gaitpref.cli.main.Parser)."""

import json
import subprocess
import sys

import pytest

from gaitpref.cli.main import build_parser

CLI = [sys.executable, "-m", "gaitpref.cli.main"]

# command, the flag's argv before and after the value, the attribute, the value, what it parses to
FLAGS = [
    (["rollout", "--out", "x"], "--omega", "omega", "-0.2,-0.1,1,0,0", "-0.2,-0.1,1,0,0"),
    (["rollout", "--out", "x"], "--omega", "omega", "-.2 -0.1 1 0 0", "-.2 -0.1 1 0 0"),
    (["rollout", "--out", "x"], "--omega", "omega", "-1e-1,0,0,1,0", "-1e-1,0,0,1,0"),
    (["rollout", "--out", "x"], "--omega", "omega", "-inf,0,1,0,0", "-inf,0,1,0,0"),
    (["learn", "--rollouts", "a", "b"], "--ranking", "ranking", "-1,0", "-1,0"),
    (["learn", "--rollouts", "a", "b"], "--ranking", "ranking", "-1=0", "-1=0"),
    (["study", "--out", "x"], "--n", "n", "-4,8", (-4, 8)),
    (["rollout", "--omega", "0,0,1,0,0", "--out", "x"], "--seconds", "seconds", "-1", -1.0),
]


@pytest.mark.parametrize("joined", [False, True], ids=["space", "equals"])
@pytest.mark.parametrize("before,flag,attr,value,parsed", FLAGS,
                         ids=[f"{f[0][0]}{f[1]}={f[3]}" for f in FLAGS])
def test_a_value_starting_with_a_minus_reaches_the_flag(before, flag, attr, value, parsed, joined):
    argv = before + ([f"{flag}={value}"] if joined else [flag, value])
    assert getattr(build_parser().parse_args(argv), attr) == parsed


def test_rollout_of_a_negative_omega_as_typed(tmp_path):
    out = tmp_path / "back"
    proc = subprocess.run(CLI + ["rollout", "--omega", "-0.2,-0.1,1,0,0", "--seconds", "1.5",
                                 "--no-video", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["omega"] == [-0.2, -0.1, 1.0, 0.0, 0.0]


@pytest.mark.parametrize("argv,fragment", [
    (["learn", "--rollouts", "a", "b", "--ranking", "-1,0"], "ranking"),
    (["study", "--n", "-4,8", "--out", "{tmp}/s"], "--n values must be between 2 and 12"),
    (["rollout", "--omega", "-0.7,0,1,0,0", "--out", "{tmp}/r"], "velocity=-0.7 is outside"),
])
def test_a_negative_value_that_is_out_of_range_is_named_by_the_validation(tmp_path, argv, fragment):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    proc = subprocess.run(CLI + argv, capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert fragment in lines[0] and "expected one argument" not in lines[0]
    assert not (tmp_path / "s").exists() and not (tmp_path / "r").exists()
