"""An oracle user: ranks rollouts by their true return under a hidden omega*.

Noise-free, the ranking sorts the trajectories by mean per-step reward r_omega* (the project's
one reward). Two kinds of noise can be added, in this order:

- Bradley-Terry sampling with a rationality coefficient beta: the ranking is drawn from the
  Plackett-Luce model with utilities beta * (mean per-step return), so any two trajectories
  appear in order with probability sigmoid(beta * (R_i - R_j)) -- Bradley-Terry -- (drawn with
  the Gumbel trick). beta = inf (or None) is the noise-free ranking.
- a mistake rate epsilon: every one of the C(n, 2) pairwise orders of that ranking is flipped
  independently with probability epsilon, and the full ranking is rebuilt from the flipped
  comparisons by their win counts (Copeland), ties broken at random.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import torch

from gaitpref.errors import ConfigError
from gaitpref.preference.ranking import Ranking
from gaitpref.task.omega import Omega
from gaitpref.task.reward import RewardFeatures, RewardWeights, reward


@dataclass(frozen=True)
class OracleUser:
    omega: Omega  # the user's intended omega*
    rationality: float | None = None  # beta on mean per-step return; None = noise-free
    mistake_rate: float = 0.0  # probability of flipping each pairwise order
    weights: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        if self.rationality is not None and not (0 < self.rationality < math.inf):
            raise ConfigError(f"rationality must be positive and finite (or None, a perfect chooser), "
                              f"got {self.rationality!r}")
        if not (0.0 <= self.mistake_rate <= 1.0):
            raise ConfigError(f"mistake rate must be in [0, 1], got {self.mistake_rate!r}")

    @property
    def noise_free(self) -> bool:
        return (self.rationality is None or math.isinf(self.rationality)) and self.mistake_rate == 0

    def returns(self, trajectories: RewardFeatures | Sequence[dict[str, np.ndarray]]) -> np.ndarray:
        """True mean per-step return (n,) of each trajectory under omega*."""
        features = _as_features(trajectories)
        omega = torch.as_tensor(self.omega.to_array(), dtype=features.forward_velocity.dtype)
        with torch.no_grad():
            per_step = reward(features, omega, self.weights)
        return per_step.mean(dim=-1).reshape(-1).numpy().astype(np.float64)

    def rank(self, trajectories: RewardFeatures | Sequence[dict[str, np.ndarray]],
             seed: int | np.random.Generator | None = 0) -> Ranking:
        return rank_by_returns(self.returns(trajectories), self.rationality, self.mistake_rate,
                               seed)


def rank_by_returns(returns: np.ndarray, rationality: float | None = None,
                    mistake_rate: float = 0.0,
                    seed: int | np.random.Generator | None = 0) -> Ranking:
    """A full strict ranking (best first) of items with the given returns, optionally noisy."""
    returns = np.asarray(returns, dtype=np.float64).reshape(-1)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = len(returns)
    utility = returns.copy()
    if rationality is not None and not math.isinf(rationality):
        utility = rationality * returns + rng.gumbel(size=n)
    order = np.argsort(-utility, kind="stable")
    if mistake_rate <= 0:
        return Ranking.from_order(order.tolist())
    position = np.empty(n, dtype=np.int64)
    position[order] = np.arange(n)
    wins = np.zeros(n)
    for i in range(n):
        for j in range(i + 1, n):
            i_first = position[i] < position[j]
            if rng.random() < mistake_rate:
                i_first = not i_first
            wins[i if i_first else j] += 1
    tie_break = rng.random(n)
    final = np.lexsort((tie_break, -wins))  # most wins first, random among equal wins
    return Ranking.from_order(final.tolist())


def _as_features(trajectories) -> RewardFeatures:
    if isinstance(trajectories, RewardFeatures):
        if trajectories.forward_velocity.dim() == 1:
            return RewardFeatures.stack([trajectories])
        return trajectories
    return RewardFeatures.stack([RewardFeatures.from_record(r) for r in trajectories])
