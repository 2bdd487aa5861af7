"""Minimising the objective over the box of velocities and pitches: scipy's L-BFGS-B.

All gait hypotheses are minimised in one call: E is a sum of independent terms, one per
hypothesis, so the stacked problem's minimum is every hypothesis' own minimum, and each
function evaluation is one batched pass over all of them (three fits for the price of one
pass each). The bounds are the task space's own; no reparameterisation is needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np
import torch
from scipy.optimize import minimize

from gaitpref.preference.objective import DTYPE


@lru_cache(maxsize=1)
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@dataclass(frozen=True)
class Minimum:
    x: torch.Tensor  # (G, d)
    iterations: int
    evaluations: int
    converged: bool
    message: str


def minimise(value_and_grad: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]],
             x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_iter: int = 200,
             tolerance: float = 1e-9) -> Minimum:
    """Minimise sum_g E_g(x_g) over x (G, d) within lower <= x_g <= upper (d,) each."""
    x0 = np.asarray(x0, dtype=np.float64)
    shape = x0.shape

    def fun(flat: np.ndarray) -> tuple[float, np.ndarray]:
        values, grad = value_and_grad(torch.as_tensor(flat.reshape(shape), dtype=DTYPE))
        return float(values.sum()), grad.numpy().reshape(-1).astype(np.float64)

    bounds = list(zip(np.broadcast_to(lower, shape).reshape(-1), np.broadcast_to(upper, shape).reshape(-1)))
    start = np.clip(x0, lower, upper).reshape(-1)
    # L-BFGS-B's BLAS calls are on vectors of a few numbers: OpenBLAS's worker threads only
    # add wake-ups, 0.33 s against 6 ms for a 52-evaluation fit on 2 busy cores (measured)
    with _blas_controller().limit(limits=1, user_api="blas"):
        result = minimize(fun, start, jac=True, method="L-BFGS-B", bounds=bounds,
                          options={"maxiter": max_iter, "ftol": tolerance * 1e-3, "gtol": tolerance})
    return Minimum(torch.as_tensor(result.x.reshape(shape), dtype=DTYPE), int(result.nit),
                   int(result.nfev), bool(result.success), str(result.message))
