"""The learning objective: how likely a ranking is under an omega, and the prior.

The policy runs one gait, so the gait is a discrete choice: for each hypothesis h = (gait
g, temperature tau) the free parameters are x = (velocity, pitch) and omega_g(x) =
[x, onehot(g)]. Every hypothesis is a row of x (H, 2); all rows are evaluated in one batched
pass. tau is how consistent the person is assumed to be (a Bradley-Terry temperature, the
inverse of a rationality); several can be compared by their evidence like the gaits.

u_h(x) (n, S) are the length-normalised segment returns of the ranked rollouts under the
project's one reward (`gaitpref.task.reward.reward`), divided by tau. The negative log
posterior of x under hypothesis h, up to a constant:

    E_h(x) = nll(u_h(x)) + 1/2 sum_c ((x_c - mu_c) / sigma_c)^2

with mu the candidates' mean velocity and pitch and sigma the prior's widths. Two
likelihoods of the same rankings (`LearnConfig.likelihood`), each counting a ranking of m
rollouts as m - 1 comparisons' worth of evidence (its pairs are not independent):

- "bt", the paper's: Bradley-Terry over sub-segment comparisons (i, a) vs (j, b), target y,
      nll = (m - 1) * mean_c [softplus(d_c) - y_c d_c],   d_c = u_i(a) - u_j(b);
- "pl": Plackett-Luce over the ranking of the rollouts' aligned segments (the same window of
  each), averaged over windows s, groups G_1..G_K best first, ties by Breslow's rule:
      nll = mean_s sum_k [ |G_k| logsumexp_{j in G_k..G_K} u_j(s) - sum_{i in G_k} u_i(s) ].

Each likelihood is implemented once (`RankingData.nll`) and returns its gradient with
respect to u; `Objective.value_and_grad` pulls that back through u's dependence on x, so the
segment-pair tensors never enter autograd. The reward is quadratic in velocity and pitch
(`gaitpref.task.reward`), hence so is every u: with z = x - mu,

    u(x) = c + b z + 1/2 z^T A z    per (hypothesis, rollout, segment),

read off the reward once per objective on a stencil of x (`UtilityQuadratic`, checked at a
further point), after which each evaluation of E costs O(n S) instead of O(n T) plus autograd.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from gaitpref.errors import ConfigError
from gaitpref.preference.ranking import RankedSet
from gaitpref.preference.segments import SegmentComparisons, SegmentSpec, segment_returns
from gaitpref.task.omega import GAITS, LOWER, UPPER
from gaitpref.task.reward import RewardFeatures, RewardWeights, reward

LIKELIHOODS = ("bt", "pl")
DTYPE = torch.float64


class RankingData:
    """The rankings in the two forms the likelihoods read: the segment comparisons of all
    their pairs (BT) and, per ranked group, its members and the rollouts not ranked above it
    (PL)."""

    def __init__(self, sets: Sequence[RankedSet], n: int, length: int, spec: SegmentSpec,
                 seed: int = 0):
        if not sets:
            raise ConfigError("learning needs at least one ranking")
        pair_parts, target_parts = zip(*(s.pair_arrays() for s in sets))
        pairs, targets = np.concatenate(pair_parts), np.concatenate(target_parts)
        if int(pairs.max()) >= n:
            raise ConfigError(f"a ranking names rollout {int(pairs.max())} but there are {n}")
        self.sets = tuple(sets)
        self.n = n
        self.comparisons = SegmentComparisons.build(pairs, targets, length, spec, seed)
        self.n_eff = sum(s.ranking.n - 1 for s in sets)
        members, risk = [], []
        for s in sets:
            idx = np.asarray(s.indices)
            for k, group in enumerate(s.ranking.groups):
                below = [i for g in s.ranking.groups[k:] for i in g]
                member_row, risk_row = np.zeros(n), np.zeros(n)
                member_row[idx[list(group)]] = 1.0
                risk_row[idx[below]] = 1.0
                members.append(member_row)
                risk.append(risk_row)
        self.members = torch.as_tensor(np.array(members), dtype=DTYPE)  # (K, n)
        self.log_risk = torch.log(torch.as_tensor(np.array(risk), dtype=DTYPE))  # 0 or -inf
        self.group_sizes = self.members.sum(dim=1)  # (K,)

    @property
    def pairs(self) -> torch.Tensor:
        return self.comparisons.pairs

    @property
    def targets(self) -> torch.Tensor:
        return self.comparisons.targets

    def nll(self, u: torch.Tensor, likelihood: str) -> tuple[torch.Tensor, torch.Tensor]:
        """Negative log-likelihood (H,) of the rankings for utilities u (H, n, S), and its
        gradient (H, n, S) with respect to u."""
        if likelihood == "bt":
            return self._bt(u)
        if likelihood == "pl":
            return self._pl(u)
        raise ConfigError(f"likelihood {likelihood!r} unknown; expected one of {', '.join(LIKELIHOODS)}")

    def _bt(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        comps = self.comparisons
        value = u.new_zeros(u.shape[:-2])
        grad = torch.zeros_like(u)
        with torch.no_grad():
            for batch in comps.batches():
                d, y = comps.differences(u, batch)
                # BCE with logits d and target y: softplus(d) - y d; derivative sigmoid(d) - y
                value += (F.softplus(d) - y * d).flatten(start_dim=u.dim() - 2).sum(-1)
                comps.add_adjoint(torch.sigmoid(d) - y, batch, grad)
        scale = self.n_eff / max(comps.count, 1)
        return value * scale, grad * scale

    def _pl(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.enable_grad():
            u = u.detach().requires_grad_(True)
            # (H, K, S): logsumexp over each group's risk set of every window's utilities
            lse = torch.logsumexp(u.unsqueeze(-3) + self.log_risk[:, :, None], dim=-2)
            chosen = torch.einsum("kn,...ns->...ks", self.members, u)
            value = (self.group_sizes[:, None] * lse - chosen).sum(dim=-2).mean(dim=-1)
            (grad,) = torch.autograd.grad(value.sum(), u)
        return value.detach(), grad


class UtilityQuadratic:
    """u (H, n, S) as the exact quadratic c + b z + 1/2 z^T A z in z = x - centre, its
    coefficients read off `utilities` on a stencil: u(0), u(+-h_d e_d), u(h_1 e_1 + h_2 e_2)."""

    STEP = (UPPER[:2] - LOWER[:2]) / 4  # a quarter of the box: a quadratic is exact at any step
    CHECK = (-0.7, 1.3)  # a further point, in steps, where the quadratic must agree with u
    TOLERANCE = 1e-9  # relative to the largest |u|; rounding leaves ~1e-15

    def __init__(self, utilities, centre: torch.Tensor, rows: int):
        h = torch.as_tensor(self.STEP, dtype=DTYPE)
        points = h * torch.tensor([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], self.CHECK],
                                  dtype=DTYPE)  # (7, 2)
        with torch.no_grad():  # one batched pass of the reward: 7 x (H, n, S)
            u0, up1, um1, up2, um2, up12, check = utilities((centre + points)[:, None, :].expand(-1, rows, 2))
        self.centre = centre
        self.c = u0
        self.b = torch.stack([(up1 - um1) / (2 * h[0]), (up2 - um2) / (2 * h[1])], dim=-1)
        a11 = (up1 + um1 - 2 * u0) / h[0] ** 2
        a22 = (up2 + um2 - 2 * u0) / h[1] ** 2
        a12 = (up12 - up1 - up2 + u0) / (h[0] * h[1])
        # (H, n, S, 2, 2)
        self.a = torch.stack([torch.stack([a11, a12], -1), torch.stack([a12, a22], -1)], -1)
        error = float((self.at((centre + points[-1]).expand(rows, 2))[0] - check).abs().max())
        if error > self.TOLERANCE * (1.0 + float(u0.abs().max())):  # (a NaN goes on as before)
            raise ConfigError(f"the reward is not quadratic in velocity and pitch (off by {error:.3g} "
                              "at a check point), which the learning objective relies on")

    def rows(self, index: Sequence[int], scale: torch.Tensor) -> "UtilityQuadratic":
        """The quadratic of rows `index` of this one, each times `scale` (H, 1, 1)."""
        out = object.__new__(UtilityQuadratic)
        out.centre = self.centre
        out.c = self.c[index] * scale
        out.b = self.b[index] * scale[..., None]
        out.a = self.a[index] * scale[..., None, None]
        return out

    def at(self, x: torch.Tensor, rows: slice = slice(None)) -> tuple[torch.Tensor, torch.Tensor]:
        """u (H, n, S) and du/dx (H, n, S, 2) at x (H, 2), for the hypotheses `rows`."""
        z = (x - self.centre)[:, None, None, :, None]  # (H, 1, 1, 2, 1)
        a, b = self.a[rows], self.b[rows]
        az = (a @ z)[..., 0]  # (H, n, S, 2)
        du = b + az
        u = self.c[rows] + ((b + 0.5 * az) * z[..., 0]).sum(-1)
        return u, du


class Objective:
    """E_h(x) for the hypotheses h = (gaits[r], temperatures[r]), one row r of x each
    (`gaits` are indices into GAITS; one temperature serves every row)."""

    def __init__(self, features: RewardFeatures, data: RankingData, gaits: Sequence[int],
                 prior_mean: Sequence[float], prior_sd: Sequence[float], likelihood: str,
                 temperatures: float | Sequence[float], weights: RewardWeights = RewardWeights()):
        if likelihood not in LIKELIHOODS:
            raise ConfigError(f"likelihood {likelihood!r} unknown; expected one of {', '.join(LIKELIHOODS)}")
        self.features = features
        self.data = data
        self.gaits = tuple(int(g) for g in gaits)
        self.likelihood = likelihood
        self.weights = weights
        self.k = data.comparisons.spec.k
        self.starts = data.comparisons.starts
        taus = torch.as_tensor(temperatures, dtype=DTYPE).reshape(-1).expand(len(self.gaits))
        self.temperatures = tuple(float(t) for t in taus)
        self._inv_tau = (1.0 / taus)[:, None, None]  # (H, 1, 1)
        self._one_hot = torch.eye(len(GAITS), dtype=DTYPE)[list(self.gaits)]  # (H, 3)
        self.prior_mean = torch.as_tensor(prior_mean, dtype=DTYPE)
        self.prior_precision = 1.0 / torch.as_tensor(prior_sd, dtype=DTYPE) ** 2
        self._quadratic: UtilityQuadratic | None = None  # built on the first value_and_grad

    # pieces -----------------------------------------------------------------------------------
    def omegas(self, x: torch.Tensor) -> torch.Tensor:
        """(..., H, 5): each row's velocity and pitch with its hypothesis' one-hot gait."""
        return torch.cat([x, self._one_hot.expand(x.shape[:-1] + self._one_hot.shape[-1:])], dim=-1)

    def utilities(self, x: torch.Tensor) -> torch.Tensor:
        """u (..., H, n, S): segment returns over tau under each row's omega, x (..., H, 2)."""
        return self._segment_returns(x, self._one_hot) * self._inv_tau

    def _segment_returns(self, x: torch.Tensor, one_hot: torch.Tensor) -> torch.Tensor:
        """(..., G, n, S) segment returns at temperature 1 under [x, one_hot] per row."""
        omegas = torch.cat([x, one_hot.expand(x.shape[:-1] + one_hot.shape[-1:])], dim=-1)
        per_step = reward(self.features, omegas[..., None, :], self.weights)  # (..., G, n, T)
        return segment_returns(per_step, self.starts, self.k)

    def _build_quadratic(self) -> UtilityQuadratic:
        """The rows' quadratics from one stencil pass per distinct gait: a row's utilities are
        its gait's at temperature 1, times 1/tau (three temperatures: a third of the reward
        passes)."""
        distinct = list(dict.fromkeys(self.gaits))
        one_hot = torch.eye(len(GAITS), dtype=DTYPE)[distinct]
        unit = UtilityQuadratic(lambda x: self._segment_returns(x, one_hot), self.prior_mean, len(distinct))
        return unit.rows([distinct.index(g) for g in self.gaits], self._inv_tau)

    def prior(self, x: torch.Tensor) -> torch.Tensor:
        return 0.5 * torch.sum(self.prior_precision * (x - self.prior_mean) ** 2, dim=-1)

    def nll(self, x: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.data.nll(self.utilities(x), self.likelihood)[0]

    # value, gradient, curvature ---------------------------------------------------------------
    def value_and_grad(self, x: torch.Tensor, rows: slice = slice(None)) -> tuple[torch.Tensor, torch.Tensor]:
        """E (H,) and dE/dx (H, 2) for every row at once (or for the rows `rows`, x holding
        only theirs)."""
        x = torch.as_tensor(x, dtype=DTYPE).detach()
        if self._quadratic is None:
            self._quadratic = self._build_quadratic()
        u, du = self._quadratic.at(x, rows)
        nll, grad_u = self.data.nll(u, self.likelihood)
        grad = torch.einsum("hns,hnsd->hd", grad_u, du) + self.prior_precision * (x - self.prior_mean)
        return nll + self.prior(x), grad

    def hessian(self, x: torch.Tensor, step: float = 1e-5) -> torch.Tensor:
        """d2E/dx2 (H, 2, 2) by central differences of the exact gradient (four batched
        gradient evaluations; exact to about 1e-9 for this smooth, low-dimensional E)."""
        x = torch.as_tensor(x, dtype=DTYPE).detach()
        columns = []
        for c in range(x.shape[-1]):
            e = torch.zeros_like(x)
            e[:, c] = step
            columns.append((self.value_and_grad(x + e)[1] - self.value_and_grad(x - e)[1]) / (2 * step))
        hess = torch.stack(columns, dim=-1)
        return 0.5 * (hess + hess.transpose(-1, -2))

    def segment_accuracy(self, x: torch.Tensor) -> torch.Tensor:
        """(H,) fraction of segment comparisons each row orders as labelled (ties: half)."""
        comps = self.data.comparisons
        with torch.no_grad():
            u = self.utilities(torch.as_tensor(x, dtype=DTYPE))
            correct = u.new_zeros(u.shape[:-2])
            for batch in comps.batches():
                d, y = comps.differences(u, batch)
                agree = torch.where(y == 1.0, (d > 0).to(DTYPE), torch.full_like(d, 0.5))
                correct += agree.flatten(start_dim=u.dim() - 2).sum(-1)
        return correct / max(comps.count, 1)
