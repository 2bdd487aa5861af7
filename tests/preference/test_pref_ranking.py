import pytest

from gaitpref.errors import RankingError
from gaitpref.preference.ranking import Ranking, parse_ranking


def test_parse_with_ties_gives_groups_and_all_pairs():
    r = parse_ranking("2,0=1,3", 4)
    assert r.groups == ((2,), (0, 1), (3,))
    assert r.order == (2, 0, 1, 3) and r.top == (2,) and not r.is_strict
    comps = r.comparisons()
    assert len(comps) == 6  # C(4, 2)
    assert (0, 1, 0.5) in comps
    for pair in [(2, 0), (2, 1), (2, 3), (0, 3), (1, 3)]:
        assert (*pair, 1.0) in comps
    pairs, targets = r.pair_arrays()
    assert pairs.shape == (6, 2) and sorted(targets.tolist()) == [0.5] + [1.0] * 5
    assert str(r) == "2,0=1,3"
    assert list(r.rank_of()) == [1, 1, 0, 2]


def test_parse_tolerates_spaces_and_strict_orders():
    r = parse_ranking(" 1 , 0 ,2 ", 3)
    assert r.order == (1, 0, 2) and r.is_strict
    assert all(y == 1.0 for _, _, y in r.comparisons())
    assert Ranking.from_scores([0.1, 0.9, 0.5]).order == (1, 2, 0)
    assert Ranking.parse("0=1").comparisons() == [(0, 1, 0.5)]


@pytest.mark.parametrize("text,n,fragment", [
    ("0,1,2", 4, "names 3 rollouts but there are 4"),
    ("0,1,1,3", 4, "repeats index 1"),
    ("0,1,2,4", 4, "out of range"),
    ("0,1,2,3,4", 4, "names 5 rollouts"),
    ("0,-1,2,3", 4, "negative"),
    ("0,a,2,3", 4, "not a rollout index"),
    ("0,1.5,2,3", 4, "not a rollout index"),
    ("", 4, "empty"),
    ("  ", 4, "empty"),
    ("0,,1,2,3", 4, "empty entry"),
    ("0=,1,2,3", 4, "empty entry"),
    ("0", 1, "at least 2"),
    ("0,2", None, "out of range"),
])
def test_malformed_rankings_raise_clear_errors(text, n, fragment):
    with pytest.raises(RankingError) as info:
        parse_ranking(text, n)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_index_is_named():
    with pytest.raises(RankingError, match="missing 2"):
        parse_ranking("0,1,3", 4)


def test_ranking_constructor_validates():
    with pytest.raises(RankingError):
        Ranking(((0,), (0,)))
    with pytest.raises(RankingError):
        Ranking(((0,), ()))
