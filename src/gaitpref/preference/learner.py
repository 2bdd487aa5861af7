"""Learning omega from a ranking: Bradley-Terry over sub-segment comparisons (MAP).

The objective (minimised over omega in the box of `gaitpref.task.omega`):

    L(omega) = mean over segment comparisons of BCE(y, sigmoid((R_i(a) - R_j(b)) / tau))
             + prior_weight * sum_{velocity, pitch} ((omega_c - mu_c) / h_c)^2
             + gait_prior_weight * sum_{gaits} ((omega_g - mu_g) / h_g)^2

R are length-normalised segment returns under the project's reward
(`gaitpref.task.reward.reward`), tau a fixed Bradley-Terry temperature, mu the candidates'
mean omega and h_c the half-width of the component's bounds. Noise-free rankings are
separable, so without the prior (or a fixed tau) the fit would grow the reward's scale
without bound.

The gait prior is weak but not zero. The gait weights enter the reward linearly, and a
ranking is often separated by velocity, pitch and the fixed penalties alone (falls, torque);
the maximum-margin-like fit then sets the gait weights by the *close* pairs -- e.g. two
trotting rollouts, the better of which trots less cleanly because it also walks faster. With
no gait prior the deployed gait was wrong in 10-20 % of oracle draws (n = 8, three seeded
sets of 20 draws, this repository's gait controller; 15-30 % with temperature 0.1 and prior
weight 0.1); a weak pull toward the candidates' gait mix (0.1) brought that to 0-5 %.
Temperature 0.3 and prior weight 0.3 were the best of a small grid (tau 0.1-0.5, weights
0.01-3) on those draws; prior weight 0.1 left the velocity error 1.5x larger. See
`gaitpref.preference.synthetic` to rerun such a comparison.

Omega stays in bounds by construction: omega = lower + (upper - lower) * sigmoid(z), and the
optimiser works on z. Everything is deterministic for a given config (the seed only draws
the random segment subsample).

Since the reward is quadratic in the targets and linear in the gait weights, segment return
*differences* are affine in omega: the data term is a logistic regression, convex in omega,
and the fit converges in a few dozen L-BFGS iterations.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from gaitpref.errors import ConfigError, RankingError, TrajectoryError
from gaitpref.preference.ranking import Ranking
from gaitpref.preference.segments import SegmentComparisons, SegmentSpec, segment_returns
from gaitpref.task.omega import COMPONENTS, DIM, LOWER, UPPER, Omega
from gaitpref.task.reward import RewardFeatures, RewardWeights, reward

OPTIMIZERS = ("lbfgs", "adam")
_DTYPE = torch.float64
_LOWER = torch.as_tensor(LOWER, dtype=_DTYPE)
_SPAN = torch.as_tensor(UPPER - LOWER, dtype=_DTYPE)
_HALF_WIDTH = _SPAN / 2


@dataclass(frozen=True)
class LearnConfig:
    segments: SegmentSpec = field(default_factory=SegmentSpec)
    temperature: float = 0.3  # Bradley-Terry temperature on length-normalised returns
    prior_weight: float = 0.3  # toward the candidates' mean velocity and pitch
    gait_prior_weight: float = 0.1  # toward the candidates' mean gait weights (weak)
    # the prior's centre: the candidates' plain mean, or their mean weighted by rank (halving
    # per place). "ranked" made the learned gait follow the top-ranked candidate's in the
    # default study (deployed MSE at n = 4/8/12: 0.101/0.115/0.083 against 0.084/0.115/0.035)
    prior_centre: str = "mean"
    # the data term is a mean over comparisons, so a fixed prior would weigh as much against
    # 12 ranked rollouts as against 4. A ranking of n carries about n - 1 independent
    # comparisons: scale the prior by (reference_n - 1) / (n - 1); 0 disables the scaling.
    # Measured (default study, deployed MSE n = 4/8/12): unscaled 0.100/0.066/0.034 (worse
    # than top-1's 0.022 at 12); reference 4: 0.100/0.033/0.001 but the n = 8 fit then loses
    # to top-1 at a 30 % oracle mistake rate; reference 6: 0.115/0.066/0.002, robust to noise
    prior_reference_n: int = 6
    optimizer: str = "lbfgs"
    max_iter: int = 200  # L-BFGS iterations or Adam steps
    lr: float = 0.05  # Adam step size (on z); L-BFGS uses unit steps with backtracking
    tolerance: float = 1e-9  # stop when the gradient (on z) or the loss change is below
    seed: int = 0
    weights: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(f"optimizer {self.optimizer!r} unknown; expected lbfgs or adam")
        for name in ("temperature", "lr", "tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive number, got {value!r}")
        for name in ("prior_weight", "gait_prior_weight"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be a non-negative number, got {value!r}")
        if self.prior_centre not in ("mean", "ranked"):
            raise ConfigError(f"prior_centre must be 'mean' or 'ranked', got {self.prior_centre!r}")
        if not isinstance(self.prior_reference_n, int) or self.prior_reference_n < 0:
            raise ConfigError(f"prior_reference_n must be a non-negative integer, got {self.prior_reference_n!r}")
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ConfigError(f"max_iter must be a positive integer, got {self.max_iter!r}")


@dataclass(frozen=True)
class LearnResult:
    omega: Omega  # the raw MAP estimate (gait weights anywhere in [0, 1])
    deployed: Omega  # argmax gait one-hot, what the policy is run with
    loss: float  # final objective (data + prior)
    data_loss: float  # mean BCE over the segment comparisons
    accuracy: float | None  # training pairwise accuracy of whole-trajectory returns (strict pairs)
    segment_accuracy: float  # the same over the segment comparisons (tied pairs: half credit)
    uncertainty: tuple[float, ...]  # Laplace: sqrt(diag(H^-1)) of the loss's Hessian in omega
    prior_mean: tuple[float, ...]
    n_rollouts: int
    n_pairs: int  # trajectory comparisons, C(n, 2)
    n_comparisons: int  # segment comparisons
    length: int  # steps T used per trajectory
    iterations: int
    evaluations: int
    converged: bool
    seconds: float
    config: LearnConfig

    def to_dict(self) -> dict:
        cfg = asdict(self.config)
        return {
            "omega": self.omega.to_list(),
            "omega_deployed": self.deployed.to_list(),
            "gait": self.deployed.gait,
            "loss": self.loss,
            "data_loss": self.data_loss,
            "accuracy": self.accuracy,
            "segment_accuracy": self.segment_accuracy,
            "uncertainty": dict(zip(COMPONENTS, self.uncertainty)),
            "prior_mean": list(self.prior_mean),
            "n_rollouts": self.n_rollouts,
            "n_pairs": self.n_pairs,
            "n_comparisons": self.n_comparisons,
            "length": self.length,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "converged": self.converged,
            "seconds": self.seconds,
            "config": cfg,
        }


def omega_from_z(z: torch.Tensor) -> torch.Tensor:
    """The smooth map from unconstrained z (5,) into the box of omegas."""
    return _LOWER + _SPAN * torch.sigmoid(z)


def z_from_omega(omega: torch.Tensor, margin: float = 1e-3) -> torch.Tensor:
    unit = ((torch.as_tensor(omega, dtype=_DTYPE) - _LOWER) / _SPAN).clamp(margin, 1 - margin)
    return torch.logit(unit)


class PreferenceObjective:
    """The MAP objective for one ranking, as a function of omega (5,)."""

    def __init__(self, features: RewardFeatures, comparisons: SegmentComparisons,
                 prior_mean: torch.Tensor, config: LearnConfig):
        self.features = features
        self.comparisons = comparisons
        self.prior_mean = torch.as_tensor(prior_mean, dtype=_DTYPE)
        self.config = config
        self.k = comparisons.spec.k
        self._inv_tau = 1.0 / config.temperature
        self._norm = 1.0 / max(comparisons.count, 1)
        prior_w = torch.zeros(DIM, dtype=_DTYPE)
        prior_w[:2] = config.prior_weight
        prior_w[2:] = config.gait_prior_weight
        n = int(features.forward_velocity.shape[0])
        if config.prior_reference_n and n > 1:
            prior_w = prior_w * (config.prior_reference_n - 1) / (n - 1)
        self._prior_w = prior_w / _HALF_WIDTH ** 2

    # pieces -----------------------------------------------------------------------------------
    def per_step(self, omega: torch.Tensor) -> torch.Tensor:
        return reward(self.features, omega, self.config.weights)

    def segment_returns(self, omega: torch.Tensor) -> torch.Tensor:
        return segment_returns(self.per_step(omega), self.comparisons.starts, self.k)

    def prior(self, omega: torch.Tensor) -> torch.Tensor:
        return torch.sum(self._prior_w * (omega - self.prior_mean) ** 2)

    def _batch_loss(self, returns: torch.Tensor, batch: slice) -> torch.Tensor:
        diff, y = self.comparisons.differences(returns, batch)
        logits = diff * self._inv_tau
        # BCE with logits, targets broadcast without being expanded: softplus(x) - y x
        return (F.softplus(logits) - y * logits).sum() * self._norm

    def batch_losses(self, omega: torch.Tensor):
        """The data term split by batch: each a differentiable function of omega whose graph
        holds only that batch (the segment returns are recomputed per batch)."""
        batches = self.comparisons.batches()
        if len(batches) == 1:
            yield self._batch_loss(self.segment_returns(omega), batches[0])
            return
        for batch in batches:
            yield self._batch_loss(self.segment_returns(omega), batch)

    def data_loss(self, omega: torch.Tensor) -> torch.Tensor:
        """The data term in one graph (only for small problems, e.g. tests)."""
        return sum(self.batch_losses(omega))

    def loss(self, omega: torch.Tensor) -> torch.Tensor:
        return self.data_loss(omega) + self.prior(omega)

    # optimisation helpers ---------------------------------------------------------------------
    def value_and_grad_z(self, z: torch.Tensor) -> tuple[float, torch.Tensor]:
        """Loss and gradient w.r.t. z. The big (segment-pair) tensors never enter autograd:
        each batch's BCE and its gradient w.r.t. the segment returns are computed in one
        fused pass, then pulled back through the small graph omega(z) -> returns."""
        z = z.detach().requires_grad_(True)
        omega = omega_from_z(z)
        returns = self.segment_returns(omega)
        grad_returns = torch.zeros_like(returns)
        total = 0.0
        with torch.no_grad():
            for batch in self.comparisons.batches():
                total += self._batch_value_grad(returns.detach(), batch, grad_returns)
        prior = self.prior(omega)
        surrogate = prior + torch.sum(returns * grad_returns)
        (grad,) = torch.autograd.grad(surrogate, z)
        return total + float(prior.detach()), grad

    def _batch_value_grad(self, returns: torch.Tensor, batch: slice,
                          grad_out: torch.Tensor) -> float:
        """BCE of one batch (already normalised); adds d(loss)/d(returns) into grad_out."""
        comps = self.comparisons
        i = comps.pairs[batch, 0]
        j = comps.pairs[batch, 1]
        y = comps.targets[batch]
        scale = self._inv_tau
        if comps.spec.mode == "random":
            a = comps.a_index[batch]
            b = comps.b_index[batch]
            ri = torch.gather(returns[i], 1, a)
            rj = torch.gather(returns[j], 1, b)
            x = (ri - rj).mul_(scale)
            yb = y[:, None]
        else:
            ri = returns[i]
            rj = returns[j]
            x = (ri[:, :, None] - rj[:, None, :]).mul_(scale)
            yb = y[:, None, None]
        # softplus(x) - y x, and its derivative sigmoid(x) - y
        e = torch.exp(-torch.abs(x))
        value = float(torch.clamp_min(x, 0).sum() + torch.log1p(e).sum() - (yb * x).sum())
        g = torch.sigmoid(x).sub_(yb).mul_(scale * self._norm)
        if comps.spec.mode == "random":
            gi = torch.zeros_like(returns[i]).scatter_add_(1, a, g)
            gj = torch.zeros_like(returns[j]).scatter_add_(1, b, g)
        else:
            gi = g.sum(dim=2)
            gj = g.sum(dim=1)
        grad_out.index_add_(0, i, gi)
        grad_out.index_add_(0, j, -gj)
        return value * self._norm

    def hessian(self, omega: torch.Tensor) -> torch.Tensor:
        """Hessian (5, 5) of the loss w.r.t. omega, summed batch by batch."""
        omega = torch.as_tensor(omega, dtype=_DTYPE).detach()
        hess = torch.autograd.functional.hessian(self.prior, omega)
        for batch in self.comparisons.batches():
            fn = lambda w, b=batch: self._batch_loss(self.segment_returns(w), b)  # noqa: E731
            hess = hess + torch.autograd.functional.hessian(fn, omega)
        return hess

    def segment_accuracy(self, omega: torch.Tensor) -> float:
        """Fraction of segment comparisons the omega orders as labelled (ties: half credit)."""
        with torch.no_grad():
            returns = self.segment_returns(omega)
            correct = 0.0
            for batch in self.comparisons.batches():
                diff, y = self.comparisons.differences(returns, batch)
                agree = torch.where(y == 1.0, (diff > 0).to(_DTYPE), torch.full_like(diff, 0.5))
                correct += float(agree.sum())
        return correct / max(self.comparisons.count, 1)


def laplace_uncertainty(hessian: torch.Tensor) -> tuple[float, ...]:
    """sqrt(diag(H^-1)); flat directions (eigenvalues <= 1e-12 of the largest) give inf."""
    hess = 0.5 * (hessian + hessian.T)
    evals, evecs = torch.linalg.eigh(hess)
    scale = float(evals.abs().max()) if evals.numel() else 0.0
    if scale == 0.0:
        return tuple(math.inf for _ in range(hess.shape[0]))
    flat = evals <= 1e-12 * scale
    inv = torch.where(flat, torch.zeros_like(evals), 1.0 / evals.clamp_min(1e-300))
    var = (evecs ** 2 * inv).sum(dim=1)
    touched = ((evecs ** 2)[:, flat] > 1e-12).any(dim=1) if flat.any() else torch.zeros(
        hess.shape[0], dtype=torch.bool)
    return tuple(math.inf if bool(t) else math.sqrt(max(float(v), 0.0))
                 for v, t in zip(var, touched))


def _optimise(objective: PreferenceObjective, z0: torch.Tensor, config: LearnConfig
              ) -> tuple[torch.Tensor, int, int, bool]:
    """Minimise over z. Hand-written L-BFGS / Adam on a 5-vector: torch.optim's first use
    imports torch._dynamo (seconds), more than a whole fit takes."""
    if config.optimizer == "lbfgs":
        return lbfgs(objective.value_and_grad_z, z0, config.max_iter, config.tolerance)
    return adam(objective.value_and_grad_z, z0, config.max_iter, config.lr, config.tolerance)


def lbfgs(fun, x0: torch.Tensor, max_iter: int = 100, tolerance: float = 1e-9,
          history: int = 10) -> tuple[torch.Tensor, int, int, bool]:
    """L-BFGS (two-loop recursion) with a backtracking Armijo line search.

    `fun(x) -> (value, gradient)`. Stops when max |gradient| <= tolerance, when a step
    changes the value by less than tolerance * 1e-3 * max(1, |value|), or after max_iter
    iterations. Returns (x, iterations, evaluations, converged)."""
    x = x0.detach().clone()
    f, g = fun(x)
    evaluations = 1
    s_hist: list[torch.Tensor] = []
    y_hist: list[torch.Tensor] = []
    rho_hist: list[float] = []
    for iteration in range(1, max_iter + 1):
        if float(g.abs().max()) <= tolerance:
            return x, iteration - 1, evaluations, True
        q = g.clone()
        alphas = []
        for s, y, rho in zip(reversed(s_hist), reversed(y_hist), reversed(rho_hist)):
            a = rho * float(s @ q)
            q -= a * y
            alphas.append(a)
        if s_hist:
            q *= float(s_hist[-1] @ y_hist[-1]) / float(y_hist[-1] @ y_hist[-1])
        else:
            q *= min(1.0, 1.0 / max(float(g.abs().sum()), 1e-12))
        for (s, y, rho), a in zip(zip(s_hist, y_hist, rho_hist), reversed(alphas)):
            b = rho * float(y @ q)
            q += (a - b) * s
        direction = -q
        slope = float(g @ direction)
        if slope >= 0:  # not a descent direction: restart from steepest descent
            s_hist.clear()
            y_hist.clear()
            rho_hist.clear()
            direction = -g * min(1.0, 1.0 / max(float(g.abs().sum()), 1e-12))
            slope = float(g @ direction)
        step = 1.0
        while True:
            x_new = x + step * direction
            f_new, g_new = fun(x_new)
            evaluations += 1
            if math.isfinite(f_new) and f_new <= f + 1e-4 * step * slope:
                break
            step *= 0.5
            if step < 1e-10:
                return x, iteration, evaluations, True  # no further decrease possible
        s = x_new - x
        y = g_new - g
        sy = float(s @ y)
        if sy > 1e-12 * float(y @ y):
            s_hist.append(s)
            y_hist.append(y)
            rho_hist.append(1.0 / sy)
            if len(s_hist) > history:
                del s_hist[0], y_hist[0], rho_hist[0]
        change = abs(f - f_new)
        x, f, g = x_new, f_new, g_new
        if change <= tolerance * 1e-3 * max(1.0, abs(f)):
            return x, iteration, evaluations, True
    return x, max_iter, evaluations, float(g.abs().max()) <= tolerance


def adam(fun, x0: torch.Tensor, steps: int = 400, lr: float = 0.05, tolerance: float = 1e-9,
         betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8
         ) -> tuple[torch.Tensor, int, int, bool]:
    """Plain Adam; stops early when max |gradient| <= tolerance."""
    x = x0.detach().clone()
    m = torch.zeros_like(x)
    v = torch.zeros_like(x)
    for step in range(1, steps + 1):
        _, g = fun(x)
        if float(g.abs().max()) <= tolerance:
            return x, step, step, True
        m.mul_(betas[0]).add_(g, alpha=1 - betas[0])
        v.mul_(betas[1]).addcmul_(g, g, value=1 - betas[1])
        m_hat = m / (1 - betas[0] ** step)
        v_hat = v / (1 - betas[1] ** step)
        x = x - lr * m_hat / (v_hat.sqrt() + eps)
    return x, steps, steps, False


def prior_mean_of(candidates: np.ndarray, ranking: Ranking | None = None,
                  centre: str = "mean") -> np.ndarray:
    cands = np.asarray(candidates, dtype=np.float64).reshape(-1, DIM)
    if len(cands) == 0:
        raise ConfigError("the prior needs at least one candidate omega")
    if centre == "ranked" and ranking is not None:
        weights = 0.5 ** ranking.rank_of().astype(np.float64)
        return (weights[:, None] * cands).sum(axis=0) / weights.sum()
    return cands.mean(axis=0)


def fit(features: RewardFeatures, ranking: Ranking, candidates: np.ndarray,
        config: LearnConfig = LearnConfig()) -> LearnResult:
    """Fit omega to a ranking of the trajectories whose stacked features (n, T) are given;
    `candidates` (n, 5) are the omegas they were rolled out with (the prior's centre)."""
    start_time = time.perf_counter()
    n = int(features.forward_velocity.shape[0])
    if ranking.n != n:
        raise RankingError(f"ranking names {ranking.n} rollouts but {n} were given")
    length = features.length
    pairs, targets = ranking.pair_arrays()
    comparisons = SegmentComparisons.build(pairs, targets, length, config.segments, config.seed)
    mu = prior_mean_of(candidates, ranking, config.prior_centre)
    objective = PreferenceObjective(features, comparisons, torch.as_tensor(mu), config)

    init = mu.copy()
    init[2:] = 0.5  # no prior on the gait: start every gait weight mid-way
    z, iterations, evaluations, converged = _optimise(objective, z_from_omega(torch.as_tensor(init)),
                                                      config)
    omega_t = omega_from_z(z).detach()
    total, _ = objective.value_and_grad_z(z)
    with torch.no_grad():
        data = total - float(objective.prior(omega_t))
    returns = trajectory_means(features, omega_t, config.weights)
    strict = targets == 1.0
    if strict.any():
        better = returns[pairs[strict, 0]] > returns[pairs[strict, 1]]
        accuracy: float | None = float(np.mean(better))
    else:
        accuracy = None
    uncertainty = laplace_uncertainty(objective.hessian(omega_t))
    omega = Omega.clipped(omega_t.numpy())  # already inside; clipping only absorbs rounding
    return LearnResult(
        omega=omega, deployed=omega.deployed(), loss=total, data_loss=data, accuracy=accuracy,
        segment_accuracy=objective.segment_accuracy(omega_t), uncertainty=uncertainty,
        prior_mean=tuple(float(v) for v in mu), n_rollouts=n, n_pairs=len(pairs),
        n_comparisons=comparisons.count, length=length, iterations=iterations,
        evaluations=evaluations, converged=converged,
        seconds=time.perf_counter() - start_time, config=config)


def trajectory_means(features: RewardFeatures, omega: torch.Tensor,
                     weights: RewardWeights = RewardWeights()) -> np.ndarray:
    """Mean per-step reward of each trajectory (n,) under omega."""
    with torch.no_grad():
        return reward(features, torch.as_tensor(omega, dtype=_DTYPE), weights).mean(dim=-1).numpy()


# records -> features ------------------------------------------------------------------------
def features_from_records(records: Sequence[dict[str, np.ndarray]], names: Sequence[str] | None = None
                          ) -> tuple[RewardFeatures, np.ndarray, int]:
    """Stacked features (n, T) of rollouts recorded at one rate, T the longest (a rollout that
    fell ends there: its features carry on as a robot lying still, RewardFeatures.padded),
    their candidate omegas (n, 5), and T."""
    if len(records) < 2:
        raise TrajectoryError(f"learning needs at least 2 rollouts, got {len(records)}")
    names = list(names) if names is not None else [f"rollout {i}" for i in range(len(records))]
    dts = [float(r["dt"]) for r in records]
    for name, dt in zip(names, dts):
        if not math.isclose(dt, dts[0], rel_tol=1e-9, abs_tol=1e-12):
            raise TrajectoryError(f"{name} was recorded every {dt:g} s but {names[0]} every "
                                  f"{dts[0]:g} s; all rollouts must share one rate")
    lengths = [len(r["time"]) for r in records]
    length = max(lengths)
    if length < 2:
        raise TrajectoryError(f"{names[0]} has {length} steps; too short to compare")
    feats = [RewardFeatures.from_record(r) for r in records]
    candidates = np.stack([np.asarray(r["omega"], dtype=np.float64).reshape(DIM) for r in records])
    return RewardFeatures.stack(feats), candidates, length


def learn(records: Sequence[dict[str, np.ndarray]], ranking: Ranking,
          config: LearnConfig = LearnConfig(), names: Sequence[str] | None = None) -> LearnResult:
    """Records of the ranked rollouts (in index order) -> the learned omega."""
    if ranking.n != len(records):
        raise RankingError(f"ranking names {ranking.n} rollouts but {len(records)} were given")
    features, candidates, _ = features_from_records(records, names)
    return fit(features, ranking, candidates, config)
