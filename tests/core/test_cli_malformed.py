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

from gaitpref.cli.main import COMMANDS, main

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


# issue 20: every malformed invocation a probe from outside found, and more of each kind ---------
# Each is one line naming the problem, exit 2, no traceback, nothing printed on stdout, and no
# hang (a watchdog alarm fails a case that blocks, e.g. on a FIFO opened where a file belongs).
HANG_S = 60


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang(f"the command blocked for {HANG_S} s")


def _policy_doc(**changes) -> dict:
    """A valid robot policy JSON (one frame in, 12 tanh outputs), with `changes`."""
    from gaitpref.robot import model as robot

    lower, upper = robot.joint_limits()
    doc = {"in_shape": [None, 36], "observation_history": 1, "use_imu": True,
           "layers": [{"type": "dense", "activation": "tanh", "shape": [None, 12],
                       "weights": [[[0.01] * 12] * 36, [0.0] * 12]}],
           "kp": 5.0, "kd": 0.25, "action_scale": 0.75, "default_joint_pos": robot.DEFAULT_POSE.tolist(),
           "joint_lower_limits": lower.tolist(), "joint_upper_limits": upper.tolist()}
    doc.update(changes)
    return doc


class _Evil:
    """A pickle that runs a command when unpickled (torch.load(weights_only=False) does)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def bad_inputs(rollouts, tmp_path_factory) -> dict[str, Path | str]:
    """The malformed inputs of the issue-20 table, made once: cases only read them (their
    outputs go to each test's own folder)."""
    return _files(tmp_path_factory.mktemp("bad-inputs"), rollouts)


def _files(tmp: Path, rollouts: dict[str, Path]) -> dict[str, Path | str]:
    import json
    import os

    import torch

    from gaitpref.policies.pupper import CHECKPOINT_FORMAT, PupperNet, save_pupper_checkpoint

    out: dict[str, Path | str] = {}

    def write(name: str, data: str | bytes) -> None:
        path = tmp / name
        path.write_bytes(data if isinstance(data, bytes) else data.encode())
        out[name.replace(".", "_")] = path

    os.mkfifo(tmp / "fifo")
    out["fifo"] = tmp / "fifo"
    out["long"] = str(tmp / ("n" * 300))  # one name over NAME_MAX (255)
    out["deep"] = str(tmp / "/".join(["d" * 200] * 30))  # a path over PATH_MAX (4096)
    write("deep.toml", "a = " + "[" * 5000 + "]" * 5000 + "\n")
    write("deep.json", "[" * 10000 + "]" * 10000)
    write("deep_policy.json", '{"in_shape": [null, 36], "layers": ' + "[" * 10000 + "]" * 10000 + "}")
    write("latin1_config.toml", "[language]\nmodel = 'caf\xe9'\n".encode("latin-1"))
    write("binary.toml", bytes(range(256)))
    write("unknown.toml", "[language]\nflavour = 'sweet'\n")
    write("badtype.toml", "[language]\ntimeout_s = 'soon'\n")
    write("notable.toml", "language = 5\n")
    write("train_nan.toml", "[env]\npush_speed = nan\n")
    write("train_inf.toml", "[ppo]\nlearning_rate = inf\n")
    write("train_save0.toml", "save_interval = 0\n")
    write("train_threads0.toml", "torch_threads = 0\n")
    write("train_hidden0.toml", "[policy]\nhidden = [0, 8]\n")
    write("train_lr0.toml", "[dagger]\nlearning_rate = 0.0\n")
    write("train_negative.toml", "[env]\nfall_penalty = -1.0\n")
    write("train_algo.toml", "algorithm = 'evolution'\n")
    write("train_unknown.toml", "[env]\nwings = 2\n")
    write("train_section.toml", "env = 3\n")
    write("train_batches.toml", "num_envs = 3\nalgorithm = 'ppo'\n[ppo]\nnum_steps_per_env = 3\n")
    write("study_n.toml", "[study]\nn = 42\n")
    write("study_tasks.toml", "[study]\ntasks = [1, 2]\n")
    write("tasks_nan.toml", '[[task]]\nname = "a"\ndescription = "a dog"\nomega = [nan, 0, 1, 0, 0]\n')
    write("tasks_short.toml", '[[task]]\nname = "a"\ndescription = "a dog"\nomega = [0, 0]\n')
    write("tasks_none.toml", "title = 'no tasks'\n")
    write("text.pt", "not a checkpoint\n")
    write("nan_policy.json", '{"in_shape": [null, 36], "kp": NaN}')
    write("junk.json", "{ this is not json")
    write("latin1.json", '{"in_shape": "caf\xe9"}'.encode("latin-1"))
    write("list.json", "[1, 2, 3]")
    for name, changes in {"neg_kp": {"kp": -5.0}, "neg_kd": {"kd": -0.25}, "bool_kp": {"kp": True},
                          "history": {"observation_history": 2},
                          "limits": {"joint_lower_limits": [1.0] * 12, "joint_upper_limits": [0.0] * 12},
                          "activation": {"layers": [{"type": "dense", "activation": "swish",
                                                     "shape": [None, 12], "weights": [[], []]}]}}.items():
        write(f"policy_{name}.json", json.dumps(_policy_doc(**changes)))
    (tmp / "empty_dir").mkdir()
    out["empty_dir"] = tmp / "empty_dir"
    net = PupperNet(hidden=(8,))
    good = tmp / "good.pt"
    save_pupper_checkpoint(good, net, {"train_steps": 0})
    raw = good.read_bytes()
    write("truncated.pt", raw[: len(raw) // 2])
    marker = tmp / "PWNED"
    out["marker"] = marker
    torch.save({"format": CHECKPOINT_FORMAT, "net": net.describe(), "evil": _Evil(marker)}, tmp / "evil.pt")
    out["evil_pt"] = tmp / "evil.pt"
    state = {k: v.clone() for k, v in net.state_dict().items()}
    for name, payload in {
        "nokeys": {"format": CHECKPOINT_FORMAT},
        "foreign": {"format": "someone-else/3", "weights": torch.zeros(3)},
        "nostate": {"format": CHECKPOINT_FORMAT, "net": net.describe(), "meta": {}},
        "huge": {"format": CHECKPOINT_FORMAT, "net": {**net.describe(), "hidden": [10**9]},
                 "state_dict": state, "meta": {}},
        "mismatch": {"format": CHECKPOINT_FORMAT, "net": {**net.describe(), "hidden": [16]},
                     "state_dict": state, "meta": {}},
        "badtrain": {"format": CHECKPOINT_FORMAT, "net": net.describe(), "state_dict": state,
                     "meta": {}, "train": {"iteration": "many"}},
        "list": [1, 2, 3],
    }.items():
        torch.save(payload, tmp / f"{name}.pt")
        out[f"{name}_pt"] = tmp / f"{name}.pt"
    # a run directory whose latest.pt is a FIFO
    (tmp / "run").mkdir()
    os.mkfifo(tmp / "run" / "latest.pt")
    out["fifo_run"] = tmp / "run"
    # a study database: one completed trial, one whose ratings were damaged
    from gaitpref.app.store import Store

    for name, ratings in (("study_db", {"LGPL": 7, "PL": 3, "L2R": 2, "L2RF": 1}),
                          ("study_bad_db", {"LGPL": "seven"})):
        store = Store(tmp / f"{name}.sqlite3")
        store.add_trial("t1", "p1", "a dog", "s1", "s2", ["LGPL", "PL"], [0, 0, 1, 0, 0], "h", {})
        store.set_ratings("t1", ratings, "LGPL")
        out[name] = tmp / f"{name}.sqlite3"
    write("text.sqlite3", "# my notes\n" * 20)
    # a rollout whose fell flag is NaN (a trajectory key the checks skipped)
    record = dict(np.load(rollouts["a"] / "trajectory.npz"))
    record["fell"] = np.array(np.nan)
    (tmp / "fell_nan").mkdir()
    np.savez(tmp / "fell_nan" / "trajectory.npz", **record)
    out["fell_nan"] = tmp / "fell_nan"
    (tmp / "fifo_rollout").mkdir()
    os.mkfifo(tmp / "fifo_rollout" / "trajectory.npz")
    out["fifo_rollout"] = tmp / "fifo_rollout"
    return out


RO = ["rollout", "--out", "{tmp}/o"]
LA = ["learn", "--rollouts", "{a}", "{b}"]
CA = ["candidates", "a dog"]
ST = ["study", "--n", "4", "--seeds", "1", "--out", "{tmp}/s"]
TR = ["train", "--out", "{tmp}/t"]
EV = ["eval-policy"]
EX = ["export", "--format", "pupper", "--out", "{tmp}/e"]
SV = ["serve", "--port", "0", "--data-dir", "{tmp}/data"]
# id, argv, a fragment of the one line, paths (under {tmp}) that must not exist after
CASES_20 = [
    # the command line itself
    ("no-such-command", ["fly"], "invalid choice: 'fly'", []),
    ("rollout-no-args", ["rollout"], "the following arguments are required", []),
    ("learn-no-ranking", ["learn", "--rollouts", "{a}"], "required: --ranking", []),
    # rollout
    ("rollout-omega-empty", RO + ["--omega", ""], "omega", ["o"]),
    ("rollout-omega-two", RO + ["--omega", "1,2"], "omega needs 5 numbers", ["o"]),
    ("rollout-omega-six", RO + ["--omega", "0.1,0,1,0,0,0"], "omega needs 5 numbers", ["o"]),
    ("rollout-omega-words", RO + ["--omega", "a,b,c,d,e"], "omega", ["o"]),
    ("rollout-omega-inf", RO + ["--omega", "inf,0,1,0,0"], "finite", ["o"]),
    ("rollout-omega-fast", RO + ["--omega", "0.9,0,1,0,0"], "outside [-0.5, 0.5]", ["o"]),
    ("rollout-omega-negative-gait", RO + ["--omega", "0,0,-1,0,0"], "omega", ["o"]),
    ("rollout-omega-nan-gait", RO + ["--omega", "0,0,nan,0,0"], "finite", ["o"]),
    ("rollout-omega-surrogate", RO + ["--omega", "0.1,0,1,0,0\udcff"], "not valid UTF-8", ["o"]),
    ("rollout-seconds-zero", RO + ["--omega", OK, "--seconds", "0"], "--seconds must be between", ["o"]),
    ("rollout-seconds-nan", RO + ["--omega", OK, "--seconds", "nan"], "--seconds must be between", ["o"]),
    ("rollout-seconds-inf", RO + ["--omega", OK, "--seconds", "inf"], "--seconds must be between", ["o"]),
    ("rollout-seconds-huge", RO + ["--omega", OK, "--seconds", "1e9"], "--seconds must be between", ["o"]),
    ("rollout-seconds-word", RO + ["--omega", OK, "--seconds", "ten"], "invalid float value", ["o"]),
    ("rollout-seed-word", RO + ["--omega", OK, "--seed", "x"], "--seed: expected a non-negative", ["o"]),
    ("rollout-seed-huge", RO + ["--omega", OK, "--seed", str(2**32)], "--seed: expected a non-negative", ["o"]),
    ("rollout-policy", RO + ["--omega", OK, "--policy", "dream"], "invalid choice: 'dream'", ["o"]),
    ("rollout-out-long-name", ["rollout", "--omega", OK, "--out", "{long}"], "cannot be written", []),
    ("rollout-out-long-path", ["rollout", "--omega", OK, "--out", "{deep}"], "cannot", []),
    ("rollout-out-fifo", ["rollout", "--omega", OK, "--out", "{fifo}"], "is not a folder", []),
    # learn
    ("learn-ranking-empty", LA + ["--ranking", ""], "ranking is empty", []),
    ("learn-ranking-repeat", LA + ["--ranking", "0,0"], "ranking", []),
    ("learn-ranking-range", LA + ["--ranking", "0,5"], "out of range", []),
    ("learn-ranking-words", LA + ["--ranking", "a,b"], "not a rollout index", []),
    ("learn-ranking-one", LA + ["--ranking", "0"], "ranking", []),
    ("learn-ranking-all-tied", LA + ["--ranking", "0=1"], "ties every rollout", []),
    ("learn-ranking-negative", LA + ["--ranking", "-1,0"], "negative", []),
    ("learn-k-zero", LA + ["--ranking", "0,1", "--k", "0"], "--k must be a positive integer", []),
    ("learn-k-long", LA + ["--ranking", "0,1", "--k", "100000"], "must be shorter than the trajectories", []),
    ("learn-stride-zero", LA + ["--ranking", "0,1", "--stride", "0"], "--stride must be a positive", []),
    ("learn-samples-zero", LA + ["--ranking", "0,1", "--samples", "0"], "--samples must be a positive", []),
    ("learn-samples-huge", LA + ["--ranking", "0,1", "--segments", "random", "--samples", "1000000000000"],
     "samples must be at most 65536", []),
    ("learn-segments", LA + ["--ranking", "0,1", "--segments", "some"], "invalid choice: 'some'", []),
    ("learn-likelihood", LA + ["--ranking", "0,1", "--likelihood", "xx"], "invalid choice: 'xx'", []),
    ("learn-temperature-word", LA + ["--ranking", "0,1", "--temperature", "warm"], "--temperature must be numbers", []),
    ("learn-temperature-nan", LA + ["--ranking", "0,1", "--temperature", "nan"], "temperatures must be", []),
    ("learn-temperature-zero", LA + ["--ranking", "0,1", "--temperature", "0"], "temperatures must be", []),
    ("learn-temperature-empty", LA + ["--ranking", "0,1", "--temperature", ","], "temperatures must be", []),
    ("learn-velocity-sd-nan", LA + ["--ranking", "0,1", "--velocity-prior-sd", "nan"], "velocity_prior_sd must be", []),
    ("learn-velocity-sd-zero", LA + ["--ranking", "0,1", "--velocity-prior-sd", "0"], "velocity_prior_sd must be", []),
    ("learn-pitch-sd-inf", LA + ["--ranking", "0,1", "--pitch-prior-sd", "inf"], "pitch_prior_sd must be", []),
    ("learn-gait-count-negative", LA + ["--ranking", "0,1", "--gait-prior-count", "-1"], "gait_prior_count must be", []),
    ("learn-gait-count-nan", LA + ["--ranking", "0,1", "--gait-prior-count", "nan"], "gait_prior_count must be", []),
    ("learn-seconds-nan", LA + ["--ranking", "0,1", "--seconds", "nan"], "--seconds must be between", []),
    ("learn-seconds-zero", LA + ["--ranking", "0,1", "--seconds", "0"], "--seconds must be between", []),
    ("learn-rollout-fifo", ["learn", "--rollouts", "{a}", "{fifo}", "--ranking", "0,1"], "not a regular file", []),
    ("learn-rollout-fifo-npz", ["learn", "--rollouts", "{a}", "{fifo_rollout}", "--ranking", "0,1"],
     "not a regular file", []),
    ("learn-rollout-long", ["learn", "--rollouts", "{a}", "{long}", "--ranking", "0,1"], "", []),
    ("learn-rollout-text", ["learn", "--rollouts", "{a}", "{file}", "--ranking", "0,1"], "cannot read trajectory", []),
    ("learn-rollout-missing", ["learn", "--rollouts", "{a}", "{tmp}/none", "--ranking", "0,1"], "does not exist", []),
    ("learn-rollout-empty-dir", ["learn", "--rollouts", "{a}", "{empty_dir}", "--ranking", "0,1"], "has no trajectory.npz", []),
    ("learn-fell-nan", ["learn", "--rollouts", "{a}", "{fell_nan}", "--ranking", "0,1"], "fell must be one flag", []),
    # candidates
    ("candidates-n-zero", CA + ["-n", "0", "--backend", "random"], "n", []),
    ("candidates-n-huge", CA + ["-n", "1000", "--backend", "random"], "n", []),
    ("candidates-n-word", CA + ["-n", "four"], "invalid int value", []),
    ("candidates-empty", ["candidates", "", "--backend", "random"], "the description is empty", []),
    ("candidates-blank", ["candidates", "   ", "--backend", "random"], "the description is empty", []),
    ("candidates-long", ["candidates", "dog " * 3000, "--backend", "random"], "characters; the limit is", []),
    ("candidates-backend", CA + ["--backend", "oracle"], "invalid choice: 'oracle'", []),
    ("candidates-url-scheme", CA + ["--backend", "openai", "--base-url", "ftp://example.org"], "must start with http", []),
    ("candidates-url-ipv6", CA + ["--backend", "openai", "--base-url", "http://[::1"], "not a valid URL", []),
    ("candidates-url-port", CA + ["--backend", "openai", "--base-url", "http://localhost:99999/v1"], "not a valid URL", []),
    ("candidates-url-space", CA + ["--backend", "openai", "--base-url", "http://local host/v1"], "not a valid URL", []),
    ("candidates-url-nohost", CA + ["--backend", "openai", "--base-url", "http:///v1"], "not a valid URL", []),
    ("candidates-url-words", CA + ["--backend", "openai", "--base-url", "my server"], "must start with http", []),
    ("candidates-url-long", CA + ["--backend", "openai", "--base-url", "http://h/" + "v" * 5000], "longer than", []),
    ("candidates-temperature-high", CA + ["--temperature", "5"], "temperature must be in [0, 2]", []),
    ("candidates-temperature-nan", CA + ["--temperature", "nan"], "temperature must be in [0, 2]", []),
    ("candidates-timeout-zero", CA + ["--timeout", "0"], "timeout_s must be in", []),
    ("candidates-timeout-nan", CA + ["--timeout", "nan"], "timeout_s must be in", []),
    ("candidates-timeout-inf", CA + ["--timeout", "inf"], "timeout_s must be in", []),
    ("candidates-retries-negative", CA + ["--max-retries", "-1"], "max_retries must be in", []),
    ("candidates-retries-huge", CA + ["--max-retries", "99"], "max_retries must be in", []),
    ("candidates-seed", CA + ["--seed", "-4"], "--seed: expected a non-negative", []),
    ("candidates-model-blank", CA + ["--backend", "openai", "--model", "  "], "model must not be empty", []),
    ("candidates-config-fifo", CA + ["--config", "{fifo}"], "not a regular file", []),
    ("candidates-config-deep", CA + ["--config", "{deep_toml}"], "nested too deeply", []),
    ("candidates-config-latin1", CA + ["--config", "{latin1_config_toml}"], "not UTF-8 text", []),
    ("candidates-config-binary", CA + ["--config", "{binary_toml}"], "not UTF-8 text", []),
    ("candidates-config-missing", CA + ["--config", "{tmp}/none.toml"], "does not exist", []),
    ("candidates-config-dir", CA + ["--config", "{empty_dir}"], "is a folder", []),
    ("candidates-config-long", CA + ["--config", "{long}"], "cannot read config file", []),
    ("candidates-config-unknown", CA + ["--config", "{unknown_toml}"], "unknown [language] keys: flavour", []),
    ("candidates-config-type", CA + ["--config", "{badtype_toml}"], "timeout_s='soon'", []),
    ("candidates-config-table", CA + ["--config", "{notable_toml}"], "[language] must be a table", []),
    # study (nothing runs: each is refused before the first rollout)
    ("study-tasks-fifo", ST + ["--tasks", "{fifo}"], "not a regular file", ["s"]),
    ("study-tasks-deep", ST + ["--tasks", "{deep_toml}"], "nested too deeply", ["s"]),
    ("study-tasks-missing", ST + ["--tasks", "{tmp}/none.toml"], "does not exist", ["s"]),
    ("study-tasks-long", ST + ["--tasks", "{long}"], "cannot read tasks file", ["s"]),
    ("study-tasks-nan", ST + ["--tasks", "{tasks_nan_toml}"], "finite", ["s"]),
    ("study-tasks-short", ST + ["--tasks", "{tasks_short_toml}"], "omega needs 5 numbers", ["s"]),
    ("study-tasks-none", ST + ["--tasks", "{tasks_none_toml}"], "has no [[task]] entries", ["s"]),
    ("study-methods-empty", ST + ["--methods", ","], "no methods given", ["s"]),
    ("study-methods-unknown", ST + ["--methods", "lgpl,magic"], "unknown methods magic", ["s"]),
    ("study-n-word", ["study", "--n", "four", "--out", "{tmp}/s"], "expected comma-separated integers", ["s"]),
    ("study-n-one", ["study", "--n", "1", "--out", "{tmp}/s"], "--n values must be between 2 and 12", ["s"]),
    ("study-n-huge", ["study", "--n", "100", "--out", "{tmp}/s"], "--n values must be between 2 and 12", ["s"]),
    ("study-seeds-zero", ["study", "--seeds", "0", "--out", "{tmp}/s"], "--seeds must be at least 1", ["s"]),
    ("study-noise-high", ST + ["--noise", "2"], "--noise is a mistake rate", ["s"]),
    ("study-noise-nan", ST + ["--noise", "nan"], "--noise is a mistake rate", ["s"]),
    ("study-rationality-inf", ST + ["--rationality", "inf"], "rationality must be positive and finite", ["s"]),
    ("study-rationality-zero", ST + ["--rationality", "0"], "rationality must be positive", ["s"]),
    ("study-seconds-zero", ST + ["--seconds", "0"], "--seconds must be in [0.5, 60]", ["s"]),
    ("study-seconds-nan", ST + ["--seconds", "nan"], "--seconds must be in [0.5, 60]", ["s"]),
    ("study-jobs-zero", ST + ["--jobs", "0"], "--jobs must be from 1 to 256", ["s"]),
    ("study-jobs-huge", ST + ["--jobs", "100000"], "--jobs must be from 1 to 256", ["s"]),
    ("study-setting-bare", ST + ["--prior-setting", "gait_cover"], "expected NAME=VALUE", ["s"]),
    ("study-setting-empty", ST + ["--refine-setting", "="], "expected NAME=VALUE", ["s"]),
    ("study-backend", ST + ["--backend", "random"], "invalid choice: 'random'", ["s"]),
    ("study-out-fifo", ["study", "--n", "4", "--seeds", "1", "--out", "{fifo}"], "is not a folder", []),
    ("study-out-long", ["study", "--n", "4", "--seeds", "1", "--out", "{long}"], "cannot be written", []),
    # report
    ("report-missing", ["report", "{tmp}/none.sqlite3"], "no database", []),
    ("report-fifo", ["report", "{fifo}"], "no database", []),
    ("report-dir", ["report", "{empty_dir}"], "no database", []),
    ("report-text", ["report", "{text_sqlite3}"], "has no user-study results", []),
    ("report-long", ["report", "{long}"], "", []),
    ("report-bad-ratings", ["report", "{study_bad_db}"], "holds malformed ratings", []),
    ("report-plot-dir", ["report", "{study_db}", "--plot", "{empty_dir}"], "is a folder", []),
    ("report-plot-unwritable", ["report", "{study_db}", "--plot", UNWRITABLE + "/r.png"], "cannot be written", []),
    ("report-plot-under-file", ["report", "{study_db}", "--plot", "{file}/r.png"], "cannot be written", []),
    ("report-plot-suffix", ["report", "{study_db}", "--plot", "{tmp}/report.txt"], "must end in .png", ["report.txt"]),
    ("report-plot-fifo", ["report", "{study_db}", "--plot", "{fifo}"], "not a regular file", []),
    ("report-plot-long", ["report", "{study_db}", "--plot", "{long}.png"], "cannot be written", []),
    # train (nothing trains: each is refused before the first step)
    ("train-steps-zero", TR + ["--steps", "0"], "--steps must be >= 1", ["t"]),
    ("train-envs-zero", TR + ["--envs", "0"], "--envs must be >= 1", ["t"]),
    ("train-steps-word", TR + ["--steps", "many"], "invalid int value", ["t"]),
    ("train-seed", TR + ["--seed", "-1"], "--seed: expected a non-negative", ["t"]),
    ("train-max-minutes-nan", TR + ["--max-minutes", "nan"], "--max-minutes must be a positive", ["t"]),
    ("train-max-minutes-inf", TR + ["--max-minutes", "inf"], "--max-minutes must be a positive", ["t"]),
    ("train-max-minutes-zero", TR + ["--max-minutes", "0"], "--max-minutes must be a positive", ["t"]),
    ("train-config-fifo", TR + ["--config", "{fifo}"], "not a regular file", ["t"]),
    ("train-config-deep", TR + ["--config", "{deep_toml}"], "nested too deeply", ["t"]),
    ("train-config-latin1", TR + ["--config", "{latin1_config_toml}"], "not UTF-8 text", ["t"]),
    ("train-config-dir", TR + ["--config", "{empty_dir}"], "is a folder", ["t"]),
    ("train-config-long", TR + ["--config", "{long}"], "cannot read config file", ["t"]),
    ("train-config-nan", TR + ["--config", "{train_nan_toml}"], "'env.push_speed' must be finite", ["t"]),
    ("train-config-inf", TR + ["--config", "{train_inf_toml}"], "'ppo.learning_rate' must be finite", ["t"]),
    ("train-config-save-interval", TR + ["--config", "{train_save0_toml}"], "'save_interval' must be at least 1", ["t"]),
    ("train-config-threads", TR + ["--config", "{train_threads0_toml}"], "'torch_threads' must be at least 1", ["t"]),
    ("train-config-hidden", TR + ["--config", "{train_hidden0_toml}"], "'policy.hidden' must be positive", ["t"]),
    ("train-config-lr", TR + ["--config", "{train_lr0_toml}"], "'dagger.learning_rate' must be positive", ["t"]),
    ("train-config-negative", TR + ["--config", "{train_negative_toml}"], "'env.fall_penalty' must not be negative", ["t"]),
    ("train-config-algorithm", TR + ["--config", "{train_algo_toml}"], "algorithm must be one of", ["t"]),
    ("train-config-unknown", TR + ["--config", "{train_unknown_toml}"], "unknown config key 'env.wings'", ["t"]),
    ("train-config-section", TR + ["--config", "{train_section_toml}"], "[env] must be a table", ["t"]),
    ("train-config-batches", TR + ["--config", "{train_batches_toml}"], "must divide into num_mini_batches", ["t"]),
    ("train-out-file", ["train", "--out", "{file}"], "--out {file} exists and is not a folder", []),
    ("train-out-unwritable", ["train", "--out", UNWRITABLE], "cannot be written", []),
    ("train-resume-evil", TR + ["--resume", "{evil_pt}"], "could run as code", ["t"]),
    ("train-resume-nokeys", TR + ["--resume", "{nokeys_pt}"], "is incomplete", ["t"]),
    ("train-resume-badtrain", TR + ["--resume", "{badtrain_pt}"], "'train' must hold", ["t"]),
    ("train-resume-shipped", TR + ["--resume", "{ckpt}"], "holds no training state", ["t"]),
    ("train-resume-fifo", TR + ["--resume", "{fifo}"], "is not a regular file", ["t"]),
    ("train-resume-fifo-run", TR + ["--resume", "{fifo_run}"], "is not a regular file", ["t"]),
    ("train-resume-text", TR + ["--resume", "{text_pt}"], "is not readable", ["t"]),
    ("train-resume-long", TR + ["--resume", "{long}"], "", ["t"]),
    # eval-policy (nothing evaluates)
    ("eval-nothing", EV, "give a policy", []),
    ("eval-both", EV + ["controller", "--pupper-json", "{tmp}"], "give a policy", []),
    ("eval-evil", EV + ["{evil_pt}"], "could run as code", []),
    ("eval-nokeys", EV + ["{nokeys_pt}"], "is incomplete", []),
    ("eval-foreign", EV + ["{foreign_pt}"], "is not a gaitpref-pupper-policy/1 checkpoint", []),
    ("eval-list", EV + ["{list_pt}"], "is not a gaitpref-pupper-policy/1 checkpoint", []),
    ("eval-huge", EV + ["{huge_pt}"], "hidden layers of 1-8192 units", []),
    ("eval-mismatch", EV + ["{mismatch_pt}"], "its weights do not fit its network", []),
    ("eval-fifo", EV + ["{fifo}"], "is not a regular file", []),
    ("eval-truncated", EV + ["{truncated_pt}"], "is not readable", []),
    ("eval-empty-dir", EV + ["{empty_dir}"], "does not exist", []),
    ("eval-json-fifo", EV + ["--pupper-json", "{fifo}"], "neither a policy JSON nor an export directory", []),
    ("eval-json-deep", EV + ["--pupper-json", "{deep_json}"], "nested too deeply", []),
    ("eval-json-deep-policy", EV + ["--pupper-json", "{deep_policy_json}"], "nested too deeply", []),
    ("eval-json-nan", EV + ["--pupper-json", "{nan_policy_json}"], "NaN is not valid JSON", []),
    ("eval-json-junk", EV + ["--pupper-json", "{junk_json}"], "not valid JSON", []),
    ("eval-json-latin1", EV + ["--pupper-json", "{latin1_json}"], "not UTF-8 text", []),
    ("eval-json-list", EV + ["--pupper-json", "{list_json}"], "the top level must be a JSON object", []),
    ("eval-json-neg-kp", EV + ["--pupper-json", "{policy_neg_kp_json}"], "'kp' must not be negative", []),
    ("eval-json-neg-kd", EV + ["--pupper-json", "{policy_neg_kd_json}"], "'kd' must not be negative", []),
    ("eval-json-bool-kp", EV + ["--pupper-json", "{policy_bool_kp_json}"], "'kp' must be one number", []),
    ("eval-json-history", EV + ["--pupper-json", "{policy_history_json}"], "observation_history", []),
    ("eval-json-limits", EV + ["--pupper-json", "{policy_limits_json}"], "above upper", []),
    ("eval-json-activation", EV + ["--pupper-json", "{policy_activation_json}"], "unknown activation 'swish'", []),
    ("eval-json-empty-dir", EV + ["--pupper-json", "{empty_dir}"], "lacks policy_trot.json", []),
    ("eval-latency-word", EV + ["--pupper-json", "{tmp}", "--latency", "slow"], "--latency must be", []),
    ("eval-latency-range", EV + ["--pupper-json", "{empty_dir}", "--latency", "2,0"], "--latency probabilities", []),
    ("eval-latency-nan", EV + ["--pupper-json", "{empty_dir}", "--latency", "nan,0.5"], "--latency probabilities", []),
    ("eval-conditions", EV + ["controller", "--conditions", "moon"], "unknown condition or gait 'moon'", []),
    ("eval-conditions-empty", EV + ["controller", "--conditions", ","], "unknown condition or gait", []),
    ("eval-gaits", EV + ["controller", "--gaits", "gallop"], "unknown condition or gait 'gallop'", []),
    ("eval-random", EV + ["controller", "--random", "-1"], "--random must be >= 0", []),
    ("eval-seconds-nan", EV + ["controller", "--seconds", "nan"], "--seconds between 0.5 and 600", []),
    ("eval-seeds-word", EV + ["controller", "--seeds", "a,b"], "--seeds must be a comma list", []),
    ("eval-seeds-negative", EV + ["controller", "--seeds", "0,-1"], "--seeds must be non-negative", []),
    ("eval-seeds-empty", EV + ["controller", "--seeds", ","], "--seeds must be non-negative", []),
    ("eval-json-out-dir", EV + ["controller", "--json", "{empty_dir}"], "is a folder", []),
    ("eval-json-out-fifo", EV + ["controller", "--json", "{fifo}"], "not a regular file", []),
    ("eval-json-out-unwritable", EV + ["controller", "--json", UNWRITABLE + "/r.json"], "cannot be written", []),
    # export
    ("export-evil", ["export", "{evil_pt}", "--out", "{tmp}/e"], "could run as code", ["e"]),
    ("export-nokeys", ["export", "{nokeys_pt}", "--out", "{tmp}/e"], "is incomplete", ["e"]),
    ("export-nostate", ["export", "{nostate_pt}", "--out", "{tmp}/e"], "'state_dict' must map names", ["e"]),
    ("export-huge", ["export", "{huge_pt}", "--out", "{tmp}/e"], "hidden layers", ["e"]),
    ("export-mismatch", ["export", "{mismatch_pt}", "--out", "{tmp}/e"], "do not fit", ["e"]),
    ("export-fifo", ["export", "{fifo}", "--out", "{tmp}/e"], "is not a regular file", ["e"]),
    ("export-fifo-run", ["export", "{fifo_run}", "--out", "{tmp}/e"], "is not a regular file", ["e"]),
    ("export-text", ["export", "{text_pt}", "--out", "{tmp}/e"], "is not readable", ["e"]),
    ("export-truncated", ["export", "{truncated_pt}", "--out", "{tmp}/e"], "is not readable", ["e"]),
    ("export-long", ["export", "{long}", "--out", "{tmp}/e"], "", ["e"]),
    ("export-format", ["export", "{ckpt}", "--format", "onnx", "--out", "{tmp}/e"], "invalid choice: 'onnx'", ["e"]),
    ("export-no-out", ["export", "{ckpt}"], "required: --out", []),
    ("export-out-long", ["export", "{ckpt}", "--out", "{long}"], "cannot be written", []),
    # deploy
    ("deploy-no-gait", ["deploy", "0.25,0.15,0,0,0"], "has no gait", []),
    ("deploy-no-gait-option", ["deploy", "--omega=-0.25,0,0,0,0"], "has no gait", []),
    ("deploy-nothing", ["deploy"], "give omega once", []),
    ("deploy-twice", ["deploy", OK, "--omega", OK], "give omega once", []),
    ("deploy-words", ["deploy", "fast"], "omega", []),
    ("deploy-fast", ["deploy", "0.9,0,1,0,0"], "outside [-0.5, 0.5]", []),
    ("deploy-nan", ["deploy", "nan,0,1,0,0"], "finite", []),
    ("deploy-surrogate", ["deploy", "0.1,0,1,0,0\udcff"], "not valid UTF-8", []),
    # serve, refused before it loads anything (the start-up errors after it: test_hardening)
    ("serve-port-negative", SV[:1] + ["--port", "-1"], "--port must be in [0, 65535]", []),
    ("serve-port-huge", SV[:1] + ["--port", "70000"], "--port must be in [0, 65535]", []),
    ("serve-port-word", SV[:1] + ["--port", "http"], "invalid int value", []),
    ("serve-seconds", SV + ["--seconds", "0"], "--seconds must be in [0.5, 60]", ["data"]),
    ("serve-seconds-nan", SV + ["--seconds", "nan"], "--seconds must be in [0.5, 60]", ["data"]),
    ("serve-queue", SV + ["--max-queue", "0"], "--max-queue must be in [1, 32]", ["data"]),
    ("serve-sessions", SV + ["--max-sessions", "0"], "--max-sessions must be at least 1", ["data"]),
    ("serve-free", SV + ["--min-free-mb", "-1"], "--min-free-mb must be at least 0", ["data"]),
    ("serve-log-level", SV + ["--log-level", "loud"], "invalid choice: 'loud'", ["data"]),
    ("serve-backend", SV + ["--backend", "oracle"], "invalid choice: 'oracle'", ["data"]),
    ("serve-study-missing", SV + ["--study", "{tmp}/none.toml"], "no study file", ["data"]),
    ("serve-study-fifo", SV + ["--study", "{fifo}"], "no study file", ["data"]),
    ("serve-study-deep", SV + ["--study", "{deep_toml}"], "nested too deeply", ["data"]),
    ("serve-study-latin1", SV + ["--study", "{latin1_config_toml}"], "not UTF-8 text", ["data"]),
    ("serve-study-n", SV + ["--study", "{study_n_toml}"], "n must be an integer from 2 to 9", ["data"]),
    ("serve-study-tasks", SV + ["--study", "{study_tasks_toml}"], "tasks must be a list", ["data"]),
    ("serve-host-unknown", SV + ["--host", "no-such-host.invalid"], "is not an address of this machine", ["data"]),
    ("serve-host-foreign", SV + ["--host", "192.0.2.1"], "cannot listen on 192.0.2.1", ["data"]),
    ("serve-host-surrogate", SV + ["--host", "local\udcffhost"], "not valid UTF-8", ["data"]),
    # bench: its own arguments, one line too
    ("bench-name", ["bench", "fastest"], "invalid choice: 'fastest'", []),
    ("bench-app-runs", ["bench", "app", "--runs", "0"], "--runs: expected an integer in [1, 7]", []),
    ("bench-app-runs-word", ["bench", "app", "--runs", "all"], "--runs: expected an integer", []),
    ("bench-app-n", ["bench", "app", "-n", "1"], "-n: expected an integer in [2, 9]", []),
    ("bench-app-seconds", ["bench", "app", "--seconds", "nan"], "--seconds: expected a number in", []),
    ("bench-app-unknown", ["bench", "app", "--fast"], "unrecognized arguments: --fast", []),
    ("bench-env-seconds", ["bench", "env", "--seconds", "0"], "--seconds: expected a number", []),
    ("bench-env-seconds-inf", ["bench", "env", "--seconds", "inf"], "--seconds: expected a number", []),
    ("bench-learn-sizes", ["bench", "learn", "--sizes", "a,b"], "--sizes must be integers", []),
    ("bench-learn-size-one", ["bench", "learn", "--sizes", "1"], "--sizes must be integers in [2, 64]", []),
    ("bench-learn-k", ["bench", "learn", "--k", "0"], "--k: expected an integer", []),
    ("bench-learn-k-long", ["bench", "learn", "--k", "600"], "is longer than a 10 s rollout", []),
    ("bench-learn-repeats", ["bench", "learn", "--repeats", "0"], "--repeats: expected an integer", []),
    ("bench-learn-threads", ["bench", "learn", "--threads", "0"], "--threads: expected an integer", []),
    ("bench-learn-seed", ["bench", "learn", "--seed", "-1"], "--seed: expected a non-negative", []),
    ("bench-train-envs", ["bench", "train", "--envs", "0"], "--envs: expected an integer", []),
    ("bench-train-iterations", ["bench", "train", "--iterations", "0"], "--iterations: expected an integer", []),
    ("bench-train-steps", ["bench", "train", "--steps-per-env", "-3"], "--steps-per-env: expected an integer", []),
    ("bench-train-batches", ["bench", "train", "--envs", "1", "--steps-per-env", "3"],
     "must divide into num_mini_batches", []),
]


def _check_one_line(argv: list[str], fragment: str, absent: list[str], tmp_path: Path, capsys) -> None:
    import signal

    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_S)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    finally:
        signal.alarm(0)
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert code == 2, out.err
    assert len(lines) == 1 and "Traceback" not in out.err, out.err
    command = argv[0] if argv[0] in COMMANDS else ""  # argparse's own: "gaitpref: error: ..."
    assert lines[0].startswith(f"gaitpref {command}".strip()) and ": error: " in lines[0], lines[0]
    assert fragment in lines[0], lines[0]
    assert out.out == ""  # nothing computed: no result printed
    for name in absent:
        assert not (tmp_path / name).exists(), f"{name} was written before the check"


@pytest.mark.parametrize("argv,fragment,absent", [c[1:] for c in CASES_20], ids=[c[0] for c in CASES_20])
def test_issue_20_malformed_input_is_one_line_exit_2(rollouts, bad_inputs, tmp_path, capsys, argv,
                                                    fragment, absent):
    names = {**{k: str(v) for k, v in rollouts.items()},
             **{k: str(v) for k, v in _tasks(tmp_path).items()},
             **{k: str(v) for k, v in bad_inputs.items()}, "tmp": str(tmp_path)}
    argv = [a.format(**names) for a in argv]
    _check_one_line(argv, fragment.format(**names), absent, tmp_path, capsys)
    assert not Path(bad_inputs["marker"]).exists(), "a checkpoint ran code"
    assert (tmp_path / "a_file").read_text() == "keep me\n"


def test_the_table_holds_150_cases():
    assert len(CASES) + len(CASES_20) >= 150


def test_bench_app_without_its_test_package_says_so(monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "httpx", None)  # as where the test extra is not installed
    code = main(["bench", "app", "--runs", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "bench app needs httpx, a test dependency" in err[0] and "--test" in err[0]


@pytest.mark.parametrize("argv", [
    ["learn", "--rollouts", "{fifo}", "{fifo}", "--ranking", "0,1"],
    ["train", "--config", "{fifo}", "--out", "{tmp}/t"],
    ["eval-policy", "{fifo}"],
    ["candidates", "a dog", "--config", "{fifo}"],
], ids=["learn-trajectory", "train-config", "eval-checkpoint", "candidates-config"])
def test_a_fifo_where_a_file_belongs_never_hangs(tmp_path, argv):
    """In a fresh process with a hard timeout: a FIFO opened for reading blocks until a writer
    comes, which never does."""
    import os

    os.mkfifo(tmp_path / "fifo")
    argv = [a.format(fifo=tmp_path / "fifo", tmp=tmp_path) for a in argv]
    proc = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", *argv],
                          capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "not a regular file" in lines[0]


def test_a_hostile_checkpoint_runs_no_code(tmp_path, capsys):
    import torch

    from gaitpref.policies.pupper import CHECKPOINT_FORMAT, load_pupper_checkpoint

    marker = tmp_path / "PWNED"
    torch.save({"format": CHECKPOINT_FORMAT, "payload": _Evil(marker)}, tmp_path / "shared.pt")
    for argv in (["export", str(tmp_path / "shared.pt"), "--out", str(tmp_path / "e")],
                 ["eval-policy", str(tmp_path / "shared.pt")],
                 ["train", "--resume", str(tmp_path / "shared.pt"), "--out", str(tmp_path / "t")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(tmp_path / "shared.pt") in err[0] and "could run as code" in err[0], err
    assert not marker.exists()
    # what the project itself wrote still loads, weights only: the committed DAgger run
    root = Path(__file__).resolve().parents[2]
    payload = load_pupper_checkpoint(root / "training" / "dagger2" / "latest.pt")
    assert payload["train"]["iteration"] > 0 and payload["net"]["history"] >= 1
    torch.load(root / "training" / "dagger2" / "latest.pt", weights_only=True)
