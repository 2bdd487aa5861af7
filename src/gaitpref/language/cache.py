"""On-disk caches of the language layer: the exported ONNX model, the library's embeddings and
the LLM record/replay store. All live under one directory so tests can point it at a tmp dir."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

CACHE_DIR_ENV = "GAITPREF_CACHE_DIR"


def cache_dir() -> Path:
    """$GAITPREF_CACHE_DIR, else the platform's user cache dir for gaitpref."""
    override = os.environ.get(CACHE_DIR_ENV)
    if override:
        return Path(override).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("gaitpref"))


def stable_hash(obj: Any) -> str:
    """sha256 of canonical JSON: the same request always gives the same key."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write via a temporary file and rename, so a concurrent reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


class RecordStore:
    """Record and replay of LLM exchanges: request -> response, one JSON file per key."""

    def __init__(self, root: Path | None = None) -> None:
        self.root = Path(root) if root is not None else cache_dir() / "llm"

    def _path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, request: dict) -> dict | None:
        path = self._path(stable_hash(request))
        try:
            entry = json.loads(path.read_text(encoding="utf-8"))
        except (FileNotFoundError, ValueError, OSError):
            return None  # a missing or corrupt entry is just a miss
        return entry.get("response") if isinstance(entry, dict) else None

    def put(self, request: dict, response: dict) -> None:
        key = stable_hash(request)
        entry = {"request": request, "response": response}
        atomic_write_bytes(self._path(key), json.dumps(entry, indent=1).encode("utf-8"))
