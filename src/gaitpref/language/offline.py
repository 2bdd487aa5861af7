"""The offline prior: candidates from the nearest entries of the behaviour library, by
sentence-embedding similarity. No network, no key."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gaitpref.language.base import (Candidate, ProposeMixin, Proposal, check_description,
                                    check_feedback, check_n, text_seed)
from gaitpref.language.feedback import apply_change, parse_feedback
from gaitpref.language.library import Library, Neighbour, load_library
from gaitpref.language.summaries import P_RANGE, V_RANGE, rank_by_target
from gaitpref.task.omega import GAITS, Omega, one_hot


@dataclass(frozen=True)
class PriorSettings:
    temperature: float = 0.05  # softmax over cosine similarity; MiniLM's are compressed
    best_k: int = 5  # neighbours averaged into the best guess
    min_neighbourhood: int = 8  # candidates are drawn from max(this, 2n) nearest entries
    jitter_v: float = 0.07  # m/s: spread around an entry so candidates differ in detail
    jitter_p: float = 0.05  # rad
    min_separation: float = 0.08  # range-scaled distance between same-gait candidates
    decimals: int = 3


def _softmax(sims: np.ndarray, temperature: float) -> np.ndarray:
    z = (sims - sims.max()) / temperature
    w = np.exp(z)
    return w / w.sum()


def _distance(a: Omega, b: Omega) -> float:
    """Range-scaled distance; a different gait counts as far apart."""
    if a.gait != b.gait:
        return np.inf
    return float(np.hypot((a.velocity - b.velocity) / V_RANGE, (a.pitch - b.pitch) / P_RANGE))


class OfflinePrior(ProposeMixin):
    name = "offline"

    def __init__(self, library: Library | None = None, embedder=None,
                 settings: PriorSettings | None = None) -> None:
        from gaitpref.language.embedder import shared_embedder

        self.library = library or load_library()
        self.embedder = embedder or shared_embedder()
        self.settings = settings or PriorSettings()

    # neighbours -------------------------------------------------------------------------------
    def neighbours(self, description: str, k: int | None = None) -> list[Neighbour]:
        return self.library.nearest(check_description(description), self.embedder, k)

    def _round(self, v: float, p: float, gait: str) -> Omega:
        d = self.settings.decimals
        return Omega.clipped([round(float(v), d), round(float(p), d), *one_hot(gait)])

    def _weighted(self, near: Sequence[Neighbour]) -> tuple[Omega, np.ndarray]:
        w = _softmax(np.array([n.similarity for n in near]), self.settings.temperature)
        v = sum(wi * n.behaviour.omega.velocity for wi, n in zip(w, near))
        p = sum(wi * n.behaviour.omega.pitch for wi, n in zip(w, near))
        votes = {g: sum(wi for wi, n in zip(w, near) if n.behaviour.gait == g) for g in GAITS}
        return self._round(v, p, max(GAITS, key=lambda g: votes[g])), w

    # the interface ----------------------------------------------------------------------------
    def best_guess(self, description: str) -> Omega:
        """Similarity-weighted mean speed and pitch of the nearest entries; their majority gait."""
        return self._weighted(self.neighbours(description, self.settings.best_k))[0]

    def propose_detailed(self, description: str, n: int, seed: int = 0) -> Proposal:
        description = check_description(description)
        check_n(n)
        s = self.settings
        k = min(len(self.library), max(s.min_neighbourhood, 2 * n))
        near = self.neighbours(description, k)
        rng = np.random.default_rng([seed & 0xFFFFFFFF, text_seed(description) & 0xFFFFFFFF])
        best, _ = self._weighted(near[: s.best_k])
        probs = _softmax(np.array([nb.similarity for nb in near]), s.temperature * 1.6)
        gaits_near = {nb.behaviour.gait for nb in near}

        # The best guess leads; the rest are similarity-weighted draws from the neighbourhood.
        chosen: list[Candidate] = [Candidate(
            best, f"best guess: weighted blend of the {s.best_k} nearest entries, "
            f"led by \"{near[0].behaviour.description}\"", "best-guess")]
        available = np.ones(len(near), dtype=bool)
        while len(chosen) < n:
            last_slot = len(chosen) == n - 1
            mask = available.copy()
            # Gait coverage: a ranking among one gait cannot tell the user's gait apart.
            if n >= 3 and last_slot and len(gaits_near) > 1 \
                    and len({c.omega.gait for c in chosen}) == 1:
                mask &= np.array([nb.behaviour.gait != chosen[0].omega.gait for nb in near])
            if not mask.any():  # neighbourhood used up: draw again, jitter keeps them apart
                available[:] = True
                mask = available.copy()
            p = np.where(mask, probs, 0.0)
            i = int(rng.choice(len(near), p=p / p.sum()))
            available[i] = False
            chosen.append(self._jittered(near[i], chosen, rng))
        return Proposal(description, self.name, tuple(chosen),
                        extra={"neighbours": [(nb.behaviour.description, round(nb.similarity, 3))
                                              for nb in near[:5]]})

    def _jittered(self, nb: Neighbour, chosen: list[Candidate], rng) -> Candidate:
        s = self.settings
        base = nb.behaviour.omega
        omega = base
        for attempt in range(40):
            grow = 1.0 + attempt / 8  # widen the jitter when the neighbourhood is crowded
            omega = self._round(base.velocity + rng.normal(0, s.jitter_v * grow),
                                base.pitch + rng.normal(0, s.jitter_p * grow), base.gait)
            if all(_distance(omega, c.omega) >= s.min_separation for c in chosen):
                break
        else:  # crowded: settle for merely distinct
            while any(omega == c.omega for c in chosen):
                omega = self._round(rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), base.gait)
        why = f"{nb.behaviour.rationale} (like \"{nb.behaviour.description}\", " \
              f"similarity {nb.similarity:.2f})"
        return Candidate(omega, why, nb.behaviour.description)

    def revise(self, description: str, current_omega: Omega, feedback_text: str) -> Omega:
        """Rules for the common words (faster, head up, trot...); feedback they do not cover
        moves the omega halfway toward the library's best guess for the feedback itself."""
        description = check_description(description)
        feedback = check_feedback(feedback_text)
        change = parse_feedback(feedback)
        if not change.empty:
            return apply_change(current_omega, change)
        # Both parts are checked; together they may be longer than one field's limit.
        near = self.library.nearest(f"{description}, {feedback}", self.embedder, self.settings.best_k)
        target = self._weighted(near)[0]
        mid = (current_omega.deployed().to_array() + target.to_array()) / 2
        return self._round(mid[0], mid[1], target.gait)

    def rank(self, description: str, summaries: Sequence[dict]) -> list[int]:
        return rank_by_target(self.best_guess(description), summaries)
