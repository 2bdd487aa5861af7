"""Learning omega from rankings (LGPL's preference learning), the gait as a discrete choice.

The policy runs one gait, so the fit does too: for each gait g it finds the MAP velocity and
pitch under omega_g = [v, pitch, onehot(g)] (`objective`: Bradley-Terry over sub-segment
comparisons, or Plackett-Luce; a Gaussian prior around the candidates' mean) at each of a
few Bradley-Terry temperatures, all gaits of a temperature in one batched L-BFGS-B run
(`optimisation`), then compares the (gait, temperature) hypotheses by their Laplace evidence,
giving P(gait | rankings) with the temperatures summed out (`posterior`). The deployed omega is the most probable
gait with its own MAP velocity and pitch; the raw omega carries the gait probabilities as
its gait weights.

Defaults and why (measured in the simulation study, docs/results): see LearnConfig.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np
import torch

from gaitpref.errors import ConfigError, RankingError
from gaitpref.preference.objective import DTYPE, LIKELIHOODS, Objective, RankingData
from gaitpref.preference.optimisation import minimise
from gaitpref.preference.posterior import (describe_gait_belief, gait_prior, gait_probabilities,
                                           laplace_sd, log_evidence)
from gaitpref.preference.ranking import RankedSet, Ranking
from gaitpref.preference.segments import SegmentSpec
from gaitpref.preference.trajectories import features_from_records
from gaitpref.task.envelope import clip_into, gait_bounds
from gaitpref.task.omega import COMPONENTS, GAITS, Omega
from gaitpref.task.reward import RewardFeatures, RewardWeights, reward

__all__ = ["LearnConfig", "LearnResult", "fit", "fit_sets", "learn", "learn_sets",
           "features_from_records", "trajectory_means"]


PRIOR_CENTRES = ("mean", "top")


@dataclass(frozen=True)
class LearnConfig:
    segments: SegmentSpec = field(default_factory=SegmentSpec)
    likelihood: str = "bt"  # "bt": Bradley-Terry over segment pairs (the paper's); "pl"
    # Bradley-Terry temperatures on length-normalised returns (1 / the person's assumed
    # rationality); with several, their evidence weighs them like the gaits'. Three, so that a
    # consistent ranking is read sharply and a noisy one softly: on the Pupper v3 model (5
    # seeds, offline prior) (0.5,) alone left LGPL at n = 4 within 10-20 % of the top pick
    # (its likelihood too flat to move off the candidates' mean, dev 0.0097 vs top-1 0.0105);
    # (0.5, 0.1, 0.02) took it to 0.0065 with the gait right in every dev cell (docs/results)
    temperatures: tuple[float, ...] = (0.5, 0.1, 0.02)
    # Gaussian prior on velocity and pitch, centred on the candidates' mean ("mean") or on the
    # last ranking's top pick ("top"; `prior_centre`). "top" keeps a speed the ranking leaves
    # free at the person's favourite (issue 21's stand-first ranking: -0.045 m/s against
    # -0.137), but the favourite is a noisy centre: paper's five, 5 seeds, LGPL deployed MSE
    # n = 4 0.0040 against 0.0027, n = 8 0.0013 against 0.0007 (a rank-weighted mean
    # 0.0028 / 0.0007, halfway 0.0031 / 0.0009; docs/results)
    prior_centre: str = "mean"
    velocity_prior_sd: float = 0.29  # m/s
    pitch_prior_sd: float = 0.17  # rad
    gait_prior_count: float = 1.0  # pseudo-count added to each gait's number of candidates
    max_iter: int = 200  # L-BFGS-B iterations
    tolerance: float = 1e-9  # on the projected gradient; the value's relative change 1e-3 of it
    seed: int = 0  # draws the random segment subsample (segments.mode "random")
    weights: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        if self.prior_centre not in PRIOR_CENTRES:
            raise ConfigError(f"prior_centre {self.prior_centre!r} unknown; expected one of "
                              f"{', '.join(PRIOR_CENTRES)}")
        if self.likelihood not in LIKELIHOODS:
            raise ConfigError(f"likelihood {self.likelihood!r} unknown; expected one of "
                              f"{', '.join(LIKELIHOODS)}")
        temps = self.temperatures
        if not isinstance(temps, tuple) or not temps or not all(
                isinstance(t, (int, float)) and math.isfinite(t) and t > 0 for t in temps):
            raise ConfigError(f"temperatures must be a tuple of positive numbers, got {temps!r}")
        for name in ("velocity_prior_sd", "pitch_prior_sd", "tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive number, got {value!r}")
        value = self.gait_prior_count
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"gait_prior_count must be a non-negative number, got {value!r}")
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ConfigError(f"max_iter must be a positive integer, got {self.max_iter!r}")


@dataclass(frozen=True)
class GaitFit:
    """The MAP velocity and pitch under one gait, and what the Laplace estimate says of it."""

    gait: str
    velocity: float  # the MAP, averaged over the temperatures by their posterior weight
    pitch: float
    velocity_sd: float  # Laplace, of that mixture
    pitch_sd: float
    energy: float  # E at the MAP of the most probable temperature: negative log posterior
    log_evidence: float  # Laplace, summed over the temperatures, up to a shared constant


@dataclass(frozen=True)
class LearnResult:
    omega: Omega  # raw: the deployed velocity and pitch, the gait probabilities as gait weights
    deployed: Omega  # the most probable gait one-hot, what the policy is run with
    gait_probabilities: tuple[float, float, float]  # P(gait | rankings), GAITS order
    gait_fits: tuple[GaitFit, ...]  # per gait, GAITS order
    temperature_probabilities: tuple[float, ...]  # P(tau | rankings), config.temperatures order
    loss: float  # E at the deployed omega (data + prior)
    data_loss: float  # the negative log-likelihood part
    accuracy: float | None  # pairwise accuracy of whole-trajectory returns (strict pairs)
    agreement: float | None  # what a person is shown: `shown_agreement` (strict pairs)
    segment_accuracy: float  # the same over the segment comparisons (tied pairs: half credit)
    uncertainty: tuple[float, ...]  # velocity, pitch: Laplace sd; gaits: sqrt(P (1 - P))
    prior_mean: tuple[float, float]  # the prior's centre (velocity, pitch): see LearnConfig.prior_centre
    gait_prior: tuple[float, float, float]
    n_rollouts: int
    n_pairs: int  # trajectory comparisons
    n_comparisons: int  # segment comparisons
    length: int  # steps T used per trajectory
    iterations: int
    evaluations: int
    converged: bool
    seconds: float
    config: LearnConfig

    @property
    def gait_belief(self) -> str:
        """"most likely a trot, 80 %": what a person reads."""
        return describe_gait_belief(self.gait_probabilities)

    def to_dict(self) -> dict:
        return {
            "omega": self.omega.to_list(),
            "omega_deployed": self.deployed.to_list(),
            "gait": self.deployed.gait,
            "gait_probabilities": dict(zip(GAITS, self.gait_probabilities)),
            "gait_belief": self.gait_belief,
            "gait_fits": [asdict(f) for f in self.gait_fits],
            "temperature_probabilities": dict(zip(map(str, self.config.temperatures),
                                                  self.temperature_probabilities)),
            "loss": self.loss,
            "data_loss": self.data_loss,
            "accuracy": self.accuracy,
            "agreement": self.agreement,
            "segment_accuracy": self.segment_accuracy,
            "uncertainty": dict(zip(COMPONENTS, self.uncertainty)),
            "prior_mean": list(self.prior_mean),
            "gait_prior": dict(zip(GAITS, self.gait_prior)),
            "n_rollouts": self.n_rollouts,
            "n_pairs": self.n_pairs,
            "n_comparisons": self.n_comparisons,
            "length": self.length,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "converged": self.converged,
            "seconds": self.seconds,
            "config": asdict(self.config),
        }


def fit(features: RewardFeatures, ranking: Ranking, candidates: np.ndarray,
        config: LearnConfig = LearnConfig()) -> LearnResult:
    """Fit omega to one ranking of all the trajectories whose stacked features (n, T) are
    given; `candidates` (n, 5) are the omegas they were rolled out with."""
    n = int(features.forward_velocity.shape[0])
    if ranking.n != n:
        raise RankingError(f"ranking names {ranking.n} rollouts but {n} were given")
    return fit_sets(features, [RankedSet.whole(ranking)], candidates, config)


def fit_sets(features: RewardFeatures, sets: Sequence[RankedSet], candidates: np.ndarray,
             config: LearnConfig = LearnConfig()) -> LearnResult:
    """Fit omega to several rankings of (some of) the stacked trajectories at once, e.g. the
    rounds of a refinement, which share a rollout."""
    start_time = time.perf_counter()
    n = int(features.forward_velocity.shape[0])
    candidates = np.asarray(candidates, dtype=np.float64).reshape(n, -1)
    length = features.length
    data = RankingData(sets, n, length, config.segments, config.seed)
    mu = prior_centre(candidates, sets, config.prior_centre)
    # one row per hypothesis (temperature, gait): gaits vary fastest
    temps = config.temperatures
    gait_of = [g for _ in temps for g in range(len(GAITS))]
    tau_of = [t for t in temps for _ in GAITS]
    objective = Objective(features, data, gait_of, mu, (config.velocity_prior_sd, config.pitch_prior_sd),
                          config.likelihood, tau_of, config.weights)

    x, iterations, evaluations, converged = _minimise_by_temperature(objective, temps, mu, config)
    energy, _ = objective.value_and_grad(x)
    hessians = objective.hessian(x)
    evidence = log_evidence(energy, hessians).numpy().reshape(len(temps), len(GAITS))
    prior = gait_prior(candidates, config.gait_prior_count)
    joint = gait_probabilities(np.log(prior)[None, :], evidence)  # (temps, gaits), sums to 1
    probs = joint.sum(axis=0)
    fits = _gait_fits(x, hessians, energy, evidence, joint, len(temps))
    best = int(np.argmax(probs))
    best_row = int(np.argmax(joint[:, best])) * len(GAITS) + best
    deployed = Omega.make(*clip_into(fits[best].velocity, fits[best].pitch, GAITS[best]), GAITS[best])
    raw = Omega.clipped([deployed.velocity, deployed.pitch, *probs])
    with torch.no_grad():
        nll = energy - objective.prior(x)  # E = nll + prior: no second pass over the data
    returns = trajectory_means(features, torch.as_tensor(deployed.to_array()), config.weights)
    pairs, targets = data.pairs.numpy(), data.targets.numpy()
    strict = targets == 1.0
    accuracy = float(np.mean(returns[pairs[strict, 0]] > returns[pairs[strict, 1]])) if strict.any() else None
    agreement = shown_agreement(features, candidates, pairs[strict], deployed, config.weights) \
        if strict.any() else None
    # only the deployed row's: one hypothesis' pass instead of all of them
    seg_acc = Objective(features, data, [gait_of[best_row]], mu,
                        (config.velocity_prior_sd, config.pitch_prior_sd), config.likelihood,
                        [tau_of[best_row]], config.weights).segment_accuracy(x[best_row:best_row + 1])
    uncertainty = (fits[best].velocity_sd, fits[best].pitch_sd,
                   *(math.sqrt(max(float(p) * (1 - float(p)), 0.0)) for p in probs))
    return LearnResult(
        omega=raw, deployed=deployed, gait_probabilities=tuple(float(p) for p in probs),
        gait_fits=tuple(fits), temperature_probabilities=tuple(float(p) for p in joint.sum(axis=1)),
        loss=float(energy[best_row]), data_loss=float(nll[best_row]),
        accuracy=accuracy, agreement=agreement, segment_accuracy=float(seg_acc[0]), uncertainty=uncertainty,
        prior_mean=(float(mu[0]), float(mu[1])), gait_prior=tuple(float(p) for p in prior),
        n_rollouts=n, n_pairs=len(pairs), n_comparisons=data.comparisons.count, length=length,
        iterations=iterations, evaluations=evaluations, converged=converged,
        seconds=time.perf_counter() - start_time, config=config)


def _minimise_by_temperature(objective: "Objective", temps: Sequence[float], mu: np.ndarray,
                             config: LearnConfig) -> tuple[torch.Tensor, int, int, bool]:
    """Every hypothesis' (velocity, pitch), rows gaits-fastest: one L-BFGS-B run per
    temperature, softest first, each starting from the one before: the sharper likelihoods
    start near their minimum, and no temperature's curvature shares a Hessian estimate with
    another's (one joint run of all nine rows took 47 iterations, 0.16 s at n = 12; this way
    0.08 s: docs/results, `bench learn`)."""
    order = sorted(range(len(temps)), key=lambda t: -temps[t])
    x = torch.empty(len(temps) * len(GAITS), 2, dtype=DTYPE)
    start = np.tile(mu, (len(GAITS), 1))
    iterations = evaluations = 0
    converged = True
    for t in order:
        rows = slice(t * len(GAITS), (t + 1) * len(GAITS))
        # each gait's fit stays inside that gait's envelope (gaitpref.task.envelope)
        found = minimise(lambda z, rows=rows: objective.value_and_grad(z, rows), start, *gait_bounds(),
                         config.max_iter, config.tolerance)
        x[rows] = found.x
        start = found.x.numpy()
        iterations += found.iterations
        evaluations += found.evaluations
        converged = converged and found.converged
    return x, iterations, evaluations, converged


def _gait_fits(x: torch.Tensor, hessians, energy: torch.Tensor, evidence: np.ndarray, joint: np.ndarray,
               n_temps: int) -> list["GaitFit"]:
    """Per gait, its fit mixed over the temperatures by their posterior weight: the mean and
    sd of (velocity, pitch) (each temperature's Laplace sd plus the spread of the means), the
    energy of its most probable temperature and log Z over the temperatures."""
    x_np = x.numpy().reshape(n_temps, len(GAITS), 2)
    sds = np.array([laplace_sd(h) for h in hessians]).reshape(n_temps, len(GAITS), 2)
    energies = energy.numpy().reshape(n_temps, len(GAITS))
    fits = []
    for g, name in enumerate(GAITS):
        w = joint[:, g] / max(joint[:, g].sum(), 1e-300)
        mean = w @ x_np[:, g]
        var = w @ (sds[:, g] ** 2 + (x_np[:, g] - mean) ** 2)
        top = int(np.argmax(w))
        log_z = float(np.logaddexp.reduce(evidence[:, g]))
        fits.append(GaitFit(name, float(mean[0]), float(mean[1]), float(np.sqrt(var[0])),
                            float(np.sqrt(var[1])), float(energies[top, g]), log_z))
    return fits


def prior_centre(candidates: np.ndarray, sets: Sequence[RankedSet], rule: str) -> np.ndarray:
    """The prior's centre (velocity, pitch): "mean", the candidates' commanded velocity and
    pitch averaged; "top", those of the last ranking's best group (averaged where the best
    tie), so that a direction the comparisons leave unconstrained stays where the person
    pointed."""
    if rule == "mean":
        return candidates[:, :2].mean(axis=0)
    last = sets[-1]
    top = [last.indices[i] for i in last.ranking.top]
    return candidates[top, :2].mean(axis=0)


def shown_agreement(features: RewardFeatures, candidates: np.ndarray, pairs: np.ndarray,
                    omega: Omega, weights: RewardWeights = RewardWeights()) -> float:
    """The share of ordered pairs (i preferred to j, (P, 2)) in which omega prefers i as the
    person saw it: each rollout scored by the reward's omega terms at its mean velocity and
    pitch with its commanded gait as its gait agreement (one-hot), i.e. by whether omega's
    speed, pitch and gait lie nearer i's than j's (score ties count half).

    Whole-trajectory returns (`LearnResult.accuracy`) also credit what omega does not choose:
    a cleaner trot, less torque. There a ranking that put a cleanly trotting stand first can
    read as fully explained by a brisk backward trot; here the stand is nearer the ranking's
    top only if omega's speed is."""
    n = int(features.forward_velocity.shape[0])
    zeros = torch.zeros(n, 1, dtype=DTYPE)
    gait_of = np.argmax(np.asarray(candidates, dtype=np.float64)[:, 2:], axis=1)
    shown = RewardFeatures(forward_velocity=features.forward_velocity.mean(-1, keepdim=True),
                           pitch=features.pitch.mean(-1, keepdim=True),
                           gait_agreement=torch.eye(len(GAITS), dtype=DTYPE)[gait_of][:, None, :],
                           action_rate=zeros, torque=zeros, body_rate=zeros, heading_error=zeros)
    score = trajectory_means(shown, torch.as_tensor(omega.to_array()), weights)
    first, second = score[pairs[:, 0]], score[pairs[:, 1]]
    return float(np.mean((first > second) + 0.5 * (first == second)))


def trajectory_means(features: RewardFeatures, omega: torch.Tensor,
                     weights: RewardWeights = RewardWeights()) -> np.ndarray:
    """Mean per-step reward of each trajectory (n,) under omega."""
    with torch.no_grad():
        return reward(features, torch.as_tensor(omega, dtype=DTYPE), weights).mean(dim=-1).numpy()


def learn(records: Sequence[dict[str, np.ndarray]], ranking: Ranking,
          config: LearnConfig = LearnConfig(), names: Sequence[str] | None = None) -> LearnResult:
    """Records of the ranked rollouts (in index order) -> the learned omega."""
    if ranking.n != len(records):
        raise RankingError(f"ranking names {ranking.n} rollouts but {len(records)} were given")
    return learn_sets(records, [RankedSet.whole(ranking)], config, names)


def learn_sets(records: Sequence[dict[str, np.ndarray]], sets: Sequence[RankedSet],
               config: LearnConfig = LearnConfig(), names: Sequence[str] | None = None) -> LearnResult:
    """Records of all rollouts some ranking names -> the omega learned from all rankings."""
    features, candidates, _ = features_from_records(records, names)
    return fit_sets(features, sets, candidates, config)
