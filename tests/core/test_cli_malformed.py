"""The CLI's malformed-input table: each bad input ends in one line naming the problem, exit
code 2, no traceback, and nothing computed or written before the check (issue 11's review).

Runs `main(argv)` in-process (an uncaught exception fails the test with its traceback); the
trajectories are real rollouts, then damaged one key at a time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaitpref.cli.main import main

UNWRITABLE = "/sys/gaitpref-test-out"  # sysfs refuses mkdir, even to root


@pytest.fixture(scope="module")
def rollouts(tmp_path_factory) -> dict[str, Path]:
    """Two real 1.5 s rollouts, and copies of the first with one key damaged."""
    from gaitpref.rollout import RolloutSpec, rollout_batch, write_rollout
    from gaitpref.task.omega import Omega

    root = tmp_path_factory.mktemp("rollouts")
    omegas = [Omega.make(0.2, 0.0, "trot"), Omega.make(-0.1, 0.1, "pace")]
    records = rollout_batch(omegas, RolloutSpec(seconds=1.5))
    dirs = {}
    for name, record, omega in zip("ab", records, omegas):
        write_rollout(record, root / name, video=False, omega=omega)
        dirs[name] = root / name
    good = dict(np.load(dirs["a"] / "trajectory.npz"))
    T = len(good["time"])

    def damaged(name: str, **changes) -> None:
        record = {**good, **changes}
        (root / name).mkdir()
        np.savez(root / name / "trajectory.npz", **record)
        dirs[name] = root / name

    fv = good["forward_velocity"].copy()
    fv[5] = np.nan
    damaged("nan_features", forward_velocity=fv)
    torque = good["torque"].copy()
    torque[3, 2] = np.inf
    damaged("inf_features", torque=torque)
    damaged("nan_omega", omega=np.array([np.nan, 0, 1, 0, 0]))
    damaged("short_omega", omega=np.array([0.2, 0.0, 1.0]))
    damaged("big_omega", omega=np.full(5, 9.0))
    damaged("dt_negative", dt=np.array(-0.02))
    damaged("dt_pair", dt=np.array([0.02, 0.02]))
    damaged("dt_text", dt=np.array("fast"))
    damaged("contacts_shape", contacts=good["contacts"][:, :3])
    contacts = good["contacts"].astype(float)
    contacts[0, 0] = 2.0
    damaged("contacts_values", contacts=contacts)
    damaged("time_backwards", time=good["time"][::-1].copy())
    damaged("time_shape", time=np.stack([good["time"]] * 2, axis=1))
    damaged("time_text", time=np.array(["t"] * T))
    return dirs


def _tasks(tmp: Path) -> dict[str, Path]:
    (tmp / "tasks_dir").mkdir()
    (tmp / "latin1.toml").write_bytes(
        '[[task]]\nname = "caf\xe9"\ndescription = "a dog"\nomega = [0, 0, 1, 0, 0]\n'.encode("latin-1"))
    (tmp / "a_file").write_text("keep me\n")
    from gaitpref.policies.pupper import PupperNet, save_pupper_checkpoint

    save_pupper_checkpoint(tmp / "policy.pt", PupperNet(hidden=(8,)), {"train_steps": 0})  # an untrained net
    return {"tasks_dir": tmp / "tasks_dir", "latin1": tmp / "latin1.toml", "file": tmp / "a_file",
            "ckpt": tmp / "policy.pt"}


LEARN = ["learn", "--rollouts"]
OK = "0.2,0,1,0,0"
# id, argv ({name} = a rollout dir or a file from _tasks, {tmp} = the test's folder), a fragment
# of the message ({T}: the rollouts' steps), and paths (under {tmp}) that must not exist after
CASES = [
    ("rollout-seed", ["rollout", "--omega", OK, "--seed=-1", "--out", "{tmp}/o"],
     "--seed: expected a non-negative integer, got '-1'", ["o"]),
    ("rollout-no-gait", ["rollout", "--omega", "0.1,0,0,0,0", "--out", "{tmp}/o"],
     "omega 0.1,0,0,0,0 has no gait", ["o"]),
    ("rollout-nan-omega", ["rollout", "--omega", "nan,0,1,0,0", "--out", "{tmp}/o"],
     "must be a finite number", ["o"]),
    ("rollout-out-file", ["rollout", "--omega", OK, "--out", "{file}"],
     "--out {file} exists and is not a folder", []),
    ("rollout-out-under-file", ["rollout", "--omega", OK, "--out", "{file}/o"],
     "--out {file}/o cannot be written", []),
    ("rollout-out-unwritable", ["rollout", "--omega", OK, "--out", UNWRITABLE],
     f"--out {UNWRITABLE} cannot be written", []),
    ("learn-nan-features", LEARN + ["{a}", "{nan_features}", "--ranking", "0,1"],
     "forward_velocity is not finite", []),
    ("learn-inf-features", LEARN + ["{a}", "{inf_features}", "--ranking", "0,1"],
     "torque is not finite", []),
    ("learn-nan-omega", LEARN + ["{a}", "{nan_omega}", "--ranking", "0,1"],
     "omega velocity must be a finite number", []),
    ("learn-short-omega", LEARN + ["{a}", "{short_omega}", "--ranking", "0,1"],
     "omega needs 5 numbers", []),
    ("learn-big-omega", LEARN + ["{a}", "{big_omega}", "--ranking", "0,1"],
     "omega velocity=9 is outside [-0.5, 0.5]", []),
    ("learn-dt-negative", LEARN + ["{a}", "{dt_negative}", "--ranking", "0,1"],
     "dt must be one positive number of seconds", []),
    ("learn-dt-pair", LEARN + ["{a}", "{dt_pair}", "--ranking", "0,1"],
     "dt must be one positive number of seconds", []),
    ("learn-dt-text", LEARN + ["{a}", "{dt_text}", "--ranking", "0,1"],
     "dt is not numeric", []),
    ("learn-contacts-shape", LEARN + ["{a}", "{contacts_shape}", "--ranking", "0,1"],
     "contacts has shape ({T}, 3), expected (T, 4)", []),
    ("learn-contacts-values", LEARN + ["{a}", "{contacts_values}", "--ranking", "0,1"],
     "contacts must be 0 or 1", []),
    ("learn-time-backwards", LEARN + ["{a}", "{time_backwards}", "--ranking", "0,1"],
     "time must increase", []),
    ("learn-time-shape", LEARN + ["{a}", "{time_shape}", "--ranking", "0,1"],
     "time has shape ({T}, 2), expected (T,)", []),
    ("learn-time-text", LEARN + ["{a}", "{time_text}", "--ranking", "0,1"],
     "time is not numeric", []),
    ("learn-rollout-out-file", LEARN + ["{a}", "{b}", "--ranking", "0,1", "--rollout-out", "{file}"],
     "--rollout-out {file} exists and is not a folder", []),
    ("learn-rollout-out-unwritable",
     LEARN + ["{a}", "{b}", "--ranking", "0,1", "--rollout-out", UNWRITABLE],
     f"--rollout-out {UNWRITABLE} cannot be written", []),
    ("learn-seed", LEARN + ["{a}", "{b}", "--ranking", "0,1", "--seed", "-3"],
     "--seed: expected a non-negative integer", []),
    ("study-tasks-dir", ["study", "--tasks", "{tasks_dir}", "--out", "{tmp}/s"],
     "cannot read tasks file", ["s"]),
    ("study-tasks-latin1", ["study", "--tasks", "{latin1}", "--out", "{tmp}/s"],
     "is not UTF-8 text", ["s"]),
    ("study-rationality-nan", ["study", "--rationality", "nan", "--n", "4", "--seeds", "1",
                               "--out", "{tmp}/s"], "rationality must be positive", ["s"]),
    ("study-prior-setting", ["study", "--prior-setting", "gait_cover=some", "--out", "{tmp}/s"],
     "gait_cover must be plausible, all or last", ["s"]),
    ("study-refine-setting", ["study", "--refine-setting", "wide=2", "--out", "{tmp}/s"],
     "'wide' is not a setting", ["s"]),
    ("study-learn-setting", ["study", "--learn-setting", "likelihood=ranked", "--out", "{tmp}/s"],
     "likelihood 'ranked' unknown", ["s"]),
    ("study-learn-setting-tuple", ["study", "--learn-setting", "temperatures=0.1", "--out", "{tmp}/s"],
     "temperatures takes a tuple", ["s"]),
    ("study-out-file", ["study", "--n", "4", "--seeds", "1", "--out", "{file}"],
     "--out {file} exists and is not a folder", []),
    ("study-out-unwritable", ["study", "--n", "4", "--seeds", "1", "--out", UNWRITABLE],
     f"--out {UNWRITABLE} cannot be written", []),
    ("export-out-unwritable", ["export", "{ckpt}", "--format", "pupper", "--out",
                               UNWRITABLE + "/policies"], "cannot be written", []),
    ("export-out-file", ["export", "{ckpt}", "--format", "pupper", "--out", "{file}"],
     "--out {file} exists and is not a folder", []),
    ("export-out-under-file", ["export", "{ckpt}", "--format", "pupper", "--out",
                               "{file}/policies"], "cannot be written", []),
    ("export-no-checkpoint", ["export", "{tmp}/none.pt", "--format", "pupper", "--out", "{tmp}/e"],
     "none.pt", ["e"]),
    ("candidates-not-utf8", ["candidates", "a dog \udcff", "--backend", "random"],
     "the description is not valid UTF-8 text", []),
]


@pytest.mark.parametrize("argv,fragment,absent", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_input_is_one_line_exit_2_and_nothing_done(rollouts, tmp_path, capsys, argv,
                                                             fragment, absent):
    names = {**{k: str(v) for k, v in rollouts.items()},
             **{k: str(v) for k, v in _tasks(tmp_path).items()}, "tmp": str(tmp_path),
             "T": str(len(np.load(rollouts["a"] / "trajectory.npz")["time"]))}
    argv = [a.format(**names) for a in argv]
    fragment = fragment.format(**names)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert code == 2, out.err
    assert len(lines) == 1 and "Traceback" not in out.err, out.err
    assert lines[0].startswith(f"gaitpref {argv[0]}: error: ") and fragment in lines[0], lines[0]
    assert out.out == ""  # nothing computed: no result printed
    for name in absent:
        assert not (tmp_path / name).exists(), f"{name} was written before the check"
    assert (tmp_path / "a_file").read_text() == "keep me\n"


def test_a_non_utf8_description_in_a_fresh_process(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "candidates",
                           b"a dog \xff", "--backend", "random"],
                          capture_output=True, timeout=120)
    err = proc.stderr.decode("utf-8", "replace").strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1, proc.stderr
    assert "not valid UTF-8" in err[0] and proc.stdout == b""
