"""Checks the commands make before any work: argument types and output paths. A bad value is
a one-line error (exit 2) before anything is computed, never a traceback after."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from gaitpref.errors import ConfigError


def non_negative_int(text: str) -> int:
    """argparse type of a seed: numpy and MuJoCo take seeds in [0, 2**32)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def bounded(kind: type, lo: float, hi: float):
    """argparse type of a number in [lo, hi] (finite: NaN and inf fail every comparison)."""
    def parse(text: str):
        try:
            value = kind(text)
        except (TypeError, ValueError, OverflowError):
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'} "
                                             f"in [{lo:g}, {hi:g}], got {text!r}")
        return value
    parse.__name__ = kind.__name__  # argparse names the type in its own messages
    return parse


def _writable_folder(path: Path) -> str | None:
    """Make `path` (and missing parents) and write a file in it; the reason it cannot be, or
    None. Folders made here are removed again when it fails."""
    if path.exists() and not path.is_dir():
        return f"{path} is not a folder"
    missing = []
    parent = path
    while not parent.exists() and parent != parent.parent:
        missing.append(parent)
        parent = parent.parent
    made = []
    try:
        for folder in reversed(missing):
            folder.mkdir()
            made.append(folder)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        for folder in reversed(made):
            folder.rmdir()
        return exc.strerror or str(exc)
    return None


def _refused(check):
    """A check whose path the file system refuses outright (a name over NAME_MAX, a path over
    PATH_MAX: pathlib's exists() raises for those) says so with its flag."""
    def checked(path: Path, flag: str) -> Path:
        try:
            return check(path, flag)
        except OSError as exc:
            raise ConfigError(f"{flag} {path} cannot be written: {exc.strerror or exc}") from None
    checked.__doc__ = check.__doc__
    return checked


@_refused
def prepare_output_dir(path: Path, flag: str) -> Path:
    """Make the output folder now and check a file can be written in it, so that a bad `--out`
    fails before the work instead of after it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag} {path} exists and is not a folder")
    reason = _writable_folder(path)
    if reason:
        raise ConfigError(f"{flag} {path} cannot be written: {reason}")
    return path


@_refused
def prepare_output_file(path: Path, flag: str) -> Path:
    """The same for an output file: its folder is made and writable, and it is no folder."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path} is a folder; give a file name")
    if path.exists() and not path.is_file():  # a FIFO would block the write at the very end
        raise ConfigError(f"{flag} {path} is not a regular file; give a file name")
    reason = _writable_folder(path.parent)
    if reason:
        raise ConfigError(f"{flag} {path} cannot be written: {reason}")
    return path
