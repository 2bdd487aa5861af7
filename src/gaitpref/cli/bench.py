"""`gaitpref bench NAME`: benchmarks that print their figures (last line: key=value)."""

from __future__ import annotations

import argparse
import importlib

from gaitpref.errors import ConfigError

BENCHMARKS = ("env", "learn", "app", "train", "scaling")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=BENCHMARKS)
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options for the benchmark")


def run(args: argparse.Namespace) -> int:
    try:
        module = importlib.import_module(f"gaitpref.bench.{args.name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"gaitpref.bench.{args.name}":
            raise ConfigError(f"benchmark {args.name!r} is not available yet") from None
        raise
    return int(module.main(args.rest) or 0)
