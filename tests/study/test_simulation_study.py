import csv
import subprocess
import sys

import pytest

from gaitpref.errors import ConfigError
from gaitpref.study.tasks import load_tasks

CLI = [sys.executable, "-m", "gaitpref.cli.main"]


def test_default_tasks_are_the_papers_five():
    tasks = load_tasks()
    assert [t.name for t in tasks] == ["happy", "sad", "scared", "angry", "excited"]
    assert load_tasks("paper") == tasks
    assert all(t.omega.is_deployed() for t in tasks)


def test_development_benchmark_covers_the_task_space_and_is_not_in_the_library():
    from gaitpref.language.library import load_library, normalise_text

    dev = load_tasks("dev")
    assert len(dev) >= 20 and all(t.omega.is_deployed() for t in dev)
    assert {t.omega.gait for t in dev} == {"trot", "pace", "bound"}
    assert min(sum(t.omega.gait == g for t in dev) for g in ("trot", "pace", "bound")) >= 5
    for sign in (-1, 1):
        assert sum(sign * t.omega.velocity > 0 for t in dev) >= 5
        assert sum(sign * t.omega.pitch > 0 for t in dev) >= 5
    library = {normalise_text(b.description) for b in load_library().entries}
    assert not [t.description for t in dev if normalise_text(t.description) in library]
    assert not {t.name for t in dev} & {t.name for t in load_tasks("paper")}


@pytest.mark.parametrize("entry,fragment", [
    ('name = "a"\ndescription = "x"\nomega = [0, 0, 1, 0]', "task #2 ('a'): omega needs 5 numbers"),
    ('name = "a"\ndescription = "x"\nomega = [0.9, 0, 1, 0, 0]', "velocity=0.9 is outside"),
    ('name = "a"\nomega = [0, 0, 1, 0, 0]', "task #2 ('a') has no description"),
    ('name = "ok"\ndescription = "x"\nomega = [0, 0, 1, 0, 0]', "duplicates the name 'ok'"),
    ('description = "x"\nomega = [0, 0, 1, 0, 0]', "task #2 has no name"),
])
def test_bad_task_file_fails_naming_the_entry(tmp_path, entry, fragment):
    path = tmp_path / "tasks.toml"
    path.write_text('[[task]]\nname = "ok"\ndescription = "a dog"\nomega = [0, 0, 1, 0, 0]\n\n'
                    f"[[task]]\n{entry}\n")
    with pytest.raises(ConfigError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        load_tasks(path)
    out = tmp_path / "out"
    proc = subprocess.run(CLI + ["study", "--tasks", str(path), "--out", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert not out.exists()  # failed before any work started


def test_rollout_cache_returns_the_very_records_it_would_simulate(tmp_path):
    import numpy as np

    from gaitpref.rollout import RolloutSpec, rollout_batch
    from gaitpref.study.rollouts import RolloutCache, rollout_fingerprint
    from gaitpref.task.omega import Omega

    spec = RolloutSpec(seconds=1.0, seed=4)
    omegas = [Omega.make(0.2, 0.1, "trot"), Omega(-0.1, 0.0, 0.2, 0.7, 0.1)]  # raw: deployed pace
    cache = RolloutCache(tmp_path)
    first = cache.rollout_batch(omegas, spec)
    assert cache.misses == 2 and len(list(tmp_path.rglob("*.npz"))) == 2
    again = RolloutCache(tmp_path).rollout_batch(omegas, spec)
    fresh = rollout_batch(omegas, spec)
    for a, b, c in zip(first, again, fresh):
        assert set(a) == set(b) == set(c)
        assert all(np.array_equal(a[k], b[k]) and np.array_equal(a[k], c[k]) for k in a)
    # the position in the batch and the seed are part of the key
    other = RolloutCache(tmp_path)
    other.rollout_batch(omegas[::-1], spec)
    other.rollout_batch(omegas, RolloutSpec(seconds=1.0, seed=5))
    assert other.hits == 0 and other.misses == 4
    assert len(rollout_fingerprint()) == 64


def test_refine_spends_the_budget_in_two_rounds_and_starts_where_lgpl_at_half_does(tmp_path):
    from gaitpref.study.methods import run_group
    from gaitpref.study.runner import StudyConfig
    from gaitpref.study.tasks import StudyTask
    from gaitpref.task.omega import Omega

    task = StudyTask("calm", "a calm dog strolling", Omega.make(0.1, 0.0, "trot"))
    config = StudyConfig(methods=("lgpl", "lgpl-refine"), seconds=2.0, cache=tmp_path)
    half = {r["method"]: r for r in run_group(task, 2, 0, ("lgpl",), config)}
    full = {r["method"]: r for r in run_group(task, 4, 0, ("lgpl", "lgpl-refine"), config)}
    assert set(full) == {"lgpl", "lgpl-refine"} and half["lgpl"]["omega_raw"]
    for row in full.values():
        assert 0.0 <= row["mse_deployed"] <= 1.0 and 0.0 <= float(row["p_true_gait"]) <= 1.0
    # round one of refine at n = 4 is lgpl at n = 2: same candidates, rollouts and oracle
    from gaitpref.study.methods import group_context, refine_rounds

    rounds = refine_rounds(task, 4, 0, group_context(task, 0, config))
    assert len(rounds) == 2
    assert ";".join(f"{v:.5f}" for v in rounds[0].omega.to_array()) == half["lgpl"]["omega_raw"]
    # round two ranks its two new candidates with round one's two shown again: one ranking of 4
    assert rounds[1].n_rollouts == 2 + 2 and rounds[1].n_pairs == 6
    assert ";".join(f"{v:.5f}" for v in rounds[1].omega.to_array()) == full["lgpl-refine"]["omega_raw"]
    # round one's best alone shown again: 3 rollouts, 3 pairs
    config = StudyConfig(methods=("lgpl-refine",), seconds=2.0, cache=tmp_path, refine={"reshown": 1})
    again = refine_rounds(task, 4, 0, group_context(task, 0, config))
    assert again[1].n_rollouts == 2 + 1 and again[1].n_pairs == 3


def test_small_study_runs_resumes_and_summarises(tmp_path):
    tasks = tmp_path / "tasks.toml"
    tasks.write_text('[[task]]\nname = "calm"\ndescription = "a calm dog strolling"\n'
                     'omega = [0.1, 0.0, 1.0, 0.0, 0.0]\n')
    out = tmp_path / "study"
    def args(seeds):
        return CLI + ["study", "--tasks", str(tasks), "--methods", "lgpl,pl,l2r,lpl,top1", "--n", "4",
                      "--seeds", str(seeds), "--seconds", "3", "--no-progress", "--out", str(out)]

    proc = subprocess.run(args(1), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("lgpl_mse_n4=") and " pl_mse_n4=" in last and " l2r_mse_n4=" in last
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert sorted(r["method"] for r in rows) == ["l2r", "lgpl", "lpl", "pl", "top1"]
    for row in rows:
        assert 0.0 <= float(row["mse_deployed"]) <= 1.0 and row["gait_correct"] in ("0.0", "1.0")
    assert (out / "summary.md").read_text().count("| lgpl |") >= 4
    assert (out / "mse.png").stat().st_size > 1000
    # resume: a second run with one more seed redoes nothing already done
    mtime_rows = len(rows)
    proc = subprocess.run(args(2),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows2 = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows2) == 2 * mtime_rows
    assert rows2[:mtime_rows] == rows


def test_report_aggregates_per_seed_task_means_and_states_the_acceptance_ratios():
    from gaitpref.study.report import acceptance_lines, aggregate

    def row(task, method, n, seed, mse, gait=1.0):
        return {"task": task, "method": method, "n": n, "seed": seed, "mse_deployed": mse,
                "gait_correct": gait, "p_true_gait": ""}

    rows = [row("a", "lgpl", 4, 0, 0.1), row("b", "lgpl", 4, 0, 0.3),  # seed 0: mean 0.2
            row("a", "lgpl", 4, 1, 0.0), row("b", "lgpl", 4, 1, 0.2),  # seed 1: mean 0.1
            row("a", "top1", 4, 0, 0.4, 0.0), row("b", "top1", 4, 0, 0.2),
            row("a", "top1", 4, 1, 0.2), row("b", "top1", 4, 1, 0.4)]
    mean, std, seeds = aggregate(rows, "mse_deployed")[("lgpl", 4)]
    assert (round(mean, 12), round(std, 12), seeds) == (0.15, 0.05, 2)  # std over seeds, not cells
    assert aggregate(rows, "p_true_gait") == {}  # empty cells are left out
    lines = acceptance_lines(rows, (4,))
    assert "| n = 4: LGPL / top-1, deployed MSE | 0.50 | <= 0.70 |" in lines
    assert "| n = 4: gait accuracy LGPL vs top-1 | 1.000 vs 0.750 | LGPL >= top-1 |" in lines


UNSUGGESTED = ("sniffing_pace", "shy_pace", "stalking_bound")  # dev tasks added by issue 21


def test_dev_tasks_whose_gait_the_prior_never_shows_are_shown_it_in_round_two(tmp_path):
    from gaitpref.study.methods import group_context, refine_rounds
    from gaitpref.study.runner import StudyConfig
    from gaitpref.study.tasks import load_tasks
    from gaitpref.task.omega import GAITS

    tasks = {t.name: t for t in load_tasks("dev")}
    config = StudyConfig(methods=("lgpl-refine",), seconds=2.0, cache=tmp_path)
    for name in UNSUGGESTED:
        task = tasks[name]
        ctx = group_context(task, 0, config)
        for seed in range(5):
            shown = {c.gait for c in ctx.language.propose(task.description, 4, seed=seed)}
            assert task.omega.gait not in shown, (name, seed, shown)
    task = tasks["stalking_bound"]
    first, second = refine_rounds(task, 8, 0, group_context(task, 0, config))
    bound = GAITS.index("bound")
    # the gait prior counts the candidates' gaits: round two's has a bound among them
    assert second.gait_prior[bound] > first.gait_prior[bound]
