"""The reachable envelope of each gait, declared once: the speeds and pitches a policy holds
in that gait. Everything that proposes, learns or judges an omega reads it: training samples
commands inside it, the evaluation and contract grids cover it, the language backends and the
learner keep their omegas inside it, and a study task outside it is refused.

Trot and pace hold the whole task space (|v| <= 0.5 m/s, |pitch| <= 0.3 rad). The bound holds
|v| <= 0.25 m/s and |pitch| <= 0.15 rad: at |v| = 0.5 with kp 5 its stance pair needs more
torque than the 3 N m servos give (p99 at the limit; kd x joint speed alone reaches 3 N m at
12 rad/s), and the gait controller falls on all six |v| = 0.5 bound cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS


@dataclass(frozen=True)
class Envelope:
    """|velocity| <= max_speed (m/s) and |pitch| <= max_pitch (rad), within the task space."""

    max_speed: float
    max_pitch: float

    def contains(self, velocity: float, pitch: float, tol: float = 1e-9) -> bool:
        return abs(velocity) <= self.max_speed + tol and abs(pitch) <= self.max_pitch + tol

    def clip(self, velocity, pitch):
        return (np.clip(velocity, -self.max_speed, self.max_speed),
                np.clip(pitch, -self.max_pitch, self.max_pitch))

    def grid(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Velocity in five steps and pitch in three across the envelope (the acceptance grid)."""
        velocities = tuple(float(v) for v in np.linspace(-self.max_speed, self.max_speed, 5))
        pitches = (-self.max_pitch, 0.0, self.max_pitch)
        return velocities, pitches

    def describe(self) -> str:
        return f"|velocity| <= {self.max_speed:g} m/s and |pitch| <= {self.max_pitch:g} rad"


ENVELOPES: dict[str, Envelope] = {
    "trot": Envelope(VELOCITY_BOUNDS[1], PITCH_BOUNDS[1]),
    "pace": Envelope(VELOCITY_BOUNDS[1], PITCH_BOUNDS[1]),
    "bound": Envelope(0.25, 0.15),
}
assert tuple(ENVELOPES) == GAITS


def envelope_table() -> np.ndarray:
    """(3, 2): max speed and max pitch per gait (trot, pace, bound), for vectorised code."""
    return np.array([[ENVELOPES[g].max_speed, ENVELOPES[g].max_pitch] for g in GAITS])
