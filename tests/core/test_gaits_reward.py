import numpy as np
import pytest
import torch

from gaitpref.task.gaits import PATTERNS, gait_match
from gaitpref.task.reward import RewardFeatures, reward


def test_patterns_pair_the_right_legs():
    phase = np.linspace(0, 1, 100, endpoint=False)
    trot, pace, bound = (PATTERNS[g].contacts(phase) for g in ("trot", "pace", "bound"))
    fr, fl, rr, rl = range(4)
    assert np.array_equal(trot[:, fr], trot[:, rl]) and np.array_equal(trot[:, fl], trot[:, rr])
    assert not np.array_equal(trot[:, fr], trot[:, fl])
    assert np.array_equal(pace[:, fr], pace[:, rr]) and np.array_equal(pace[:, fl], pace[:, rl])
    assert np.array_equal(bound[:, fr], bound[:, fl]) and np.array_equal(bound[:, rr], bound[:, rl])
    for g, p in PATTERNS.items():
        assert p.contacts(phase).mean() == pytest.approx(p.stance_ratio, abs=0.02), g


def test_gait_match_recognises_a_shifted_pattern():
    t = np.arange(300) * 0.02
    contacts = PATTERNS["pace"].contacts(PATTERNS["pace"].phase_at(t) + 0.37)
    match = gait_match(contacts, t)
    assert match["pace"] > 0.97
    assert match["pace"] - max(match["trot"], match["bound"]) > 0.3


def _random_features(rng, T=40):
    t = torch.as_tensor
    return RewardFeatures(
        forward_velocity=t(rng.uniform(-0.5, 0.5, T)), pitch=t(rng.uniform(-0.3, 0.3, T)),
        gait_agreement=t(rng.uniform(0, 1, (T, 3))), action_rate=t(rng.uniform(0, 1, T)),
        torque=t(rng.uniform(0, 5, T)), body_rate=t(rng.uniform(0, 1, T)),
        heading_error=t(rng.uniform(-0.3, 0.3, T)))


def test_reward_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    feats = _random_features(rng)
    omega = torch.tensor([0.1, -0.05, 0.3, 0.6, 0.2], dtype=torch.float64, requires_grad=True)
    total = reward(feats, omega).sum()
    (grad,) = torch.autograd.grad(total, omega)
    eps = 1e-6
    for j in range(5):
        e = torch.zeros(5, dtype=torch.float64)
        e[j] = eps
        with torch.no_grad():
            fd = (reward(feats, omega + e).sum() - reward(feats, omega - e).sum()) / (2 * eps)
        assert float(grad[j]) == pytest.approx(float(fd), rel=1e-6, abs=1e-6)
    assert torch.autograd.gradcheck(lambda w: reward(feats, w).sum(), (omega,))


def test_reward_prefers_tracking_the_target():
    rng = np.random.default_rng(1)
    feats = _random_features(rng)
    feats.forward_velocity = torch.full((40,), 0.3, dtype=torch.float64)
    near = reward(feats, torch.tensor([0.3, 0.0, 1, 0, 0.0])).sum()
    far = reward(feats, torch.tensor([-0.3, 0.0, 1, 0, 0.0])).sum()
    assert near > far


def test_reward_batches_over_trajectories_and_omegas():
    rng = np.random.default_rng(2)
    feats = RewardFeatures.stack([_random_features(rng) for _ in range(3)])
    omegas = torch.rand(3, 5, dtype=torch.float64)
    per_step = reward(feats, omegas)
    assert per_step.shape == (3, 40)
    single = reward(RewardFeatures(**{k: v[1] for k, v in vars(feats).items()}), omegas[1])
    assert torch.allclose(per_step[1], single)


def test_a_trajectory_that_fell_is_padded_as_lying_still():
    """Records end at a fall; stacked with longer ones, their features carry on as a robot
    lying still (no velocity, gait, action or torque; pitch and heading held)."""
    rng = np.random.default_rng(3)
    whole = _random_features(rng)
    fell = RewardFeatures(**{k: (v[:12] if k != "gait_agreement" else v[:12]) for k, v in vars(whole).items()})
    stacked = RewardFeatures.stack([whole, fell])
    assert stacked.forward_velocity.shape == (2, 40) and stacked.gait_agreement.shape == (2, 40, 3)
    assert torch.all(stacked.forward_velocity[1, 12:] == 0) and torch.all(stacked.gait_agreement[1, 12:] == 0)
    assert torch.all(stacked.pitch[1, 12:] == whole.pitch[11])
    assert torch.equal(stacked.forward_velocity[0], whole.forward_velocity)
    omega = torch.tensor([0.3, 0.0, 1, 0, 0], dtype=torch.float64)
    walking = RewardFeatures(**vars(whole))
    walking.forward_velocity = torch.full((40,), 0.3, dtype=torch.float64)
    walking.gait_agreement = torch.ones(40, 3, dtype=torch.float64)
    stopped_short = RewardFeatures(**{k: v[:12] for k, v in vars(walking).items()})
    both = reward(RewardFeatures.stack([walking, stopped_short]), omega).sum(dim=-1)
    assert both[1] < both[0]
