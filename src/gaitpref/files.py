"""Reading the text files a user hands the commands (TOML configs, task and study files, policy
JSONs): one place that refuses what is not a regular, UTF-8, reasonably sized and reasonably
nested file, each as one ConfigError naming the file, never a traceback or a hang.

A FIFO or a device where a file is expected would block `open` or never end a read: the file
is opened non-blocking and checked with fstat (no race with a file swapped in between)."""

from __future__ import annotations

import errno
import json
import os
import stat
import tomllib
from pathlib import Path
from typing import Any, Callable

from gaitpref.errors import ConfigError

MAX_BYTES = 64 << 20  # no config, task list or policy JSON of ours comes near this
MAX_DEPTH = 64  # ours nest 4 deep; deeper ones would reach the recursion limit of what reads them


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENOENT:
        return "it does not exist"
    if exc.errno == errno.EISDIR:
        return "it is a folder"
    return exc.strerror or type(exc).__name__


def open_regular(path: Path | str, what: str, error: Callable[[str], Exception] = ConfigError) -> int:
    """A read-only file descriptor of `path` if it is a regular file; else `error` with the
    reason ("cannot read {what} {path}: ..."). The caller closes it."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the name
        reason = _reason(exc) if isinstance(exc, OSError) else "the name holds a NUL byte"
        raise error(f"cannot read {what} {path}: {reason}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file (a FIFO, socket or device)"
        raise error(f"cannot read {what} {path}: it is {kind}")
    os.set_blocking(fd, True)
    return fd


def read_bytes(path: Path | str, what: str, error: Callable[[str], Exception] = ConfigError,
               limit: int = MAX_BYTES) -> bytes:
    fd = open_regular(path, what, error)
    try:
        with os.fdopen(fd, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {_reason(exc)}") from None
    if len(data) > limit:
        raise error(f"cannot read {what} {path}: it is over {limit >> 20} MB")
    return data


def read_text(path: Path | str, what: str, error: Callable[[str], Exception] = ConfigError) -> str:
    data = read_bytes(path, what, error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"cannot read {what} {path}: it is not UTF-8 text (byte {exc.start})") from None


def load_toml(path: Path | str, what: str, error: Callable[[str], Exception] = ConfigError
              ) -> dict[str, Any]:
    return parse_toml(read_text(path, what, error), path, what, error)


def parse_toml(text: str, path, what: str, error: Callable[[str], Exception] = ConfigError
               ) -> dict[str, Any]:
    """The TOML document `text`, read from `path` (a name for messages)."""
    try:
        return _shallow(tomllib.loads(text), path, what, error)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"cannot read {what} {path}: it is not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"cannot read {what} {path}: it is nested too deeply") from None


def load_json(path: Path | str, what: str, error: Callable[[str], Exception] = ConfigError,
              **kwargs) -> Any:
    text = read_text(path, what, error)
    try:
        return _shallow(json.loads(text, **kwargs), path, what, error)
    except RecursionError:
        raise error(f"cannot read {what} {path}: it is nested too deeply") from None
    except ValueError as exc:
        raise error(f"cannot read {what} {path}: it is not valid JSON: {exc}") from None


def _shallow(doc: Any, path, what: str, error: Callable[[str], Exception]) -> Any:
    """`doc` if it nests at most MAX_DEPTH lists and tables deep (checked without recursion)."""
    stack = [(doc, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth >= MAX_DEPTH:
                raise error(f"cannot read {what} {path}: it is nested too deeply")
            stack.extend((v, depth + 1) for v in (item.values() if isinstance(item, dict) else item))
    return doc
