"""omega -> robot commands: the controller for the gait, /cmd_vel linear.x = velocity, and the
/cmd_pose orientation whose sign makes a nose-up omega pitch a nose-up desired body."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gaitpref.deploy.commands import desired_up_from_quaternion, pose_quaternion, robot_command
from gaitpref.sim import kinematics as kin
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
    gaitpref.sim.kinematics), and the controller's quatRotate(q^-1, z) is world z seen from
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
