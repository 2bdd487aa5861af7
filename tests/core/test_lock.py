"""The lock files against pyproject.toml and the environment (CI runs this through scripts/test):
the lock must still be what scripts/lock makes from pyproject.toml's requirements, and an
environment that scripts/install built must hold exactly the lock's versions."""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("lockfile", ROOT / "scripts" / "lockfile.py")
lockfile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lockfile)

REFRESH = "pyproject.toml's requirements changed since the lock was made: run scripts/lock"
LOCKS = {"lock.txt": ("main", "build"), "lock-test.txt": ("main", "test", "build")}
ROOT_VIA = ("gaitpref (pyproject.toml)", "-r requirements/build.in")


def _lock(name: str):
    return lockfile.read_lock(ROOT / "requirements" / name)


def _declared(groups) -> list[Requirement]:
    declared = lockfile.declared()
    reqs = [Requirement(text) for group in groups for text in declared[group]]
    return [r for r in reqs if r.marker is None or r.marker.evaluate()]


@pytest.mark.parametrize("name", LOCKS)
def test_the_lock_is_stamped_with_the_current_requirements(name):
    stamp, _ = _lock(name)
    assert stamp == lockfile.fingerprint(), REFRESH


@pytest.mark.parametrize("name", LOCKS)
def test_the_lock_roots_are_the_declared_requirements_within_their_ranges(name):
    _, pins = _lock(name)
    declared = _declared(LOCKS[name])
    for req in declared:
        key = lockfile.normalise(req.name)
        assert key in pins, f"{req} is declared but not in requirements/{name}: {REFRESH}"
        version = pins[key]["version"]
        assert req.specifier.contains(Version(version), prereleases=True), (
            f"requirements/{name} pins {req.name}=={version}, outside {req}: {REFRESH}")
    roots = {k for k, pin in pins.items() if any(v in ROOT_VIA for v in pin["via"])}
    assert roots == {lockfile.normalise(r.name) for r in declared}, REFRESH
    for key, pin in pins.items():
        assert pin["hashes"], f"requirements/{name}: {key} has no hash"
        assert pin["via"], f"requirements/{name}: {key} is required by nothing"


def test_the_main_lock_is_the_test_lock_without_the_test_extra():
    _, main = _lock("lock.txt")
    _, full = _lock("lock-test.txt")
    assert {k: p["version"] for k, p in main.items()} == \
        {k: full[k]["version"] for k in main}
    test_roots = {lockfile.normalise(r.name) for r in _declared(["test"])}
    assert test_roots <= set(full) - set(main)


@pytest.mark.parametrize("name", LOCKS)
def test_torch_is_the_cpu_build_on_disk(name):
    _, pins = _lock(name)
    assert pins["torch"]["version"] == "2.13.0+cpu"
    wheels = Path("/opt/wheels")
    if not any(wheels.glob("torch-*.whl")):
        pytest.skip("no torch wheel in /opt/wheels on this machine")
    assert lockfile.check_torch(ROOT / "requirements" / name, wheels) is None


def test_the_environment_holds_the_current_lock():
    marker = Path(sys.prefix) / "gaitpref-lock.sha256"
    if not marker.is_file():
        pytest.skip(f"{sys.prefix} was not built by scripts/install")
    digest, lock = marker.read_text().split()
    current = hashlib.sha256((ROOT / lock).read_bytes()).hexdigest()
    assert digest == current, f"{lock} changed since this environment was built: run scripts/install"
    _, pins = lockfile.read_lock(ROOT / lock)
    wrong = {}
    for key, pin in pins.items():
        try:
            installed = importlib.metadata.version(key)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed is None or Version(installed) != Version(pin["version"]):
            wrong[key] = (pin["version"], installed)
    assert not wrong, f"installed versions differ from {lock} (locked, installed): {wrong}"
