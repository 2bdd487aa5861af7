"""The policy interface shared by the gait controller and the learned network."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Policy(Protocol):
    """pi(a | s, omega): joint position targets (N, 12) for a batch of observations.

    `observation` is the env's dict of (N, ...) arrays; `omega` is (N, 5). Policies may keep
    per-robot state; they detect a new episode from `observation["time"] == 0`."""

    name: str

    def act(self, observation: dict[str, np.ndarray], omega: np.ndarray) -> np.ndarray: ...


def make_policy(name: str) -> Policy:
    from gaitpref.errors import ConfigError

    if name == "controller":
        from gaitpref.policies.controller import GaitController

        return GaitController()
    if name == "learned":
        from gaitpref.policies.pupper import PupperPolicy

        return PupperPolicy.load_default()
    raise ConfigError(f"unknown policy {name!r}; expected controller or learned")
