"""Parsing and validating an LLM's answer. Text in, plain data out: nothing the model writes
is ever executed, only read as JSON and checked against the schema and the task space."""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

from gaitpref.task.envelope import outside
from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS, Omega, one_hot


class InvalidAnswer(Exception):
    """The answer cannot be used; the message is shown to the model when it is re-asked."""


class Refusal(InvalidAnswer):
    """The model declined."""


_FENCE = re.compile(r"```[a-zA-Z]*\s*\n?(.*?)```", re.DOTALL)
_REFUSAL = re.compile(r"\b(i can(?:no|')?t|i'm (?:sorry|unable|not able)|i am (?:sorry|unable|not "
                      r"able)|i won'?t|i must decline|as an ai)\b", re.IGNORECASE)


@dataclass(frozen=True)
class ParsedCandidates:
    omegas: tuple[Omega, ...]
    notes: tuple[str, ...]
    reasoning: str


def _reject_constant(name: str):
    raise ValueError(f"{name} is not allowed")


def _loads(text: str):
    return json.loads(text, parse_constant=_reject_constant)


def extract_json(text: str | None, key: str) -> tuple[dict, str]:
    """The first JSON object in the text that has `key`, and the prose before it. Accepts a
    bare object, one inside a code fence, or one inside prose."""
    if not text or not text.strip():
        raise InvalidAnswer("the answer was empty")
    found_other = False
    starts: list[tuple[str, str]] = [(text.strip(), "")]
    starts += [(m.group(1).strip(), text[: m.start()]) for m in _FENCE.finditer(text)]
    for chunk, before in starts:
        try:
            obj = _loads(chunk)
        except ValueError:
            continue
        if isinstance(obj, dict) and key in obj:
            return obj, before.strip()
        found_other = True
    decoder = json.JSONDecoder(parse_constant=_reject_constant)
    for m in re.finditer(r"\{", text):
        try:
            obj, _ = decoder.raw_decode(text, m.start())
        except ValueError:
            continue
        if isinstance(obj, dict) and key in obj:
            return obj, text[: m.start()].strip().rstrip("`").strip()
        found_other = True
    if f'"{key}"' in text:
        raise InvalidAnswer(f"the JSON object with \"{key}\" is not valid JSON")
    if found_other:
        raise InvalidAnswer(f"the JSON object has no \"{key}\" field")
    if _REFUSAL.search(text):
        raise Refusal(f"the model declined: {one_line(text, 160)}")
    raise InvalidAnswer("no JSON object was found in the answer")


def one_line(text: str, limit: int = 200) -> str:
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def _number(item: dict, key: str, where: str, bounds: tuple[float, float]) -> float:
    value = item.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidAnswer(f"{where}: \"{key}\" must be a number, got {json.dumps(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise InvalidAnswer(f"{where}: \"{key}\" must be finite")
    lo, hi = bounds
    if not lo - 1e-9 <= value <= hi + 1e-9:
        raise InvalidAnswer(f"{where}: {key} {value:g} is outside [{lo:g}, {hi:g}]")
    return min(max(value, lo), hi)


def parse_candidates(text: str | None, n: int) -> ParsedCandidates:
    obj, prose = extract_json(text, "candidates")
    items = obj["candidates"]
    if not isinstance(items, list):
        raise InvalidAnswer("\"candidates\" must be a list")
    if len(items) < n:
        raise InvalidAnswer(f"expected {n} candidates, got {len(items)}")
    omegas: list[Omega] = []
    notes: list[str] = []
    for i, item in enumerate(items[:n]):  # extra candidates are dropped, not an error
        where = f"candidate {i + 1}"
        if not isinstance(item, dict):
            raise InvalidAnswer(f"{where} must be an object with velocity, pitch and gait")
        v = _number(item, "velocity", where, VELOCITY_BOUNDS)
        p = _number(item, "pitch", where, PITCH_BOUNDS)
        gait = item.get("gait")
        if not isinstance(gait, str) or gait.strip().lower() not in GAITS:
            raise InvalidAnswer(f"{where}: gait must be one of {', '.join(GAITS)}, "
                                f"got {json.dumps(gait)}")
        why = outside(v, p, gait.strip().lower())
        if why:
            raise InvalidAnswer(f"{where}: {why}")
        omega = Omega(v, p, *one_hot(gait.strip().lower()))
        if omega in omegas:
            raise InvalidAnswer(f"{where} repeats candidate {omegas.index(omega) + 1}; "
                                "all candidates must differ")
        omegas.append(omega)
        note = item.get("why", "")
        notes.append(one_line(note, 200) if isinstance(note, str) else "")
    reasoning = obj.get("reasoning")
    reasoning = reasoning.strip() if isinstance(reasoning, str) and reasoning.strip() else prose
    return ParsedCandidates(tuple(omegas), tuple(notes), reasoning)


def parse_ranking(text: str | None, m: int) -> tuple[list[int], str]:
    obj, prose = extract_json(text, "ranking")
    ranking = obj["ranking"]
    if not isinstance(ranking, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in ranking):
        raise InvalidAnswer("\"ranking\" must be a list of integer ids")
    if sorted(ranking) != list(range(m)):
        raise InvalidAnswer(f"\"ranking\" must list each id 0..{m - 1} exactly once, "
                            f"got {json.dumps(ranking)}")
    reasoning = obj.get("reasoning")
    return list(ranking), reasoning.strip() if isinstance(reasoning, str) else prose
