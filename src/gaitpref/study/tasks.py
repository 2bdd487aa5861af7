"""Study task files: `[[task]]` entries with name, description and the expert's omega*.
Everything is validated before any work starts; errors name the entry."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from gaitpref.errors import ConfigError, OmegaError
from gaitpref.task.omega import Omega


@dataclass(frozen=True)
class StudyTask:
    name: str
    description: str
    omega: Omega


def default_tasks_path() -> Path:
    return Path(str(resources.files("gaitpref.study").joinpath("tasks.toml")))


def load_tasks(path: Path | None = None) -> list[StudyTask]:
    path = Path(path) if path else default_tasks_path()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"tasks file {path} does not exist") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"tasks file {path} is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:  # a folder, no permission
        raise ConfigError(f"cannot read tasks file {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"tasks file {path} is not valid TOML: {exc}") from None
    entries = data.get("task")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"tasks file {path} has no [[task]] entries")
    tasks, seen = [], set()
    for index, entry in enumerate(entries, start=1):
        label = f"task #{index}" + (f" ({entry.get('name')!r})" if isinstance(entry, dict) and entry.get("name") else "")
        if not isinstance(entry, dict):
            raise ConfigError(f"{path}: {label} is not a table")
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{path}: {label} has no name")
        if name in seen:
            raise ConfigError(f"{path}: {label} duplicates the name {name!r}")
        description = entry.get("description")
        if not isinstance(description, str) or not description.strip():
            raise ConfigError(f"{path}: {label} has no description")
        raw = entry.get("omega")
        if not isinstance(raw, list):
            raise ConfigError(f"{path}: {label} needs omega = [velocity, pitch, trot, pace, bound]")
        try:
            omega = Omega.from_sequence(raw)
        except OmegaError as exc:
            raise ConfigError(f"{path}: {label}: {exc}") from None
        unknown = set(entry) - {"name", "description", "omega"}
        if unknown:
            raise ConfigError(f"{path}: {label} has unknown keys: {', '.join(sorted(unknown))}")
        seen.add(name)
        tasks.append(StudyTask(name, description.strip(), omega))
    return tasks
