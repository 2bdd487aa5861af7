"""The study's rollouts, cached on disk.

A rollout is fully determined by its omega, the rollout spec (seconds, seed, policy, env
settings), its position in the batch (the reset draws each robot's joint noise in turn from
the seed; checked: a robot's record is bit-identical whatever the rest of its batch holds,
for the controller and the learned policy) and the code and model that simulate it. The key
holds all of these; the code and model enter as one fingerprint of the files that make a
rollout (robot model, simulator, policies and their checkpoints, the rollout loop), so a
change to any of them starts a fresh cache rather than reusing stale records.

Studies at several oracle noise levels share their candidates' rollouts this way, and a
re-run after a change to learning only simulates the deployed omegas.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np

from gaitpref.task.omega import Omega

# what decides a rollout, relative to the gaitpref package
_ROLLOUT_SOURCES = ("robot", "sim", "policies", "rollout.py", "task/gaits.py", "task/omega.py")


@lru_cache(maxsize=1)
def rollout_fingerprint() -> str:
    """sha256 over the files (names and bytes) that decide what a rollout records."""
    import gaitpref

    root = Path(gaitpref.__file__).parent
    h = hashlib.sha256()
    for entry in _ROLLOUT_SOURCES:
        path = root / entry
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for f in files:
            if "__pycache__" in f.parts:
                continue
            h.update(str(f.relative_to(root)).encode() + b"\0")
            h.update(f.read_bytes())
    return h.hexdigest()


def default_cache_root() -> Path:
    from gaitpref.language.cache import cache_dir

    return cache_dir() / "study-rollouts"


class RolloutCache:
    """`rollout_batch` with every record kept under root (None: no cache)."""

    def __init__(self, root: Path | None):
        self.root = None if root is None else Path(root) / rollout_fingerprint()[:16]
        self.hits = 0
        self.misses = 0

    def _path(self, omega: Omega, spec, index: int) -> Path:
        values = ",".join(repr(float(v)) for v in omega.deployed().as_tuple())
        key = hashlib.sha256(f"{spec!r}|{index}|{values}".encode()).hexdigest()
        return self.root / key[:2] / f"{key}.npz"

    def rollout_batch(self, omegas: Sequence[Omega], spec) -> list[dict[str, np.ndarray]]:
        from gaitpref.rollout import rollout_batch

        omegas = list(omegas)
        if not omegas:
            return []
        if self.root is None:
            return rollout_batch(omegas, spec)
        paths = [self._path(o, spec, i) for i, o in enumerate(omegas)]
        records = [_load(p) for p in paths]
        if all(r is not None for r in records):
            self.hits += len(records)
            return [_with_omega(r, o) for r, o in zip(records, omegas)]
        # a missing robot must be simulated at its own position in the batch: run it whole
        self.misses += sum(r is None for r in records)
        fresh = rollout_batch(omegas, spec)
        for path, record in zip(paths, fresh):
            _store(path, record)
        return fresh


def _with_omega(record: dict, omega: Omega) -> dict:
    """The record as rollout_batch returns it for this omega (raw, as given)."""
    out = dict(record)
    out["omega"] = omega.to_array()
    return out


def _load(path: Path) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError):  # absent or torn: simulate again
        return None


def _store(path: Path, record: dict[str, np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **{k: np.asarray(v) for k, v in record.items()})  # uncompressed: float noise barely compresses
    tmp.replace(path)
