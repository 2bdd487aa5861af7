"""SayTap-style desired foot-contact patterns for trot, pace and bound.

Legs are the robot's, in its order FR, FL, BR, BL (gaitpref.robot.model.LEG_LABELS). A leg is
in stance (1) while its own phase, (phase + offset) mod 1, is below the gait's stance ratio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitpref.task.omega import GAITS


@dataclass(frozen=True)
class GaitPattern:
    name: str
    cycle_s: float  # seconds per gait cycle
    stance_ratio: float  # fraction of the cycle a foot is on the ground
    offsets: tuple[float, float, float, float]  # per-leg phase offsets, in cycles

    def contacts(self, phase: np.ndarray) -> np.ndarray:
        """Desired contacts (..., 4) in {0, 1} for gait phase(s) in cycles."""
        phase = np.asarray(phase, dtype=np.float64)[..., None]
        return self.in_stance(phase + np.asarray(self.offsets))

    def in_stance(self, leg_phase: np.ndarray) -> np.ndarray:
        """1 where a leg at phase + offset `leg_phase` (cycles, not yet wrapped) is in stance, else 0."""
        # x - floor(x) is np.mod(x, 1) bit for bit (exact for x >= 0; below 0 both round the
        # same exact sum) and ~15x faster: this runs on every shift of every distinct phase
        return ((leg_phase - np.floor(leg_phase)) < self.stance_ratio).astype(np.float64)

    def phase_at(self, time_s: np.ndarray) -> np.ndarray:
        """The pattern's phase at these times, as contacts are scored (`_snap`)."""
        return _snap(gait_phase(time_s, GAITS.index(self.name)))


PATTERNS: dict[str, GaitPattern] = {
    # diagonal pairs (FR+BL, FL+BR) half a cycle apart
    "trot": GaitPattern("trot", 0.36, 0.6, (0.0, 0.5, 0.5, 0.0)),
    # lateral pairs (FR+BR, FL+BL) half a cycle apart, a shorter cycle
    "pace": GaitPattern("pace", 0.30, 0.6, (0.0, 0.5, 0.0, 0.5)),
    # front pair, then rear pair half a cycle later
    "bound": GaitPattern("bound", 0.30, 0.55, (0.0, 0.0, 0.5, 0.5)),
}
assert tuple(PATTERNS) == GAITS
CYCLES = np.array([PATTERNS[g].cycle_s for g in GAITS])


def gait_phase(time_s: np.ndarray, gait_index: np.ndarray | int, lead_s: np.ndarray | float = 0.0) -> np.ndarray:
    """The gait clock, in cycles in [0, 1): (time + lead) / cycle mod 1, the cycle of gait
    `gait_index` (0 trot, 1 pace, 2 bound). The one definition of a gait's phase: the reward's
    patterns, the controller's feet and the policies' clocks all read it."""
    t = np.asarray(time_s, dtype=np.float64) + lead_s
    return np.mod(t / CYCLES[gait_index], 1.0)


def _snap(phase: np.ndarray) -> np.ndarray:
    """A phase rounded to 1e-9 cycles, for scoring contacts: a control step's phase is a
    fraction like 9 / 15, and the float quotient t / cycle lands a rounding error either side
    of it, so whether a step on a stance boundary counted as stance was float noise; rounded,
    every step at the same point of the cycle has the same phase, bit for bit."""
    return np.mod(np.round(phase, 9), 1.0)

PHASE_SHIFTS = np.linspace(0.0, 1.0, 36, endpoint=False)


def agreement_per_step(contacts: np.ndarray, time_s: np.ndarray, gait: str,
                       shift: float = 0.0) -> np.ndarray:
    """1 - mean |measured - desired| over the feet, per step: (T,)."""
    pattern = PATTERNS[gait]
    desired = pattern.contacts(pattern.phase_at(time_s) + shift)
    # sum / 4 is np.mean bit for bit, without its Python wrapper (this runs 3 times a step)
    return 1.0 - np.abs(np.asarray(contacts, dtype=np.float64) - desired).sum(axis=-1) / desired.shape[-1]


def best_shift(contacts: np.ndarray, time_s: np.ndarray, gait: str) -> float:
    """The whole-pattern phase shift that best explains the measured contacts: the fewest
    mismatched (step, foot) contacts, the first such shift on a tie.

    For a desired d in {0, 1}, |c - d| = c + d (1 - 2c), so a shift's mismatches are a
    constant plus the sum of d (1 - 2c). Feet sharing an offset share d, and d depends on a
    step only through its phase (a whole rollout has about a fifth as many distinct phases as
    steps), so each distinct (phase, offset) is scored once, weighted by the sum of 1 - 2c
    over its steps and feet. With 0/1 contacts every sum is an exact integer: the scores and
    their ties are the (S, T, 4) count's, at a tenth of its cost."""
    pattern = PATTERNS[gait]
    contacts = np.asarray(contacts, dtype=np.float64)
    phases, step_phase = np.unique(pattern.phase_at(time_s), return_inverse=True)
    offsets, foot_offset = np.unique(pattern.offsets, return_inverse=True)
    cell = step_phase.reshape(-1)[:, None] * len(offsets) + foot_offset[None, :]  # (T, 4)
    weight = np.bincount(cell.reshape(-1), weights=(1.0 - 2.0 * contacts).reshape(-1),
                         minlength=len(phases) * len(offsets))  # (U * O,)
    shifted = phases[None, :] + PHASE_SHIFTS[:, None]  # (S, U), as the per-step sum
    desired = pattern.in_stance(shifted[..., None] + offsets)  # (S, U, O)
    score = desired.reshape(len(PHASE_SHIFTS), -1) @ weight
    return float(PHASE_SHIFTS[int(np.argmin(score))])


def gait_agreement_features(contacts: np.ndarray, time_s: np.ndarray,
                            shifts: dict[str, float] | None = None) -> np.ndarray:
    """Per-step agreement with every gait, (T, 3), each at its best whole-trajectory shift
    unless shifts are given (the RL environment uses its own clock: shift 0)."""
    columns = []
    for gait in GAITS:
        shift = best_shift(contacts, time_s, gait) if shifts is None else shifts[gait]
        columns.append(agreement_per_step(contacts, time_s, gait, shift))
    return np.stack(columns, axis=-1)


def gait_match(contacts: np.ndarray, time_s: np.ndarray) -> dict[str, float]:
    """Trajectory-level agreement with each gait (best over phase shifts)."""
    feats = gait_agreement_features(contacts, time_s)
    return {g: float(feats[:, i].mean()) for i, g in enumerate(GAITS)}


def gait_margin(match: dict[str, float], gait: str) -> float:
    return match[gait] - max(v for g, v in match.items() if g != gait)


class RunningGaitMatch:
    """The contract's gait measure (`gait_match`: each gait's agreement at the whole-run best
    phase shift, `best_shift`'s rule) kept up to date step by step for a batch of robots, so
    that training rewards what the contract and the harness score.

    With a fixed control step dt, a step's phase (t / cycle) mod 1 is one of P values b / P,
    P the denominator of dt / cycle as a fraction (trot at 50 Hz: 1/18, P = 18; at the
    robot's 52 Hz: 25/468, P = 468). Per robot, gait and phase bin we keep the steps n_b
    and the contact sums C_b (4 legs) since `start`; a shift s then mismatches
    sum_b [n_b |D_(b,s)| + |C_b| - 2 C_b . D_(b,s)] (contacts in {0, 1}: |c - d| = c + d - 2cd)
    with D_(b,s) the pattern's contacts at b / P + s, and the agreement at the best shift is
    1 minus the least mismatch over 4 sum_b n_b. `update` also returns this step's agreement
    at that shift (a per-step reward whose sum over the run is the run's agreement; a rhythm
    off the pattern's rate drifts away from the run's best shift and earns less and less).
    It equals `gait_match` over the same steps (the mismatch counts are the same integers).
    """

    def __init__(self, n: int, dt: float):
        self.bins: list[int] = []
        self._count, self._pattern, self._desired = [], [], []
        from fractions import Fraction

        for name in GAITS:
            pattern = PATTERNS[name]
            ratio = Fraction(dt / pattern.cycle_s).limit_denominator(2000)
            bins = ratio.denominator
            if abs(float(ratio) - dt / pattern.cycle_s) > 1e-12:
                raise ValueError(f"the control step {dt} s and the {name} cycle {pattern.cycle_s} s have no "
                                 "common period of at most 2000 steps")
            self.bins.append(bins)
            phase = _snap(np.arange(bins) / bins)  # the phases phase_at gives the steps
            desired = pattern.in_stance(phase[:, None, None] + PHASE_SHIFTS[None, :, None]
                                        + np.asarray(pattern.offsets)[None, None, :])  # (P, S, 4)
            self._desired.append(desired)
            self._count.append(desired.sum(axis=2))  # (P, S): |D_(b,s)|
            self._pattern.append(desired.transpose(0, 2, 1).reshape(bins * 4, len(PHASE_SHIFTS)))
        self.steps = [np.zeros((n, p)) for p in self.bins]
        self.sums = [np.zeros((n, p, 4)) for p in self.bins]

    def reset(self, ids: np.ndarray) -> None:
        for g in range(len(GAITS)):
            self.steps[g][ids] = 0.0
            self.sums[g][ids] = 0.0

    def update(self, contacts: np.ndarray, time_s: np.ndarray, counted: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Add one step (contacts (N, 4) in {0, 1} at times (N,)) for the robots where
        `counted` (default all). Returns (N, 3) each: the agreement so far at each gait's best
        shift, and this step's agreement at that shift."""
        n = len(contacts)
        rows = np.arange(n)
        counted = np.ones(n, dtype=bool) if counted is None else np.asarray(counted, dtype=bool)
        so_far, now = np.zeros((n, len(GAITS))), np.zeros((n, len(GAITS)))
        for g in range(len(GAITS)):
            p = self.bins[g]
            b = np.rint(PATTERNS[GAITS[g]].phase_at(time_s) * p).astype(np.int64) % p
            self.steps[g][rows[counted], b[counted]] += 1.0
            self.sums[g][rows[counted], b[counted]] += contacts[counted]
            total = self.steps[g].sum(axis=1)
            mismatch = (self.steps[g] @ self._count[g] + self.sums[g].sum(axis=(1, 2))[:, None]
                        - 2.0 * self.sums[g].reshape(n, -1) @ self._pattern[g])  # (N, S)
            best = np.argmin(mismatch, axis=1)  # the first on a tie, as best_shift
            so_far[:, g] = 1.0 - mismatch[rows, best] / (4.0 * np.maximum(total, 1.0))
            desired = self._desired[g][b, best]  # (N, 4)
            now[:, g] = 1.0 - np.mean(np.abs(contacts - desired), axis=1)
        return so_far, now
