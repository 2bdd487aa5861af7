"""The simulation study: methods x tasks x numbers of ranked trajectories x seeds.

The unit of work is a group (task, n, seed): its language candidates are rolled out once and
shared by lgpl, lpl and top1, its random candidates by pl; l2r needs no ranking. Each group
returns one row per (method) cell. Groups go to an executor (gaitpref.executor: this process,
`--jobs` processes or a Ray cluster); rows are appended to results.csv as they arrive, so an
interrupted study resumes without redoing finished cells. A group's new rollouts come back
with its rows and are stored here, so the rollout cache has this one writer.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from gaitpref.errors import ConfigError
from gaitpref.study.tasks import StudyTask
from gaitpref.task.envelope import ROLLOUT_SECONDS

METHODS = ("lgpl", "lgpl-refine", "pl", "l2r", "lpl", "top1")
DEFAULT_METHODS = ("lgpl", "pl", "l2r", "lpl", "top1")
ROW_FIELDS = ("task", "method", "n", "seed", "omega_raw", "omega_deployed", "mse_raw",
              "mse_deployed", "mse_vel_pitch", "gait_correct", "vel_error", "pitch_error",
              "regret", "train_accuracy", "p_true_gait")


@dataclass(frozen=True)
class StudyConfig:
    methods: tuple[str, ...] = DEFAULT_METHODS
    n_values: tuple[int, ...] = (4, 8, 12)
    seeds: int = 5
    backend: str = "offline"
    noise: float = 0.0  # oracle mistake rate: fraction of pairwise orders flipped
    rationality: float | None = None  # Bradley-Terry oracle instead, with this coefficient
    seconds: float = ROLLOUT_SECONDS
    k: int = 50
    jobs: int = 1
    policy: str = "controller"  # what rolls the candidates and the deployed omegas out
    cache: Path | None = None  # rollout cache root (`gaitpref.study.rollouts`); None: none
    language: dict = field(default_factory=dict)  # LanguageConfig overrides for the backend
    learn: dict = field(default_factory=dict)  # LearnConfig overrides
    prior: dict = field(default_factory=dict)  # PriorSettings overrides (offline backend)
    refine: dict = field(default_factory=dict)  # RefineSettings overrides (lgpl-refine)

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ConfigError(f"unknown methods {', '.join(unknown)}; expected some of {', '.join(METHODS)}")
        if not self.methods:
            raise ConfigError("no methods given")
        bad_n = [n for n in self.n_values if not 2 <= n <= 12]
        if bad_n or not self.n_values:
            raise ConfigError(f"--n values must be between 2 and 12, got {list(self.n_values)}")
        if self.seeds < 1:
            raise ConfigError("--seeds must be at least 1")
        if not 0.0 <= self.noise < 0.5:
            raise ConfigError(f"--noise is a mistake rate in [0, 0.5), got {self.noise}")
        if not 1 <= self.jobs <= 256:  # a worker process each: more would exhaust the machine
            raise ConfigError(f"--jobs must be from 1 to 256, got {self.jobs}")
        if self.policy not in ("controller", "learned"):
            raise ConfigError(f"--policy must be controller or learned, got {self.policy!r}")


def cell_key(row: dict) -> tuple[str, str, int, int]:
    return (str(row["task"]), str(row["method"]), int(row["n"]), int(row["seed"]))


def read_results(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("regret") not in (None, "")]
    return rows


def planned_groups(tasks: list[StudyTask], config: StudyConfig, done: set) -> list[tuple]:
    groups = []
    for task in tasks:
        for n in config.n_values:
            for seed in range(config.seeds):
                missing = tuple(m for m in config.methods if (task.name, m, n, seed) not in done)
                if missing:
                    groups.append((task, n, seed, missing))
    return groups


def run_study(tasks: list[StudyTask], config: StudyConfig, out_dir: Path,
              progress: bool = True, executor=None) -> list[dict]:
    """executor: where the groups run (gaitpref.executor); default this process, or
    config.jobs worker processes."""
    from gaitpref.executor import local_executor
    from gaitpref.study.rollouts import RolloutCache

    out_dir.mkdir(parents=True, exist_ok=True)
    results_path = out_dir / "results.csv"
    rows = read_results(results_path)
    done = {cell_key(r) for r in rows}
    groups = planned_groups(tasks, config, done)
    total_cells = sum(len(g[3]) for g in groups)
    if groups:
        _rewrite(results_path, rows)  # drop a torn last line from an interrupted run
        owned = executor is None
        executor = local_executor(config.jobs) if owned else executor
        cache = RolloutCache(config.cache)
        bar = _progress(total_cells, progress)
        try:
            with results_path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=ROW_FIELDS)
                units = [(task, n, seed, missing, config) for task, n, seed, missing in groups]
                for _, (new_rows, fresh) in executor.map_unordered(run_cells, units):
                    for key, record in fresh.items():  # before the rows: a resume finds them
                        cache.put(key, record)
                    for row in new_rows:
                        writer.writerow(row)
                        rows.append({k: str(v) for k, v in row.items()})
                    f.flush()
                    os.fsync(f.fileno())
                    bar.update(len(new_rows))
        finally:
            bar.close()
            if owned:
                executor.close()
        if executor.lost:
            again = sorted(set(executor.rerun))
            print(f"study: {executor.lost} worker{'s' if executor.lost > 1 else ''} died while "
                  f"running {len(again)} group{'s' if len(again) > 1 else ''} "
                  f"({sum(len(groups[i][3]) for i in again)} cells); "
                  f"{'they' if len(again) > 1 else 'it'} ran again, no cell written twice",
                  file=sys.stderr, flush=True)
    return rows


def _rewrite(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=ROW_FIELDS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in ROW_FIELDS})
    tmp.replace(path)


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


class _Bar:
    """tqdm's cells done / total, rate and time left, and the clock time it expects to finish."""

    def __init__(self, total: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc="study cells", unit="cell", dynamic_ncols=True)

    def update(self, n: int) -> None:
        self.bar.update(n)
        elapsed = self.bar.format_dict["elapsed"]
        if 0 < self.bar.n < self.bar.total and elapsed > 0:
            left_s = (self.bar.total - self.bar.n) * elapsed / self.bar.n
            self.bar.set_postfix_str(f"finish ~{time.strftime('%H:%M', time.localtime(time.time() + left_s))}")

    def close(self) -> None:
        self.bar.close()


def _progress(total: int, enabled: bool):
    return _Bar(total) if enabled else _NoBar()


# one group ------------------------------------------------------------------------------------


def run_cells(task: StudyTask, n: int, seed: int, methods: tuple[str, ...],
              config: StudyConfig) -> tuple[list[dict], dict]:
    """The study's unit of work, wherever it runs: one group's rows and the rollouts it
    simulated ({cache key: record}). Its cache reads what is stored and writes nothing; the
    caller stores them."""
    from gaitpref.study import methods as study_methods
    from gaitpref.study.rollouts import RolloutCache

    cache = RolloutCache(config.cache, store=False)
    rows = study_methods.run_group(task, n, seed, methods, config, cache=cache)
    return rows, cache.fresh
