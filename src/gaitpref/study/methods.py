"""The study's methods, run for one group (task, n, seed):

- lgpl: language candidates, oracle ranking, preference learning
- pl:   uniform random candidates, oracle ranking, the same learning
- l2r:  the language backend's best guess, no ranking
- lpl:  language candidates ranked by the language backend itself, then the same learning
- top1: language candidates, oracle ranking, the winner without learning
"""

from __future__ import annotations

import zlib

from gaitpref.study.metrics import normalised_regret, omega_metrics
from gaitpref.study.tasks import StudyTask
from gaitpref.task.omega import Omega

_GENERATORS: dict[str, object] = {}


def _language_generator(backend: str, overrides: dict):
    """One generator per process: the offline prior's embedder loads once."""
    key = f"{backend}:{sorted(overrides.items())}"
    if key not in _GENERATORS:
        from gaitpref.language.config import LanguageConfig
        from gaitpref.language.factory import make_generator

        _GENERATORS[key] = make_generator(backend, LanguageConfig(**overrides).replace(backend=backend))
    return _GENERATORS[key]


def group_seed(task: StudyTask, n: int, seed: int, salt: str) -> int:
    return zlib.crc32(f"{task.name}/{n}/{seed}/{salt}".encode())


def run_group(task: StudyTask, n: int, seed: int, methods: tuple[str, ...], config) -> list[dict]:
    from gaitpref.language.factory import make_generator
    from gaitpref.preference.learner import LearnConfig, learn
    from gaitpref.preference.oracle import OracleUser
    from gaitpref.preference.ranking import Ranking
    from gaitpref.preference.segments import SegmentSpec
    from gaitpref.rollout import RolloutSpec, rollout_batch, summarize

    spec = RolloutSpec(seconds=config.seconds, seed=seed)
    oracle = OracleUser(task.omega, rationality=config.rationality, mistake_rate=config.noise)
    learn_config = LearnConfig(segments=SegmentSpec(k=config.k), seed=seed)
    language = _language_generator(config.backend, dict(config.language))

    needs_language = any(m in methods for m in ("lgpl", "lpl", "top1"))
    lang_candidates = language.propose(task.description, n, seed=seed) if needs_language else []
    random_candidates = []
    if "pl" in methods:
        random_gen = make_generator("random", seed=group_seed(task, n, seed, "pl"))
        random_candidates = random_gen.propose(task.description, n, seed=group_seed(task, n, seed, "pl"))
    records = rollout_batch(lang_candidates + random_candidates, spec) if (lang_candidates or random_candidates) else []
    lang_records, random_records = records[:len(lang_candidates)], records[len(lang_candidates):]
    oracle_seed = group_seed(task, n, seed, "oracle")

    estimates: dict[str, tuple[Omega, float | None]] = {}
    if lang_candidates:
        lang_ranking = oracle.rank(lang_records, seed=oracle_seed)
    if "lgpl" in methods:
        result = learn(lang_records, lang_ranking, learn_config)
        estimates["lgpl"] = (result.omega, result.accuracy)
    if "top1" in methods:
        estimates["top1"] = (lang_candidates[lang_ranking.order[0]], None)
    if "lpl" in methods:
        summaries = [summarize(r, o) for r, o in zip(lang_records, lang_candidates)]
        self_ranking = Ranking.from_order(language.rank(task.description, summaries))
        result = learn(lang_records, self_ranking, learn_config)
        estimates["lpl"] = (result.omega, result.accuracy)
    if "pl" in methods:
        result = learn(random_records, oracle.rank(random_records, seed=oracle_seed), learn_config)
        estimates["pl"] = (result.omega, result.accuracy)
    if "l2r" in methods:
        estimates["l2r"] = (language.best_guess(task.description), None)

    # regret: the deployed omegas' rollouts against omega*'s own, scored under omega*
    order = [m for m in methods if m in estimates]
    finals = rollout_batch([task.omega] + [estimates[m][0].deployed() for m in order], spec)
    returns = oracle.returns(finals)
    rows = []
    for i, method in enumerate(order):
        omega, accuracy = estimates[method]
        row = {"task": task.name, "method": method, "n": n, "seed": seed,
               "omega_raw": ";".join(f"{v:.5f}" for v in omega.to_array()),
               "omega_deployed": ";".join(f"{v:.5f}" for v in omega.deployed().to_array())}
        row.update(omega_metrics(omega, task.omega))
        row["regret"] = normalised_regret(float(returns[0]), float(returns[i + 1]))
        row["train_accuracy"] = "" if accuracy is None else f"{accuracy:.4f}"
        rows.append(row)
    return rows
