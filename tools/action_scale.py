"""Measure the joint offsets the gait controller commands, per gait and joint, and the action
scale that holds them: what `gaitpref.policies.action_space.ACTION_SPACES` is set from.

    .venv/bin/python tools/action_scale.py [--seeds 0-4]

For each gait it rolls the controller out on its contract grid (nominal conditions, 10 s, the
given seeds), takes every settled target (after the first second) clamped to the joint
ranges, and prints per joint the largest |target - default| and that over the declared u
headroom (`SETTLED_U`, 0.95): the smallest scale whose |u| <= 0.95 holds every such target.
The controller is run unclipped here (its raw targets), so the figures do not depend on the
scale being measured.
"""

from __future__ import annotations

import argparse

import numpy as np

from gaitpref.policies.action_space import SETTLED_U
from gaitpref.policies.contract import GRIDS, grid_omegas
from gaitpref.policies.controller import GaitController
from gaitpref.robot import model as robot
from gaitpref.rollout import RolloutSpec, rollout_batch
from gaitpref.task.envelope import ROLLOUT_SECONDS


class _Recording(GaitController):
    """The controller's raw targets (before the action mapping) with the time they were asked at."""

    def __init__(self):
        super().__init__(through_action_space=False)
        self.settled: list[np.ndarray] = []

    def act(self, observation, omega):
        targets = super().act(observation, omega)
        keep = np.asarray(observation["time"]) >= 1.0
        self.settled.append(targets[keep])
        return targets


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-4")
    args = parser.parse_args()
    lower, upper = robot.joint_limits()
    for gait in GRIDS:
        controller = _Recording()
        for seed in parse_seeds(args.seeds):
            rollout_batch(grid_omegas(gait), RolloutSpec(seconds=ROLLOUT_SECONDS, seed=seed), policy=controller)
        offsets = np.abs(np.clip(np.concatenate(controller.settled), lower, upper) - robot.DEFAULT_POSE)
        largest = offsets.max(axis=0)
        print(f"{gait}: largest |target - default| per joint (rad): {np.round(largest, 3).tolist()}")
        print(f"{gait}: scale for |u| <= {SETTLED_U}: {np.round(largest / SETTLED_U, 3).tolist()}")


if __name__ == "__main__":
    main()
