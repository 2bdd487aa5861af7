"""Shared real rollouts for the preference tests (generated once per session, batched)."""

from __future__ import annotations

import pytest
import torch

from gaitpref.task.omega import Omega

SMALL = [Omega.make(0.25, 0.1, "trot"), Omega.make(-0.2, 0.0, "pace"),
         Omega.make(0.1, 0.2, "bound"), Omega.make(0.0, -0.15, "trot")]


@pytest.fixture(scope="session", autouse=True)
def _one_torch_thread():
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def small_records():
    """Four real 3 s rollouts (150 steps) of different omegas."""
    from gaitpref.rollout import RolloutSpec, rollout_batch

    return rollout_batch(SMALL, RolloutSpec(seconds=3.0, seed=0))


@pytest.fixture(scope="session")
def small_dirs(small_records, tmp_path_factory):
    """The same rollouts written by write_rollout (no video), as the CLI reads them."""
    from gaitpref.rollout import write_rollout

    root = tmp_path_factory.mktemp("rollouts")
    dirs = []
    for i, (record, omega) in enumerate(zip(small_records, SMALL)):
        write_rollout(record, root / f"r{i}", video=False, omega=omega)
        dirs.append(root / f"r{i}")
    return dirs


@pytest.fixture(scope="session")
def draws():
    """20 seeded draws of a hidden omega* with 8 candidates near it; all 160 candidates
    rolled out for 6 s in one batch."""
    from gaitpref.preference.synthetic import make_draws

    return make_draws(n_draws=20, n=8, seconds=6.0, seed=0)
