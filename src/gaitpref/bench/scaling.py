"""`gaitpref bench scaling`: simulation work on more workers (gaitpref.executor), on this machine.

Study: one study (the paper's tasks, default methods, n 4, --seeds seeds, --seconds rollouts,
no rollout cache, so every run simulates everything) run by each executor in turn: this process
(`--jobs 1`, today's default), 2 processes (`--jobs 2`), and local Ray clusters of 1 and 2 CPUs
(`--ray --jobs 1|2`). For each: cells per second over the run (workers' start-up included, the
cluster's own start-up not: it is printed apart), and every run's results.csv is checked to be
the same cells as the first. Ray's overhead per cell is (Ray 1 CPU's time - this process's time)
/ cells: what a task costs beyond the simulation itself, with one worker each.

App: --sessions people at once against `gaitpref serve` with the one compute lock (the default)
and with `--workers 2`, each describing a behaviour (streamed as the page does), then ranking
its candidates: p50 / p95 seconds to the candidates (the whole round answered) and to the
learned result. --max-queue is raised to --sessions so nobody is told 503: the figures are
waiting, not refusals.

Last line: key=value for every figure. Measure on a quiet machine: other load shows up in full.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import threading
import time
from pathlib import Path

from gaitpref.bench.app import DESCRIPTIONS, load_line, running_server, streamed
from gaitpref.task.envelope import ROLLOUT_SECONDS

STUDY_EXECUTORS = (("here", None, 1), ("jobs2", None, 2), ("ray1", "local", 1), ("ray2", "local", 2))


def _percentile(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def bench_study(seeds: int, seconds: float, which: tuple[str, ...]) -> dict[str, float]:
    from gaitpref.executor import make_executor
    from gaitpref.study.runner import StudyConfig, run_study
    from gaitpref.study.tasks import load_tasks

    tasks = load_tasks("paper")
    figures: dict[str, float] = {}
    reference = None
    with tempfile.TemporaryDirectory(prefix="gaitpref-bench-scaling-") as tmp:
        for name, ray, workers in STUDY_EXECUTORS:
            if name not in which:
                continue
            config = StudyConfig(n_values=(4,), seeds=seeds, seconds=seconds)
            t0 = time.perf_counter()
            with make_executor(ray, workers) as executor:
                ready_s = time.perf_counter() - t0
                t1 = time.perf_counter()
                rows = run_study(tasks, config, Path(tmp) / name, progress=False, executor=executor)
                run_s = time.perf_counter() - t1
            cells = {(r["task"], r["method"], r["n"], r["seed"]): r
                     for r in csv.DictReader((Path(tmp) / name / "results.csv").open())}
            if reference is None:
                reference = cells
            elif cells != reference:
                raise RuntimeError(f"{name}: results.csv differs from {STUDY_EXECUTORS[0][0]}'s")
            figures[f"study_{name}_cells_per_s"] = len(rows) / run_s
            print(f"study on {executor.describe()}: {len(rows)} cells in {run_s:.1f} s "
                  f"({len(rows) / run_s:.3f} cells/s; start-up {ready_s:.1f} s)", flush=True)
            figures[f"_cells_{name}"] = len(rows)
            figures[f"_seconds_{name}"] = run_s
    if "here" in which and "ray1" in which:
        figures["ray_overhead_s_per_cell"] = ((figures["_seconds_ray1"] - figures["_seconds_here"])
                                              / figures["_cells_here"])
    return {k: v for k, v in figures.items() if not k.startswith("_")}


def _session(c, i: int, n: int, out: dict[str, list[float]], errors: list[str]) -> None:
    description = DESCRIPTIONS[i % len(DESCRIPTIONS)] + f" ({i})"
    try:
        t0 = time.perf_counter()
        _, data = streamed(c, "/api/sessions", {"description": description, "n": n})
        t1 = time.perf_counter()
        ids = [cand["id"] for cand in data["candidates"]]
        order = [[ids[-1]], ids[1:-1], [ids[0]]] if len(ids) > 2 else [[ids[1]], [ids[0]]]
        t2 = time.perf_counter()
        streamed(c, f"/api/sessions/{data['session_id']}/ranking", {"order": order})
        t3 = time.perf_counter()
    except Exception as exc:  # noqa: BLE001 (counted and printed)
        errors.append(f"session {i}: {exc}")
        return
    out["candidates_s"].append(t1 - t0)
    out["learned_s"].append(t3 - t2)


def bench_app(sessions: int, n: int, seconds: float, which: tuple[str, ...]) -> dict[str, float]:
    import httpx

    figures: dict[str, float] = {}
    setups = (("lock", ()), ("workers2", ("--workers", "2")))
    with tempfile.TemporaryDirectory(prefix="gaitpref-bench-scaling-app-") as tmp:
        for name, extra in setups:
            if name not in which:
                continue
            queue = ("--max-queue", str(max(1, min(32, sessions))))
            with running_server(Path(tmp), seconds, videos=False, extra=(*extra, *queue)) as (c, ready_s):
                out: dict[str, list[float]] = {"candidates_s": [], "learned_s": []}
                errors: list[str] = []
                clients = [httpx.Client(base_url=str(c.base_url), timeout=900) for _ in range(sessions)]
                threads = [threading.Thread(target=_session, args=(clients[i], i, n, out, errors))
                           for i in range(sessions)]
                t0 = time.perf_counter()
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                wall = time.perf_counter() - t0
                for client in clients:
                    client.close()
            for e in errors:
                print(f"app {name}: {e}", file=sys.stderr)
            if not out["candidates_s"]:
                raise RuntimeError(f"app {name}: no session finished")
            for key, values in out.items():
                figures[f"app_{name}_{key}_p50"] = _percentile(values, 0.5)
                figures[f"app_{name}_{key}_p95"] = _percentile(values, 0.95)
            print(f"app, {name} ({' '.join(extra) or 'one compute lock'}; server ready in "
                  f"{ready_s:.1f} s): {sessions} sessions at once, {len(errors)} failed, all done in "
                  f"{wall:.1f} s; to candidates p50 {figures[f'app_{name}_candidates_s_p50']:.1f} s "
                  f"p95 {figures[f'app_{name}_candidates_s_p95']:.1f} s; to the learned result p50 "
                  f"{figures[f'app_{name}_learned_s_p50']:.1f} s p95 "
                  f"{figures[f'app_{name}_learned_s_p95']:.1f} s", flush=True)
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gaitpref bench scaling", description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=2, help="study seeds (default 2: 10 groups, 50 cells)")
    parser.add_argument("--seconds", type=float, default=ROLLOUT_SECONDS, help="rollout length (default %(default)g)")
    parser.add_argument("--sessions", type=int, default=20, help="app sessions at once (default 20)")
    parser.add_argument("-n", type=int, default=4, help="candidates per app round (default 4)")
    parser.add_argument("--only", default=",".join([s for s, _, _ in STUDY_EXECUTORS] + ["lock", "workers2"]),
                        help="which runs: some of here, jobs2, ray1, ray2, lock, workers2 (default all)")
    args = parser.parse_args(argv)
    which = tuple(x.strip() for x in args.only.split(",") if x.strip())
    known = {s for s, _, _ in STUDY_EXECUTORS} | {"lock", "workers2"}
    if set(which) - known:
        parser.error(f"--only: unknown {', '.join(sorted(set(which) - known))}")
    if args.seeds < 1 or args.sessions < 1 or not 2 <= args.n <= 9 or not 1.5 < args.seconds <= 60:
        parser.error("--seeds and --sessions must be at least 1, -n in [2, 9], --seconds in (1.5, 60]")
    print(f"gaitpref bench scaling: {load_line()}", flush=True)
    figures = {}
    try:
        figures.update(bench_study(args.seeds, args.seconds, which))
        figures.update(bench_app(args.sessions, args.n, args.seconds, which))
    except RuntimeError as exc:
        print(f"gaitpref bench scaling: {exc}", file=sys.stderr)
        return 1
    print(f"{load_line()}; figures from a busy machine are not the machine's")
    print(" ".join(f"{k}={v:.3f}" for k, v in figures.items()))
    return 0
