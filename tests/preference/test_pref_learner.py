import math
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from gaitpref.errors import ConfigError, RankingError, TrajectoryError
from gaitpref.preference.learner import (LearnConfig, features_from_records, fit_sets, learn, prior_centre,
                                         shown_agreement, trajectory_means)
from gaitpref.preference.objective import Objective, RankingData
from gaitpref.preference.posterior import (describe_gait_belief, gait_prior, gait_probabilities,
                                           laplace_sd, log_evidence)
from gaitpref.preference.ranking import RankedSet, parse_ranking
from gaitpref.preference.segments import SegmentSpec
from gaitpref.task.envelope import gait_bounds
from gaitpref.task.omega import GAITS, LOWER, UPPER, Omega
from gaitpref.task.reward import reward

RANKING = "2,0=1,3"
SPECS = [SegmentSpec(k=50, stride=10), SegmentSpec(k=50, mode="random", samples=32),
         SegmentSpec(k=50, mode="all", max_batch=25_000)]  # "all": 100^2 per pair, 6 batches


def _objective(records, spec, likelihood="bt", ranking=RANKING, sets=None, tau=0.3,
               centre=LearnConfig().prior_centre):
    """The objective of all three gaits at one temperature, as `fit_sets` builds it."""
    features, candidates, length = features_from_records(records)
    sets = sets or [RankedSet.whole(parse_ranking(ranking, len(records)))]
    data = RankingData(sets, len(records), length, spec, seed=0)
    mu = prior_centre(candidates, sets, centre)
    return Objective(features, data, range(3), mu, (0.29, 0.17), likelihood, tau), features, data


def _reference_energy(obj, features, data, x, likelihood, tau=0.3):
    """The same E written out plainly, one autograd graph: the check on the fused code."""
    omegas = torch.cat([x, torch.eye(3, dtype=torch.float64)], dim=1)
    per_step = reward(features, omegas[:, None, :])  # (3, n, T)
    starts, k = data.comparisons.starts, data.comparisons.spec.k
    u = torch.stack([per_step[..., s:s + k].mean(-1) for s in starts.tolist()], dim=-1) / tau
    if likelihood == "bt":
        total, count = 0.0, 0
        for batch in data.comparisons.batches():
            d, y = data.comparisons.differences(u, batch)
            total = total + (F.softplus(d) - y * d).flatten(1).sum(1)
            count += d[0].numel()
        nll = total * data.n_eff / count
    else:
        nll = torch.zeros(3, dtype=torch.float64)
        for s in data.sets:
            groups = [[s.indices[i] for i in g] for g in s.ranking.groups]
            for k_, group in enumerate(groups):
                risk = [i for g in groups[k_:] for i in g]
                lse = torch.logsumexp(u[:, risk, :], dim=1)  # (3, S)
                nll = nll + (len(group) * lse - u[:, group, :].sum(1)).mean(-1)
    prior = 0.5 * (((x - obj.prior_mean) ** 2) * obj.prior_precision).sum(-1)
    return nll + prior


@pytest.mark.parametrize("likelihood", ["bt", "pl"])
@pytest.mark.parametrize("spec", SPECS, ids=["grid", "random", "all-batched"])
def test_energy_and_gradient_match_a_plain_implementation(small_records, spec, likelihood):
    obj, features, data = _objective(small_records, spec, likelihood)
    x = torch.tensor([[0.2, -0.1], [-0.3, 0.15], [0.05, 0.25]], dtype=torch.float64)
    values, grad = obj.value_and_grad(x)
    xr = x.clone().requires_grad_(True)
    ref = _reference_energy(obj, features, data, xr, likelihood)
    (ref_grad,) = torch.autograd.grad(ref.sum(), xr)
    assert torch.allclose(values, ref.detach(), rtol=1e-10, atol=1e-12)
    assert torch.allclose(grad, ref_grad, rtol=1e-8, atol=1e-11)
    # and central finite differences of the value
    h = 1e-6
    for c in range(2):
        e = torch.zeros_like(x)
        e[:, c] = h
        fd = (obj.value_and_grad(x + e)[0] - obj.value_and_grad(x - e)[0]) / (2 * h)
        assert torch.allclose(grad[:, c], fd, rtol=1e-5, atol=1e-8)


def test_utilities_quadratic_is_the_reward_across_the_box(small_records):
    """value_and_grad reads u off its quadratic form (UtilityQuadratic); it must be the
    reward's own segment returns anywhere in the box, corners included."""
    obj, _, _ = _objective(small_records, SPECS[0])
    obj.value_and_grad(torch.zeros(3, 2, dtype=torch.float64))
    rng = np.random.default_rng(0)
    corners = [[LOWER[0], LOWER[1]], [UPPER[0], UPPER[1]], [LOWER[0], UPPER[1]]]
    for x in [torch.tensor(corners, dtype=torch.float64)] + [
            torch.as_tensor(rng.uniform(LOWER[:2], UPPER[:2], (3, 2))) for _ in range(5)]:
        u, du = obj._quadratic.at(x)
        want = obj.utilities(x)
        assert torch.allclose(u, want, rtol=0, atol=1e-12 * float(want.abs().max()))
        xr = x.clone().requires_grad_(True)
        (grad,) = torch.autograd.grad(obj.utilities(xr)[:, 0, 1].sum(), xr)  # one segment's du/dx
        assert torch.allclose(du[:, 0, 1], grad, rtol=1e-10, atol=1e-12)


def test_a_reward_not_quadratic_in_velocity_and_pitch_is_refused(small_records, monkeypatch):
    """The quadratic form is exact only for a reward quadratic in velocity and pitch: another
    reward must stop the fit with a clear error, not fit a wrong u."""
    from gaitpref.preference import objective as objective_module

    monkeypatch.setattr(objective_module, "reward",
                        lambda f, omega, w: reward(f, omega, w) + omega[..., 0, None] ** 3)
    obj, _, _ = _objective(small_records, SPECS[0])
    with pytest.raises(ConfigError, match="not quadratic in velocity and pitch"):
        obj.value_and_grad(torch.zeros(3, 2, dtype=torch.float64))


@pytest.mark.parametrize("likelihood", ["bt", "pl"])
def test_hessian_matches_autograd(small_records, likelihood):
    obj, features, data = _objective(small_records, SPECS[0], likelihood)
    x = torch.tensor([[0.2, -0.1], [-0.3, 0.15], [0.05, 0.25]], dtype=torch.float64)
    hess = obj.hessian(x)
    for g in range(3):
        def row(xg, g=g):
            full = x.clone()
            full = torch.cat([full[:g], xg[None], full[g + 1:]])
            return _reference_energy(obj, features, data, full, likelihood)[g]
        want = torch.autograd.functional.hessian(row, x[g])
        assert torch.allclose(hess[g], want, rtol=1e-6, atol=1e-8)


def test_tied_and_multi_round_rankings_enter_both_likelihoods(small_records):
    # round one ranks 0..3; round two ranks rollout 2 (round one's best) against 1 and 3
    sets = [RankedSet.whole(parse_ranking("2,0,1,3", 4)), RankedSet((2, 1, 3), parse_ranking("0,1=2", 3))]
    for likelihood in ("bt", "pl"):
        obj, features, data = _objective(small_records, SPECS[0], likelihood, sets=sets)
        assert data.n_eff == 3 + 2 and data.pairs.shape == (6 + 3, 2)
        x = torch.tensor([[0.1, 0.0], [0.2, 0.1], [-0.1, 0.2]], dtype=torch.float64)
        assert torch.allclose(obj.value_and_grad(x)[0], _reference_energy(obj, features, data, x, likelihood))


def test_laplace_evidence_of_a_gaussian_is_exact():
    # E(x) = 1/2 (x - m)^T A (x - m) + c  ->  log int exp(-E) = -c + log(2 pi) - 1/2 log det A
    a = torch.tensor([[[4.0, 1.0], [1.0, 2.0]], [[9.0, 0.0], [0.0, 0.5]]], dtype=torch.float64)
    c = torch.tensor([0.3, -1.2], dtype=torch.float64)
    exact = -c - 0.5 * torch.logdet(a)  # the log(2 pi) is common to both
    assert torch.allclose(log_evidence(c, a), exact)


def test_gait_probabilities_agree_with_numerical_integration(small_records):
    """Laplace's P(gait) against the evidence integrated on a fine grid over the box (the prior
    centred inside the bound's envelope, so that no gait's mass sits at its envelope's edge)."""
    obj, features, data = _objective(small_records, SPECS[0], "bt", ranking="0,2,3,1", centre="mean")
    v = torch.linspace(LOWER[0], UPPER[0], 81, dtype=torch.float64)
    p = torch.linspace(LOWER[1], UPPER[1], 61, dtype=torch.float64)
    grid = torch.stack(torch.meshgrid(v, p, indexing="ij"), dim=-1).reshape(-1, 2)
    energies = torch.stack([obj.value_and_grad(torch.stack([xy, xy, xy]))[0] for xy in grid])  # (V*P, 3)
    cell = float((v[1] - v[0]) * (p[1] - p[0]))
    log_z = torch.logsumexp(-energies, dim=0) + math.log(cell)
    quadrature = torch.softmax(log_z, dim=0).numpy()
    result = fit_sets(features, data.sets, features_from_records(small_records)[1],
                      LearnConfig(segments=SPECS[0], temperatures=(0.3,), prior_centre="mean",
                                  gait_prior_count=1e9))  # ~uniform gait prior: evidence only
    assert np.allclose(result.gait_probabilities, quadrature, atol=0.05)


def test_fit_returns_a_deployable_result_with_gait_probabilities(small_records):
    result = learn(small_records, parse_ranking(RANKING, 4))
    probs = np.array(result.gait_probabilities)
    assert probs.sum() == pytest.approx(1.0) and np.all(probs >= 0)
    assert result.deployed.is_deployed() and result.deployed.gait == GAITS[int(np.argmax(probs))]
    assert np.allclose(result.omega.gait_weights, probs) and result.omega.deployed() == result.deployed
    best = result.gait_fits[GAITS.index(result.deployed.gait)]
    assert (best.velocity, best.pitch) == pytest.approx((result.deployed.velocity, result.deployed.pitch))
    assert result.n_pairs == 6 and result.length == 150
    assert result.n_comparisons == 6 * 4 ** 2  # (150 - 50) / 25 starts, squared, per pair
    assert 0 <= result.accuracy <= 1 and 0 <= result.segment_accuracy <= 1
    assert math.isfinite(result.loss) and result.loss >= result.data_loss > 0
    assert len(result.uncertainty) == 5 and all(u > 0 for u in result.uncertainty[:2])
    assert result.converged
    d = result.to_dict()
    assert d["gait"] == result.deployed.gait and set(d["uncertainty"]) == {
        "velocity", "pitch", "trot", "pace", "bound"}
    assert set(d["gait_probabilities"]) == set(GAITS) and d["gait_belief"].startswith("most likely a ")
    # the fit is a minimum: each gait's gradient vanishes (or points out of its gait's envelope,
    # gaitpref.task.envelope); with one temperature (with several, a gait's figures are their
    # evidence-weighted average)
    single = LearnConfig(temperatures=(0.5,))
    result = learn(small_records, parse_ranking(RANKING, 4), single)
    obj, _, _ = _objective(small_records, single.segments, tau=single.temperatures[0])
    x = torch.tensor([[f.velocity, f.pitch] for f in result.gait_fits], dtype=torch.float64)
    _, grad = obj.value_and_grad(x)
    lower, upper = (torch.as_tensor(b) for b in gait_bounds())
    at_lower = x <= lower + 1e-9
    at_upper = x >= upper - 1e-9
    free = ~(at_lower | at_upper)
    assert torch.all(grad[free].abs() < 1e-5)
    assert torch.all(grad[at_lower] >= -1e-5) and torch.all(grad[at_upper] <= 1e-5)


def test_bt_and_pl_fit_alike_and_deterministically(small_records):
    ranking = parse_ranking("3,1,0,2", 4)
    config = LearnConfig(segments=SegmentSpec(k=50, mode="random", samples=32), seed=7)
    a = learn(small_records, ranking, config)
    b = learn(small_records, ranking, config)
    assert a.omega == b.omega and a.loss == b.loss and a.gait_probabilities == b.gait_probabilities
    c = learn(small_records, ranking, replace(config, seed=8))
    assert c.omega != a.omega  # another random subsample of segment pairs
    assert np.allclose(c.omega.to_array()[:2], a.omega.to_array()[:2], atol=0.05)
    pl = learn(small_records, ranking, LearnConfig(likelihood="pl"))
    assert pl.deployed.gait == learn(small_records, ranking).deployed.gait


def test_grid_matches_exhaustive(small_records):
    ranking = parse_ranking(RANKING, 4)
    grid = learn(small_records, ranking, LearnConfig(segments=SegmentSpec(k=50, stride=5)))
    full = learn(small_records, ranking, LearnConfig(segments=SegmentSpec(k=50, mode="all")))
    assert np.allclose(grid.omega.to_array(), full.omega.to_array(), atol=5e-3)


@pytest.mark.parametrize("ranking", ["0,1,2,3", "3,2,1,0", "2,0=1,3", "1,3,0,2"])
def test_fits_stay_in_bounds_even_barely_regularised(small_records, ranking):
    # a wide prior and a sharp temperature: separable rankings push the fit to the box's edge
    config = LearnConfig(velocity_prior_sd=100.0, pitch_prior_sd=100.0, temperatures=(0.03,))
    for likelihood in ("bt", "pl"):
        result = learn(small_records, parse_ranking(ranking, 4), replace(config, likelihood=likelihood))
        raw = result.omega.to_array()
        assert np.all(raw >= LOWER) and np.all(raw <= UPPER) and np.all(np.isfinite(raw))
        assert all(LOWER[0] <= f.velocity <= UPPER[0] and LOWER[1] <= f.pitch <= UPPER[1]
                   for f in result.gait_fits)


def test_posterior_pieces():
    cands = np.array([[0, 0, 1, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 0, 1]], dtype=float)
    assert gait_prior(cands, 1.0) == pytest.approx([3 / 6, 1 / 6, 2 / 6])
    assert gait_prior(cands, 0.0) == pytest.approx([2 / 3, 0, 1 / 3])
    assert gait_probabilities(np.log([0.5, 0.25, 0.25]), [0.0, 0.0, math.log(2)]) == pytest.approx(
        [0.4, 0.2, 0.4])
    h = torch.diag(torch.tensor([4.0, 100.0, 1e-30], dtype=torch.float64))
    sd = laplace_sd(h)
    assert sd[:2] == pytest.approx((0.5, 0.1)) and math.isinf(sd[2])
    assert describe_gait_belief([0.8, 0.15, 0.05]) == "most likely a trot, 80 % (else a pace, 15 %)"
    assert describe_gait_belief([0.02, 0.03, 0.95]) == "most likely a bound, 95 %"
    assert describe_gait_belief([0.0001, 0.9998, 0.0001]) == "most likely a pace, over 99 %"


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
    with pytest.raises(RankingError, match="distinct"):
        RankedSet((0, 0), parse_ranking("0,1", 2))
    with pytest.raises(RankingError, match="3 rollout indices"):
        RankedSet((0, 1, 2), parse_ranking("0,1", 2))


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


@pytest.mark.parametrize("kwargs", [dict(temperatures=(0,)), dict(temperatures=()), dict(velocity_prior_sd=-1),
                                    dict(likelihood="probit"), dict(max_iter=0),
                                    dict(gait_prior_count=-0.5)])
def test_bad_configs(kwargs):
    with pytest.raises(ConfigError):
        LearnConfig(**kwargs)


def test_the_evidence_weighs_how_consistent_the_person_was(small_records):
    from gaitpref.preference.oracle import OracleUser
    from gaitpref.task.omega import Omega

    oracle = OracleUser(Omega.make(0.2, 0.05, "trot"))
    consistent = oracle.rank(small_records)
    reversed_ = parse_ranking(",".join(map(str, reversed(consistent.order))), 4)
    config = LearnConfig(temperatures=(0.1, 0.3, 1.0))
    sharp = learn(small_records, consistent, config)
    soft = learn(small_records, reversed_, config)
    for result in (sharp, soft):
        assert len(result.temperature_probabilities) == 3
        assert sum(result.temperature_probabilities) == pytest.approx(1.0)
        assert sum(result.gait_probabilities) == pytest.approx(1.0)
    # an oracle's own ranking is best explained by a sharp chooser; its reverse (every pair
    # against the returns of omega* yet explicable by another omega) by a softer one
    assert np.argmax(sharp.temperature_probabilities) < np.argmax(soft.temperature_probabilities) \
        or sharp.temperature_probabilities[0] > soft.temperature_probabilities[0]
    one = learn(small_records, consistent, LearnConfig(temperatures=(0.3,)))
    assert one.temperature_probabilities == pytest.approx((1.0,))


# The app case of issue 21: "a nervous rescue dog creeping forward" gave four candidates all
# backward or standing; the person put the stand first and was shown a brisk retreat with
# "100 % of the pairs in your order".
NERVOUS = [Omega.make(-0.23, -0.16, "trot"), Omega.make(-0.25, -0.15, "bound"),
           Omega.make(-0.032, -0.148, "trot"), Omega.make(-0.2, -0.12, "bound")]
STAND_FIRST = "2,0,3,1"


@pytest.fixture(scope="module")
def nervous_records():
    from gaitpref.rollout import RolloutSpec, rollout_batch

    return rollout_batch(NERVOUS, RolloutSpec(seconds=3.0, seed=0))


def test_a_ranking_with_the_stand_first_stays_among_the_candidates(nervous_records):
    ranking = parse_ranking(STAND_FIRST, 4)
    speeds = [o.velocity for o in NERVOUS]
    result = learn(nervous_records, ranking)
    assert result.deployed.gait == "trot"
    # the stand trots cleaner than the retreat, which explains its place at any speed, so the
    # ranking leaves the speed to the prior: centred on the candidates' mean it lands between
    # the stand and the retreat (measured -0.137 m/s), never beyond the candidates, and the
    # agreement shown says so (measured 4 of 6) where whole returns read every pair as agreed
    assert min(speeds) + 0.05 < result.deployed.velocity < max(speeds) - 0.05
    assert result.accuracy == 1.0 and result.agreement <= 5 / 6
    # centred on the person's favourite, the free speed stays at the stand
    at_top = learn(nervous_records, ranking, LearnConfig(prior_centre="top"))
    assert at_top.deployed.gait == "trot" and abs(at_top.deployed.velocity - NERVOUS[2].velocity) < 0.05
    assert at_top.agreement == 1.0


def test_the_agreement_shown_does_not_read_full_for_a_retreat_the_stand_beat(nervous_records):
    features, candidates, _ = features_from_records(nervous_records)
    pairs = parse_ranking(STAND_FIRST, 4).pair_arrays()[0]
    brisk_retreat = Omega.make(-0.23, -0.16, "trot")
    whole = trajectory_means(features, torch.as_tensor(brisk_retreat.to_array()))
    assert np.all(whole[pairs[:, 0]] > whole[pairs[:, 1]])  # whole returns: "100 %"
    assert shown_agreement(features, candidates, pairs, brisk_retreat) <= 5 / 6
    stand = Omega.make(-0.032, -0.15, "trot")
    assert shown_agreement(features, candidates, pairs, stand) == 1.0
