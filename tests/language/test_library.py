"""The behaviour library, config loading, the random baseline, feedback rules, summaries."""

from __future__ import annotations

import pytest

from gaitpref.errors import ConfigError
from gaitpref.language.config import LanguageConfig, load_config
from gaitpref.language.errors import LanguageError
from gaitpref.language.factory import make_generator
from gaitpref.language.feedback import apply_change, parse_feedback
from gaitpref.language.library import (EVALUATION_TASKS, MIN_ENTRIES, gait_counts, load_library,
                                       normalise_text, parse_library)
from gaitpref.language.random_gen import CENTRE, RandomGenerator
from gaitpref.language.summaries import rank_by_target
from gaitpref.task.omega import GAITS, Omega

ENTRY = """[[behaviour]]
description = "{d}"
velocity = {v}
pitch = 0.0
gait = "trot"
rationale = "r"
"""


def test_library_size_coverage_and_separation_from_the_study():
    lib = load_library()
    assert len(lib) >= MIN_ENTRIES
    descs = {normalise_text(b.description) for b in lib.entries}
    assert len(descs) == len(lib)
    assert not descs & {normalise_text(t) for t in EVALUATION_TASKS}
    assert all(count >= 10 for count in gait_counts(lib.entries).values())
    tags = {t for b in lib.entries for t in b.tags}
    for needed in ("joy", "sadness", "fear", "anger", "excitement", "calm", "speed",
                   "direction", "style"):
        assert needed in tags
    assert any(b.omega.velocity < 0 for b in lib.entries)  # directions: backward too
    assert all(b.rationale and b.omega.is_deployed() for b in lib.entries)


def test_library_rejects_evaluation_tasks_duplicates_and_bad_values():
    def lib(*entries):
        return ("".join(ENTRY.format(d=d, v=v) for d, v in entries)).encode()

    ok = [(f"a dog number {i}", 0.1) for i in range(3)]
    assert len(parse_library(lib(*ok), min_entries=3)) == 3
    with pytest.raises(LanguageError, match="evaluation task"):
        parse_library(lib(*ok, ("A Happy Dog.", 0.1)), min_entries=3)
    with pytest.raises(LanguageError, match="twice"):
        parse_library(lib(*ok, ok[0]), min_entries=3)
    with pytest.raises(LanguageError, match="outside"):
        parse_library(lib(*ok, ("a rocket dog", 0.9)), min_entries=3)
    with pytest.raises(LanguageError, match="needs"):
        parse_library(lib(*ok), min_entries=4)
    with pytest.raises(LanguageError, match="TOML"):
        parse_library(b"[[behaviour]\n", min_entries=0)


def test_config_layers_file_env_flags(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_config(env={}) == LanguageConfig()
    (tmp_path / "gaitpref.toml").write_text(
        '[language]\nbackend = "openai"\nmodel = "file-model"\ntemperature = 0.2\n'
        'max_retries = 1\n[other]\nx = 1\n')
    cfg = load_config(env={})
    assert (cfg.backend, cfg.model, cfg.temperature, cfg.max_retries) == ("openai", "file-model", 0.2, 1)
    env = {"GAITPREF_LLM_MODEL": "env-model", "GAITPREF_LLM_CACHE": "off",
           "GAITPREF_LLM_TIMEOUT_S": "5"}
    cfg = load_config(env=env)
    assert (cfg.model, cfg.cache, cfg.timeout_s) == ("env-model", False, 5.0)
    cfg = load_config(env=env, model="flag-model", base_url="http://localhost:11434/v1",
                      backend=None)
    assert (cfg.model, cfg.base_url, cfg.backend) == ("flag-model", "http://localhost:11434/v1",
                                                      "openai")


@pytest.mark.parametrize("text,match", [
    ('[language]\nbackend = "gpt"\n', "backend"),
    ('[language]\ntemperature = "hot"\n', "temperature"),
    ('[language]\nmodle = "x"\n', "unknown"),
    ('[language]\nmax_retries = 1.5\n', "integer"),
    ('[language]\nbase_url = "ftp://x"\n', "base_url"),
    ("[language\n", "TOML"),
])
def test_config_errors_are_typed(tmp_path, text, match):
    path = tmp_path / "g.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(path, env={})
    with pytest.raises(ConfigError):
        load_config(tmp_path / "missing.toml", env={})


def test_random_generator_is_uniform_seeded_and_distinct():
    gen = RandomGenerator(seed=3)
    a = gen.propose("anything", 8, seed=1)
    assert a == gen.propose("something else", 8, seed=1)  # ignores language on purpose
    assert a != gen.propose("anything", 8, seed=2)
    assert len(set(a)) == 8 and all(o.is_deployed() for o in a)
    many = gen.propose("x", 32, seed=0) + gen.propose("x", 32, seed=5)
    assert {o.gait for o in many} == set(GAITS)
    assert min(o.velocity for o in many) < -0.3 and max(o.velocity for o in many) > 0.3
    assert gen.best_guess("a dog") == CENTRE
    r = gen.revise("a dog", CENTRE, "faster")
    assert r == gen.revise("a dog", CENTRE, "faster")
    summaries = [{"mean_velocity": 0.0, "mean_pitch": 0.0, "gait_match": dict.fromkeys(GAITS, 0.5)}] * 4
    assert sorted(gen.rank("a dog", summaries)) == [0, 1, 2, 3]


def test_factory_backends():
    assert make_generator("random").name == "random"
    assert make_generator("openai", LanguageConfig()).name == "openai"
    with pytest.raises(ConfigError):
        make_generator("gpt5")
    with pytest.raises(LanguageError):
        RandomGenerator().propose("a dog", 0)
    with pytest.raises(LanguageError):
        RandomGenerator().propose("   ", 3)


@pytest.mark.parametrize("words,check", [
    ("faster please", lambda o: o.velocity == pytest.approx(0.35)),
    ("a bit slower", lambda o: o.velocity == pytest.approx(0.125)),
    ("too fast", lambda o: o.velocity == pytest.approx(0.05)),
    ("raise the head", lambda o: o.pitch == pytest.approx(0.1)),
    ("nose down a lot", lambda o: o.pitch == pytest.approx(-0.2)),
    ("stop and stand still", lambda o: o.velocity == 0.0),
    ("walk backwards", lambda o: o.velocity == pytest.approx(-0.2)),
    ("make it bounce", lambda o: o.gait == "bound"),
    ("at a faster pace", lambda o: o.gait == "trot" and o.velocity > 0.2),
    ("switch to pacing", lambda o: o.gait == "pace"),
])
def test_feedback_rules(words, check):
    current = Omega.make(0.2, 0.0, "trot")
    assert check(apply_change(current, parse_feedback(words)))


def test_rank_by_target_prefers_the_matching_rollout():
    target = Omega.make(-0.3, -0.15, "trot")
    good = {"mean_velocity": -0.28, "mean_pitch": -0.12, "fell": False,
            "gait_match": {"trot": 0.9, "pace": 0.6, "bound": 0.5}}
    wrong_gait = {**good, "gait_match": {"trot": 0.6, "pace": 0.5, "bound": 0.9}}
    forward = {**good, "mean_velocity": 0.4}
    fell = {**good, "fell": True}
    order = rank_by_target(target, [fell, forward, wrong_gait, good])
    assert order[0] == 3 and order[-1] == 0 and sorted(order) == [0, 1, 2, 3]
    with pytest.raises(LanguageError, match="gait_match"):
        rank_by_target(target, [{"mean_velocity": 0, "mean_pitch": 0}])
    with pytest.raises(LanguageError):
        rank_by_target(target, [])
