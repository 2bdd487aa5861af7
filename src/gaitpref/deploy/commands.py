"""omega -> what to tell a real Pupper v3: which controller to activate and what to publish.

The robot has no omega input; omega reaches it through its own channels (pupper-v3.md 4.2,
4.7, 4.8 and 9):
- the gait is which of three NeuralController instances runs (`neural_controller_trot`,
  `_pace`, `_bound`, one exported policy each, declared in the export's config.yaml);
  switching is `/controller_manager/switch_controller` (controller_manager_msgs/srv/
  SwitchController), activating one and deactivating the others, as the robot's joy_util_node
  does (ros2_ws/src/joy_utils/src/estop_controller.cpp), best effort;
- velocity v is `/cmd_vel` (geometry_msgs/msg/Twist) linear.x = v (m/s, forward); linear.y and
  angular.z (yaw rate) are 0: omega asks to keep the heading;
- pitch p (+ = nose up) is `/cmd_pose` (geometry_msgs/msg/Pose, only its orientation is read):
  the rotation about body +y by -p, q = (x, y, z, w) = (0, -sin(p/2), 0, cos(p/2)). The
  controller turns it into the "desired world z in the body frame" slots 9..11 of its
  observation as quatRotate(q^-1, (0, 0, 1)) = (sin p, 0, cos p) (neural_controller.cpp),
  which is what a body pitched nose-up by p sees (section 9 found this sign on the robot's
  own published policy).

The controller zeroes its velocity command when it is activated and keeps the last message
of each topic, so the commands are sent after the switch. `robot_command` is the one
mapping; the CLI (`gaitpref deploy`) and the web app print it.

The three gait controllers are not on a stock robot (its switch refuses them): `INSTALL` is
the one-time export, copy, build and spawn. Each `ros2 topic pub -r` runs until stopped, so a
behaviour's steps say which terminal runs what (`steps`), or one script runs both publishers
and stops them on Ctrl-C (`script`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gaitpref.task.omega import GAITS, Omega

CONTROLLER_PREFIX = "neural_controller_"
# the robot's own controllers that claim the same command interfaces (config.yaml joy_util_node
# controller_names at 11b6d52): deactivated too, so that the switch cannot leave two running
ROBOT_CONTROLLERS = ("neural_controller", "neural_controller_three_legged", "forward_kp_controller",
                     "forward_kd_controller", "forward_position_controller")
SWITCH_SERVICE = "/controller_manager/switch_controller"
SWITCH_TYPE = "controller_manager_msgs/srv/SwitchController"
BEST_EFFORT = 1  # SwitchController.srv: BEST_EFFORT=1, STRICT=2
PUBLISH_RATE_HZ = 10  # re-sent: the robot keeps the last message, a restarted mux may not
INIT_PLUS_FADE_S = 2.0  # config.yaml's init_duration + fade_in_duration for the exported controllers
ROBOT = "pi@pupper.local"  # the stock image's user and mDNS name; a placeholder for yours
WORKSPACE = "~/pupperv3-monorepo/ros2_ws"
EXPORT_DIR = "pupper_export"
CONTROLLERS = tuple(CONTROLLER_PREFIX + g for g in GAITS)

# Once per robot, before any behaviour: (title, where it runs, commands, note).
INSTALL = (
    ("Export the three gait policies", "on your computer",
     [f"gaitpref export learned --format pupper --out {EXPORT_DIR}"],
     "writes policy_trot.json, policy_pace.json, policy_bound.json, config.yaml and README.md"),
    ("Copy them to the robot", "on your computer",
     [f"scp {EXPORT_DIR}/policy_*.json {ROBOT}:{WORKSPACE}/src/neural_controller/launch/",
      f"scp {EXPORT_DIR}/config.yaml {ROBOT}:gaitpref-config.yaml"],
     f"Use your robot's login in place of {ROBOT}. Then, on the robot, merge "
     "gaitpref-config.yaml into src/neural_controller/launch/config.yaml: the three controller "
     "types, their parameter blocks, and its joy_util_node block (it lists every controller)"),
    ("Build", "on the robot",
     [f"cd {WORKSPACE} && colcon build --packages-select neural_controller"], ""),
    ("Relaunch the robot's controllers", "on the robot, terminal 1 (keeps running)",
     [f"cd {WORKSPACE} && source install/setup.bash && ros2 launch neural_controller launch.py"], ""),
    ("Spawn the three gait controllers, inactive", "on the robot, terminal 2",
     [f"ros2 run controller_manager spawner {' '.join(CONTROLLERS)} "
      "--controller-manager /controller_manager --inactive",
      "ros2 control list_controllers"],
     "the list then shows the three as inactive; after a reboot, relaunch and spawn again (or add "
     "them to launch.py as its README says)"),
)


def controller_name(gait: str) -> str:
    if gait not in GAITS:
        raise ValueError(f"unknown gait {gait!r}")
    return CONTROLLER_PREFIX + gait


def policy_file(gait: str) -> str:
    """The exported policy JSON of a gait's controller (its config.yaml model_path)."""
    controller_name(gait)
    return f"policy_{gait}.json"


def pose_quaternion(pitch: float) -> dict[str, float]:
    """/cmd_pose orientation (geometry_msgs/Quaternion) for a nose-up body pitch `pitch`."""
    return {"x": 0.0, "y": 0.0 - math.sin(pitch / 2), "z": 0.0, "w": math.cos(pitch / 2)}


def desired_up_from_quaternion(q: dict[str, float]) -> np.ndarray:
    """What neural_controller computes from a /cmd_pose orientation: (0, 0, 1) rotated by q^-1,
    i.e. R(q)^T e_z, the third row of R(q)."""
    x, y, z, w = (float(q[k]) for k in ("x", "y", "z", "w"))
    n = math.sqrt(x * x + y * y + z * z + w * w)  # tf2 normalises in quatRotate
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])


@dataclass(frozen=True)
class RobotCommand:
    omega: Omega  # as deployed: the one-hot gait
    controller: str
    deactivate: tuple[str, ...]
    cmd_vel: dict
    cmd_pose: dict

    @property
    def desired_up(self) -> np.ndarray:
        return desired_up_from_quaternion(self.cmd_pose["orientation"])

    def switch_command(self) -> str:
        return f"ros2 control switch_controllers --activate {self.controller} --deactivate {' '.join(self.deactivate)}"

    def service_call(self) -> str:
        request = {"activate_controllers": [self.controller], "deactivate_controllers": list(self.deactivate),
                   "strictness": BEST_EFFORT}
        return f"ros2 service call {SWITCH_SERVICE} {SWITCH_TYPE} '{_yaml_flow(request)}'"

    def publish_commands(self) -> list[str]:
        return [f"ros2 topic pub -r {PUBLISH_RATE_HZ} /cmd_pose geometry_msgs/msg/Pose '{_yaml_flow(self.cmd_pose)}'",
                f"ros2 topic pub -r {PUBLISH_RATE_HZ} /cmd_vel geometry_msgs/msg/Twist '{_yaml_flow(self.cmd_vel)}'"]

    def steps(self) -> list[dict]:
        """The behaviour's run, in order, with the terminal each command needs: the switch
        returns; each publisher runs until Ctrl-C, so it gets a terminal of its own."""
        pose, vel = self.publish_commands()
        return [
            {"terminal": 2, "title": f"Switch to {self.controller}", "commands": [self.switch_command()],
             "until_stopped": False,
             "note": "returns at once; the controller stands up and fades the policy in over "
                     f"about {INIT_PLUS_FADE_S:g} s"},
            {"terminal": 2, "title": "Hold the head angle (/cmd_pose)", "commands": [pose],
             "until_stopped": True, "note": "keeps publishing until Ctrl-C"},
            {"terminal": 3, "title": "Walk (/cmd_vel)", "commands": [vel], "until_stopped": True,
             "note": "keeps publishing until Ctrl-C; the robot moves from now"},
            {"terminal": 2, "title": "Stop", "commands": self.stop_commands(), "until_stopped": False,
             "note": "first Ctrl-C in terminals 2 and 3; then stand still, or the e-stop (damping "
                     "only: the robot sinks to the ground)"},
        ]

    def script(self) -> str:
        """One bash script that runs the behaviour: the switch, both publishers in the
        background, and on Ctrl-C both stopped and a stand-still sent."""
        pose, vel = self.publish_commands()
        return "\n".join([
            "#!/usr/bin/env bash",
            f"# gaitpref: {self.omega.gait}, {self.omega.velocity:+.3f} m/s, pitch {self.omega.pitch:+.3f} rad "
            "on a Pupper v3 (after the one-time install). Ctrl-C stops it.",
            f"{self.switch_command()} || exit 1",
            f"{pose} &",
            f"{vel} &",
            f"stop() {{ kill $(jobs -p) 2>/dev/null; wait; {self.stop_commands()[0]}; exit 0; }}",
            "trap stop INT TERM",
            'echo "running; press Ctrl-C to stop and stand still"',
            "wait",
        ]) + "\n"

    def stop_commands(self) -> list[str]:
        """Stand still; then the e-stop (every controller sends zero kp, damping only: the robot
        sinks to the ground)."""
        return ["ros2 topic pub --once /cmd_vel geometry_msgs/msg/Twist '{}'",
                "ros2 topic pub --once /emergency_stop std_msgs/msg/Empty '{}'"]

    def to_json(self) -> dict:
        return {
            "format": "gaitpref-robot-command/1",
            "omega": self.omega.to_list(),
            "gait": self.omega.gait,
            "controller": self.controller,
            "deactivate": list(self.deactivate),
            "switch_controller": {"service": SWITCH_SERVICE, "type": SWITCH_TYPE,
                                  "request": {"activate_controllers": [self.controller],
                                              "deactivate_controllers": list(self.deactivate),
                                              "strictness": BEST_EFFORT}},
            "cmd_vel": {"topic": "/cmd_vel", "type": "geometry_msgs/msg/Twist", "msg": self.cmd_vel},
            "cmd_pose": {"topic": "/cmd_pose", "type": "geometry_msgs/msg/Pose", "msg": self.cmd_pose},
            "observation_desired_up": [round(float(v), 6) for v in self.desired_up],
            "shell": [self.switch_command(), *self.publish_commands()],
            "stop": self.stop_commands(),
            "install": install_json(),
            "steps": self.steps(),
            "script": self.script(),
        }

    def text(self) -> str:
        o = self.omega
        up = ", ".join(f"{v:.4f}" for v in self.desired_up)
        lines = [
            f"omega (deployed) {', '.join(f'{v:g}' for v in o.to_list())}: {o.gait}, "
            f"{o.velocity:+.3f} m/s, pitch {o.pitch:+.3f} rad ({'nose up' if o.pitch > 0 else 'nose down' if o.pitch < 0 else 'level'})",
            "",
            f"1. activate controller {self.controller} (and deactivate the others):",
            f"   {self.switch_command()}",
            "   or, as the robot's joy_util_node does it:",
            f"   {self.service_call()}",
            "",
            f"2. then send the commands (the controller zeroes them on activation; it moves to the "
            f"default pose and fades the policy in over the next {INIT_PLUS_FADE_S:g} s); each "
            "runs until Ctrl-C, so one terminal each (terminal 1 runs the robot's launch):",
            *(f"   terminal {step['terminal']}: {step['commands'][0]}" for step in self.steps()
              if step["until_stopped"]),
            f"   (the policy then sees desired world z in the body frame = ({up}))",
            "",
            "3. stop: Ctrl-C the publishers, then stand still with",
            f"   {self.stop_commands()[0]}",
            "   or e-stop (zero kp, damping only: the robot sinks to the ground)",
            f"   {self.stop_commands()[1]}",
        ]
        return "\n".join(lines)


def install_json() -> list[dict]:
    return [{"title": t, "where": w, "commands": list(c), "note": n} for t, w, c, n in INSTALL]


def robot_command(omega: Omega | str | Sequence[float]) -> RobotCommand:
    """The robot command for an omega (raw or deployed; the gait with the largest weight runs)."""
    if isinstance(omega, str):
        omega = Omega.parse(omega)
    elif not isinstance(omega, Omega):
        omega = Omega.from_sequence(omega)
    deployed = omega.deployed()
    controller = controller_name(deployed.gait)
    others = tuple(controller_name(g) for g in GAITS if g != deployed.gait) + ROBOT_CONTROLLERS
    cmd_vel = {"linear": {"x": float(deployed.velocity), "y": 0.0, "z": 0.0},
               "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
    cmd_pose = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": pose_quaternion(float(deployed.pitch))}
    return RobotCommand(deployed, controller, others, cmd_vel, cmd_pose)


def _yaml_flow(value) -> str:
    """A ROS 2 CLI message argument (YAML flow style); floats keep full precision."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml_flow(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(0.0 if value == 0 else value)  # no "-0.0"
    return json.dumps(value) if isinstance(value, str) and not value.replace("_", "").isalnum() else str(value)
