"""The offline prior: real MiniLM embeddings (ONNX), no network, informative candidates."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from gaitpref.language.library import EVALUATION_TASKS, load_library
from gaitpref.task.omega import Omega

SENTENCES = [
    "a happy dog greeting its owner",
    "a nervous dog unsure whether to come closer",
    "a dog sneaking up on a cat",
    "walk backwards slowly with the head held high, then stop and look around. " * 12,  # > 256 tokens
    "x",
]


class _Counting:
    """Wraps an embedder and counts encoded texts (to see what the cache saves)."""

    def __init__(self, inner):
        self.inner, self.kind, self.texts = inner, inner.kind, 0

    @property
    def model_id(self):
        return self.inner.model_id

    def encode(self, texts):
        self.texts += len(texts)
        return self.inner.encode(texts)


@pytest.fixture
def no_network(monkeypatch):
    """Any attempt to open a network connection fails the test."""
    attempts = []

    def refuse(*args, **kwargs):
        attempts.append(args)
        raise AssertionError(f"network access attempted: {args!r}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    return attempts


def test_onnx_matches_sentence_transformers(embedder, no_network):
    from gaitpref.language.embedder import SentenceTransformerEmbedder

    ours = embedder.encode(SENTENCES)
    ref = SentenceTransformerEmbedder().encode(SENTENCES)
    assert ours.shape == ref.shape == (len(SENTENCES), 384)
    assert np.allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-5)
    assert np.max(np.abs(ours - ref)) < 1e-5
    assert not no_network


def test_offline_prior_opens_no_socket(session_cache, no_network):
    from gaitpref.language.embedder import OnnxEmbedder
    from gaitpref.language.offline import OfflinePrior

    # A fresh embedder and library: the model and embeddings load inside the guard.
    gen = OfflinePrior(library=load_library(), embedder=OnnxEmbedder(root=session_cache / "models"))
    omegas = gen.propose("a dog trotting proudly in a parade", 4, seed=0)
    assert len(set(omegas)) == 4
    gen.best_guess("a sleepy dog")
    assert not no_network


@pytest.mark.parametrize("description", [*EVALUATION_TASKS, "a dog sneaking up on a cat",
                                         "a robot that is late for a meeting", "zzz"])
@pytest.mark.parametrize("n", [1, 3, 4, 8])
def test_candidates_valid_distinct_and_cover_gaits(prior, description, n):
    props = prior.propose_detailed(description, n, seed=7)
    omegas = props.omegas
    assert len(omegas) == n and len(set(omegas)) == n
    for o in omegas:
        assert isinstance(o, Omega) and o.is_deployed()
        Omega.from_sequence(o.to_list())  # in bounds
    near_gaits = {nb.behaviour.gait for nb in prior.neighbours(description, max(8, 2 * n))}
    if n >= 3 and len(near_gaits) > 1:
        assert len({o.gait for o in omegas}) >= 2
    assert omegas[0] == prior.best_guess(description)
    assert all(c.rationale and c.source for c in props.candidates)


def test_candidates_are_seeded_and_spread(prior):
    a = prior.propose("a frightened puppy", 6, seed=1)
    assert a == prior.propose("a frightened puppy", 6, seed=1)
    assert a != prior.propose("a frightened puppy", 6, seed=2)
    v = np.array([o.velocity for o in a])
    p = np.array([o.pitch for o in a])
    assert v.std() > 0.03 and p.std() > 0.02  # a ranking among near-identical ones says little


def _tags(prior, text, k=3):
    return [set(nb.behaviour.tags) for nb in prior.neighbours(text, k)]


def test_nearest_neighbours_are_sensible(prior):
    assert all(t & {"fear", "caution"} for t in _tags(prior, "a nervous dog unsure whether to come closer"))
    assert any("stealth" in t for t in _tags(prior, "a dog sneaking up on a cat"))
    assert all(t & {"joy", "excitement"} for t in _tags(prior, "a joyful puppy", 2))
    assert "anger" in _tags(prior, "a furious dog", 1)[0]
    assert all("sadness" in t for t in _tags(prior, "a depressed dog", 2))


def test_best_guesses_point_the_right_way(prior):
    happy = prior.best_guess("a happy dog")
    sad = prior.best_guess("a sad dog")
    scared = prior.best_guess("a scared dog")
    angry = prior.best_guess("an angry dog")
    excited = prior.best_guess("an excited dog")
    assert happy.velocity > 0.1 and happy.pitch > 0.05
    assert sad.pitch < -0.1 and abs(sad.velocity) < 0.2
    assert scared.velocity < -0.1
    assert angry.velocity > 0.1 and angry.pitch < -0.05
    assert excited.velocity > 0.1 and excited.gait == "bound"
    assert prior.best_guess("a dog running as fast as it can").velocity >= 0.4


def test_revise_follows_words_and_falls_back_to_the_library(prior):
    cur = Omega.make(0.1, 0.0, "trot")
    assert prior.revise("a calm dog", cur, "faster, and lift the head").velocity > 0.1
    assert prior.revise("a calm dog", cur, "faster, and lift the head").pitch > 0.0
    assert prior.revise("a calm dog", cur, "bound instead").gait == "bound"
    moved = prior.revise("a calm dog", cur, "more like a terrified dog fleeing")
    assert moved.velocity < cur.velocity  # toward the fleeing entries


def test_offline_rank_uses_the_measured_behaviour(prior):
    def summary(v, p, gait):
        match = {"trot": 0.5, "pace": 0.5, "bound": 0.5, gait: 0.9}
        return {"omega": Omega.make(v, p, gait).to_list(), "mean_velocity": v, "mean_pitch": p,
                "gait_match": match, "fell": False, "return": 0.0}

    rollouts = [summary(0.4, 0.2, "bound"), summary(-0.3, -0.15, "trot"),
                summary(0.0, -0.3, "pace")]
    assert prior.rank("a scared dog", rollouts)[0] == 1
    assert prior.rank("a joyful dog bouncing around", rollouts)[0] == 0


def test_library_embeddings_are_cached_on_disk(cache_dir, embedder):
    from gaitpref.language.library import parse_library, default_library_bytes
    from gaitpref.language.offline import OfflinePrior

    first = _Counting(embedder)
    OfflinePrior(library=parse_library(default_library_bytes()), embedder=first).best_guess("a dog")
    lib_size = len(load_library())
    assert first.texts == lib_size + 1
    assert list((cache_dir / "embeddings").glob("library-*.npy"))
    second = _Counting(embedder)
    OfflinePrior(library=parse_library(default_library_bytes()), embedder=second).best_guess("a dog")
    assert second.texts == 1  # only the query


def test_prepare_warms_the_caches(cache_dir):
    from gaitpref.language.prepare import prepare

    assert "embedding model ready" in prepare()
    assert list((cache_dir / "embeddings").glob("library-*.npy"))


def test_gait_probes_cover_the_gaits_the_neighbours_leave_possible(prior):
    """A description whose neighbours vote for more than one gait gets a probe in each other
    gait with at least min_gait_vote of the vote ("plausible"), near the best guess's speed and
    pitch (probe_offset neighbourhood sds away, on opposite sides; 0: on the guess itself);
    "last" (the old rule) leaves them out."""
    import dataclasses

    from gaitpref.language.offline import OfflinePrior

    text = "a dog hopping around a friend it has not seen in a while"
    votes = prior.gait_votes(prior.neighbours(text, 8))
    assert sum(votes.values()) == pytest.approx(1.0)
    props = prior.propose_detailed(text, 4, seed=0)
    best = props.omegas[0]
    probes = [o for o, c in zip(props.omegas, props.candidates) if c.source == "gait-probe"]
    possible = {g for g, v in votes.items() if v >= prior.settings.min_gait_vote and g != best.gait}
    expected = sorted(possible, key=lambda g: -votes[g])[:2]  # n = 4: two slots, one kept for a draw
    assert expected and [o.gait for o in probes] == expected
    s = prior.settings
    assert s.probe_offset > 0 and len(probes) == 2
    offsets = np.array([(o.velocity - best.velocity, o.pitch - best.pitch) for o in probes])
    assert np.all(np.abs(offsets) <= np.array(s.max_probe_step) + 1e-3)
    assert np.any(np.abs(offsets) >= np.array(s.min_probe_step) * 0.5, axis=1).all()  # moved off it
    assert offsets[0] == pytest.approx(-offsets[1], abs=2e-3)  # opposite sides (3 decimals)
    on_guess = OfflinePrior(library=prior.library, embedder=prior.embedder,
                            settings=dataclasses.replace(s, probe_offset=0.0))
    props0 = on_guess.propose_detailed(text, 4, seed=0)
    probes0 = [o for o, c in zip(props0.omegas, props0.candidates) if c.source == "gait-probe"]
    assert [o.gait for o in probes0] == expected
    for o in probes0:  # only the gait differs from the best guess
        assert (o.velocity, o.pitch) == (best.velocity, best.pitch) and o.gait != best.gait
    one = OfflinePrior(library=prior.library, embedder=prior.embedder,
                       settings=dataclasses.replace(prior.settings, max_gait_probes=1))
    props_one = one.propose_detailed(text, 4, seed=0)
    assert [o.gait for o, c in zip(props_one.omegas, props_one.candidates)
            if c.source == "gait-probe"] == expected[:1]
    old = OfflinePrior(library=prior.library, embedder=prior.embedder,
                       settings=dataclasses.replace(prior.settings, gait_cover="last"))
    assert not any(c.source == "gait-probe" for c in old.propose_detailed(text, 4, seed=0).candidates)
    with pytest.raises(ValueError, match="gait_cover"):
        dataclasses.replace(prior.settings, gait_cover="some")


@pytest.mark.parametrize("description, direction, head", [
    ("a nervous rescue dog creeping forward", 1, 0),  # nearest entries back away
    ("a shy dog walking towards its owner", 1, 0),
    ("a happy dog backing away from the door", -1, 0),  # nearest entries move forward
    ("a tired dog with its head hanging low", 0, -1),
    ("a scared dog stepping forward with its head held high", 1, 1),
])
def test_stated_direction_and_head_hold_for_every_candidate(prior, description, direction, head):
    """Words a description says outright (feedback.stated_cues) hold for all candidates, not
    only for what the embedding finds near them."""
    from gaitpref.language.feedback import stated_cues

    assert stated_cues(description) == (direction, head)
    s = prior.settings
    for n in (4, 8):
        omegas = prior.propose(description, n, seed=3)
        assert len(set(omegas)) == n
        if direction:
            assert all(o.velocity * direction >= s.min_stated_speed for o in omegas), omegas
        if head:
            assert all(o.pitch * head >= s.min_stated_pitch for o in omegas), omegas
    # the unturned library disagrees, so the words did it
    raw = prior.library.nearest(description, prior.embedder, 8)
    assert any((direction and nb.behaviour.omega.velocity * direction < s.min_stated_speed)
               or (head and nb.behaviour.omega.pitch * head < s.min_stated_pitch) for nb in raw)


def test_hedged_or_absent_directions_change_nothing(prior):
    from gaitpref.language.feedback import parse_feedback, stated_cues

    assert stated_cues("a nervous dog unsure whether to come closer") == (0, 0)
    assert stated_cues("a dog going forward, then backward") == (0, 0)  # both: neither holds
    assert prior.neighbours("a sneaky dog") == prior.library.nearest("a sneaky dog", prior.embedder)
    # feedback still reads the softer words
    assert parse_feedback("come closer").direction == 1 and parse_feedback("back away").direction == -1


def test_the_offline_and_random_backends_propose_nothing_outside_a_gaits_envelope(prior):
    from gaitpref.language.random_gen import RandomGenerator
    from gaitpref.task.envelope import ENVELOPES

    def inside(omega) -> bool:
        return ENVELOPES[omega.gait].contains(omega.velocity, omega.pitch)

    for text in ("a dog running as fast as it can", "a joyful puppy leaping around", "an excited dog",
                 "a dog bounding backwards in fear", "a kangaroo", "a happy dog greeting its owner"):
        proposal = prior.propose_detailed(text, 8, seed=1)
        assert all(inside(c.omega) for c in proposal.candidates), text
    assert all(inside(c.omega) for c in RandomGenerator(seed=2).propose_detailed("anything", 9).candidates)
