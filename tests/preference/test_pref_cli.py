import json
import subprocess
import sys

import numpy as np
import pytest

from gaitpref.sim.record import load_record, save_record

CLI = [sys.executable, "-m", "gaitpref.cli.main", "learn"]


def _run(args, timeout=240):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


def test_learn_happy_path_text_json_and_rollout_out(small_dirs, tmp_path):
    proc = _run(["--rollouts", *small_dirs, "--ranking", "2,0=1,3"])
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for fragment in ("learned omega (raw)", "deployed omega", "uncertainty", "loss",
                     "training pairwise accuracy", "segment comparisons", "gait: most likely a ",
                     "as a trot", "as a pace", "as a bound"):
        assert fragment in out

    dest = tmp_path / "deployed"
    proc = _run(["--rollouts", *small_dirs, "--ranking", "0,3,1,2", "--k", "40", "--json",
                 "--seed", "3", "--rollout-out", dest, "--seconds", "2"])
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert len(data["omega"]) == 5 and len(data["omega_deployed"]) == 5
    assert sorted(data["omega_deployed"][2:]) == [0.0, 0.0, 1.0]
    assert data["ranking"] == "0,3,1,2" and data["config"]["segments"]["k"] == 40
    assert 0 <= data["accuracy"] <= 1 and set(data["uncertainty"]) == {
        "velocity", "pitch", "trot", "pace", "bound"}
    probs = data["gait_probabilities"]
    assert set(probs) == {"trot", "pace", "bound"} and abs(sum(probs.values()) - 1) < 1e-9
    assert data["gait"] == max(probs, key=probs.get) and data["gait_belief"].startswith(
        f"most likely a {data['gait']}, ")
    assert data["omega"][2:] == [probs["trot"], probs["pace"], probs["bound"]]
    record = load_record(dest)
    assert len(record["time"]) == 100
    assert np.allclose(record["omega"], data["omega_deployed"])
    assert (dest / "summary.json").exists() and not (dest / "video.mp4").exists()


@pytest.mark.parametrize("ranking,fragment", [
    ("0,1,2", "names 3 rollouts but there are 4"),
    ("0,1,1,3", "repeats index 1"),
    ("0,1,2,5", "out of range"),
    ("0,1,2,3,4", "names 5 rollouts"),
    ("0;1;2;3", "not a rollout index"),
])
def test_malformed_rankings_exit_2_with_one_line(small_dirs, ranking, fragment):
    proc = _run(["--rollouts", *small_dirs, "--ranking", ranking], timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_unknown_directory_and_other_rate_exit_2(small_dirs, tmp_path):
    proc = _run(["--rollouts", small_dirs[0], tmp_path / "nope", "--ranking", "0,1"], timeout=60)
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr

    odd = dict(load_record(small_dirs[1]))
    odd["dt"] = np.float64(0.01)
    save_record(odd, tmp_path / "odd" / "trajectory.npz")
    (tmp_path / "empty").mkdir()
    for other, fragment in ((tmp_path / "odd", "share one rate"), (tmp_path / "empty", "no trajectory")):
        proc = _run(["--rollouts", small_dirs[0], other, "--ranking", "1,0"], timeout=120)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in proc.stderr

    proc = _run(["--rollouts", *small_dirs[:2], "--ranking", "1,0", "--k", "500"], timeout=120)
    assert proc.returncode == 2 and "shorter than the trajectories" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
