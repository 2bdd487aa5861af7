"""The rollout store: every rollout the app simulated, as files named by content hash under
`<data_dir>/rollouts/<hash>/`: trajectory.npz (the full record), poses.json (browser
playback), summary.json and, once rendered, video.mp4.

A rollout is written whole into `.tmp-<hash>-<pid>-<random>/` and renamed into place, so
`<hash>/` either holds all three files or does not exist; opening the store sweeps the temp
directories of dead processes (a SIGKILL mid-write) and stale render temps."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import secrets
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from gaitpref.app.poses import poses_from_qpos
from gaitpref.task.omega import Omega

log = logging.getLogger("gaitpref.app")

TMP_PREFIX = ".tmp-"
STALE_RENDER_S = 600  # a render temp this old belongs to no live render (one takes seconds)


@dataclass(frozen=True)
class StoredRollout:
    hash: str
    omega: Omega
    summary: dict
    path: Path  # the rollout's directory


def content_hash(record: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for key in ("omega", "dt", "qpos", "contacts"):
        arr = np.ascontiguousarray(np.asarray(record[key]))
        h.update(key.encode())
        h.update(str(arr.dtype).encode() + str(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()[:24]


def playback(record: dict) -> dict:
    """A rollout's poses for the browser (see poses.poses_from_qpos)."""
    return poses_from_qpos(record["qpos"], float(record["dt"]), contacts=record["contacts"])


def valid_hash(digest: str) -> bool:
    return isinstance(digest, str) and len(digest) == 24 and all(c in "0123456789abcdef" for c in digest)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def sweep_rollouts(rollout_dir: Path) -> int:
    """Remove what interrupted writes left: temp directories whose writer is dead, rollout
    directories without their summary (written last by servers before the temp-and-rename
    scheme), and old render temps. The number of entries removed."""
    removed = 0
    now_s = time.time()
    for entry in os.scandir(rollout_dir):
        path = Path(entry.path)
        if entry.name.startswith(TMP_PREFIX):
            parts = entry.name.split("-")
            pid = int(parts[2]) if len(parts) > 3 and parts[2].isdigit() else None
            if pid is None or pid == os.getpid() or not _pid_alive(pid):
                shutil.rmtree(path, ignore_errors=True)
                removed += 1
        elif entry.is_dir() and valid_hash(entry.name):
            if not (path / "summary.json").exists():
                shutil.rmtree(path, ignore_errors=True)
                removed += 1
                continue
            for f in path.iterdir():
                if "tmp" in f.name and now_s - f.stat().st_mtime > STALE_RENDER_S:
                    f.unlink(missing_ok=True)
                    removed += 1
    return removed


class RolloutStore:
    def __init__(self, rollout_dir: Path) -> None:
        self.dir = Path(rollout_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        swept = sweep_rollouts(self.dir)
        if swept:
            log.warning("removed %d unfinished rollout write(s) left by a stop", swept)

    def store(self, omega: Omega, record: dict, summarize) -> StoredRollout:
        """The rollout of `omega`, written unless the same content is stored already (then
        its stored summary; else summarize(record, omega)'s)."""
        digest = content_hash(record)
        directory = self.dir / digest
        if self.exists(digest):
            summary = json.loads((directory / "summary.json").read_text())
        else:
            summary = summarize(record, omega)
            self._write(directory, record, summary)
        return StoredRollout(digest, omega, summary, directory)

    def _write(self, directory: Path, record: dict, summary: dict) -> None:
        """All of a rollout's files, written in a private temp directory renamed into place."""
        from gaitpref.sim.record import save_record

        tmp = self.dir / f"{TMP_PREFIX}{directory.name}-{os.getpid()}-{secrets.token_hex(4)}"
        tmp.mkdir()
        try:
            save_record(record, tmp / "trajectory.npz")
            (tmp / "poses.json").write_text(json.dumps(playback(record), separators=(",", ":")))
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1))
            try:
                os.rename(tmp, directory)
            except OSError:  # there already: the same content (a race) or an old half directory
                if not (directory / "summary.json").exists():
                    shutil.rmtree(directory)
                    os.rename(tmp, directory)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def exists(self, digest: str) -> bool:
        return valid_hash(digest) and (self.dir / digest / "summary.json").exists()

    def poses_path(self, digest: str) -> Path | None:
        path = self.dir / digest / "poses.json"
        return path if valid_hash(digest) and path.exists() else None

    def summary_path(self, digest: str) -> Path:
        return self.dir / digest / "summary.json"

    def records(self, digests: Sequence[str]) -> list[dict[str, np.ndarray]]:
        from gaitpref.sim.record import load_record

        return [load_record(self.dir / d) for d in digests]
