"""Random candidates (the PL baseline): uniform over the task space, seeded; no language."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from gaitpref.language.base import (Candidate, ProposeMixin, Proposal, check_description,
                                    check_n, text_seed)
from gaitpref.language.summaries import parse_summaries
from gaitpref.task.envelope import scale_into
from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS, Omega, one_hot

CENTRE = Omega(0.0, 0.0, 1 / 3, 1 / 3, 1 / 3)  # the middle of the task space


class RandomGenerator(ProposeMixin):
    name = "random"

    def __init__(self, seed: int = 0, decimals: int = 3) -> None:
        self.seed = seed
        self.decimals = decimals

    def _draw(self, rng: np.random.Generator) -> Omega:
        v, p = float(rng.uniform(*VELOCITY_BOUNDS)), float(rng.uniform(*PITCH_BOUNDS))
        gait = GAITS[int(rng.integers(len(GAITS)))]
        v, p = scale_into(v, p, gait)  # uniform over the gait's envelope
        return Omega(round(v, self.decimals), round(p, self.decimals), *one_hot(gait))

    def propose_detailed(self, description: str, n: int, seed: int = 0) -> Proposal:
        description = check_description(description)
        check_n(n)
        # The description is ignored on purpose: PL knows no language. Same seed, same draws.
        rng = np.random.default_rng([self.seed & 0xFFFFFFFF, seed & 0xFFFFFFFF])
        out: list[Omega] = []
        while len(out) < n:
            omega = self._draw(rng)
            if omega not in out:
                out.append(omega)
        return Proposal(description, self.name,
                        tuple(Candidate(o, "uniform over the gait's envelope", "uniform") for o in out))

    def best_guess(self, description: str) -> Omega:
        """No language, no guess: the centre of the task space (trot when deployed)."""
        check_description(description)
        return CENTRE

    def revise(self, description: str, current_omega: Omega, feedback_text: str) -> Omega:
        """Feedback is not understood: a fresh uniform draw, reproducible for the same inputs."""
        rng = np.random.default_rng(text_seed(self.seed, description, current_omega, feedback_text))
        return self._draw(rng)

    def rank(self, description: str, summaries: Sequence[dict]) -> list[int]:
        """A seeded random order (a chance-level re-ranker)."""
        m = len(parse_summaries(summaries))
        rng = np.random.default_rng(text_seed(self.seed, description, m))
        return [int(i) for i in rng.permutation(m)]
