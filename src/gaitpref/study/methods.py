"""The study's methods, run for one group (task, n, seed):

- lgpl:        language candidates, oracle ranking, preference learning
- lgpl-refine: the same budget in two rounds: n/2 language candidates ranked and learned,
               then n - n/2 new candidates chosen from what was learned
               (`gaitpref.preference.refine`, the app's Refine) ranked together with round
               one's candidates shown again (`RefineSettings.reshown`, best first), and
               learned again from that ranking, as the app's Refine learns from its round's
- pl:          uniform random candidates, oracle ranking, the same learning
- l2r:         the language backend's best guess, no ranking
- lpl:         language candidates ranked by the language backend itself, then the same learning
- top1:        language candidates, oracle ranking, the winner without learning

lgpl-refine's first round is exactly lgpl's at n/2 (the same candidates, rollouts and
oracle draw), so the two rounds' gain over one round is measured on equal terms.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

from gaitpref.study.metrics import normalised_regret, omega_metrics
from gaitpref.study.tasks import StudyTask
from gaitpref.task.omega import GAITS, Omega

_GENERATORS: dict[str, object] = {}


def _language_generator(backend: str, overrides: dict, prior: dict | None = None):
    """One generator per process: the offline prior's embedder loads once. `prior` overrides
    the offline prior's PriorSettings (e.g. its gait-coverage rule)."""
    prior = dict(prior or {})
    key = f"{backend}:{sorted(overrides.items())}:{sorted(prior.items())}"
    if key not in _GENERATORS:
        from dataclasses import replace

        from gaitpref.language.config import LanguageConfig
        from gaitpref.language.factory import make_generator

        generator = make_generator(backend, LanguageConfig(**overrides).replace(backend=backend))
        if prior:
            if not hasattr(generator, "settings"):
                from gaitpref.errors import ConfigError

                raise ConfigError(f"prior settings apply to the offline backend only, not {backend!r}")
            generator.settings = replace(generator.settings, **prior)
        _GENERATORS[key] = generator
    return _GENERATORS[key]


def group_seed(task: StudyTask, n: int, seed: int, salt: str) -> int:
    return zlib.crc32(f"{task.name}/{n}/{seed}/{salt}".encode())


@dataclass(frozen=True)
class GroupContext:
    """What every method of a group shares."""

    spec: object  # RolloutSpec
    cache: object  # RolloutCache
    oracle: object  # OracleUser
    learn_config: object  # LearnConfig
    language: object  # the candidate generator
    refine: dict  # RefineSettings overrides


def group_context(task: StudyTask, seed: int, config, cache=None) -> GroupContext:
    """cache: the RolloutCache to use (default: one on config.cache that writes as it goes)."""
    from gaitpref.preference.learner import LearnConfig
    from gaitpref.preference.oracle import OracleUser
    from gaitpref.preference.segments import SegmentSpec
    from gaitpref.rollout import RolloutSpec
    from gaitpref.study.rollouts import RolloutCache

    return GroupContext(
        spec=RolloutSpec(seconds=config.seconds, seed=seed, policy=config.policy),
        cache=RolloutCache(config.cache) if cache is None else cache,
        oracle=OracleUser(task.omega, rationality=config.rationality, mistake_rate=config.noise),
        learn_config=LearnConfig(**{"segments": SegmentSpec(k=config.k), "seed": seed,
                                    **dict(config.learn)}),
        language=_language_generator(config.backend, dict(config.language), dict(config.prior)),
        refine=dict(config.refine))


def run_group(task: StudyTask, n: int, seed: int, methods: tuple[str, ...], config,
              cache=None) -> list[dict]:
    from gaitpref.language.factory import make_generator
    from gaitpref.preference.learner import learn
    from gaitpref.preference.ranking import Ranking
    from gaitpref.rollout import summarize

    ctx = group_context(task, seed, config, cache)
    spec, cache, oracle, learn_config, language = ctx.spec, ctx.cache, ctx.oracle, ctx.learn_config, ctx.language

    needs_language = any(m in methods for m in ("lgpl", "lpl", "top1"))
    lang_candidates = language.propose(task.description, n, seed=seed) if needs_language else []
    random_candidates = []
    if "pl" in methods:
        random_gen = make_generator("random", seed=group_seed(task, n, seed, "pl"))
        random_candidates = random_gen.propose(task.description, n, seed=group_seed(task, n, seed, "pl"))
    records = cache.rollout_batch(lang_candidates + random_candidates, spec)
    lang_records, random_records = records[:len(lang_candidates)], records[len(lang_candidates):]
    oracle_seed = group_seed(task, n, seed, "oracle")

    estimates: dict[str, tuple[Omega, object]] = {}
    if lang_candidates:
        lang_ranking = oracle.rank(lang_records, seed=oracle_seed)
    if "lgpl" in methods:
        estimates["lgpl"] = _learned(learn(lang_records, lang_ranking, learn_config))
    if "lgpl-refine" in methods:
        estimates["lgpl-refine"] = _learned(refine_rounds(task, n, seed, ctx)[-1])
    if "top1" in methods:
        estimates["top1"] = (lang_candidates[lang_ranking.order[0]], None)
    if "lpl" in methods:
        summaries = [summarize(r, o) for r, o in zip(lang_records, lang_candidates)]
        self_ranking = Ranking.from_order(language.rank(task.description, summaries))
        estimates["lpl"] = _learned(learn(lang_records, self_ranking, learn_config))
    if "pl" in methods:
        result = learn(random_records, oracle.rank(random_records, seed=oracle_seed), learn_config)
        estimates["pl"] = _learned(result)
    if "l2r" in methods:
        estimates["l2r"] = (language.best_guess(task.description), None)

    # regret: the deployed omegas' rollouts against omega*'s own, scored under omega*
    order = [m for m in methods if m in estimates]
    finals = cache.rollout_batch([task.omega] + [estimates[m][0].deployed() for m in order], spec)
    returns = oracle.returns(finals)
    truth = GAITS.index(task.omega.gait)
    rows = []
    for i, method in enumerate(order):
        omega, result = estimates[method]
        row = {"task": task.name, "method": method, "n": n, "seed": seed,
               "omega_raw": ";".join(f"{v:.5f}" for v in omega.to_array()),
               "omega_deployed": ";".join(f"{v:.5f}" for v in omega.deployed().to_array())}
        row.update(omega_metrics(omega, task.omega))
        row["regret"] = normalised_regret(float(returns[0]), float(returns[i + 1]))
        accuracy = None if result is None else result.accuracy
        row["train_accuracy"] = "" if accuracy is None else f"{accuracy:.4f}"
        row["p_true_gait"] = "" if result is None else f"{result.gait_probabilities[truth]:.4f}"
        rows.append(row)
    return rows


def _learned(result) -> tuple[Omega, object]:
    return result.omega, result


def refine_rounds(task: StudyTask, n: int, seed: int, ctx: GroupContext) -> list:
    """lgpl-refine's fits, round by round: n/2 language candidates, then n - n/2 chosen by
    `next_candidates` from round one's fit, ranked with round one's shown again."""
    from gaitpref.preference.learner import learn
    from gaitpref.preference.refine import Belief, RefineSettings, next_candidates, reshown_candidates

    language, oracle, spec, cache, learn_config = ctx.language, ctx.oracle, ctx.spec, ctx.cache, ctx.learn_config
    first = max(2, n // 2)
    candidates = language.propose(task.description, first, seed=seed)
    # laid out as lgpl's batch at n/2 (its random candidates after them), so the cache
    # hands back the very same rollouts
    records = cache.rollout_batch(candidates, spec)
    ranking = oracle.rank(records, seed=group_seed(task, first, seed, "oracle"))
    result = learn(records, ranking, learn_config)
    second = n - first
    if second < 1:
        return [result]
    settings = RefineSettings(**ctx.refine)
    proposals = next_candidates(Belief.from_result(result), second,
                                seed=group_seed(task, n, seed, "refine"), settings=settings,
                                seen_gaits={c.gait for c in candidates})
    new = [o for o, _ in proposals]
    new_records = cache.rollout_batch(new, spec)
    # as the app lays a refine round out: the new candidates, then the old ones shown again
    shown = new_records + [records[i] for i in reshown_candidates(ranking.order, candidates, new, settings)]
    ranking2 = oracle.rank(shown, seed=group_seed(task, n, seed, "refine-oracle"))
    return [result, learn(shown, ranking2, learn_config)]
