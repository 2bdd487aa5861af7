import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from gaitpref.errors import ConfigError, RankingError, TrajectoryError
from gaitpref.preference.learner import (LearnConfig, PreferenceObjective, features_from_records,
                                         laplace_uncertainty, learn, omega_from_z)
from gaitpref.preference.ranking import parse_ranking
from gaitpref.preference.segments import SegmentComparisons, SegmentSpec
from gaitpref.task.omega import LOWER, UPPER

RANKING = "2,0=1,3"


def _objective(records, spec, config=None, ranking=RANKING, seed=0):
    config = config or LearnConfig(segments=spec)
    features, candidates, length = features_from_records(records)
    r = parse_ranking(ranking, len(records))
    pairs, targets = r.pair_arrays()
    comps = SegmentComparisons.build(pairs, targets, length, spec, seed)
    return PreferenceObjective(features, comps, torch.as_tensor(candidates.mean(0)), config)


SPECS = [SegmentSpec(k=50, stride=10), SegmentSpec(k=50, mode="random", samples=32),
         SegmentSpec(k=50, mode="all", max_batch=25_000)]  # "all": 100^2 per pair, 6 batches


@pytest.mark.parametrize("spec", SPECS, ids=["grid", "random", "all-batched"])
def test_fused_gradient_matches_autograd_and_finite_differences(small_records, spec):
    obj = _objective(small_records, spec)
    z = torch.tensor([0.4, -0.3, 0.2, -0.5, 0.7], dtype=torch.float64)
    value, grad = obj.value_and_grad_z(z)
    # the same loss through plain autograd (one graph)
    zr = z.clone().requires_grad_(True)
    loss = obj.loss(omega_from_z(zr))
    (auto,) = torch.autograd.grad(loss, zr)
    assert value == pytest.approx(float(loss.detach()), rel=1e-12, abs=1e-12)
    assert torch.allclose(grad, auto, rtol=1e-9, atol=1e-12)
    # central finite differences in z
    h = 1e-6
    fd = torch.zeros(5, dtype=torch.float64)
    for c in range(5):
        e = torch.zeros(5, dtype=torch.float64)
        e[c] = h
        fd[c] = (obj.value_and_grad_z(z + e)[0] - obj.value_and_grad_z(z - e)[0]) / (2 * h)
    assert torch.allclose(grad, fd, rtol=1e-5, atol=1e-8)


def test_loss_gradient_in_omega_by_finite_differences(small_records):
    obj = _objective(small_records, SPECS[0])
    omega = torch.tensor([0.1, 0.05, 0.6, 0.3, 0.2], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda w: obj.loss(w), (omega.clone().requires_grad_(True),),
                                    eps=1e-6, atol=1e-7)


def test_batched_hessian_equals_single_graph_hessian(small_records):
    batched = _objective(small_records, SegmentSpec(k=50, mode="all", max_batch=25_000))
    assert len(batched.comparisons.batches()) > 1
    omega = torch.tensor([0.1, 0.05, 0.6, 0.3, 0.2], dtype=torch.float64)
    want = torch.autograd.functional.hessian(lambda w: batched.loss(w), omega)
    assert torch.allclose(batched.hessian(omega), want, rtol=1e-9, atol=1e-12)


def test_laplace_uncertainty():
    h = torch.diag(torch.tensor([4.0, 100.0, 1.0, 0.25, 1e-30], dtype=torch.float64))
    unc = laplace_uncertainty(h)
    assert unc[:4] == pytest.approx((0.5, 0.1, 1.0, 2.0))
    assert math.isinf(unc[4])


def test_fit_returns_a_deployable_result(small_records):
    result = learn(small_records, parse_ranking(RANKING, 4))
    assert result.deployed == result.omega.deployed() and result.deployed.is_deployed()
    assert result.n_pairs == 6 and result.length == 150
    assert result.n_comparisons == 6 * 10 ** 2  # (150 - 50) / 10 starts, squared, per pair
    assert 0 <= result.accuracy <= 1 and 0 <= result.segment_accuracy <= 1
    assert math.isfinite(result.loss) and result.loss >= result.data_loss > 0
    assert len(result.uncertainty) == 5 and all(u > 0 for u in result.uncertainty)
    assert result.converged
    d = result.to_dict()
    assert d["gait"] == result.deployed.gait and set(d["uncertainty"]) == {
        "velocity", "pitch", "trot", "pace", "bound"}
    # L-BFGS and Adam reach the same (convex) optimum
    adam = learn(small_records, parse_ranking(RANKING, 4),
                 LearnConfig(optimizer="adam", max_iter=3000, lr=0.05))
    assert np.allclose(adam.omega.to_array(), result.omega.to_array(), atol=2e-3)


def test_deterministic_given_seed(small_records):
    ranking = parse_ranking("3,1,0,2", 4)
    config = LearnConfig(segments=SegmentSpec(k=50, mode="random", samples=32), seed=7)
    a = learn(small_records, ranking, config)
    b = learn(small_records, ranking, config)
    assert a.omega == b.omega and a.loss == b.loss and a.uncertainty == b.uncertainty
    c = learn(small_records, ranking, replace(config, seed=8))
    assert c.omega != a.omega  # another random subsample of segment pairs
    assert np.allclose(c.omega.to_array()[:2], a.omega.to_array()[:2], atol=0.05)


def test_grid_matches_exhaustive(small_records):
    ranking = parse_ranking(RANKING, 4)
    grid = learn(small_records, ranking, LearnConfig(segments=SegmentSpec(k=50, stride=5)))
    full = learn(small_records, ranking, LearnConfig(segments=SegmentSpec(k=50, mode="all")))
    assert np.allclose(grid.omega.to_array(), full.omega.to_array(), atol=5e-3)


def test_bounds_are_respected():
    z = torch.tensor([[-1e3] * 5, [1e3] * 5, [40.0, -40.0, 0.0, 37.0, -37.0]], dtype=torch.float64)
    omega = omega_from_z(z)
    assert torch.all(omega >= torch.as_tensor(LOWER)) and torch.all(omega <= torch.as_tensor(UPPER))


@pytest.mark.parametrize("ranking", ["0,1,2,3", "3,2,1,0", "2,0=1,3", "1,3,0,2"])
def test_fits_stay_in_bounds_even_unregularised(small_records, ranking):
    # without a prior, noise-free rankings are separable: the fit runs to the box's edge
    config = LearnConfig(prior_weight=0.0, gait_prior_weight=0.0, temperature=0.03, max_iter=300)
    for optimizer in ("lbfgs", "adam"):
        result = learn(small_records, parse_ranking(ranking, 4), replace(config, optimizer=optimizer))
        raw = result.omega.to_array()
        assert np.all(raw >= LOWER) and np.all(raw <= UPPER) and np.all(np.isfinite(raw))


def test_mismatched_inputs(small_records):
    with pytest.raises(RankingError, match="names 3 rollouts but 4"):
        learn(small_records, parse_ranking("0,1,2", 3))
    odd = dict(small_records[1])
    odd["dt"] = np.float64(0.01)
    with pytest.raises(TrajectoryError, match="share one rate"):
        learn([small_records[0], odd], parse_ranking("0,1", 2))
    with pytest.raises(TrajectoryError, match="at least 2"):
        features_from_records(small_records[:1])
    with pytest.raises(ConfigError, match="shorter than"):
        learn(small_records[:2], parse_ranking("0,1", 2), LearnConfig(segments=SegmentSpec(k=150)))


def test_a_rollout_that_ended_early_is_compared_as_lying_still(small_records):
    """A record ends at a fall: the comparison runs over the longest, the shorter one's features
    carried on as a robot lying still (RewardFeatures.padded), so falling early is not hidden by
    cutting the others to its length."""
    short = {k: (v[:120] if hasattr(v, "__len__") and np.ndim(v) >= 1 and len(v) == 150 else v)
             for k, v in small_records[1].items()}
    feats, _, length = features_from_records([small_records[0], short])
    assert length == 150 and feats.forward_velocity.shape[-1] == 150
    assert bool((feats.forward_velocity[1, 120:] == 0).all()) and bool((feats.gait_agreement[1, 120:] == 0).all())
    result = learn([small_records[0], short], parse_ranking("0,1", 2))
    assert result.length == 150


@pytest.mark.parametrize("kwargs", [dict(temperature=0), dict(prior_weight=-1),
                                    dict(optimizer="sgd"), dict(max_iter=0)])
def test_bad_configs(kwargs):
    with pytest.raises(ConfigError):
        LearnConfig(**kwargs)
