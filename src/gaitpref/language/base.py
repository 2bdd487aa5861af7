"""The one interface every candidate source implements, and the small types it returns."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Protocol, Sequence, runtime_checkable

from gaitpref.language.errors import LanguageError
from gaitpref.task.omega import Omega

MAX_CANDIDATES = 32


@dataclass(frozen=True)
class Candidate:
    omega: Omega
    rationale: str = ""
    source: str = ""  # where it came from: a library entry, "llm", "uniform"

    def to_json(self) -> dict:
        return {"omega": self.omega.to_list(), "gait": self.omega.gait,
                "rationale": self.rationale, "source": self.source}


@dataclass(frozen=True)
class Proposal:
    description: str
    backend: str
    candidates: tuple[Candidate, ...]
    reasoning: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def omegas(self) -> list[Omega]:
        return [c.omega for c in self.candidates]

    def to_json(self) -> dict:
        out = {"description": self.description, "backend": self.backend,
               "candidates": [c.to_json() for c in self.candidates]}
        if self.reasoning is not None:
            out["reasoning"] = self.reasoning
        return out


@runtime_checkable
class CandidateGenerator(Protocol):
    """PL (random), the offline prior and the LLM all answer the same four questions."""

    name: str

    def propose_detailed(self, description: str, n: int, seed: int = 0) -> Proposal:
        """n distinct, valid candidates with where each came from."""
        ...

    def propose(self, description: str, n: int, seed: int = 0) -> list[Omega]:
        """n distinct, valid candidate omegas (the LGPL/PL query set)."""
        ...

    def best_guess(self, description: str) -> Omega:
        """The single most likely omega (the L2R baseline)."""
        ...

    def revise(self, description: str, current_omega: Omega, feedback_text: str) -> Omega:
        """A new omega after the user says in words what to change (the L2RF baseline)."""
        ...

    def rank(self, description: str, summaries: Sequence[dict]) -> list[int]:
        """Indices of the rollouts' summaries, best match first (the LPL baseline)."""
        ...


class ProposeMixin:
    """propose() as the omegas of propose_detailed()."""

    def propose(self, description: str, n: int, seed: int = 0) -> list[Omega]:
        return self.propose_detailed(description, n, seed).omegas  # type: ignore[attr-defined]


MAX_DESCRIPTION = 500  # characters, whitespace collapsed: the CLI's argument and the app's field
MAX_FEEDBACK = 500


def check_text(value: object, what: str, limit: int, empty_hint: str = "") -> str:
    """User text, checked the one way wherever it enters (the CLI, the app, the study): a str,
    runs of whitespace collapsed to one space, not empty, at most `limit` characters, and
    only Unicode characters: no lone UTF-16 surrogate (JSON's "\\ud800" decodes to one, and so
    does a non-UTF-8 byte in argv), which SQLite, the tokenizer and HTTP clients cannot encode."""
    if value is None:
        raise LanguageError(f"{what} is missing")
    if not isinstance(value, str):
        raise LanguageError(f"{what} must be a string, got {type(value).__name__}")
    text = " ".join(value.split())
    if not text:
        raise LanguageError(f"{what} is empty{empty_hint}")
    if len(text) > limit:
        raise LanguageError(f"{what} is {len(text)} characters; the limit is {limit}")
    bad = next((i for i, ch in enumerate(text) if "\ud800" <= ch <= "\udfff"), None)
    if bad is not None:
        raise LanguageError(f"{what} is not valid text: character {bad + 1} is a lone surrogate "
                            f"(U+{ord(text[bad]):04X}), half of a UTF-16 pair or a byte that is "
                            "not UTF-8")
    return text


def check_description(description: object) -> str:
    return check_text(description, "the description", MAX_DESCRIPTION,
                      "; say what behaviour you want")


def check_feedback(feedback: object) -> str:
    return check_text(feedback, "the feedback", MAX_FEEDBACK, "; say what to change")


def check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_CANDIDATES:
        raise LanguageError(f"n must be an integer in [1, {MAX_CANDIDATES}], got {n!r}")
    return n


def text_seed(*parts: object) -> int:
    """A stable 63-bit seed from text (Python's hash() is salted per process)."""
    digest = hashlib.sha256("\x1f".join(map(str, parts)).encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little") >> 1
