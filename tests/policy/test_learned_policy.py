import numpy as np
import pytest
import torch

from gaitpref.errors import ConfigError
from gaitpref.policies.controller import GaitController
from gaitpref.policies.learned import LearnedPolicy, PolicyMeta, PolicyNet, phase_clock
from gaitpref.rollout import RolloutSpec, rollout_batch, summarize
from gaitpref.task.omega import Omega

OMEGAS = [Omega.make(0.25, 0.0, "trot"), Omega.make(0.0, 0.15, "pace")]


def _zero_residual_policy():
    net = PolicyNet(hidden=(16,))
    with torch.no_grad():
        net.mlp[-1].weight.zero_()
        net.mlp[-1].bias.zero_()
    return LearnedPolicy(net, PolicyMeta(residual=True))


def test_zero_residual_reproduces_the_controller():
    spec = RolloutSpec(seconds=1.0)
    learned = rollout_batch(OMEGAS, spec, policy=_zero_residual_policy())
    ctrl = rollout_batch(OMEGAS, spec, policy=GaitController())
    for a, b in zip(learned, ctrl):
        np.testing.assert_allclose(a["action"], b["action"], atol=1e-12)


def test_checkpointed_policy_through_rollout_batch(trained_checkpoint):
    policy = LearnedPolicy.load(trained_checkpoint / "policy.pt")
    records = rollout_batch(OMEGAS, RolloutSpec(seconds=1.5), policy=policy)
    for omega, rec in zip(OMEGAS, records):
        assert rec["action"].shape == (75, 12) and np.all(np.isfinite(rec["action"]))
        s = summarize(rec, omega)
        assert set(s["gait_match"]) == {"trot", "pace", "bound"}


def test_phase_clock_follows_the_commanded_gait():
    om = np.array([[0, 0, 1, 0, 0], [0, 0, 0, 1, 0]], dtype=float)
    clock = phase_clock(np.array([0.18, 0.15]), om)  # half a trot (0.36 s) / pace (0.30 s) cycle
    np.testing.assert_allclose(clock, [[0, -1], [0, -1]], atol=1e-12)


def test_missing_checkpoint_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        LearnedPolicy.load(tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_text("not a checkpoint")
    with pytest.raises(ConfigError, match="not readable"):
        LearnedPolicy.load(junk)
