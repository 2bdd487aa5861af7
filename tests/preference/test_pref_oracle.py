import numpy as np
import pytest
import torch

from gaitpref.errors import ConfigError
from gaitpref.preference.oracle import OracleUser, rank_by_returns
from gaitpref.task.omega import Omega
from gaitpref.task.reward import RewardFeatures, trajectory_return


def test_noise_free_oracle_sorts_by_true_return(small_records):
    target = Omega.make(0.2, 0.1, "trot")
    oracle = OracleUser(target)
    returns = oracle.returns(small_records)
    for record, value in zip(small_records, returns):
        feats = RewardFeatures.from_record(record)
        want = float(trajectory_return(feats, torch.as_tensor(target.to_array()))) / len(record["time"])
        assert value == pytest.approx(want, rel=1e-9)
    ranking = oracle.rank(small_records)
    assert ranking.is_strict and ranking.n == 4
    assert list(ranking.order) == list(np.argsort(-returns))
    assert oracle.noise_free


def test_bradley_terry_sampling_matches_the_model():
    rng = np.random.default_rng(0)
    beta, delta = 2.0, 0.5
    wins = sum(rank_by_returns([delta, 0.0], rationality=beta, seed=rng).order[0] == 0
               for _ in range(4000))
    expected = 1 / (1 + np.exp(-beta * delta))  # 0.731
    assert abs(wins / 4000 - expected) < 0.03


def test_mistake_rate_flips_pairwise_orders():
    rng = np.random.default_rng(1)
    flips = sum(rank_by_returns([1.0, 0.0], mistake_rate=0.2, seed=rng).order[0] == 1
                for _ in range(4000))
    assert abs(flips / 4000 - 0.2) < 0.03
    # with many items, the fraction of discordant pairs grows with the mistake rate
    returns = np.linspace(1, 0, 8)

    def discordant(rate):
        out = []
        for s in range(200):
            pos = np.argsort(rank_by_returns(returns, mistake_rate=rate, seed=s).order)
            out.append(np.mean([pos[i] > pos[j] for i in range(8) for j in range(i + 1, 8)]))
        return float(np.mean(out))

    d = [discordant(r) for r in (0.0, 0.1, 0.3)]
    assert d[0] == 0.0 and 0 < d[1] < d[2] < 0.3


def test_noisy_rankings_are_full_and_seeded():
    returns = np.arange(10.0)
    a = rank_by_returns(returns, rationality=1.0, mistake_rate=0.2, seed=3)
    b = rank_by_returns(returns, rationality=1.0, mistake_rate=0.2, seed=3)
    assert a == b and a.is_strict and sorted(a.order) == list(range(10))


@pytest.mark.parametrize("kwargs", [dict(rationality=0.0), dict(mistake_rate=1.5)])
def test_bad_oracle(kwargs):
    with pytest.raises(ConfigError):
        OracleUser(Omega.make(0, 0, "trot"), **kwargs)
