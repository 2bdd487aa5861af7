"""Where simulation work runs: the one seam that the study's cells and the app's rollouts go
through.

A unit of work is a module-level function and its arguments whose result depends on them
alone: the study's group of cells (`gaitpref.study.runner.run_cells`), the app's batch of
omegas rolled out with one spec and seed (`gaitpref.rollout.rollout_unit`). So a result
depends on the unit, never on where or in what order it ran, and every executor gives the
same results.

- `Here()`: this process, one unit at a time: what always ran (no service, nothing to start).
- `Processes(n)`: n worker processes on this machine (`study --jobs N`, `serve --workers N`),
  each its own one-process pool, so a worker that dies takes only the unit it ran with it.
- `RayCluster(address)`: Ray tasks on a cluster: a local one it starts itself (address None)
  or a running one it joins (`ray start` on each machine; the command runs on one of them).

Two ways in: `map_unordered(fn, items)` (the study: every item run, results as they arrive; a
unit whose worker died runs again, so each result comes once) and `slot()` (the app: a worker
held for one request, `slot.run(fn, *args)`; a worker lost under it raises WorkerLost).
"""

from __future__ import annotations

import collections
import ipaddress
import multiprocessing
import os
import pickle
import queue
import socket
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

from gaitpref.errors import ClusterError, WorkerLost

RETRIES = 3  # a unit whose worker died this often stops the run: the unit kills it, not bad luck
LOCAL = "local"  # `--ray` with no address: a local cluster the command starts itself
LOCAL_OBJECT_STORE = 256 << 20  # bytes: a study group's new rollouts are ~10 MB, the app's ~3 MB

Items = Sequence[tuple]


def configure_worker(threads: int) -> None:
    """A worker process's thread counts: `threads` torch and MuJoCo threads (a worker per
    core: more threads than cores only thrash)."""
    import torch

    torch.set_num_threads(threads)
    os.environ["GAITPREF_SIM_THREADS"] = str(threads)


def _process_worker(threads: int, parent: int) -> None:
    """Processes' worker set-up: its threads, and an end when its parent has gone (a server
    killed with SIGKILL runs no shutdown; an idle worker would wait for work for ever)."""
    configure_worker(threads)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, name="gaitpref-parent-watch", daemon=True).start()


class Executor:
    """What every executor offers (Here is the plain case)."""

    slots = 1  # units that may run at once

    def __init__(self) -> None:
        self.lost = 0  # workers that died under a unit
        self.rerun: list[int] = []  # map_unordered items that ran again after a death
        self.where: collections.Counter = collections.Counter()  # Ray: node id -> units run
        # compute that runs in this process (the app's fits) holds it; Here's slot is this very
        # lock, so there a fit and a simulation take turns, as they always did
        self.local_lock = threading.Lock()

    def describe(self) -> str:
        return "this process"

    def map_unordered(self, fn: Callable, items: Items) -> Iterator[tuple[int, Any]]:
        """(index, fn(*items[index])) for every item, in the order they finish."""
        for index, args in enumerate(items):
            yield index, fn(*args)

    @contextmanager
    def slot(self) -> Iterator["Executor"]:
        """A worker for one request's units (`.run(fn, *args)`), waited for while all are busy."""
        with self.local_lock:
            yield self

    def run(self, fn: Callable, *args) -> Any:
        return fn(*args)

    def busy(self) -> bool:
        """Whether every worker is taken now (a new slot would wait)."""
        return self.local_lock.locked()

    def warm_up(self, fn: Callable, *args) -> None:
        """Run fn(*args) once on every worker, so that each one's first real unit runs warm
        (here: nothing, the caller's own process is the worker and warms itself)."""

    def close(self) -> None:
        pass

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _again(self, index: int, why: str) -> None:
        """Book a unit whose worker died for another run, or stop if it keeps happening."""
        self.lost += 1
        if self.rerun.count(index) >= RETRIES - 1:
            raise ClusterError(f"a unit of work lost its worker {RETRIES} times ({why}); stopped "
                               "(what finished is kept)")
        self.rerun.append(index)


Here = Executor


class Processes(Executor):
    """n worker processes on this machine, started fresh (spawn: a forked copy of a server's
    threads and torch pools can deadlock), each with a core's share of threads."""

    def __init__(self, n: int, threads: int | None = None) -> None:
        super().__init__()
        if n < 1:
            raise ClusterError(f"the number of worker processes must be at least 1, got {n}")
        self.slots = n
        self.threads = threads or max(1, (os.cpu_count() or 2) // n)
        self._pools = [self._pool() for _ in range(n)]
        self._free: queue.Queue[int] = queue.Queue()
        for i in range(n):
            self._free.put(i)

    def describe(self) -> str:
        return f"{self.slots} worker processes on this machine"

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_process_worker, initargs=(self.threads, os.getpid()))

    def _replace(self, i: int) -> None:
        self._pools[i].shutdown(wait=False, cancel_futures=True)
        self._pools[i] = self._pool()

    def _submit(self, i: int, fn: Callable, args: tuple):
        try:
            return self._pools[i].submit(fn, *args)
        except BrokenProcessPool:  # it died idle, before this unit: nothing of it was lost
            self._replace(i)
            return self._pools[i].submit(fn, *args)

    def _result(self, i: int, future) -> Any:
        try:
            return future.result()
        except BrokenProcessPool:
            self._replace(i)
            raise WorkerLost(f"worker process {i + 1} of {self.slots} died while it ran this") from None

    def map_unordered(self, fn: Callable, items: Items) -> Iterator[tuple[int, Any]]:
        todo = collections.deque(enumerate(items))
        free = list(range(self.slots))
        running: dict = {}  # future -> (pool, item index, args)
        while todo or running:
            while todo and free:
                i = free.pop()
                index, args = todo.popleft()
                running[self._submit(i, fn, args)] = (i, index, args)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                i, index, args = running.pop(future)
                free.append(i)
                try:
                    result = self._result(i, future)
                except WorkerLost as exc:
                    self._again(index, str(exc))
                    todo.appendleft((index, args))
                    continue
                yield index, result

    @contextmanager
    def slot(self) -> Iterator["_Worker"]:
        i = self._free.get()
        try:
            yield _Worker(self, i)
        finally:
            self._free.put(i)

    def busy(self) -> bool:
        return self._free.empty()

    def warm_up(self, fn: Callable, *args) -> None:
        futures = [(i, self._submit(i, fn, args)) for i in range(self.slots)]
        for i, future in futures:
            self._result(i, future)

    def close(self) -> None:
        for pool in self._pools:  # waits for a running unit: a unit takes seconds
            pool.shutdown(wait=True, cancel_futures=True)


class _Worker:
    """One of Processes' workers, held by a slot."""

    def __init__(self, owner: Processes, index: int) -> None:
        self.owner, self.index = owner, index

    def run(self, fn: Callable, *args) -> Any:
        return self.owner._result(self.index, self.owner._submit(self.index, fn, args))


def local_executor(jobs: int) -> Executor:
    """This machine's: this process for one job, else that many worker processes."""
    return Here() if jobs == 1 else Processes(jobs)


# Ray ------------------------------------------------------------------------------------------


def _ray(local: bool = False):
    """The ray module. local: this process starts a cluster of its own, which Ray is told is
    single-node (its flag for Windows and macOS) so that it stays on 127.0.0.1: else Ray swaps
    127.0.0.1 for the machine's outward address (services.resolve_ip_for_localhost)."""
    if "ray" not in sys.modules:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report sent anywhere
        if local:
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise ClusterError("--ray needs Ray, which this install lacks: install the ray extra "
                           "(pip install 'gaitpref[ray]'; scripts/install --test has it)") from None
    return ray


def check_ray_address(address: str | None, workers: int | None = None) -> None:
    """Ray is installed and, for an address host:port, something answers there: a bad
    `--ray` fails in a second with one line, before any other work (ray.init would wait).
    workers: the number asked for (--jobs, --workers), which sizes a local cluster only."""
    if address not in (None, LOCAL) and workers is not None:
        raise ClusterError(f"--ray {address}: a running cluster has the CPUs it has; the number "
                           "of workers sizes only a local one (--ray alone)")
    _ray(local=address in (None, LOCAL))
    if address in (None, LOCAL, "auto") or address.startswith("ray://"):
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ClusterError(f"--ray {address}: expected HOST:PORT of a cluster's head (its GCS "
                           "port, 6379 by default), 'auto', or nothing for a local cluster")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=3).close()
    except OSError as exc:
        raise ClusterError(f"--ray {address}: no Ray cluster answers there "
                           f"({exc.strerror or exc})") from None


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _lost_errors(ray) -> tuple[type, ...]:
    """Ray's errors for a task whose worker, node or result went away (not the task's own)."""
    names = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError",
             "OwnerDiedError", "OutOfMemoryError", "TaskCancelledError")
    return tuple(getattr(ray.exceptions, n) for n in names if hasattr(ray.exceptions, n))


_configured = False


def _ray_unit(fn: Callable, args: tuple) -> tuple[bytes, str]:
    """A unit on a Ray worker: one thread (a task holds one CPU), the result pickled here and
    unpickled by the caller, so its arrays are ordinary writable copies (Ray hands numpy
    results back as read-only views of its object store)."""
    global _configured
    if not _configured:
        configure_worker(1)
        _configured = True
    import ray

    return pickle.dumps(fn(*args), protocol=5), ray.get_runtime_context().get_node_id()


class RayCluster(Executor):
    """Ray tasks, one CPU each. address None (or "local"): a local cluster started here with
    `cpus` CPUs (default: every core), stopped at close; else the address of a running cluster
    (host:port of its head, or "auto"), which this process joins (it must run on one of the
    cluster's machines)."""

    def __init__(self, address: str | None = None, cpus: int | None = None) -> None:
        super().__init__()
        local = address in (None, LOCAL)
        check_ray_address(address, cpus)
        ray = self._ray = _ray(local)
        self.address = None if local else address
        kwargs: dict = dict(include_dashboard=False, log_to_driver=False, logging_level="WARNING",
                            configure_logging=True)
        if local:  # a new cluster (not one `ray start` left running here), on loopback
            kwargs.update(address="local", num_cpus=cpus or os.cpu_count() or 1,
                          _node_ip_address="127.0.0.1", object_store_memory=LOCAL_OBJECT_STORE)
        else:
            kwargs.update(address=address)
            host = address.rpartition(":")[0].strip("[]")
            if _is_loopback(host):  # a cluster on this machine's loopback: join it as its head
                kwargs.update(_node_ip_address=host)
        try:
            ray.init(**kwargs)
        except Exception as exc:  # noqa: BLE001 (Ray raises many kinds; each is one line here)
            lines = str(exc).strip().splitlines() or [type(exc).__name__]
            where = "start a local Ray cluster" if local else f"join the Ray cluster at {address}"
            raise ClusterError(f"--ray: cannot {where}: {lines[0]}") from None
        resources = ray.cluster_resources()
        self.slots = max(1, int(resources.get("CPU", 1)))
        self.nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        self._lost = _lost_errors(ray)
        # retries are ours (a lost worker is counted and said); SPREAD: every node takes a share
        self._task = ray.remote(_ray_unit).options(num_cpus=1, max_retries=0, name="gaitpref_unit")
        self._spread = ray.remote(_ray_unit).options(num_cpus=1, max_retries=0, name="gaitpref_unit",
                                                     scheduling_strategy="SPREAD")
        self._held = 0
        self._held_lock = threading.Lock()
        self._permits = threading.BoundedSemaphore(self.slots)

    def describe(self) -> str:
        where = "a local Ray cluster" if self.address is None else f"the Ray cluster at {self.address}"
        return (f"{where}: {self.slots} CPU{'s' if self.slots != 1 else ''} on {self.nodes} "
                f"node{'s' if self.nodes != 1 else ''}")

    def _get(self, ref) -> Any:
        """A task's result; WorkerLost if its worker died, the task's own error as it was."""
        ray = self._ray
        try:
            payload, node = ray.get(ref)
        except self._lost as exc:
            raise WorkerLost(f"a Ray worker died while it ran this ({type(exc).__name__})") from None
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, BaseException):
                raise cause from None
            raise
        self.where[node] += 1
        return pickle.loads(payload)

    def map_unordered(self, fn: Callable, items: Items) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        spread = self._spread
        pending = {spread.remote(fn, args): (index, args) for index, args in enumerate(items)}
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    index, args = pending.pop(ref)
                    try:
                        result = self._get(ref)
                    except WorkerLost as exc:
                        self._again(index, str(exc))
                        pending[spread.remote(fn, args)] = (index, args)
                        continue
                    yield index, result
        finally:
            for ref in pending:  # stopped early (an error, ^C): leave no work behind
                ray.cancel(ref, force=True)

    @contextmanager
    def slot(self) -> Iterator["RayCluster"]:
        self._permits.acquire()
        with self._held_lock:
            self._held += 1
        try:
            yield self
        finally:
            with self._held_lock:
                self._held -= 1
            self._permits.release()

    def run(self, fn: Callable, *args) -> Any:
        try:
            return self._get(self._task.remote(fn, args))
        except WorkerLost:
            self.lost += 1
            raise

    def busy(self) -> bool:
        with self._held_lock:
            return self._held >= self.slots

    def warm_up(self, fn: Callable, *args) -> None:
        for ref in [self._spread.remote(fn, args) for _ in range(self.slots)]:
            self._get(ref)
        self.where.clear()

    def close(self) -> None:
        self._ray.shutdown()


def make_executor(ray: str | None = None, workers: int | None = None) -> Executor:
    """`--ray [ADDRESS]` (None: not asked; "local": a local cluster of `workers` CPUs, every
    core if not given) or else `workers` processes on this machine (1 or None: this process)."""
    if ray is None:
        return local_executor(workers or 1)
    return RayCluster(ray, cpus=workers)
