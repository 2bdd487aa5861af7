import math

import pytest
import torch

from gaitpref.errors import ConfigError
from gaitpref.preference.ranking import parse_ranking
from gaitpref.preference.segments import (SegmentComparisons, SegmentSpec, count_segment_pairs,
                                          segment_returns, segment_starts)


def _comparisons(n, T, spec, seed=0):
    ranking = parse_ranking(",".join(map(str, range(n))), n)
    pairs, targets = ranking.pair_arrays()
    return SegmentComparisons.build(pairs, targets, T, spec, seed)


def test_exhaustive_count_is_paper_formula_without_materialising():
    n, T, k = 12, 500, 50
    spec = SegmentSpec(k=k, mode="all")
    expected = (T - k) ** 2 * math.comb(n, 2)
    assert expected == 13_365_000
    assert count_segment_pairs(math.comb(n, 2), T, spec) == expected
    comps = _comparisons(n, T, spec)
    assert comps.count == expected
    # nothing of that size exists: starts (T-k,) and the pairs (66, 2) only
    assert comps.starts.numel() == T - k and comps.a_index is None
    batches = comps.batches()
    assert all((b.stop - b.start) * comps.per_pair <= spec.max_batch for b in batches)
    assert sum(b.stop - b.start for b in batches) == math.comb(n, 2)


def test_grid_and_random_counts():
    grid = SegmentSpec(k=50, stride=10)
    assert count_segment_pairs(66, 500, grid) == 66 * 45 ** 2 == _comparisons(12, 500, grid).count
    rand = SegmentSpec(k=50, mode="random", samples=64)
    assert count_segment_pairs(28, 300, rand) == 28 * 64 == _comparisons(8, 300, rand).count
    assert count_segment_pairs(6, 50, grid) == 0
    skip = SegmentSpec(k=50, stride=1, mode="grid", skip=50)
    assert segment_starts(300, skip)[0] == 50 and len(segment_starts(300, skip)) == 200


def test_segment_returns_from_prefix_sums_match_direct_sums():
    torch.manual_seed(0)
    per_step = torch.randn(3, 40, dtype=torch.float64)
    starts = torch.arange(0, 30, 3)
    got = segment_returns(per_step, starts, 10)
    want = torch.stack([torch.stack([per_step[i, s:s + 10].sum() / 10 for s in starts])
                        for i in range(3)])
    assert torch.allclose(got, want, atol=1e-12)


def test_batches_cover_every_segment_pair_once():
    spec = SegmentSpec(k=5, mode="all", max_batch=300)
    comps = _comparisons(5, 20, spec)  # 15 starts: 225 per pair, one pair per batch
    returns = torch.randn(5, len(comps.starts), dtype=torch.float64)
    total = 0
    for batch in comps.batches():
        diff, y = comps.differences(returns, batch)
        assert diff.numel() <= 300 and diff.shape[1:] == (15, 15)
        total += diff.numel()
    assert total == comps.count == 10 * 225
    d, _ = comps.differences(returns, slice(0, 1))
    i, j = comps.pairs[0].tolist()
    assert torch.allclose(d[0, 3, 7], returns[i, 3] - returns[j, 7])


@pytest.mark.parametrize("spec", [SegmentSpec(k=5, stride=3), SegmentSpec(k=5, mode="random", samples=7)],
                         ids=["grid", "random"])
def test_adjoint_is_the_transpose_of_differences(spec):
    # <g, D(R)> = <D^T(g), R> for every batch, with a leading hypothesis dimension
    comps = _comparisons(5, 30, spec)
    returns = torch.randn(3, 5, len(comps.starts), dtype=torch.float64)
    for batch in comps.batches():
        diff, _ = comps.differences(returns, batch)
        g = torch.randn_like(diff)
        back = torch.zeros_like(returns)
        comps.add_adjoint(g, batch, back)
        assert torch.allclose((g * diff).sum(), (back * returns).sum())


def test_random_mode_is_seeded():
    spec = SegmentSpec(k=10, mode="random", samples=16)
    a = _comparisons(4, 60, spec, seed=1)
    b = _comparisons(4, 60, spec, seed=1)
    c = _comparisons(4, 60, spec, seed=2)
    assert torch.equal(a.a_index, b.a_index) and not torch.equal(a.a_index, c.a_index)


@pytest.mark.parametrize("kwargs", [dict(k=0), dict(stride=0), dict(mode="nope"), dict(skip=-1)])
def test_bad_specs(kwargs):
    with pytest.raises(ConfigError):
        SegmentSpec(**kwargs)


def test_segment_longer_than_trajectory_is_an_error():
    with pytest.raises(ConfigError, match="shorter than the trajectories"):
        segment_starts(50, SegmentSpec(k=50))
