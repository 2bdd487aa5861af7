"""The `gaitpref` command. Subcommands live in small modules under gaitpref.cli; each has
`configure(parser)` and `run(args) -> int` and imports heavy libraries only inside `run`, so
that a quick command (e.g. `gaitpref candidates`) starts without loading torch or MuJoCo."""

from __future__ import annotations

import argparse
import importlib
import sys

from gaitpref.errors import GaitprefError

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "serve": ("gaitpref.cli.serve", "run the interactive web app"),
    "rollout": ("gaitpref.cli.rollout", "roll out a policy for one omega; write trajectory, video, summary"),
    "candidates": ("gaitpref.cli.candidates", "propose candidate omegas for a description"),
    "learn": ("gaitpref.cli.learn", "learn omega from a ranking of rollouts"),
    "study": ("gaitpref.cli.study", "run the simulation study"),
    "report": ("gaitpref.cli.report", "report a user study's results"),
    "train": ("gaitpref.cli.train", "train the learned policy with PPO"),
    "eval-policy": ("gaitpref.cli.eval_policy", "evaluate a policy on the grid contract"),
    "export": ("gaitpref.cli.export", "export a policy checkpoint for the robot"),
    "deploy": ("gaitpref.cli.deploy", "print the controller and /cmd_vel, /cmd_pose messages for an omega on a Pupper v3"),
    "bench": ("gaitpref.cli.bench", "benchmarks: env, learn, app, train"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gaitpref", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue  # not built yet
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.configure(p)
        p.set_defaults(_run=module.run)
    return parser



def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except GaitprefError as exc:
        print(f"gaitpref {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gaitpref {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
