"""Sub-segment comparisons (the paper's data expansion) without materialising them.

Every trajectory comparison (i, j, y) of a ranking expands into comparisons of sub-segments
of length k: segment a of trajectory i against segment b of trajectory j, with the same
target y. A trajectory of T steps has T - k segment starts (0 .. T-k-1, as in the paper), so
the exhaustive expansion has (T - k)^2 segment pairs per trajectory pair.

Segment returns come from prefix sums of the per-step rewards: R_i(a) = (C_i[a+k] - C_i[a]) / k
with C_i the cumulative reward, normalised by the segment length so that logits do not grow
with k. Only the (n, S) table of segment returns is kept; segment *pairs* are formed one
batch of trajectory pairs at a time.

Modes:
- "all": every start (stride 1): (T - k)^2 segment pairs per trajectory pair (slow; the
  reference the others are checked against);
- "grid" (default): starts every `stride`-th step, all pairs of those: ceil((T - k) /
  stride)^2 per trajectory pair. Overlapping segments are nearly redundant: stride 10 gave
  the same omega as "all" within about 5e-4 at 1/100 of the cost, and stride 25 (the
  default, segments overlapping by half) the same P(gait) and velocity/pitch error as
  stride 10 within 0.001 on the development benchmark (26 tasks, n = 4/8/12, 5 seeds) at
  1/6 of stride 10's cost;
- "random": `samples` random (a, b) start pairs per trajectory pair, drawn once from a seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np
import torch

from gaitpref.errors import ConfigError

MODES = ("all", "grid", "random")


MAX_SAMPLES = 1 << 16  # random segment pairs per trajectory pair (64 by default)


@dataclass(frozen=True)
class SegmentSpec:
    k: int = 50  # segment length, control steps
    mode: str = "grid"
    stride: int = 25  # grid: a segment start every stride-th step
    samples: int = 64  # random: segment pairs per trajectory pair
    max_batch: int = 1 << 21  # segment comparisons formed at once (memory: ~8 bytes each, x a few)
    skip: int = 0  # steps at the start no segment may use (e.g. the ramp-in after reset)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"segment mode {self.mode!r} unknown; expected one of {', '.join(MODES)}")
        for name in ("k", "stride", "samples", "max_batch"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"segment {name} must be a positive integer, got {value!r}")
        if self.samples > MAX_SAMPLES:  # each is a comparison per pair: more would never end
            raise ConfigError(f"segment samples must be at most {MAX_SAMPLES}, got {self.samples}")
        if not isinstance(self.skip, (int, np.integer)) or self.skip < 0:
            raise ConfigError(f"segment skip must be a non-negative integer, got {self.skip!r}")


def segment_starts(length: int, spec: SegmentSpec) -> np.ndarray:
    """Segment start steps used for trajectories of `length` steps (all starts for random)."""
    n_starts = length - spec.k - spec.skip
    if n_starts < 1:
        raise ConfigError(f"segment length k={spec.k} must be shorter than the trajectories "
                          f"({length} steps{f', {spec.skip} skipped' if spec.skip else ''})")
    stride = spec.stride if spec.mode == "grid" else 1
    return np.arange(spec.skip, spec.skip + n_starts, stride, dtype=np.int64)


def count_segment_pairs(n_pairs: int, length: int, spec: SegmentSpec) -> int:
    """Segment comparisons for n_pairs trajectory pairs, computed, not materialised."""
    n_starts = length - spec.k - spec.skip
    if n_starts < 1:
        return 0
    if spec.mode == "all":
        per_pair = n_starts ** 2
    elif spec.mode == "grid":
        per_pair = math.ceil(n_starts / spec.stride) ** 2
    else:
        per_pair = spec.samples
    return int(n_pairs) * per_pair


def segment_returns(per_step: torch.Tensor, starts: torch.Tensor, k: int) -> torch.Tensor:
    """Length-normalised returns (..., S) of the segments [s, s+k) from per-step rewards (..., T)."""
    zero = torch.zeros(per_step.shape[:-1] + (1,), dtype=per_step.dtype)
    prefix = torch.cat([zero, torch.cumsum(per_step, dim=-1)], dim=-1)
    return (prefix[..., starts + k] - prefix[..., starts]) / k


@dataclass
class SegmentComparisons:
    """The segment comparisons of a set of trajectory comparisons (pairs (P, 2), targets (P,)),
    held implicitly: starts (S,), and for the random mode the sampled (P, m) start indices."""

    pairs: torch.Tensor  # (P, 2) int64 trajectory indices (i preferred with probability y)
    targets: torch.Tensor  # (P,) y in {1, 0.5}
    starts: torch.Tensor  # (S,) segment start steps
    spec: SegmentSpec
    length: int  # T
    a_index: torch.Tensor | None = None  # random mode: (P, m) indices into starts, side i
    b_index: torch.Tensor | None = None  # random mode: (P, m) indices into starts, side j

    @classmethod
    def build(cls, pairs: np.ndarray, targets: np.ndarray, length: int, spec: SegmentSpec,
              seed: int = 0) -> "SegmentComparisons":
        pairs_t = torch.as_tensor(np.asarray(pairs, dtype=np.int64).reshape(-1, 2))
        targets_t = torch.as_tensor(np.asarray(targets, dtype=np.float64).reshape(-1))
        if len(pairs_t) != len(targets_t):
            raise ConfigError("pairs and targets differ in length")
        starts = torch.as_tensor(segment_starts(length, spec))
        a_index = b_index = None
        if spec.mode == "random":
            rng = np.random.default_rng(seed)
            shape = (len(pairs_t), spec.samples)
            a_index = torch.as_tensor(rng.integers(0, len(starts), size=shape))
            b_index = torch.as_tensor(rng.integers(0, len(starts), size=shape))
        return cls(pairs_t, targets_t, starts, spec, int(length), a_index, b_index)

    @property
    def n_pairs(self) -> int:
        return int(len(self.pairs))

    @property
    def per_pair(self) -> int:
        if self.spec.mode == "random":
            return int(self.spec.samples)
        return int(len(self.starts)) ** 2

    @property
    def count(self) -> int:
        """Total segment comparisons (never materialised at once)."""
        return self.n_pairs * self.per_pair

    def batches(self) -> list[slice]:
        """Slices of trajectory pairs, each forming at most max_batch segment comparisons
        (at least one trajectory pair per batch)."""
        step = max(1, self.spec.max_batch // max(self.per_pair, 1))
        return [slice(s, min(s + step, self.n_pairs)) for s in range(0, self.n_pairs, step)]

    def differences(self, returns: torch.Tensor, batch: slice) -> tuple[torch.Tensor, torch.Tensor]:
        """Return differences R_i(a) - R_j(b) of one batch, (..., B, S, S) or (..., B, m), for
        segment returns (..., n, S) (leading dims: e.g. one per gait hypothesis), and the
        targets broadcastable to them."""
        i = self.pairs[batch, 0]
        j = self.pairs[batch, 1]
        y = self.targets[batch]
        ri = returns[..., i, :]
        rj = returns[..., j, :]
        if self.spec.mode == "random":
            a = self.a_index[batch].expand(ri.shape[:-1] + self.a_index.shape[-1:])
            b = self.b_index[batch].expand(rj.shape[:-1] + self.b_index.shape[-1:])
            return torch.gather(ri, -1, a) - torch.gather(rj, -1, b), y[:, None]
        return ri[..., :, :, None] - rj[..., :, None, :], y[:, None, None]

    def add_adjoint(self, grad_diff: torch.Tensor, batch: slice, grad_returns: torch.Tensor) -> None:
        """The adjoint of `differences`: adds d/dR of sum(grad_diff * differences(R, batch))
        into grad_returns (..., n, S). Lets a loss take its gradient with respect to the
        segment returns without autograd over the (large) segment-pair tensors."""
        i = self.pairs[batch, 0]
        j = self.pairs[batch, 1]
        if self.spec.mode == "random":
            shape = grad_diff.shape[:-1] + (grad_returns.shape[-1],)
            a = self.a_index[batch].expand(grad_diff.shape)
            b = self.b_index[batch].expand(grad_diff.shape)
            gi = grad_diff.new_zeros(shape).scatter_add_(-1, a, grad_diff)
            gj = grad_diff.new_zeros(shape).scatter_add_(-1, b, grad_diff)
        else:
            gi = grad_diff.sum(dim=-1)
            gj = grad_diff.sum(dim=-2)
        grad_returns.index_add_(-2, i, gi)
        grad_returns.index_add_(-2, j, -gj)
