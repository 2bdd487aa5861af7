"""Every config the project ships reads to the values it read to when this golden set was
written (golden/configs.json), and a table of bad inputs gets the same answer (the value it
resolves to, or the error's type and message). Regenerate only on purpose:

    PYTHONPATH=src python tests/core/test_config_golden.py --write
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import pytest

from gaitpref.app.user_study import load_user_study
from gaitpref.files import load_json
from gaitpref.language.config import load_config
from gaitpref.language.library import load_library
from gaitpref.study.tasks import TASK_SETS, load_tasks
from gaitpref.train.config import TrainConfig

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).parent / "golden" / "configs.json"


def _plain(value):
    """JSON-comparable: dataclasses and tuples to dicts and lists, NaN to a string."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _outcome(read):
    try:
        return {"value": _plain(read())}
    except Exception as exc:  # noqa: BLE001 (the type and message are what is pinned)
        return {"error": type(exc).__name__, "message": str(exc)}


def _train(text: str):
    return lambda path: TrainConfig.from_toml(path).validate()


def _language(text: str, env: dict | None = None):
    return lambda path: load_config(path, env=env or {})


def _library_entries(library):
    return {"digest": library.digest, "entries": [
        {"description": b.description, "omega": b.omega.to_list(), "rationale": b.rationale,
         "tags": list(b.tags)} for b in library.entries]}


def _tasks(tasks):
    return [{"name": t.name, "description": t.description, "omega": t.omega.to_list()} for t in tasks]


TRAIN_BAD = {
    "unknown": "nope = 1\n", "unknown_nested": "[env]\nnope = 1\n", "section": "env = 3\n",
    "int_text": "num_envs = 'a'\n", "int_float": "num_envs = 1.5\n", "int_bool": "num_envs = true\n",
    "bool_int": "[env]\nboard_limits = 1\n", "float_text": "[env]\nepisode_seconds = 'x'\n",
    "float_int": "[env]\nepisode_seconds = 3\n", "str_int": "[ppo]\nschedule = 3\n",
    "pair_scalar": "[env]\ncommand_rate = 3\n", "pair_short": "[env]\ncommand_rate = [1]\n",
    "odds_short": "[env]\ngait_odds = [1, 2]\n", "odds_text": "[env]\ngait_odds = ['a', 1, 1]\n",
    "range_short": "[env.randomisation]\nfriction_range = [1]\n",
    "range_order": "[env.randomisation]\nfriction_range = [1.2, 1.0]\n",
    "randomisation_unknown": "[env.randomisation]\nnope = 1\n",
    "hidden_text": "[policy]\nhidden = [1, 'a']\n", "hidden_empty": "[policy]\nhidden = []\n",
    "hidden_long": "[policy]\nhidden = [8, 8, 8, 8, 8]\n", "hidden_float": "[policy]\nhidden = [8.5]\n",
    "envs0": "num_envs = 0\n", "nan": "[env]\nepisode_seconds = nan\n",
    "mixing": "[dagger]\nmixing = 'x'\n", "latency": "[env.randomisation]\nmax_latency_s = 1.0\n",
    "imu": "[env]\nimu_latency_p = 2.0\n", "lr_end": "[dagger]\nlearning_rate_end = 1.0\n",
    "ok_partial": "seed = 3\n[env]\ngait_odds = [1, 0, 2]\n[policy]\nhidden = [64, 64]\n",
}
# each a line of the [language] table, but the two that test the table itself
LANGUAGE_BAD = {name: f"[language]\n{line}\n" for name, line in (
    ("unknown", "flavour = 1"), ("float_text", "temperature = 'hot'"),
    ("float_range", "temperature = 3.0"), ("float_text_number", "temperature = '0.5'"),
    ("int_float", "max_retries = 2.5"), ("int_whole_float", "max_retries = 2.0"),
    ("int_text", "max_retries = '3'"), ("int_bool", "max_retries = true"),
    ("bool_text_off", "cache = 'off'"), ("bool_text_bad", "cache = 'maybe'"),
    ("bool_int", "cache = 1"), ("str_int", "model = 3"), ("backend", "backend = 'gpt'"),
    ("url", "base_url = 'ftp://x'"), ("timeout_bool", "timeout_s = true"),
    ("float_int", "timeout_s = 3"), ("examples", "examples = 'all'"),
    ("ok", "backend = 'random'\nn_examples = 3"))}
LANGUAGE_BAD |= {"table": "language = 3\n", "other_tables": "[other]\nx = 1\n"}
LANGUAGE_ENV = {
    "temperature": {"GAITPREF_LLM_TEMPERATURE": "x"}, "cache_bad": {"GAITPREF_LLM_CACHE": "maybe"},
    "cache_off": {"GAITPREF_LLM_CACHE": "OFF"}, "retries_float": {"GAITPREF_LLM_MAX_RETRIES": "2.5"},
    "retries_ok": {"GAITPREF_LLM_MAX_RETRIES": " 3 "}, "timeout": {"GAITPREF_LLM_TIMEOUT_S": "9"},
    "backend": {"GAITPREF_LLM_BACKEND": "random", "GAITPREF_LLM_MODEL": "m"},
}
STUDY_BAD = {
    "ok": "[study]\ntitle = 'T'\nn = 3\ntasks = [' a dog ']\n", "empty": "", "table": "study = 1\n",
    "unknown": "[study]\nnope = 1\n", "n_text": "[study]\nn = '3'\n", "n_bool": "[study]\nn = true\n",
    "n_big": "[study]\nn = 42\n", "n_float": "[study]\nn = 3.0\n", "tasks_int": "[study]\ntasks = [1]\n",
    "tasks_blank": "[study]\ntasks = [' ']\n", "tasks_str": "[study]\ntasks = 'a dog'\n",
    "title_int": "[study]\ntitle = 3\n", "other_tables": "[other]\nx = 1\n",
}
_TASK = '[[task]]\nname = "a"\ndescription = " a dog "\nomega = [0.2, 0, 1, 0, 0]\n'
TASKS_BAD = {
    "ok": _TASK, "none": "title = 'x'\n", "not_list": "task = 3\n", "entry_not_table": "task = [1]\n",
    "no_name": '[[task]]\ndescription = "a"\nomega = [0, 0, 1, 0, 0]\n',
    "blank_name": '[[task]]\nname = " "\ndescription = "a"\nomega = [0, 0, 1, 0, 0]\n',
    "duplicate": _TASK + _TASK, "no_description": '[[task]]\nname = "a"\nomega = [0, 0, 1, 0, 0]\n',
    "omega_missing": '[[task]]\nname = "a"\ndescription = "a"\n',
    "omega_short": '[[task]]\nname = "a"\ndescription = "a"\nomega = [0, 0]\n',
    "omega_text": '[[task]]\nname = "a"\ndescription = "a"\nomega = ["a", 0, 1, 0, 0]\n',
    "outside": '[[task]]\nname = "a"\ndescription = "a"\nomega = [2.0, 0, 0, 0, 1]\n',
    "unknown": _TASK + 'colour = "red"\n',
}
_BEHAVIOUR = '[[behaviour]]\ndescription = "{d}"\nvelocity = 0.2\npitch = 0.0\ngait = "trot"\nrationale = "r"\n'
LIBRARY_BAD = {
    "not_toml": "[[", "short": _BEHAVIOUR.format(d="a"),
    "missing": '[[behaviour]]\ndescription = "a"\n', "entry_not_table": "behaviour = [1]\n",
    "tags": _BEHAVIOUR.format(d="a") + "tags = [1]\n",
    "gait": _BEHAVIOUR.format(d="a").replace('"trot"', '"gallop"'),
}


def resolve(tmp: Path) -> dict:
    def file(name: str, text: str) -> Path:
        path = tmp / name
        path.write_text(text)
        return path

    out: dict = {"shipped": {}, "bad": {}}
    shipped = out["shipped"]
    for path in sorted((ROOT / "src/gaitpref/train").glob("*.toml")):
        shipped[f"train/{path.name}"] = _outcome(lambda: TrainConfig.from_toml(path).validate())
    for path in sorted((ROOT / "training").glob("*/config.json")):
        shipped[f"training/{path.parent.name}"] = _outcome(
            lambda: TrainConfig.from_dict(load_json(path, "config")).validate())
    shipped["train/default"] = _outcome(lambda: TrainConfig().validate())
    shipped["language/example"] = _outcome(lambda: load_config(ROOT / "examples/gaitpref.toml", env={}))
    shipped["language/behaviours"] = _outcome(lambda: _library_entries(load_library()))
    for name in TASK_SETS:
        shipped[f"tasks/{name}"] = _outcome(lambda: _tasks(load_tasks(name)))
    bad = out["bad"]
    for key, text in TRAIN_BAD.items():
        bad[f"train/{key}"] = _outcome(lambda: TrainConfig.from_toml(file("t.toml", text)).validate())
    for key, text in LANGUAGE_BAD.items():
        bad[f"language/{key}"] = _outcome(lambda: load_config(file("l.toml", text), env={}))
    for key, env in LANGUAGE_ENV.items():
        bad[f"language/env_{key}"] = _outcome(lambda: load_config(file("l.toml", ""), env=env))
    for key, text in STUDY_BAD.items():
        bad[f"study/{key}"] = _outcome(lambda: load_user_study(file("s.toml", text)))
    for key, text in TASKS_BAD.items():
        bad[f"tasks/{key}"] = _outcome(lambda: _tasks(load_tasks(file("k.toml", text))))
    for key, text in LIBRARY_BAD.items():
        bad[f"library/{key}"] = _outcome(lambda: _library_entries(load_library(file("b.toml", text))))
    # paths differ between runs: the golden set names the file by its name alone
    return json.loads(json.dumps(out).replace(str(tmp) + "/", "<tmp>/"))


EXPECTED = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {"shipped": {}, "bad": {}}


@pytest.fixture(scope="module")
def resolved(tmp_path_factory):
    return resolve(tmp_path_factory.mktemp("configs"))


def _as_pinned(actual, expected):
    """`actual` with the fields the golden set does not know left out: a field added to a
    config since (with its default) does not move what was pinned."""
    if isinstance(actual, dict) and isinstance(expected, dict):
        return {k: _as_pinned(v, expected[k]) if k in expected else v
                for k, v in actual.items() if k in expected}
    return actual


REGENERATE = ("if the change is meant, regenerate with "
              "PYTHONPATH=src python tests/core/test_config_golden.py --write")


@pytest.mark.parametrize("name", sorted(EXPECTED["shipped"]))
def test_shipped_config_reads_as_before(resolved, name):
    expected = EXPECTED["shipped"][name]
    assert _as_pinned(resolved["shipped"][name], expected) == expected, REGENERATE


@pytest.mark.parametrize("name", sorted(EXPECTED["bad"]))
def test_config_input_answers_as_before(resolved, name):
    expected = EXPECTED["bad"][name]
    assert _as_pinned(resolved["bad"][name], expected) == expected, REGENERATE


def test_golden_set_covers_every_case(resolved):
    """Every config the package ships and every bad input is pinned; a training run committed
    after the golden set was written (training/NAME) is new data, not a config that could move."""
    unpinned = set(resolved["shipped"]) - set(EXPECTED["shipped"])
    assert {name for name in unpinned if not name.startswith("training/")} == set()
    assert set(EXPECTED["shipped"]) <= set(resolved["shipped"])
    assert set(resolved["bad"]) == set(EXPECTED["bad"])


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        GOLDEN.write_text(json.dumps(resolve(Path(tmp)), indent=1, sort_keys=True) + "\n")
