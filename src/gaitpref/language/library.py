"""The curated behaviour library (behaviours.toml): the one source of behaviour knowledge.
The offline prior samples from it; the LLM prompt takes its in-context examples from it."""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from gaitpref.errors import OmegaError
from gaitpref.files import parse_toml, read_bytes
from gaitpref.language.cache import atomic_write_bytes, cache_dir
from gaitpref.language.errors import LanguageError
from gaitpref.task.omega import GAITS, Omega

# The study's evaluation tasks. The library must not contain them verbatim, or the prior
# (and the LLM's in-context examples) would be handed the answers.
EVALUATION_TASKS: tuple[str, ...] = (
    "a happy dog", "a sad dog", "a scared dog", "an angry dog", "an excited dog",
)
MIN_ENTRIES = 60


def normalise_text(text: str) -> str:
    return " ".join(text.lower().strip().rstrip(".!").split())


@dataclass(frozen=True)
class Behaviour:
    description: str
    omega: Omega  # deployed: one-hot gait
    rationale: str
    tags: tuple[str, ...] = ()

    @property
    def gait(self) -> str:
        return self.omega.gait


@dataclass(frozen=True)
class Neighbour:
    behaviour: Behaviour
    similarity: float
    index: int


@dataclass
class Library:
    entries: tuple[Behaviour, ...]
    digest: str  # sha256 of the TOML bytes: keys the embedding cache
    _embeddings: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self.entries)

    def embeddings(self, embedder) -> np.ndarray:
        """(N, 384) unit rows; cached on disk keyed by the TOML digest and the model."""
        memo = f"{embedder.kind}|{embedder.model_id}"
        if memo in self._embeddings:
            return self._embeddings[memo]
        key = hashlib.sha256(f"{self.digest}|{embedder.model_id}|{embedder.kind}".encode())
        path = cache_dir() / "embeddings" / f"library-{key.hexdigest()[:32]}.npy"
        vecs = None
        try:
            vecs = np.load(path, allow_pickle=False)
            if vecs.shape[0] != len(self.entries):
                vecs = None
        except (FileNotFoundError, ValueError, OSError):
            vecs = None
        if vecs is None:
            vecs = embedder.encode([b.description for b in self.entries])
            buf = io.BytesIO()
            np.save(buf, vecs, allow_pickle=False)
            try:
                atomic_write_bytes(path, buf.getvalue())
            except OSError:
                pass  # a read-only cache only costs speed
        self._embeddings[memo] = vecs
        return vecs

    def nearest(self, query: str, embedder, k: int | None = None) -> list[Neighbour]:
        """Entries by cosine similarity to the query, most similar first."""
        q = embedder.encode([query])[0]
        sims = self.embeddings(embedder) @ q
        order = np.argsort(-sims, kind="stable")
        if k is not None:
            order = order[:k]
        return [Neighbour(self.entries[i], float(sims[i]), int(i)) for i in order]

    def fixed_subset(self, k: int) -> list[Behaviour]:
        """A spread of k entries (every N/k-th), for prompts built without the embedder."""
        step = max(1, len(self.entries) // max(k, 1))
        return list(self.entries[::step][:k])


def _parse_entry(i: int, raw: object) -> Behaviour:
    where = f"behaviour #{i + 1}"
    if not isinstance(raw, dict):
        raise LanguageError(f"{where}: expected a table")
    missing = [k for k in ("description", "velocity", "pitch", "gait", "rationale") if k not in raw]
    if missing:
        raise LanguageError(f"{where}: missing {', '.join(missing)}")
    desc = raw["description"]
    if not isinstance(desc, str) or not desc.strip():
        raise LanguageError(f"{where}: description must be a non-empty string")
    try:
        omega = Omega.make(raw["velocity"], raw["pitch"], raw["gait"])
    except (OmegaError, TypeError) as exc:
        raise LanguageError(f"{where} ({desc!r}): {exc}") from None
    tags = raw.get("tags", [])
    if not isinstance(tags, list) or not all(isinstance(t, str) for t in tags):
        raise LanguageError(f"{where}: tags must be a list of strings")
    return Behaviour(desc.strip(), omega, str(raw["rationale"]).strip(), tuple(tags))


def parse_library(data: bytes, *, min_entries: int = MIN_ENTRIES,
                  source: str = "(shipped)") -> Library:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LanguageError(f"cannot read behaviour library {source}: it is not UTF-8 text "
                            f"(byte {exc.start})") from None
    doc = parse_toml(text, source, "behaviour library", LanguageError)
    raw = doc.get("behaviour", [])
    entries = tuple(_parse_entry(i, r) for i, r in enumerate(raw))
    if len(entries) < min_entries:
        raise LanguageError(f"behaviour library has {len(entries)} entries; needs {min_entries}")
    seen: set[str] = set()
    banned = {normalise_text(t) for t in EVALUATION_TASKS}
    for b in entries:
        key = normalise_text(b.description)
        if key in banned:
            raise LanguageError(f"behaviour library contains the evaluation task {b.description!r}")
        if key in seen:
            raise LanguageError(f"behaviour library lists {b.description!r} twice")
        seen.add(key)
    return Library(entries, hashlib.sha256(data).hexdigest())


_default: Library | None = None


def default_library_bytes() -> bytes:
    return resources.files("gaitpref.language").joinpath("behaviours.toml").read_bytes()


def load_library(path: str | Path | None = None) -> Library:
    """The shipped library (cached per process), or one from a path."""
    global _default
    if path is not None:
        return parse_library(read_bytes(path, "behaviour library", LanguageError), source=str(path))
    if _default is None:
        _default = parse_library(default_library_bytes())
    return _default


def gait_counts(entries: Sequence[Behaviour]) -> dict[str, int]:
    return {g: sum(1 for b in entries if b.gait == g) for g in GAITS}
