"""The `gaitpref` command. Subcommands live in small modules under gaitpref.cli; each has
`configure(parser)` and `run(args) -> int` and imports heavy libraries only inside `run`, so
that a quick command (e.g. `gaitpref candidates`) starts without loading torch or MuJoCo."""

from __future__ import annotations

import argparse
import importlib
import re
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
    "bench": ("gaitpref.cli.bench", "benchmarks: env, learn, app, train, scaling"),
}


# A number, or a list of numbers separated by commas, spaces or '=' (a ranking's ties), that
# starts with a minus: a value such as `--omega -0.2,-0.1,1,0,0`, never an option (inf and nan
# too, so that they reach the validation that names them).
_NUMBER = r"(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|infinity|nan)"
NEGATIVE_VALUE = re.compile(rf"^-{_NUMBER}(?:[,=\s]+[-+]?{_NUMBER})*[,\s]*$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    r"""argparse takes an argument that starts with '-' for an option unless it is one plain
    negative number (its `_negative_number_matcher`, `^-\d+$|^-\d*\.\d+$`, consulted in
    `_parse_optional` of CPython 3.11's Lib/argparse.py), so `--omega -0.2,-0.1,1,0,0` fails
    with "expected one argument". Every parser of the CLI uses this class (subparsers take
    their parent's class) and so takes any NEGATIVE_VALUE as a value, with a space as with
    '='. No option of ours looks like a negative number, so none is hidden by it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message: str):
        """One line, like every other error of the CLI (argparse adds the usage; --help has it)."""
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        """Also refuse text arguments that are not UTF-8: Python hands such bytes of argv on
        as lone surrogates, which fail later wherever the text is encoded. Paths are exempt
        (type=Path): a file name may be any bytes."""
        namespace, extras = super().parse_known_args(args, namespace)
        for action in self._actions:
            value = getattr(namespace, action.dest, None)
            for item in value if isinstance(value, (list, tuple)) else [value]:
                if isinstance(item, str) and not _is_utf8(item):
                    name = action.option_strings[-1] if action.option_strings else f"the {action.dest}"
                    self.error(f"{name} is not valid UTF-8 text")
        return namespace, extras


def _is_utf8(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="gaitpref", description=__doc__.split("\n")[0])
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
    except OSError as exc:  # the file system refused a path given (too long a name, no room...)
        where = f" {exc.filename}" if exc.filename else ""
        print(f"gaitpref {args.command}: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gaitpref {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
