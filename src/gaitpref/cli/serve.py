"""`gaitpref serve`: placeholder until the web app lands."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)


def run(args: argparse.Namespace) -> int:
    print("gaitpref serve: the web app is not yet available (see the open issue for it)")
    return 0
