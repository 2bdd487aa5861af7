"""The task space omega = [velocity, pitch, trot, pace, bound]: one small typed class used everywhere."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from gaitpref.errors import OmegaError

GAITS: tuple[str, ...] = ("trot", "pace", "bound")
COMPONENTS: tuple[str, ...] = ("velocity", "pitch", *GAITS)
DIM = len(COMPONENTS)

VELOCITY_BOUNDS = (-0.5, 0.5)  # m/s, forward positive
PITCH_BOUNDS = (-0.3, 0.3)  # rad, + = nose up
GAIT_BOUNDS = (0.0, 1.0)

LOWER = np.array([VELOCITY_BOUNDS[0], PITCH_BOUNDS[0], 0.0, 0.0, 0.0])
UPPER = np.array([VELOCITY_BOUNDS[1], PITCH_BOUNDS[1], 1.0, 1.0, 1.0])


@dataclass(frozen=True)
class Omega:
    """A task vector. Raw omegas (learned) may have any gait weights in [0, 1];
    `deployed()` projects onto the one-hot gait the policy is run with."""

    velocity: float
    pitch: float
    trot: float
    pace: float
    bound: float

    def __post_init__(self) -> None:
        values = self.as_tuple()
        for name, value in zip(COMPONENTS, values):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise OmegaError(f"omega {name} must be a finite number, got {value!r}")
        # A tiny tolerance so values produced by float arithmetic at a bound are accepted.
        tol = 1e-9
        for name, value, lo, hi in zip(COMPONENTS, values, LOWER, UPPER):
            if value < lo - tol or value > hi + tol:
                raise OmegaError(f"omega {name}={value:g} is outside [{lo:g}, {hi:g}]")

    # construction -----------------------------------------------------------------------------
    @classmethod
    def from_sequence(cls, values: Iterable[float]) -> "Omega":
        try:
            items = [float(v) for v in values]
        except (TypeError, ValueError) as exc:
            raise OmegaError(f"omega must be {DIM} numbers: {exc}") from None
        if len(items) != DIM:
            raise OmegaError(
                f"omega needs {DIM} numbers ({', '.join(COMPONENTS)}), got {len(items)}"
            )
        items = [float(np.clip(v, lo, hi)) if abs(v - np.clip(v, lo, hi)) <= 1e-9 else v
                 for v, lo, hi in zip(items, LOWER, UPPER)]
        return cls(*items)

    @classmethod
    def parse(cls, text: str) -> "Omega":
        """Parse 'v,pitch,trot,pace,bound' (commas or spaces)."""
        if not isinstance(text, str) or not text.strip():
            raise OmegaError("omega is empty; expected 5 numbers like 0.25,0.15,1,0,0")
        parts = [p for p in text.replace(",", " ").split()]
        values = []
        for part in parts:
            try:
                values.append(float(part))
            except ValueError:
                raise OmegaError(f"omega component {part!r} is not a number") from None
        return cls.from_sequence(values)

    @classmethod
    def make(cls, velocity: float, pitch: float, gait: str) -> "Omega":
        return cls(velocity, pitch, *one_hot(gait))

    @classmethod
    def clipped(cls, values: Sequence[float]) -> "Omega":
        """Clip into bounds (for numbers produced by our own arithmetic, never user input)."""
        arr = np.asarray(values, dtype=float)
        if arr.shape != (DIM,) or not np.all(np.isfinite(arr)):
            raise OmegaError(f"cannot clip {values!r} into an omega")
        return cls(*np.clip(arr, LOWER, UPPER).tolist())

    # views ------------------------------------------------------------------------------------
    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.velocity, self.pitch, self.trot, self.pace, self.bound)

    def to_array(self) -> np.ndarray:
        return np.array(self.as_tuple(), dtype=np.float64)

    def to_list(self) -> list[float]:
        return [float(v) for v in self.as_tuple()]

    @property
    def gait_weights(self) -> np.ndarray:
        return np.array([self.trot, self.pace, self.bound])

    @property
    def gait(self) -> str:
        """The deployed gait: the one with the largest weight (ties: first in GAITS order)."""
        return GAITS[int(np.argmax(self.gait_weights))]

    @property
    def gait_index(self) -> int:
        return GAITS.index(self.gait)

    def check_gait(self) -> "Omega":
        """Self, if some gait weight is above 0. The deployed gait is the largest weight, so an
        omega with none (e.g. typed as 0.1,0,0,0,0) would silently run the first gait."""
        if not np.any(self.gait_weights > 0):
            example = Omega(self.velocity, self.pitch, *one_hot(GAITS[0]))
            raise OmegaError(f"omega {self} has no gait: give trot, pace or bound a weight "
                             f"above 0, e.g. {example}")
        return self

    def deployed(self) -> "Omega":
        return Omega(self.velocity, self.pitch, *one_hot(self.gait))

    def is_deployed(self) -> bool:
        return self == self.deployed()

    def __str__(self) -> str:
        return ",".join(f"{v:.4g}" for v in self.as_tuple())

    def describe(self) -> str:
        """Plain words for a person: speed, head up or down, gait."""
        return describe(self)


def one_hot(gait: str) -> tuple[float, float, float]:
    if gait not in GAITS:
        raise OmegaError(f"unknown gait {gait!r}; expected one of {', '.join(GAITS)}")
    return tuple(1.0 if g == gait else 0.0 for g in GAITS)  # type: ignore[return-value]


def stack(omegas: Sequence[Omega]) -> np.ndarray:
    return np.stack([o.to_array() for o in omegas]) if omegas else np.zeros((0, DIM))


def mse(a: Omega, b: Omega) -> float:
    return float(np.mean((a.to_array() - b.to_array()) ** 2))


def describe(omega: Omega) -> str:
    v, p = omega.velocity, omega.pitch
    if abs(v) < 0.05:
        speed = "standing in place"
    else:
        pace_word = "slowly" if abs(v) < 0.2 else ("briskly" if abs(v) < 0.4 else "fast")
        speed = f"moving {'forward' if v > 0 else 'backward'} {pace_word} ({abs(v):.2f} m/s)"
    if abs(p) < 0.05:
        head = "head level"
    else:
        head = f"head {'up' if p > 0 else 'down'} ({abs(math.degrees(p)):.0f} degrees)"
    gait = {"trot": "trotting (diagonal legs together)",
            "pace": "pacing (legs on each side together)",
            "bound": "bounding (front legs, then back legs)"}[omega.gait]
    return f"{speed}, {head}, {gait}"
