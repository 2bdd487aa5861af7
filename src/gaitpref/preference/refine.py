"""The next round's candidates after a fit: the app's Refine and the study's lgpl-refine.

A round is informative where the fit is unsure, so the candidates are placed by what it
believes (`Belief`):

1. the learned omega itself (the person sees what was learned, and ranks it against the rest);
2. every gait the person has not been shown yet (`seen_gaits`), at the learned velocity and
   pitch (as far as that gait's envelope goes): a ranking can only overturn a gait it saw,
   and the gait posterior of a gait never shown is the language prior's belief alone, not
   evidence. A gait that was shown and ranked low is ruled out by that ranking and gets no
   probe unless the posterior still gives it weight (3). Where more gaits are unseen than
   there are slots, they take the learned omega's slot too;
3. where the gait is uncertain, the runner-up gait (P(gait) >= `min_gait_probability`; up to
   `max_gait_alternatives` of the others, most probable first) at the learned velocity and
   pitch, so that only the gait differs and the ranking answers the gait question directly;
3. the remaining slots on an ellipse around the learned velocity and pitch with radii
   `radius` x the Laplace sd (clipped to what a person can tell apart and to a sane
   maximum), evenly spaced in angle from a seeded start, reflected back into the task space
   at its bounds;
4. beside those new candidates, up to `reshown` of the last round's (best first) are shown
   again, and the round is ranked as one: each new candidate is then compared with every old
   one, not only with the last round's best, and the fit reads the round's ranking alone
   (`reshown_candidates`; the app's Refine and the study's lgpl-refine).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Collection, Mapping, Sequence

import numpy as np

from gaitpref.task.envelope import ENVELOPES, clip_into
from gaitpref.task.omega import GAITS, Omega, one_hot

GAIT_WORDS = {"trot": "trotting", "pace": "pacing", "bound": "bounding"}


@dataclass(frozen=True)
class Belief:
    """What a fit believes: the deployed omega, P(gait), and the sd of velocity and pitch
    (None where the fit could not tell)."""

    omega: Omega
    gait_probabilities: tuple[float, float, float]
    velocity_sd: float | None
    pitch_sd: float | None

    @classmethod
    def from_result(cls, result) -> "Belief":
        """From a `gaitpref.preference.learner.LearnResult`."""
        return cls(result.deployed, tuple(result.gait_probabilities),
                   _finite_or_none(result.uncertainty[0]), _finite_or_none(result.uncertainty[1]))

    @classmethod
    def from_stored(cls, raw: Omega, uncertainty: Mapping[str, float | None],
                    gait_probabilities: Mapping[str, float] | None = None) -> "Belief":
        """From what the app stores: the raw omega, the uncertainty by component and P(gait)
        by name where the learner gave it (else the raw omega's gait weights, normalised:
        the discrete-gait learner stores its probabilities there too)."""
        if gait_probabilities:
            probs = np.array([float(gait_probabilities.get(g, 0.0)) for g in GAITS])
            if probs.sum() > 0:
                best = GAITS[int(np.argmax(probs))]
                return cls(Omega.clipped([raw.velocity, raw.pitch, *one_hot(best)]), tuple(float(p) for p in probs / probs.sum()),
                           _finite_or_none(uncertainty.get("velocity")),
                           _finite_or_none(uncertainty.get("pitch")))
        weights = np.clip(raw.gait_weights, 0.0, None)
        probs = weights / weights.sum() if weights.sum() > 0 else np.full(len(GAITS), 1 / len(GAITS))
        return cls(raw.deployed(), tuple(float(p) for p in probs),
                   _finite_or_none(uncertainty.get("velocity")), _finite_or_none(uncertainty.get("pitch")))


@dataclass(frozen=True)
class RefineSettings:
    # where the gait is uncertain, the runner-up gait gets a slot: a gait this probable gets a
    # candidate, at most max_gait_alternatives of them. 0.3, since every gait is shown by
    # round two (probe_unseen_gaits) and one that was shown and lost is ruled out by that
    # ranking: paper's five, n = 8, 5 seeds, lgpl-refine deployed MSE 0.00134 at 0.1 (the
    # slot went to a gait round one had ranked low), 0.00100 at 0.3, 0.00094 at 0.99 (the
    # ellipse at 1.5 sd, steps up to 0.25 m/s / 0.15 rad)
    min_gait_probability: float = 0.3
    max_gait_alternatives: int = 1
    probe_unseen_gaits: bool = True  # every gait not shown yet gets a probe (rule 2)
    # ellipse radii in Laplace sds, and the steps' limits: round two's points far enough apart
    # that their order is decided by speed and pitch, not by near-ties in the rest of the
    # return (paper's five, n = 8, 5 seeds, min_gait_probability 0.99, lgpl-refine deployed
    # MSE: radius 1.0 with steps up to 0.25 m/s / 0.15 rad 0.00108, 1.5 0.00094, 2.5 with
    # steps up to 0.4 / 0.24 0.00085; steps up to 0.15 / 0.09 0.00158)
    radius: float = 2.5
    min_velocity_step: float = 0.05  # m/s: closer than this a person cannot tell them apart
    min_pitch_step: float = 0.04  # rad (about 2 degrees)
    max_velocity_step: float = 0.4  # m/s
    max_pitch_step: float = 0.24  # rad
    # the last round's candidates shown again beside the new ones, best first. Paper's five,
    # 5 seeds, lgpl-refine 4 + 4 deployed MSE against one-shot LGPL 8's 0.00073 (0.00152 at
    # noise 0.1): round one's best alone (the old rule, fitted from both rankings) 0.00090
    # (0.00210), all four 0.00062 (0.00121); 2 + 2 (one-shot 4: 0.00267, 0.0189): 0.00352
    # (0.0356) -> 0.00349 (0.0204) (docs/results)
    reshown: int = 4
    unknown_velocity_sd: float = 0.15  # m/s, where the fit reports no sd
    unknown_pitch_sd: float = 0.1  # rad
    decimals: int = 3


def next_candidates(belief: Belief, n: int, seed: int = 0,
                    settings: RefineSettings = RefineSettings(),
                    seen_gaits: Collection[str] | None = None) -> list[tuple[Omega, str]]:
    """n distinct candidates (omega, why) for the next round, the learned omega first
    (unless more gaits are unseen than n - 1). `seen_gaits`: the gaits of every candidate
    shown so far (None: all of them)."""
    if n < 1:
        return []
    s = settings
    centre = belief.omega.deployed()
    probs = np.asarray(belief.gait_probabilities, dtype=np.float64)
    by_belief = [GAITS[int(g)] for g in np.argsort(-probs, kind="stable")]
    shown = GAITS if seen_gaits is None or not s.probe_unseen_gaits else seen_gaits
    seen = set(shown) | {centre.gait}
    unseen = [g for g in by_belief if g not in seen]
    probes = [(_omega(centre.velocity, centre.pitch, g, s.decimals),
               f"learned, {GAIT_WORDS[g]} instead (not shown yet)") for g in unseen]
    if len(probes) >= n:
        return probes[:n]
    out: list[tuple[Omega, str]] = [(centre, "the learned behaviour"), *probes]
    # keep one slot for velocity and pitch when there are three or more
    gait_slots = len(probes) + min(s.max_gait_alternatives, n - 1 - len(probes) - (1 if n >= 3 else 0))
    for gait in by_belief:
        g = GAITS.index(gait)
        if len(out) - 1 >= gait_slots or gait == centre.gait or gait in unseen \
                or probs[g] < s.min_gait_probability:
            continue
        omega = _omega(centre.velocity, centre.pitch, gait, s.decimals)
        out.append((omega, f"learned, {GAIT_WORDS[gait]} instead ({100 * probs[g]:.0f} % likely)"))
    m = n - len(out)
    if m <= 0:
        return out[:n]
    sd_v = belief.velocity_sd if belief.velocity_sd is not None else s.unknown_velocity_sd
    sd_p = belief.pitch_sd if belief.pitch_sd is not None else s.unknown_pitch_sd
    step_v = float(np.clip(s.radius * sd_v, s.min_velocity_step, s.max_velocity_step))
    step_p = float(np.clip(s.radius * sd_p, s.min_pitch_step, s.max_pitch_step))
    rng = np.random.default_rng(seed & 0xFFFFFFFF)
    start = float(rng.uniform(0.0, 2 * math.pi))
    for k in range(m * 4):  # later turns, half a step off, if reflections made duplicates
        if len(out) >= n:
            break
        angle = start + 2 * math.pi * (k % m) / m + (k // m) * math.pi / m
        scale = 1.0 + 0.5 * (k // m)
        reach = ENVELOPES[centre.gait]  # the round's candidates stay where the gait can go
        v = _reflect(centre.velocity + scale * step_v * math.cos(angle), -reach.max_speed, reach.max_speed)
        p = _reflect(centre.pitch + scale * step_p * math.sin(angle), -reach.max_pitch, reach.max_pitch)
        omega = _omega(v, p, centre.gait, s.decimals)
        if any(omega == o for o, _ in out):
            continue
        out.append((omega, f"learned, moved {omega.velocity - centre.velocity:+.2f} m/s, "
                           f"{math.degrees(omega.pitch - centre.pitch):+.0f} degrees"))
    return out


def reshown_candidates(last_order: Sequence[int], last_omegas: Sequence[Omega], new: Sequence[Omega],
                       settings: RefineSettings = RefineSettings()) -> list[int]:
    """Which of the last round's candidates (`last_omegas`, ranked `last_order`, best first)
    the next round shows again beside its `new` ones: the first `reshown` of them, skipping
    any the new ones already hold (the same omega twice would be two copies of one rollout)."""
    out = [i for i in last_order if not any(last_omegas[i] == o for o in new)]
    return out[:max(0, settings.reshown)]


def _omega(v: float, p: float, gait: str, decimals: int) -> Omega:
    v, p = clip_into(v, p, gait)  # a probe of another gait at the learned speed, as far as that gait goes
    return Omega.clipped([round(v, decimals), round(p, decimals), *one_hot(gait)])


def _reflect(x: float, lo: float, hi: float) -> float:
    """Fold a value that left [lo, hi] back in (a step past a bound goes the other way)."""
    if x > hi:
        x = 2 * hi - x
    if x < lo:
        x = 2 * lo - x
    return float(min(max(x, lo), hi))


def _finite_or_none(value) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None
