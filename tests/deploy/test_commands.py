"""omega -> robot commands: the controller for the gait, /cmd_vel linear.x = velocity, and the
/cmd_pose orientation whose sign makes a nose-up omega pitch a nose-up desired body."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gaitpref.deploy.commands import desired_up_from_quaternion, pose_quaternion, robot_command
from gaitpref.robot import kinematics as kin
from gaitpref.task.omega import Omega

CLI = [sys.executable, "-m", "gaitpref.cli.main"]


@pytest.mark.parametrize("text,gait,velocity,pitch", [
    ("0.25,0.15,1,0,0", "trot", 0.25, 0.15),
    ("-0.25,-0.3,0,1,0", "pace", -0.25, -0.3),
    ("0.5,0.3,0.2,0.1,0.9", "bound", 0.5, 0.3),  # raw weights: the largest runs
    ("0,0,1,0,0", "trot", 0.0, 0.0),
])
def test_messages_for_omegas(text, gait, velocity, pitch):
    cmd = robot_command(text)
    assert cmd.controller == f"neural_controller_{gait}"
    assert cmd.controller not in cmd.deactivate
    assert {f"neural_controller_{g}" for g in ("trot", "pace", "bound")} - {cmd.controller} <= set(cmd.deactivate)
    assert "neural_controller" in cmd.deactivate and "neural_controller_three_legged" in cmd.deactivate
    assert cmd.cmd_vel == {"linear": {"x": velocity, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
    q = cmd.cmd_pose["orientation"]
    # a rotation about body +y by -pitch: nose up (pitch > 0) is a negative y component
    assert q["x"] == 0 and q["z"] == 0 and math.isclose(q["w"], math.cos(pitch / 2))
    assert math.isclose(q["y"], -math.sin(pitch / 2), abs_tol=1e-15)
    assert math.copysign(1, q["y"]) == (-1 if pitch > 0 else 1)  # no "-0.0" for level
    np.testing.assert_allclose(cmd.desired_up, [math.sin(pitch), 0, math.cos(pitch)], atol=1e-12)


@pytest.mark.parametrize("pitch", [-0.3, -0.1, 0.15, 0.3])
def test_pose_is_the_body_orientation_with_that_pitch_in_the_projects_convention(pitch):
    """The /cmd_pose quaternion, read as a body orientation, has gaitpref's pitch (+ = nose up,
    gaitpref.robot.kinematics), and the controller's quatRotate(q^-1, z) is world z seen from
    that body: minus its gravity direction."""
    q = pose_quaternion(pitch)
    wxyz = np.array([q["w"], q["x"], q["y"], q["z"]])
    assert math.isclose(float(kin.pitch(wxyz)), pitch, abs_tol=1e-12)
    np.testing.assert_allclose(desired_up_from_quaternion(q), -kin.gravity_in_base(wxyz), atol=1e-12)


def test_shell_lines_and_json_agree():
    cmd = robot_command(Omega.make(-0.5, 0.3, "bound"))
    doc = cmd.to_json()
    assert doc["controller"] == "neural_controller_bound" and doc["gait"] == "bound"
    assert doc["switch_controller"]["request"]["strictness"] == 1  # BEST_EFFORT, as joy_util_node
    switch, pose, vel = doc["shell"]
    assert switch.startswith("ros2 control switch_controllers --activate neural_controller_bound --deactivate ")
    assert pose.startswith("ros2 topic pub -r 10 /cmd_pose geometry_msgs/msg/Pose '{position: {x: 0.0")
    assert f"y: {-math.sin(0.15)!r}" in pose and f"w: {math.cos(0.15)!r}" in pose
    assert vel == ("ros2 topic pub -r 10 /cmd_vel geometry_msgs/msg/Twist "
                   "'{linear: {x: -0.5, y: 0.0, z: 0.0}, angular: {x: 0.0, y: 0.0, z: 0.0}}'")
    np.testing.assert_allclose(doc["observation_desired_up"], [math.sin(0.3), 0, math.cos(0.3)], atol=1e-6)


def test_deploy_cli_text_and_json():
    proc = subprocess.run(CLI + ["deploy", "0.25,0.15,1,0,0"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "activate controller neural_controller_trot" in out and "nose up" in out
    assert "/cmd_vel geometry_msgs/msg/Twist '{linear: {x: 0.25," in out
    assert "ros2 service call /controller_manager/switch_controller" in out
    # a negative velocity and pitch, as an option (a leading '-' is not a positional for argparse)
    proc = subprocess.run(CLI + ["deploy", "--omega=-0.25,-0.3,0,0,1", "--json"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["controller"] == "neural_controller_bound"
    assert doc["cmd_vel"]["msg"]["linear"]["x"] == -0.25
    assert doc["cmd_pose"]["msg"]["orientation"]["y"] > 0  # nose down: a positive rotation about +y
    assert doc["observation_desired_up"][0] < 0


@pytest.mark.parametrize("argv,fragment", [
    (["deploy", "0.9,0,1,0,0"], "outside [-0.5, 0.5]"),
    (["deploy", "0.2,0,1,0"], "needs 5 numbers"),
    (["deploy"], "give omega once"),
    (["deploy", "0.2,0,1,0,0", "--omega=0.1,0,1,0,0"], "give omega once"),
])
def test_deploy_cli_errors_are_one_line(argv, fragment):
    proc = subprocess.run(CLI + argv, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in proc.stderr, proc.stderr


def test_robot_steps_install_first_then_one_terminal_per_publisher():
    """An owner's steps: the one-time install (export, copy, build, spawn) with commands;
    then the switch before the publishers, each `pub -r` (runs until stopped) in a terminal of
    its own, and the stop last."""
    doc = robot_command(Omega.make(0.2, -0.1, "pace")).to_json()
    titles = " / ".join(step["title"].lower() for step in doc["install"])
    for word in ("export", "copy", "build", "spawn"):
        assert word in titles
    assert "gaitpref export learned --format pupper" in doc["install"][0]["commands"][0]
    spawn = doc["install"][-1]["commands"][0]
    assert all(f"neural_controller_{g}" in spawn for g in ("trot", "pace", "bound")) and "--inactive" in spawn
    steps = doc["steps"]
    assert steps[0]["commands"][0].startswith("ros2 control switch_controllers --activate neural_controller_pace")
    runners = [s for s in steps if s["until_stopped"]]
    assert [s["commands"][0].split()[5] for s in runners] == ["/cmd_pose", "/cmd_vel"]
    assert len({s["terminal"] for s in runners}) == len(runners)  # never two in one terminal
    assert 1 not in {s["terminal"] for s in steps}  # terminal 1 runs the launch (install)
    assert all("-r 10" not in c for s in steps if not s["until_stopped"] for c in s["commands"])
    assert steps[-1]["title"] == "Stop"


def test_robot_script_runs_both_publishers_and_stops_them(tmp_path):
    """The one-script form, against a stand-in `ros2` that records its calls and, for
    `pub -r`, runs until killed: a TERM (or Ctrl-C) stops both publishers and stands still."""
    import os
    import signal
    import time

    log = tmp_path / "calls"
    fake = tmp_path / "ros2"
    fake.write_text(f'#!/usr/bin/env bash\necho "$*" >> {log}\n'
                    'if [[ "$*" == *"-r 10"* ]]; then exec sleep 600; fi\n')
    fake.chmod(0o755)
    script = tmp_path / "run.sh"
    script.write_text(robot_command(Omega.make(0.2, -0.1, "pace")).script())
    proc = subprocess.Popen(["bash", str(script)], env={**os.environ, "PATH": f"{tmp_path}:{os.environ['PATH']}"},
                            stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and (not log.exists() or log.read_text().count("pub -r") < 2):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=20) == 0
    calls = log.read_text().splitlines()
    assert calls[0].startswith("control switch_controllers --activate neural_controller_pace")
    assert sorted(c.split()[4] for c in calls[1:3]) == ["/cmd_pose", "/cmd_vel"]
    assert calls[3].startswith("topic pub --once /cmd_vel")  # stood still after both stopped
    left = subprocess.run(["pgrep", "-f", "sleep 600"], capture_output=True, text=True).stdout.split()
    assert not [pid for pid in left if os.path.exists(f"/proc/{pid}") and
                str(tmp_path) in open(f"/proc/{pid}/environ", "rb").read().decode(errors="ignore")]
