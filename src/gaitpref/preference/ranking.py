"""Rankings of n rollouts, and the ordered pairwise comparisons they imply.

A ranking is written best first, rollouts by their 0-based index, groups of equally good
rollouts joined by '=': `2,0=1,3` means 2 is best, 0 and 1 tie, 3 is worst. A ranking of n
rollouts implies C(n, 2) comparisons (i, j, y) with y = P(i preferred to j): 1 across groups
(i from the better group), 0.5 within a group.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from gaitpref.errors import RankingError

MAX_ROLLOUTS = 64  # far above the 2-12 a person ranks; guards against pasted nonsense


@dataclass(frozen=True)
class Ranking:
    """Groups of rollout indices, best group first; members of one group tie."""

    groups: tuple[tuple[int, ...], ...]

    def __post_init__(self) -> None:
        validate_groups(self.groups)

    # construction -----------------------------------------------------------------------------
    @classmethod
    def parse(cls, text: str, n: int | None = None) -> "Ranking":
        return parse_ranking(text, n)

    @classmethod
    def from_order(cls, order: Iterable[int]) -> "Ranking":
        """A strict ranking from indices listed best first."""
        return cls(tuple((int(i),) for i in order))

    @classmethod
    def from_scores(cls, scores: Sequence[float]) -> "Ranking":
        """Strict ranking by descending score (equal scores: lower index first)."""
        order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
        return cls.from_order(order.tolist())

    # views ------------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return sum(len(g) for g in self.groups)

    @property
    def order(self) -> tuple[int, ...]:
        """All indices best first (tied ones in the order written)."""
        return tuple(i for g in self.groups for i in g)

    @property
    def top(self) -> tuple[int, ...]:
        """The best group (one index unless the best rollouts tie)."""
        return self.groups[0]

    @property
    def is_strict(self) -> bool:
        return all(len(g) == 1 for g in self.groups)

    def check_informative(self, what: str = "rollout") -> "Ranking":
        """The ranking, if it orders something: one group ties everything, which a person's
        ranking (the CLI's, the app's) should not silently be."""
        if len(self.groups) == 1:
            raise RankingError(f"the ranking ties every {what}, which says nothing to learn from; "
                               "order at least two groups")
        return self

    def rank_of(self) -> np.ndarray:
        """(n,) group position of every index: 0 = best."""
        out = np.empty(self.n, dtype=np.int64)
        for pos, group in enumerate(self.groups):
            out[list(group)] = pos
        return out

    def comparisons(self) -> list[tuple[int, int, float]]:
        """All C(n, 2) comparisons (i, j, y): y = 1 if i is ranked above j, 0.5 for a tie."""
        out: list[tuple[int, int, float]] = []
        for a, group in enumerate(self.groups):
            for x, i in enumerate(group):
                out.extend((i, j, 0.5) for j in group[x + 1:])
            for worse in self.groups[a + 1:]:
                out.extend((i, j, 1.0) for i in group for j in worse)
        return out

    def pair_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, 2) int64 index pairs and (P,) float64 targets of `comparisons()`."""
        comps = self.comparisons()
        pairs = np.array([(i, j) for i, j, _ in comps], dtype=np.int64).reshape(-1, 2)
        targets = np.array([y for _, _, y in comps], dtype=np.float64)
        return pairs, targets

    def __str__(self) -> str:
        return ",".join("=".join(str(i) for i in g) for g in self.groups)


@dataclass(frozen=True)
class RankedSet:
    """A ranking of some of the rollouts one fit learns from: ranking index k is rollout
    `indices[k]`. A refinement round ranks its new rollouts together with one already seen,
    so the rounds' rankings share rollouts and are learned from together."""

    indices: tuple[int, ...]
    ranking: Ranking

    def __post_init__(self) -> None:
        if len(self.indices) != self.ranking.n:
            raise RankingError(f"the ranking names {self.ranking.n} rollouts but {len(self.indices)} "
                               "rollout indices were given")
        if len(set(self.indices)) != len(self.indices) or min(self.indices) < 0:
            raise RankingError(f"rollout indices {list(self.indices)} must be distinct and non-negative")

    @classmethod
    def whole(cls, ranking: Ranking) -> "RankedSet":
        """The ranking of all rollouts, in their own order."""
        return cls(tuple(range(ranking.n)), ranking)

    def pair_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The ranking's comparisons with rollout indices: (P, 2) int64 pairs, (P,) targets."""
        pairs, targets = self.ranking.pair_arrays()
        return np.asarray(self.indices, dtype=np.int64)[pairs].reshape(-1, 2), targets


_TOKEN = re.compile(r"^[+-]?\d+$")


def parse_ranking(text: str, n: int | None = None) -> Ranking:
    """Parse `2,0=1,3` (best first; '=' joins ties). With n, the ranking must name every
    index 0..n-1 exactly once."""
    if not isinstance(text, str) or not text.strip():
        raise RankingError("ranking is empty; expected rollout indices best first, e.g. 2,0=1,3")
    groups: list[tuple[int, ...]] = []
    for g_text in text.split(","):
        members = []
        for token in g_text.split("="):
            token = token.strip()
            if not token:
                raise RankingError(
                    f"ranking {text.strip()!r} has an empty entry; write indices separated by "
                    "',' (best first) and '=' for ties, e.g. 2,0=1,3")
            if not _TOKEN.match(token):
                raise RankingError(f"ranking entry {token!r} is not a rollout index (an integer)")
            members.append(int(token))
        groups.append(tuple(members))
    return Ranking(validate_groups(tuple(groups), n))


def validate_groups(groups: tuple[tuple[int, ...], ...], n: int | None = None
                    ) -> tuple[tuple[int, ...], ...]:
    """Check the groups name 0..m-1 exactly once each (m = n when given)."""
    if not groups or any(len(g) == 0 for g in groups):
        raise RankingError("ranking has an empty group")
    flat = [i for g in groups for i in g]
    if any(not isinstance(i, (int, np.integer)) for i in flat):
        raise RankingError("ranking entries must be integer rollout indices")
    negative = sorted({i for i in flat if i < 0})
    if negative:
        raise RankingError(f"ranking index {negative[0]} is negative; indices start at 0")
    seen: set[int] = set()
    repeated = []
    for i in flat:
        if i in seen and i not in repeated:
            repeated.append(i)
        seen.add(i)
    if repeated:
        raise RankingError(
            f"ranking repeats index {', '.join(map(str, repeated))}; each rollout appears once")
    m = len(flat) if n is None else int(n)
    if n is not None and len(flat) != m:
        missing = sorted(set(range(m)) - seen)
        extra = sorted(i for i in flat if i >= m)
        detail = "".join([f"; missing {', '.join(map(str, missing))}" if missing else "",
                          f"; out of range {', '.join(map(str, extra))}" if extra else ""])
        raise RankingError(f"ranking names {len(flat)} rollouts but there are {m} "
                           f"(indices 0..{m - 1}, each once){detail}")
    if m < 2:
        raise RankingError("a ranking needs at least 2 rollouts")
    if m > MAX_ROLLOUTS:
        raise RankingError(f"a ranking of {m} rollouts is more than the {MAX_ROLLOUTS} supported")
    out_of_range = sorted(i for i in flat if i >= m)
    if out_of_range:
        missing = sorted(set(range(m)) - seen)
        extra = f" and {', '.join(map(str, missing))} is missing" if missing else ""
        raise RankingError(f"ranking index {out_of_range[0]} is out of range 0..{m - 1}{extra}")
    return tuple(tuple(int(i) for i in g) for g in groups)
