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

from gaitpref.task.omega import GAITS, PITCH_BOUNDS, VELOCITY_BOUNDS, Omega


# the evaluation grid, declared once: velocity at these fractions of a gait's reach, pitch at
# every other one (the contract, the evaluation, the tuner and training's grid draws read it)
GRID_STEPS = (-1.0, -0.5, 0.0, 0.5, 1.0)
PITCH_GRID_STEPS = GRID_STEPS[::2]
ROLLOUT_SECONDS = 10.0  # a rollout's default length: the contract's, the evaluation's and the app's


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
        """Velocity in five steps and pitch in three across the envelope (the acceptance
        grid: `GRID_STEPS` and `PITCH_GRID_STEPS` of its reach)."""
        velocities = tuple(float(v) for v in np.linspace(-self.max_speed, self.max_speed, len(GRID_STEPS)))
        pitches = tuple(self.max_pitch * s if s else 0.0 for s in PITCH_GRID_STEPS)
        return velocities, pitches

    def describe(self) -> str:
        return f"|velocity| <= {self.max_speed:g} m/s and |pitch| <= {self.max_pitch:g} rad"


TASK_SPACE = Envelope(VELOCITY_BOUNDS[1], PITCH_BOUNDS[1])  # the whole task space, as one envelope


ENVELOPES: dict[str, Envelope] = {
    "trot": TASK_SPACE,
    "pace": TASK_SPACE,
    "bound": Envelope(0.25, 0.15),
}
assert tuple(ENVELOPES) == GAITS


def grid_omegas(gaits=GAITS) -> list[Omega]:
    """Each gait's envelope grid (`Envelope.grid`), gait by gait, velocity-major."""
    out = []
    for g in gaits:
        velocities, pitches = ENVELOPES[g].grid()
        out += [Omega.make(v, p, g) for v in velocities for p in pitches]
    return out


def envelope_table() -> np.ndarray:
    """(3, 2): max speed and max pitch per gait (trot, pace, bound), for vectorised code."""
    return np.array([[ENVELOPES[g].max_speed, ENVELOPES[g].max_pitch] for g in GAITS])


def gait_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(3, 2) lower and upper bounds of (velocity, pitch) per gait (trot, pace, bound)."""
    reach = envelope_table()
    return -reach, reach


def clip_into(velocity: float, pitch: float, gait: str) -> tuple[float, float]:
    """(velocity, pitch) clipped into `gait`'s envelope."""
    v, p = ENVELOPES[gait].clip(velocity, pitch)
    return float(v), float(p)


def scale_into(velocity: float, pitch: float, gait: str) -> tuple[float, float]:
    """A point of the whole task space mapped linearly onto `gait`'s envelope (so a uniform
    draw over the task space becomes a uniform draw over the envelope)."""
    reach = ENVELOPES[gait]
    return (float(velocity) * reach.max_speed / VELOCITY_BOUNDS[1],
            float(pitch) * reach.max_pitch / PITCH_BOUNDS[1])


def outside(velocity: float, pitch: float, gait: str) -> str | None:
    """Why (velocity, pitch) is outside `gait`'s envelope, or None when it is inside."""
    reach = ENVELOPES[gait]
    if reach.contains(velocity, pitch):
        return None
    return (f"a {gait} holds {reach.describe()} (gaitpref.task.envelope), "
            f"not velocity {velocity:g} and pitch {pitch:g}")
