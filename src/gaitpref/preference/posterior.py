"""What a fit believes: P(gait | rankings) from Laplace estimates of each gait's evidence,
and the uncertainty of velocity and pitch.

For each gait hypothesis g with MAP x_g and Hessian H_g of E_g at x_g (`objective`), the
Laplace estimate of the evidence is

    log p(rankings | g) ~ -E_g(x_g) + (d/2) log(2 pi) - 1/2 log det H_g + log Z_prior,

(d and the prior's normaliser are the same for every gait), so

    P(g | rankings) = softmax_g( log pi(g) - E_g(x_g) - 1/2 log det H_g ).

pi is the prior over gaits: the candidates' gaits counted, plus a pseudo-count for each, so
a gait the candidates never tried keeps some mass. Velocity and pitch sd are
sqrt(diag(H_g^-1)).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch

from gaitpref.task.omega import GAITS

GAIT_NOUNS = {"trot": "a trot", "pace": "a pace", "bound": "a bound"}


def gait_prior(candidates: np.ndarray, pseudo_count: float) -> np.ndarray:
    """pi (3,): the candidates' deployed gaits counted, plus pseudo_count each."""
    cands = np.asarray(candidates, dtype=np.float64).reshape(-1, len(GAITS) + 2)
    counts = np.bincount(np.argmax(cands[:, 2:], axis=1), minlength=len(GAITS)).astype(np.float64)
    counts += pseudo_count
    return counts / counts.sum()


def log_evidence(energy: torch.Tensor, hessian: torch.Tensor) -> torch.Tensor:
    """Laplace log evidence (G,) up to a constant shared by all rows: -E - 1/2 log det H.
    Directions with no curvature (a numerically flat H) count at a tiny fixed curvature."""
    evals = torch.linalg.eigvalsh(0.5 * (hessian + hessian.transpose(-1, -2)))
    floor = 1e-12 * evals.abs().amax(dim=-1, keepdim=True).clamp_min(1e-300)
    return -energy - 0.5 * torch.log(torch.maximum(evals, floor)).sum(dim=-1)


def gait_probabilities(log_prior: np.ndarray, log_evidence: np.ndarray) -> np.ndarray:
    """Posterior probabilities of the hypotheses: softmax over all entries of
    log_prior + log_evidence (broadcast; e.g. (temperatures, gaits))."""
    scores = np.asarray(log_prior, dtype=np.float64) + np.asarray(log_evidence, dtype=np.float64)
    scores = scores - scores.max()
    p = np.exp(scores)
    return p / p.sum()


def laplace_sd(hessian: torch.Tensor) -> tuple[float, ...]:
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


def describe_gait_belief(probabilities: Sequence[float]) -> str:
    """Words for a person: "most likely a trot, 80 %" (and the runner-up when it has 10 %+)."""
    p = np.asarray(probabilities, dtype=np.float64)
    order = np.argsort(-p, kind="stable")
    best, second = int(order[0]), int(order[1])
    text = f"most likely {GAIT_NOUNS[GAITS[best]]}, {_percent(p[best])}"
    if p[second] >= 0.1:
        text += f" (else {GAIT_NOUNS[GAITS[second]]}, {_percent(p[second])})"
    return text


def _percent(p: float) -> str:
    value = 100.0 * float(p)
    if value > 99.0:  # never claim certainty a rounding made
        return "over 99 %"
    return f"{max(1, round(value))} %"
