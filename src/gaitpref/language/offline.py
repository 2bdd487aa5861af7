"""The offline prior: candidates from the nearest entries of the behaviour library, by
sentence-embedding similarity. No network, no key.

Candidates leave room to be corrected. The library's entries near a description vote on its
gait (similarity-weighted); every other gait with at least `min_gait_vote` of the vote gets a
"gait probe": the best guess's own speed and pitch in that gait, so that the ranking of the
best guess against it answers the gait question directly, and a confident wrong guess can be
overturned. The other candidates are similarity-weighted draws from the neighbourhood,
jittered around their entries.

A description that says its direction ("forward", "backing away", "towards") or its head
("head hanging low", "head held high") outright gets only candidates that keep to it: the
neighbours' speeds and pitches are turned that way (mirrored, or moved off standing / level)
before anything is drawn, and every candidate is held to it after its jitter. The embedding
alone misses such words: "a nervous rescue dog creeping forward" is nearest to nervous
entries that back away."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from gaitpref.language.base import (Candidate, ProposeMixin, Proposal, check_description,
                                    check_feedback, check_n, text_seed)
from gaitpref.language.feedback import apply_change, parse_feedback, stated_cues
from gaitpref.language.library import Library, Neighbour, load_library
from gaitpref.language.summaries import P_RANGE, V_RANGE, rank_by_target
from gaitpref.task.envelope import ENVELOPES, clip_into
from gaitpref.task.omega import GAITS, Omega, one_hot


@dataclass(frozen=True)
class PriorSettings:
    temperature: float = 0.05  # softmax over cosine similarity; MiniLM's are compressed
    best_k: int = 5  # neighbours averaged into the best guess
    min_neighbourhood: int = 8  # candidates are drawn from max(this, 2n) nearest entries
    jitter_v: float = 0.07  # m/s: spread around an entry so candidates differ in detail
    jitter_p: float = 0.05  # rad
    min_separation: float = 0.08  # range-scaled distance between same-gait candidates
    # gait coverage: "plausible" probes every gait with min_gait_vote of the neighbours' vote,
    # "all" every gait, "last" only makes the last slot another gait when all share one
    gait_cover: str = "plausible"
    min_gait_vote: float = 0.1
    max_gait_probes: int = 2  # at most this many probes (2: every other gait)
    # probes sit this many neighbourhood sds (similarity-weighted sd of the entries' speed and
    # pitch) from the best guess, on opposite sides, so they also say which way speed and
    # pitch should move; 0 puts them on the guess itself. A quarter sd (Pupper v3 model, 5
    # seeds, with the learner's three temperatures): LGPL n = 4 paper 0.0022 -> 0.0018, dev
    # 0.0065 -> 0.0062, gait right in every cell; a whole sd confounded gait with speed (dev
    # gait accuracy 0.96, deployed 0.021)
    probe_offset: float = 0.25
    min_probe_step: tuple[float, float] = (0.05, 0.04)  # m/s, rad
    max_probe_step: tuple[float, float] = (0.2, 0.12)
    # this share of the slots left after the gait probes (rounded up) goes to "spread
    # probes": the best guess's gait on an ellipse of one neighbourhood sd around it
    spread_share: float = 0.0
    decimals: int = 3
    # a stated direction or head means at least this much of it (moving: views.STANDING is 0.05)
    min_stated_speed: float = 0.08  # m/s
    min_stated_pitch: float = 0.08  # rad, about 5 degrees
    # below this cosine similarity to every entry the description was not understood: MiniLM
    # gives 0.13-0.21 for Chinese, emoji, French or German and gibberish, 0.42 for "walk",
    # 0.5-0.87 for English descriptions of a dog
    min_understood: float = 0.3

    def __post_init__(self) -> None:
        if self.gait_cover not in ("plausible", "all", "last"):
            raise ValueError(f"gait_cover must be plausible, all or last, got {self.gait_cover!r}")


@dataclass(frozen=True)
class Cues:
    """What a description says outright (feedback.stated_cues); the candidates keep to it."""
    direction: int = 0  # +1 forward, -1 backward, 0 unsaid
    head: int = 0  # +1 up, -1 down, 0 unsaid

    def apply(self, v: float, p: float, settings: PriorSettings) -> tuple[float, float]:
        if self.direction and v * self.direction < settings.min_stated_speed:
            v = self.direction * max(abs(v), settings.min_stated_speed)
        if self.head and p * self.head < settings.min_stated_pitch:
            p = self.head * max(abs(p), settings.min_stated_pitch)
        return v, p

    def words(self) -> str:
        said = [{1: "forward", -1: "backward"}.get(self.direction, ""),
                {1: "head up", -1: "head down"}.get(self.head, "")]
        return ", ".join(w for w in said if w)


NO_CUES = Cues()


SPEED_SHORTFALL = 0.1  # m/s: how far short of the asked speed the majority gait may fall


def _softmax(sims: np.ndarray, temperature: float) -> np.ndarray:
    z = (sims - sims.max()) / temperature
    w = np.exp(z)
    return w / w.sum()


def _distance(a: Omega, b: Omega) -> float:
    """Range-scaled distance; a different gait counts as far apart."""
    if a.gait != b.gait:
        return np.inf
    return float(np.hypot((a.velocity - b.velocity) / V_RANGE, (a.pitch - b.pitch) / P_RANGE))


class OfflinePrior(ProposeMixin):
    name = "offline"

    def __init__(self, library: Library | None = None, embedder=None,
                 settings: PriorSettings | None = None) -> None:
        from gaitpref.language.embedder import shared_embedder

        self.library = library or load_library()
        self.embedder = embedder or shared_embedder()
        self.settings = settings or PriorSettings()

    # neighbours -------------------------------------------------------------------------------
    def neighbours(self, description: str, k: int | None = None) -> list[Neighbour]:
        """The nearest entries, turned to the direction and head the description states."""
        description = check_description(description)
        near = self.library.nearest(description, self.embedder, k)
        cues = self.cues(description)
        return near if cues == NO_CUES else [self._obeying(nb, cues) for nb in near]

    @staticmethod
    def cues(description: str) -> Cues:
        return Cues(*stated_cues(description))

    def _obeying(self, nb: Neighbour, cues: Cues) -> Neighbour:
        o = nb.behaviour.omega
        v, p = cues.apply(o.velocity, o.pitch, self.settings)
        if (v, p) == (o.velocity, o.pitch):
            return nb
        turned = replace(nb.behaviour, omega=Omega.make(v, p, o.gait),
                         rationale=f"{nb.behaviour.rationale}; turned {cues.words()}, as the "
                                   "description says")
        return Neighbour(turned, nb.similarity, nb.index)

    def _round(self, v: float, p: float, gait: str, cues: Cues = NO_CUES) -> Omega:
        d = self.settings.decimals
        v, p = clip_into(*cues.apply(float(v), float(p), self.settings), gait)  # nothing the gait cannot hold
        return Omega.clipped([round(v, d), round(p, d), *one_hot(gait)])

    def gait_votes(self, near: Sequence[Neighbour]) -> dict[str, float]:
        """Each gait's similarity-weighted share of the neighbourhood."""
        w = _softmax(np.array([nb.similarity for nb in near]), self.settings.temperature * 1.6)
        return {g: float(sum(wi for wi, nb in zip(w, near) if nb.behaviour.gait == g)) for g in GAITS}

    def _weighted(self, near: Sequence[Neighbour], cues: Cues = NO_CUES) -> tuple[Omega, np.ndarray]:
        w = _softmax(np.array([n.similarity for n in near]), self.settings.temperature)
        v = sum(wi * n.behaviour.omega.velocity for wi, n in zip(w, near))
        p = sum(wi * n.behaviour.omega.pitch for wi, n in zip(w, near))
        votes = {g: sum(wi for wi, n in zip(w, near) if n.behaviour.gait == g) for g in GAITS}
        # the majority gait, unless its envelope falls short of the speed asked for by more
        # than SPEED_SHORTFALL and a gait the neighbours also name holds it: "a dog running as
        # fast as it can" (0.50 m/s from bound and trot neighbours) is a trot, not a 0.25 m/s
        # bound; "an excited dog" (0.18 m/s, nose up 0.19) stays a bound, its pitch clipped
        ranked = sorted(GAITS, key=lambda g: -votes[g])
        holding = [g for g in ranked if votes[g] > 0 and abs(v) <= ENVELOPES[g].max_speed + SPEED_SHORTFALL]
        return self._round(v, p, holding[0] if holding else ranked[0], cues), w

    # the interface ----------------------------------------------------------------------------
    def best_guess(self, description: str) -> Omega:
        """Similarity-weighted mean speed and pitch of the nearest entries; their majority gait."""
        return self._weighted(self.neighbours(description, self.settings.best_k))[0]

    def propose_detailed(self, description: str, n: int, seed: int = 0) -> Proposal:
        description = check_description(description)
        check_n(n)
        s = self.settings
        k = min(len(self.library), max(s.min_neighbourhood, 2 * n))
        near = self.neighbours(description, k)
        cues = self.cues(description)
        rng = np.random.default_rng([seed & 0xFFFFFFFF, text_seed(description) & 0xFFFFFFFF])
        best, _ = self._weighted(near[: s.best_k], cues)
        probs = _softmax(np.array([nb.similarity for nb in near]), s.temperature * 1.6)
        gaits_near = {nb.behaviour.gait for nb in near}

        # The best guess leads; the rest are similarity-weighted draws from the neighbourhood.
        chosen: list[Candidate] = [Candidate(
            best, f"best guess: weighted blend of the {s.best_k} nearest entries, "
            f"led by \"{near[0].behaviour.description}\"", "best-guess")]
        chosen += self._gait_probes(best, near, n, rng, cues)
        chosen += self._spread_probes(best, near, n - len(chosen), rng, cues)
        available = np.ones(len(near), dtype=bool)
        while len(chosen) < n:
            last_slot = len(chosen) == n - 1
            mask = available.copy()
            # Gait coverage: a ranking among one gait cannot tell the user's gait apart.
            if n >= 3 and last_slot and len(gaits_near) > 1 \
                    and len({c.omega.gait for c in chosen}) == 1:
                mask &= np.array([nb.behaviour.gait != chosen[0].omega.gait for nb in near])
            if not mask.any():  # neighbourhood used up: draw again, jitter keeps them apart
                available[:] = True
                mask = available.copy()
            p = np.where(mask, probs, 0.0)
            i = int(rng.choice(len(near), p=p / p.sum()))
            available[i] = False
            chosen.append(self._jittered(near[i], chosen, rng, cues))
        return Proposal(description, self.name, tuple(chosen),
                        extra={"neighbours": [(nb.behaviour.description, round(nb.similarity, 3))
                                              for nb in near[:5]],
                               "understood": near[0].similarity >= s.min_understood})

    def _gait_probes(self, best: Omega, near: Sequence[Neighbour], n: int, rng,
                     cues: Cues = NO_CUES) -> list[Candidate]:
        """The best guess's speed and pitch in each other gait the neighbours leave possible,
        most voted first; with three or more slots one is kept for a draw."""
        s = self.settings
        if s.gait_cover == "last" or n < 2:
            return []
        votes = self.gait_votes(near)
        slots = min(s.max_gait_probes, n - 1 - (1 if n >= 3 else 0))
        others = sorted((g for g in GAITS if g != best.gait), key=lambda g: -votes[g])
        if s.gait_cover == "plausible":
            others = [g for g in others if votes[g] >= s.min_gait_vote]
        others = others[:slots]
        steps = np.zeros(2)
        if s.probe_offset > 0 and others:
            steps = self._neighbourhood_steps(near, s.probe_offset)
        start = float(rng.uniform(0, 2 * np.pi)) if s.probe_offset > 0 else 0.0
        out = []
        for i, g in enumerate(others):
            angle = start + 2 * np.pi * i / max(len(others), 2)
            v = float(np.clip(best.velocity + steps[0] * np.cos(angle), -0.5, 0.5))
            p = float(np.clip(best.pitch + steps[1] * np.sin(angle), -0.3, 0.3))
            out.append(Candidate(self._round(v, p, g, cues),
                                 f"the best guess as a {g} ({100 * votes[g]:.0f} % of the nearby "
                                 "entries' vote): tells the gaits apart", "gait-probe"))
        return out

    def _neighbourhood_steps(self, near: Sequence[Neighbour], scale: float) -> np.ndarray:
        """scale x the similarity-weighted sd of the neighbours' speed and pitch, clipped."""
        s = self.settings
        w = _softmax(np.array([nb.similarity for nb in near]), s.temperature * 1.6)
        vp = np.array([[nb.behaviour.omega.velocity, nb.behaviour.omega.pitch] for nb in near])
        sd = np.sqrt(w @ (vp - w @ vp) ** 2)
        return np.clip(scale * sd, s.min_probe_step, s.max_probe_step)

    def _spread_probes(self, best: Omega, near: Sequence[Neighbour], free: int, rng,
                       cues: Cues = NO_CUES) -> list[Candidate]:
        """Where the prior is unsure of speed and pitch, candidates around the best guess on an
        ellipse of one neighbourhood sd, evenly spaced in angle from a seeded start."""
        count = int(np.ceil(self.settings.spread_share * free)) if free > 0 else 0
        if count <= 0:
            return []
        steps = self._neighbourhood_steps(near, 1.0)
        start = float(rng.uniform(0, 2 * np.pi))
        out = []
        for i in range(count):
            angle = start + 2 * np.pi * i / count
            v = float(np.clip(best.velocity + steps[0] * np.cos(angle), -0.5, 0.5))
            p = float(np.clip(best.pitch + steps[1] * np.sin(angle), -0.3, 0.3))
            out.append(Candidate(self._round(v, p, best.gait, cues),
                                 f"the best guess moved {v - best.velocity:+.2f} m/s, "
                                 f"{np.degrees(p - best.pitch):+.0f} degrees: the prior is unsure "
                                 "there", "spread-probe"))
        return out

    def _jittered(self, nb: Neighbour, chosen: list[Candidate], rng, cues: Cues = NO_CUES) -> Candidate:
        s = self.settings
        base = nb.behaviour.omega
        omega = base
        for attempt in range(40):
            grow = 1.0 + attempt / 8  # widen the jitter when the neighbourhood is crowded
            omega = self._round(base.velocity + rng.normal(0, s.jitter_v * grow),
                                base.pitch + rng.normal(0, s.jitter_p * grow), base.gait, cues)
            if all(_distance(omega, c.omega) >= s.min_separation for c in chosen):
                break
        else:  # crowded: settle for merely distinct
            while any(omega == c.omega for c in chosen):
                omega = self._round(rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), base.gait, cues)
        why = f"{nb.behaviour.rationale} (like \"{nb.behaviour.description}\", " \
              f"similarity {nb.similarity:.2f})"
        return Candidate(omega, why, nb.behaviour.description)

    def revise(self, description: str, current_omega: Omega, feedback_text: str) -> Omega:
        """Rules for the common words (faster, head up, trot...); feedback they do not cover
        moves the omega halfway toward the library's best guess for the feedback itself."""
        description = check_description(description)
        feedback = check_feedback(feedback_text)
        change = parse_feedback(feedback)
        if not change.empty:
            return apply_change(current_omega, change)
        # Both parts are checked; together they may be longer than one field's limit.
        near = self.library.nearest(f"{description}, {feedback}", self.embedder, self.settings.best_k)
        target = self._weighted(near)[0]
        mid = (current_omega.deployed().to_array() + target.to_array()) / 2
        return self._round(mid[0], mid[1], target.gait)

    def rank(self, description: str, summaries: Sequence[dict]) -> list[int]:
        return rank_by_target(self.best_guess(description), summaries)
