import json
import subprocess
import sys

import numpy as np
import pytest

from gaitpref.sim.record import load_record

CLI = [sys.executable, "-m", "gaitpref.cli.main"]


def test_rollout_writes_trajectory_video_and_summary(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(CLI + ["rollout", "--omega", "0.25,0.15,1,0,0", "--seconds", "4",
                                 "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("omega", "mean_velocity", "mean_pitch", "gait_match", "fell", "return"):
        assert key in summary
    assert set(summary["gait_match"]) == {"trot", "pace", "bound"}
    assert summary["omega"] == [0.25, 0.15, 1.0, 0.0, 0.0] and summary["fell"] is False
    record = load_record(out)
    assert len(record["time"]) == 200 and record["qpos"].shape == (200, 19)

    import imageio.v2 as imageio

    reader = imageio.get_reader(out / "video.mp4")
    frames = [reader.get_data(i) for i in (0, 50, 99)]
    assert frames[0].shape == (240, 320, 3)
    assert reader.count_frames() == 100  # 25 fps for 4 s
    # the robot moves: frames differ, and the picture is not blank
    assert np.abs(frames[0].astype(int) - frames[2].astype(int)).mean() > 0.5
    assert frames[1].std() > 10


@pytest.mark.parametrize("omega,fragment", [
    ("0.25,0.15,1,0", "needs 5 numbers"),
    ("0.25,x,1,0,0", "not a number"),
    ("0.9,0,1,0,0", "outside"),
])
def test_bad_omega_is_one_line_and_exit_2(tmp_path, omega, fragment):
    proc = subprocess.run(CLI + ["rollout", "--omega", omega, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in proc.stderr
