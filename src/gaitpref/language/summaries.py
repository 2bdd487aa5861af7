"""Rollout summaries (summary.json) as the re-rankers read them, and the offline LPL score."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from gaitpref.language.errors import LanguageError
from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS, Omega

V_RANGE = VELOCITY_BOUNDS[1] - VELOCITY_BOUNDS[0]
P_RANGE = PITCH_BOUNDS[1] - PITCH_BOUNDS[0]
GAIT_MISS_WEIGHT = 0.5  # a wrong gait is as visible as about 70 % of the speed range
FELL_PENALTY = 2.0  # a fall is never a good rendition of anything


@dataclass(frozen=True)
class Measured:
    """What a rollout did (not what it was told)."""

    mean_velocity: float
    mean_pitch: float
    gait_match: dict[str, float]
    fell: bool
    omega: Omega | None

    @property
    def gait(self) -> str:
        return max(GAITS, key=lambda g: self.gait_match[g])

    def figures(self) -> dict:
        """The figures an LLM re-ranker is shown (rounded: the noise is not informative)."""
        out = {"mean_velocity": round(self.mean_velocity, 3),
               "mean_pitch": round(self.mean_pitch, 3),
               "gait_match": {g: round(self.gait_match[g], 3) for g in GAITS},
               "fell": self.fell}
        if self.omega is not None:
            out["commanded"] = {"velocity": round(self.omega.velocity, 3),
                                "pitch": round(self.omega.pitch, 3), "gait": self.omega.gait}
        return out


def _number(summary: dict, key: str, where: str) -> float:
    value = summary.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LanguageError(f"{where}: {key} must be a finite number, got {value!r}")
    return float(value)


def parse_summary(summary: dict, index: int = 0) -> Measured:
    where = f"summary #{index}"
    if not isinstance(summary, dict):
        raise LanguageError(f"{where}: expected a JSON object")
    match = summary.get("gait_match")
    if not isinstance(match, dict) or set(GAITS) - set(match):
        raise LanguageError(f"{where}: gait_match must give {', '.join(GAITS)}")
    gm = {g: _number(match, g, f"{where} gait_match") for g in GAITS}
    omega = None
    if summary.get("omega") is not None:
        try:
            omega = Omega.from_sequence(summary["omega"])
        except Exception as exc:  # OmegaError or a non-iterable
            raise LanguageError(f"{where}: omega: {exc}") from None
    return Measured(_number(summary, "mean_velocity", where), _number(summary, "mean_pitch", where),
                    gm, bool(summary.get("fell", False)), omega)


def parse_summaries(summaries: Sequence[dict]) -> list[Measured]:
    if not isinstance(summaries, (list, tuple)) or not summaries:
        raise LanguageError("need at least one rollout summary to rank")
    return [parse_summary(s, i) for i, s in enumerate(summaries)]


def match_score(target: Omega, m: Measured) -> float:
    """Higher is better: minus a squared distance, each component scaled by its range, between
    the measured behaviour and the target; the gait term is 0 when the target gait is the best
    matched one, rising to 1 as another gait wins by 0.1 or more."""
    dv = (m.mean_velocity - target.velocity) / V_RANGE
    dp = (m.mean_pitch - target.pitch) / P_RANGE
    lead = max(m.gait_match.values()) - m.gait_match[target.gait]
    miss = min(1.0, max(0.0, lead / 0.1))
    return -(dv * dv + dp * dp + GAIT_MISS_WEIGHT * miss
             + 0.1 * (1.0 - m.gait_match[target.gait])  # breaks ties among right-gait rollouts
             + (FELL_PENALTY if m.fell else 0.0))


def rank_by_target(target: Omega, summaries: Sequence[dict]) -> list[int]:
    measured = parse_summaries(summaries)
    scores = [match_score(target, m) for m in measured]
    return sorted(range(len(scores)), key=lambda i: (-scores[i], i))
