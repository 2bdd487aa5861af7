"""What pyproject.toml declares, against the lock files: one implementation for scripts/lock
(which stamps the fingerprint into each lock) and tests/core/test_lock.py (which fails when the
lock no longer matches). Standard library only: it runs before anything is installed.

    python scripts/lockfile.py build-in    # print pyproject's [build-system] requires, one a line
    python scripts/lockfile.py stamp FILE  # put the fingerprint line at the top of a lock file
    python scripts/lockfile.py check-torch FILE DIR  # fail unless torch is pinned to a wheel in DIR
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = ROOT / "pyproject.toml"
LOCK = ROOT / "requirements" / "lock.txt"  # dependencies (+ build requirements)
LOCK_TEST = ROOT / "requirements" / "lock-test.txt"  # the same plus the test extra
FINGERPRINT = "# pyproject.toml requirements sha256: "
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)")
_HASH = re.compile(r"--hash=sha256:([0-9a-f]{64})")


def declared(pyproject: Path = PYPROJECT) -> dict[str, list[str]]:
    """The requirement strings pyproject.toml declares: main, the test extra, the build."""
    doc = tomllib.loads(pyproject.read_text(encoding="utf-8"))
    project = doc["project"]
    return {"main": list(project.get("dependencies", [])),
            "test": list(project.get("optional-dependencies", {}).get("test", [])),
            "build": list(doc.get("build-system", {}).get("requires", [])),
            "python": [project.get("requires-python", "")]}


def fingerprint(pyproject: Path = PYPROJECT) -> str:
    """sha256 of the declared requirements, whitespace removed: any change to a name, range,
    extra or marker changes it, a comment or reformatting does not."""
    norm = {k: sorted("".join(r.split()) for r in v) for k, v in declared(pyproject).items()}
    return hashlib.sha256(json.dumps(norm, sort_keys=True).encode()).hexdigest()


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()  # PEP 503


def read_lock(path: Path) -> tuple[str | None, dict[str, dict]]:
    """(the stamped fingerprint or None, {name: {"version", "hashes", "via"}})."""
    stamp, pins, current = None, {}, None
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith(FINGERPRINT):
            stamp = line[len(FINGERPRINT):].strip()
        elif m := _PIN.match(line):
            current = {"version": m.group(2), "hashes": [], "via": []}
            pins[normalise(m.group(1))] = current
            current["hashes"] += _HASH.findall(line)
        elif current is not None and "--hash=" in line:
            current["hashes"] += _HASH.findall(line)
        elif current is not None and line.strip().startswith("#"):
            via = line.strip().lstrip("#").strip()
            via = via[len("via"):].strip() if via.startswith("via") else via
            if via:
                current["via"].append(via)
    return stamp, pins


def stamp(path: Path) -> None:
    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines()
             if not ln.startswith(FINGERPRINT)]
    path.write_text("\n".join([FINGERPRINT + fingerprint(), *lines]) + "\n", encoding="utf-8")


def check_torch(path: Path, wheels: Path) -> str | None:
    """None if the lock pins torch to a CPU build whose every hash is a wheel's in `wheels`
    (the file on disk), else what is wrong: PyPI's torch of the same version is a CUDA build
    of several GB, and uv would lock it if it ever missed the folder."""
    torch = read_lock(path)[1].get("torch")
    if torch is None:
        return f"{path} pins no torch"
    on_disk = {hashlib.sha256(f.read_bytes()).hexdigest()
               for f in sorted(wheels.glob("torch-*.whl"))}
    if not torch["version"].endswith("+cpu") or not set(torch["hashes"]) <= on_disk:
        return (f"{path} pins torch=={torch['version']} with hashes that are not the CPU wheel's "
                f"in {wheels}")
    return None


if __name__ == "__main__":
    if sys.argv[1:2] == ["build-in"]:
        print("\n".join(declared()["build"]))
    elif sys.argv[1:2] == ["stamp"] and len(sys.argv) == 3:
        stamp(Path(sys.argv[2]))
    elif sys.argv[1:2] == ["check-torch"] and len(sys.argv) == 4:
        problem = check_torch(Path(sys.argv[2]), Path(sys.argv[3]))
        if problem:
            sys.exit("scripts/lock: " + problem)
    else:
        sys.exit(__doc__)
