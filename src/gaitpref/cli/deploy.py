"""`gaitpref deploy OMEGA`: what to run on a Pupper v3 for an omega (controller, /cmd_vel,
/cmd_pose), as `ros2` command lines or, with --json, as JSON."""

from __future__ import annotations

import argparse
import json

from gaitpref.errors import OmegaError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("omega", nargs="?", help="velocity,pitch,trot,pace,bound e.g. 0.25,0.15,1,0,0 "
                                                 "(for a negative velocity write --omega=-0.25,...)")
    parser.add_argument("--omega", dest="omega_option", metavar="OMEGA", help="the same, as an option")
    parser.add_argument("--json", action="store_true", help="print the commands as JSON")


def run(args: argparse.Namespace) -> int:
    from gaitpref.deploy.commands import robot_command

    text = args.omega_option if args.omega_option is not None else args.omega
    if text is None or (args.omega_option is not None and args.omega is not None):
        raise OmegaError("give omega once: `gaitpref deploy 0.25,0.15,1,0,0` or `--omega=-0.25,0,1,0,0`")
    from gaitpref.task.omega import Omega

    command = robot_command(Omega.parse(text).check_gait())  # no gait weight: refused, not a trot
    print(json.dumps(command.to_json(), indent=2) if args.json else command.text())
    return 0
