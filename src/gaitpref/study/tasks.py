"""Study task files: `[[task]]` entries with name, description and the expert's omega*.
Everything is validated before any work starts; errors name the entry.

Two sets ship with the package, selectable by name: "paper" (tasks.toml, the paper's five
emotive behaviours, the default) and "dev" (dev_tasks.toml, the 26-task development
benchmark of issue 14). Any other value is a path to a tasks file."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from gaitpref.config import coerce_table
from gaitpref.errors import ConfigError, OmegaError
from gaitpref.files import load_toml
from gaitpref.task.envelope import outside
from gaitpref.task.omega import Omega


@dataclass(frozen=True)
class StudyTask:
    name: str
    description: str
    omega: Omega


TASK_SETS = {"paper": "tasks.toml", "dev": "dev_tasks.toml"}


def task_set_path(name: str) -> Path:
    return Path(str(resources.files("gaitpref.study").joinpath(TASK_SETS[name])))


def default_tasks_path() -> Path:
    return task_set_path("paper")


def resolve_tasks(value: str | Path | None) -> Path:
    """A built-in set's name ("paper", "dev") or a path to a tasks file."""
    if value is None:
        return default_tasks_path()
    if isinstance(value, str) and value in TASK_SETS:
        return task_set_path(value)
    return Path(value)


@dataclass(frozen=True)
class _Entry:
    """A [[task]] table as written, before its rules are checked."""

    name: str = ""
    description: str = ""
    omega: tuple[float, ...] = ()


def load_tasks(path: str | Path | None = None) -> list[StudyTask]:
    path = resolve_tasks(path)
    data = load_toml(path, "tasks file")
    entries = data.get("task")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"tasks file {path} has no [[task]] entries")
    tasks, seen = [], set()
    for index, raw in enumerate(entries, start=1):
        label = f"task #{index}" + (f" ({raw.get('name')!r})" if isinstance(raw, dict) and raw.get("name") else "")
        if not isinstance(raw, dict):
            raise ConfigError(f"{path}: {label} is not a table")
        entry = _Entry(**coerce_table(_Entry, raw, str(path), f"task #{index}"))
        tasks.append(_task(entry, raw, label, path, seen))
        seen.add(entry.name)
    return tasks


def _task(entry: _Entry, raw: dict, label: str, path: Path, seen: set[str]) -> StudyTask:
    if not entry.name.strip():
        raise ConfigError(f"{path}: {label} has no name")
    if entry.name in seen:
        raise ConfigError(f"{path}: {label} duplicates the name {entry.name!r}")
    if not entry.description.strip():
        raise ConfigError(f"{path}: {label} has no description")
    if "omega" not in raw:
        raise ConfigError(f"{path}: {label} needs omega = [velocity, pitch, trot, pace, bound]")
    try:
        omega = Omega.from_sequence(entry.omega)
    except OmegaError as exc:
        raise ConfigError(f"{path}: {label}: {exc}") from None
    why = outside(omega.velocity, omega.pitch, omega.gait)
    if why:  # no policy can show that behaviour, so no ranking could recover it
        raise ConfigError(f"{path}: {label}'s omega is outside its gait's reachable envelope: {why}")
    return StudyTask(entry.name, entry.description.strip(), omega)
