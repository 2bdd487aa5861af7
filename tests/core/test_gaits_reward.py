import numpy as np
import pytest
import torch

from gaitpref.robot import kinematics as kin
from gaitpref.task.gaits import GAITS, PATTERNS, PHASE_SHIFTS, best_shift, gait_match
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


def _best_shift_by_counting(contacts, t, gait):
    """The plain definition: every shift's (S, T, 4) desired contacts, mismatches counted."""
    pattern = PATTERNS[gait]
    phases = pattern.phase_at(t)[None, :, None] + PHASE_SHIFTS[:, None, None] + np.asarray(pattern.offsets)
    desired = (np.mod(phases, 1.0) < pattern.stance_ratio).astype(float)
    mismatches = np.abs(desired - contacts[None]).sum(axis=(1, 2))
    return float(PHASE_SHIFTS[int(np.argmin(mismatches))])


def test_best_shift_is_the_fewest_mismatches_first_on_a_tie():
    """best_shift scores each distinct phase once; it must pick what counting every step and
    foot picks, ties included (a pattern's own contacts match several shifts equally)."""
    rng = np.random.default_rng(4)
    cases = []
    for T in (1, 3, 150, 500):
        t = np.arange(1, T + 1) * 0.02
        cases += [(rng.integers(0, 2, (T, 4)).astype(float), t), (np.zeros((T, 4)), t), (np.ones((T, 4)), t),
                  (rng.integers(0, 2, (T, 4)).astype(float), np.cumsum(rng.uniform(0.01, 0.03, T)))]
        cases += [(PATTERNS[g].contacts(PATTERNS[g].phase_at(t) + shift), t)
                  for g in GAITS for shift in (0.0, 0.37, 0.5, 5 / 36)]
    for contacts, t in cases:
        for gait in GAITS:
            assert best_shift(contacts, t, gait) == _best_shift_by_counting(contacts, t, gait), (gait, len(t))


def test_in_stance_wraps_the_phase_as_np_mod_does():
    x = np.concatenate([np.random.default_rng(5).uniform(-3, 3, 10_000), np.arange(-4, 4, 0.25),
                        [0.0, -0.0, np.nextafter(1.0, 0.0), -np.nextafter(1.0, 0.0), -1e-20, 1e-300]])
    for pattern in PATTERNS.values():
        want = (np.mod(x, 1.0) < pattern.stance_ratio).astype(float)
        assert np.array_equal(pattern.in_stance(x), want)


def test_course_references_step_like_follow_heading_on_arrays():
    """A single heading sequence steps in Python floats; it must give what numpy's per-step
    arrays give (a batch of sequences takes that path), bit for bit, across the +-pi seam."""
    rng = np.random.default_rng(6)
    seqs = np.stack([rng.uniform(-np.pi, np.pi, 300), kin.wrap(np.cumsum(rng.normal(0, 0.4, 300))),
                     np.tile([np.pi, -np.pi, 3.1, -3.1], 75)])
    batch = kin.course_references(seqs, 0.02)
    for row, seq in zip(batch, seqs):
        ref, want = np.asarray(seq[0]), []
        for h in seq:
            want.append(ref)
            ref = kin.follow_heading(ref, np.asarray(h), 0.02)
        assert np.array_equal(kin.course_references(seq, 0.02), np.array(want))
        assert np.array_equal(row, np.array(want))
    assert kin.wrap(3 * np.pi) == kin.wrap(np.array(3 * np.pi)) and isinstance(kin.wrap(1.0), float)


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


def test_running_gait_match_is_the_contracts_measure_at_every_step():
    """Training's running measure equals gait_match (the contract's and the harness's) over
    the steps so far, for patterns at any phase, off the pattern's rate, and with noise; a
    rhythm 3 % off the rate earns less per step as the run goes on."""
    from gaitpref.task.gaits import RunningGaitMatch

    rng = np.random.default_rng(0)
    for (name, shift, rate), dt in zip((("trot", 0.31, 1.0), ("pace", 0.72, 0.97), ("bound", 0.13, 1.02),
                                       ("trot", 0.5, 1.04), ("pace", 0.1, 1.0)), (0.02, 0.02, 1 / 52, 1 / 52, 1 / 52)):
        t = np.arange(51, 501) * dt
        contacts = PATTERNS[name].contacts(PATTERNS[name].phase_at(t * rate) + shift)
        contacts = np.where(rng.random(contacts.shape) < 0.1, 1.0 - contacts, contacts)
        running = RunningGaitMatch(2, dt)
        late = []
        for k in range(len(t)):
            so_far, now = running.update(np.repeat(contacts[k:k + 1], 2, axis=0), np.repeat(t[k:k + 1], 2),
                                         np.array([True, k % 2 == 0]))
            if k >= 49 and k % 25 == 24:
                want = gait_match(contacts[:k + 1], t[:k + 1])
                assert so_far[0] == pytest.approx([want[g] for g in GAITS], abs=1e-12)
            late.append(now[0, GAITS.index(name)])
        if rate != 1.0:  # off the rate: the run's best shift fits the end worse than the middle
            assert np.mean(late[-100:]) < np.mean(late[150:250]) - 0.05
    with pytest.raises(ValueError, match="no common period"):
        RunningGaitMatch(1, 0.0201234567)
