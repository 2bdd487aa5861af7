"""`gaitpref study --ray`: the same cells as a study run here, on a local Ray cluster the
command starts and on a two-node cluster, with a worker killed mid-study."""

from __future__ import annotations

import csv
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ray_nodes import free_port, kill_a_running_unit, ray_env

CLI = [sys.executable, "-m", "gaitpref.cli.main", "study"]
TASKS = ('[[task]]\nname = "calm"\ndescription = "a calm dog strolling"\n'
         'omega = [0.1, 0.0, 1.0, 0.0, 0.0]\n')


def study_args(tmp: Path, out: str) -> list[str]:
    """A tiny study: one task, n 2 and 4, one seed, 1.5 s rollouts: two groups of 4 cells."""
    tasks = tmp / "tasks.toml"
    tasks.write_text(TASKS)
    return CLI + ["--tasks", str(tasks), "--methods", "lgpl,pl,l2r,top1", "--n", "2,4",
                  "--seeds", "1", "--seconds", "1.5", "--cache", str(tmp / out / "cache"),
                  "--out", str(tmp / out / "study")]


def rows_of(study: Path) -> list[dict]:
    return list(csv.DictReader((study / "results.csv").open()))


def by_cell(rows: list[dict]) -> dict:
    cells = {(r["task"], r["method"], r["n"], r["seed"]): r for r in rows}
    assert len(cells) == len(rows), "a cell was written twice"
    return cells


def cache_files(root: Path) -> dict[str, bytes]:
    """The cache's records by key (the code's fingerprint, then the content key)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*.npz")}


def run(args: list[str], own_session: list[int], timeout: float = 300, on_start=None):
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ray_env(), start_new_session=True)
    own_session.append(proc.pid)
    killed = on_start() if on_start else None
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err, killed


@pytest.fixture(scope="module")
def here(tmp_path_factory, two_nodes_starting):
    """The same study run as always: in this process, no cluster (while the two-node cluster
    starts for the tests that use it)."""
    tmp = tmp_path_factory.mktemp("study-here")
    proc = subprocess.run(study_args(tmp, "here") + ["--no-progress"], capture_output=True,
                          text=True, timeout=300, env=ray_env())
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(tmp / "here" / "study")
    assert len(rows) == 8
    return by_cell(rows), cache_files(tmp / "here" / "cache")


def test_a_local_ray_cluster_with_a_worker_killed_gives_the_cells_and_cache_of_a_run_here(
        here, tmp_path, own_session):
    """--ray alone: a local cluster of one CPU that the command starts; the first worker seen
    running a group is killed: that group runs again, every cell is written once."""
    cells, cache = here
    rc, out, err, killed = run(study_args(tmp_path, "ray") + ["--ray", "--jobs", "1"], own_session,
                               on_start=lambda: kill_a_running_unit(own_session))
    assert rc == 0, err
    assert killed
    assert "study: cells run on a local Ray cluster: 1 CPU on 1 node" in err
    lost = [line for line in err.splitlines() if line.startswith("study:") and "died" in line]
    assert lost == ["study: 1 worker died while running 1 group (4 cells); it ran again, no cell "
                    "written twice"], err
    assert "8/8" in err and "cell" in err and "finish ~" in err  # done/total, rate, finish
    assert by_cell(rows_of(tmp_path / "ray" / "study")) == cells
    # the driver stored what the workers simulated, byte for byte what a run here stores
    assert cache_files(tmp_path / "ray" / "cache") == cache
    assert out.strip().splitlines()[-1].startswith("lgpl_mse_n4=")


def test_a_two_node_cluster_shares_the_work_and_gives_the_cells_of_a_run_here(here, tmp_path,
                                                                              two_nodes, own_session):
    cells, cache = here
    args = study_args(tmp_path, "two") + ["--ray", two_nodes.address, "--no-progress"]
    rc, out, err, _ = run(args, own_session)
    assert rc == 0, err
    assert f"on the Ray cluster at {two_nodes.address}: 2 CPUs on 2 nodes" in err
    spread = next(line for line in err.splitlines() if "groups per Ray node" in line)
    assert spread.count(",") == 1, spread  # SPREAD: each node ran one of the two groups
    assert by_cell(rows_of(tmp_path / "two" / "study")) == cells
    assert cache_files(tmp_path / "two" / "cache") == cache


def test_an_address_with_no_cluster_is_one_line_before_any_work(tmp_path):
    port = free_port()
    args = study_args(tmp_path, "none") + ["--ray", f"127.0.0.1:{port}"]
    t0 = time.monotonic()
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120, env=ray_env())
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--ray 127.0.0.1:{port}: no Ray cluster answers there" in lines[0]
    assert not (tmp_path / "none").exists()
    assert time.monotonic() - t0 < 60


def test_without_ray_installed_the_flag_is_one_line_and_the_default_needs_none(tmp_path):
    """The default install has no Ray (it is the ray extra): --ray says so in one line, and
    nothing without --ray imports it."""
    blocked = ("import sys, runpy; sys.modules['ray'] = None; "  # `import ray` fails as if absent
               "sys.argv = ['gaitpref'] + sys.argv[1:]; runpy.run_module('gaitpref.cli.main', run_name='__main__')")
    args = study_args(tmp_path, "plain")[len(CLI):]  # the study's own arguments
    proc = subprocess.run([sys.executable, "-c", blocked, "study", *args, "--ray"], capture_output=True,
                          text=True, timeout=120, env=ray_env())
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--ray needs Ray" in lines[0] and "gaitpref[ray]" in lines[0], lines
    # the default path imports no Ray: the modules, and the executor a run without --ray makes
    proc = subprocess.run([sys.executable, "-c", "import sys; sys.modules['ray'] = None\n"
                           "import gaitpref.cli.study, gaitpref.cli.serve, gaitpref.study.runner, "
                           "gaitpref.app.server\nfrom gaitpref.executor import make_executor\n"
                           "make_executor(None, None).close(); print(type(make_executor()).__name__)"],
                          capture_output=True, text=True, timeout=120, env=ray_env())
    assert proc.returncode == 0 and proc.stdout.strip() == "Executor", proc.stderr
    proc = subprocess.run([sys.executable, "-c", blocked, "serve", "--ray", "--port", "0"],
                          capture_output=True, text=True, timeout=120, env=ray_env())
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--ray needs Ray" in proc.stderr
