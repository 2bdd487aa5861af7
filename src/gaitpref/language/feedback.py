"""Plain-words feedback ("a bit faster, head up") to an omega change, for the offline L2RF
baseline. Rules, not a model: transparent, and enough for the words people use most."""

from __future__ import annotations

import re
from dataclasses import dataclass

from gaitpref.task.omega import Omega, one_hot

SPEED_STEP = 0.15  # m/s per "faster"; about one of the paper's prompt grid steps (0.25)
PITCH_STEP = 0.1  # rad per "head up"


@dataclass(frozen=True)
class Change:
    speed: float = 0.0  # change of |velocity|
    direction: int = 0  # +1 forward, -1 backward, 0 keep
    stop: bool = False
    pitch: float = 0.0
    gait: str | None = None

    @property
    def empty(self) -> bool:
        return self == Change()


def _rx(*alternatives: str) -> re.Pattern[str]:
    return re.compile("|".join(alternatives), re.IGNORECASE)


# Checked in this order; text a rule matched is blanked so "too fast" is not also "fast".
_SLOWER = _rx(r"\b(?:slower|slow(?:ly)?(?: it)? down|too (?:fast|quick)|less (?:fast|quick)\w*",
              r"not so (?:fast|quick)|calmer|more slowly|gentler|more relaxed)\b")
_FASTER = _rx(r"\b(?:faster|speed(?: it)? up|quicker|too slow\w*|more quickly|hurry|fast",
              r"more energ\w*|livelier|run(?:ning)?)\b")
_STOP = _rx(r"\b(?:stop(?: moving)?|stand(?:ing)? still|don'?t move|stay(?: put)?|in place)\b")
# A direction said outright; descriptions are read with these alone (stated_cues), feedback
# also takes the softer "closer", "approach" ("unsure whether to come closer" states none).
_STATED_BACKWARD = r"\b(?:backwards?|back(?:ing)? (?:up|off|away)|reverse|retreat\w*|away)\b"
_STATED_FORWARD = r"\b(?:forwards?|toward\w*)\b"
_BACKWARD = _rx(_STATED_BACKWARD)
_FORWARD = _rx(_STATED_FORWARD, r"\b(?:approach\w*|closer|ahead)\b")
_HEAD_UP = _rx(r"\b(?:head|nose|chin)s? (?:(?:held |more )?(?:up|higher|high))\b",
               r"\b(?:raise|lift)\w* (?:the |its |your )?(?:head|nose|chin)\b",
               r"\blook(?:ing)? up\b|\bmore proud\w*\b|\bprouder\b")
_HEAD_DOWN = _rx(r"\b(?:head|nose|chin)s? (?:(?:held |more |hanging |hung )?(?:down|lower|low))\b",
                 r"\b(?:lower|drop|bow|hang)\w* (?:the |its |his |her |your )?(?:head|nose|chin)\b",
                 r"\b(?:head|nose|chin)s? (?:hanging|hung|bowed)\b",
                 r"\blook(?:ing)? down\b|\bdroop\w*\b")
_GAITS = (
    ("bound", _rx(r"\b(?:bound\w*|bounc\w*|hop\w*|leap\w*|jump\w*|gallop\w*|springy)\b")),
    ("trot", _rx(r"\btrot\w*\b")),
    # "pace" alone is a gait, but "a faster pace" is about speed.
    ("pace", _rx(r"(?<!faster )(?<!slower )(?<!steady )(?<!quicker )\b(?:pace|pacing|amble\w*)\b")),
)
_MORE = _rx(r"\b(?:much|a lot|way|far|really|very)\b")
_LESS = _rx(r"\b(?:a (?:little )?bit|slightly|a little|somewhat|a touch)\b")


def _take(pattern: re.Pattern[str], text: str) -> tuple[bool, str]:
    found = bool(pattern.search(text))
    return found, pattern.sub(" ", text)


def parse_feedback(text: str) -> Change:
    text = original = " " + " ".join(text.lower().split()) + " "
    scale = 2.0 if _MORE.search(text) else (0.5 if _LESS.search(text) else 1.0)
    slower, text = _take(_SLOWER, text)
    stop, text = _take(_STOP, text)
    faster, text = _take(_FASTER, text)
    back, text = _take(_BACKWARD, text)
    fwd, text = _take(_FORWARD, text)
    up, text = _take(_HEAD_UP, text)
    down, text = _take(_HEAD_DOWN, text)
    gait = next((g for g, rx in _GAITS if rx.search(original)), None)
    speed = SPEED_STEP * scale * ((1 if faster else 0) - (1 if slower else 0))
    pitch = PITCH_STEP * scale * ((1 if up else 0) - (1 if down else 0))
    return Change(speed=speed, direction=_sign(fwd, back), stop=stop and not faster, pitch=pitch,
                  gait=gait)


def _sign(plus: bool, minus: bool) -> int:
    """+1 or -1 for one of two opposite words, 0 for neither or both."""
    return int(plus) - int(minus)


_STATED_FORWARD_RX = _rx(_STATED_FORWARD)


def stated_cues(text: str) -> tuple[int, int]:
    """(direction, head) that a description says outright: +1 forward / head up, -1 backward /
    head down, 0 unsaid (or both said). The offline prior keeps its candidates to them."""
    text = " " + " ".join(text.lower().split()) + " "
    return (_sign(bool(_STATED_FORWARD_RX.search(text)), bool(_BACKWARD.search(text))),
            _sign(bool(_HEAD_UP.search(text)), bool(_HEAD_DOWN.search(text))))


def apply_change(current: Omega, change: Change) -> Omega:
    v = current.velocity
    if change.stop:
        v = 0.0
    else:
        if change.direction and (v == 0 or (v > 0) != (change.direction > 0)):
            v = change.direction * max(abs(v), SPEED_STEP)
        if change.speed:
            sign = (1.0 if v > 0 else -1.0) if v != 0 else float(change.direction or 1)
            v = sign * max(0.0, abs(v) + change.speed)
    p = current.pitch + change.pitch
    gait = change.gait or current.gait
    return Omega.clipped([round(v, 3), round(p, 3), *one_hot(gait)])
