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
import re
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


_KEY = re.compile(r"^[0-9a-f]{16}/[0-9a-f]{2}/[0-9a-f]{64}\.npz$")


class RolloutCache:
    """`rollout_batch` with every record kept under root (None: no cache).

    store=False: records are read from root but what is simulated is kept in `fresh` (key ->
    record, the key a path under root) rather than written, for the process that runs the
    study to `put`: so the cache has one writer wherever a group ran (a Ray worker on another
    machine may not even see root)."""

    def __init__(self, root: Path | None, store: bool = True):
        self.base = None if root is None else Path(root)
        self.root = None if root is None else self.base / rollout_fingerprint()[:16]
        self.store = store
        self.fresh: dict[str, dict[str, np.ndarray]] = {}
        self.hits = 0
        self.misses = 0

    def _key(self, omega: Omega, spec, index: int) -> str:
        values = ",".join(repr(float(v)) for v in omega.deployed().as_tuple())
        digest = hashlib.sha256(f"{spec!r}|{index}|{values}".encode()).hexdigest()
        return f"{self.root.name}/{digest[:2]}/{digest}.npz"

    def _get(self, key: str) -> dict[str, np.ndarray] | None:
        record = self.fresh.get(key)
        return record if record is not None else _load(self.base / key)

    def put(self, key: str, record: dict[str, np.ndarray]) -> None:
        """Store a record another cache simulated (its `fresh`), unless it is here already."""
        if not _KEY.match(key):
            raise ValueError(f"not a rollout cache key: {key!r}")
        path = self.base / key
        if not path.exists():
            _store(path, record)

    def rollout_batch(self, omegas: Sequence[Omega], spec) -> list[dict[str, np.ndarray]]:
        from gaitpref.rollout import rollout_batch

        omegas = list(omegas)
        if not omegas:
            return []
        if self.root is None:
            return rollout_batch(omegas, spec)
        keys = [self._key(o, spec, i) for i, o in enumerate(omegas)]
        records = [self._get(k) for k in keys]
        if all(r is not None for r in records):
            self.hits += len(records)
            return [_with_omega(r, o) for r, o in zip(records, omegas)]
        # a missing robot must be simulated at its own position in the batch: run it whole
        self.misses += sum(r is None for r in records)
        fresh = rollout_batch(omegas, spec)
        for key, record in zip(keys, fresh):
            if self.store:
                _store(self.base / key, record)
            else:
                self.fresh[key] = record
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
