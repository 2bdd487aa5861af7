"""Real Ray clusters on this machine for the executor's tests (gaitpref.executor), and the
processes they run (a module of its own: every test folder's conftest is named conftest).

`two_nodes`: a head (127.0.0.2) and a second node (127.0.0.3), each started with `ray start`
and one CPU, so two units at once run one on each node. Both stay on loopback: Ray swaps
127.0.0.1 (only that, and localhost) for the machine's outward address, other loopback
addresses it takes as given. Each `ray start` runs in a session of its own, and everything it
starts (GCS, raylet, workers) keeps that process group, so teardown ends exactly this
cluster's processes (`ray stop` would end every Ray process on the machine), also when a test
fails. Ray (2.61) runs its clusters with token authentication and `ray start --head` will not
make a token for a cluster of several nodes, so the nodes and every client of the tests share
one made here (RAY_AUTH_TOKEN_PATH), not whatever ~/.ray/auth_token holds (on a fresh machine,
nothing until some local `ray.init` writes one: the suite's order decided whether it
existed)."""

from __future__ import annotations

import atexit
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RAY = str(Path(sys.executable).parent / "ray")
UNIT_TITLE = "ray::gaitpref_unit"  # a Ray worker's process title while it runs one of our units
AUTH_TOKEN = Path(tempfile.mkdtemp(prefix="rtok", dir="/tmp")) / "auth_token"
AUTH_TOKEN.write_text(secrets.token_hex(32))  # the form `ray get-auth-token --generate` writes
atexit.register(shutil.rmtree, AUTH_TOKEN.parent, True)


def ray_env() -> dict[str, str]:
    env = dict(os.environ)
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    env["RAY_AUTH_TOKEN_PATH"] = str(AUTH_TOKEN)
    env.setdefault("MUJOCO_GL", "egl")
    return env


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def end_groups(roots, grace: float = 3.0) -> None:
    """SIGTERM the processes of `roots` (see family), then SIGKILL what is left after
    `grace` seconds."""
    roots = list(roots)
    for sig, wait_s in ((signal.SIGTERM, grace), (signal.SIGKILL, 5.0)):
        for pid in family(roots):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait_s
        while family(roots) and time.monotonic() < deadline:
            time.sleep(0.2)
        if not family(roots):
            return


def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()  # fields after the command name


def _table() -> dict[int, tuple[int, int]]:
    """pid -> (ppid, pgid) of every live (not zombie) process."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            fields = _stat(int(entry))
            if fields and fields[0] != "Z":
                out[int(entry)] = (int(fields[1]), int(fields[2]))
    return out


def family(roots) -> list[int]:
    """Live processes of the process groups `roots`, or descended from one of their members (a
    process that set up a group of its own is still a descendant). By group, not by pid: a
    group's number is not reused while any of its processes lives, a dead pid may be."""
    table, roots = _table(), set(roots)

    def ours(pid: int) -> bool:
        for _ in range(64):
            if pid not in table:
                return False
            ppid, pgid = table[pid]
            if pgid in roots:
                return True
            pid = ppid
        return False

    return [pid for pid in table if ours(pid)]


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
    except OSError:
        return ""


def cpu_ticks(pid: int) -> int:
    fields = _stat(pid)
    return int(fields[11]) + int(fields[12]) if fields else -1


def running_units(pgids) -> list[int]:
    """Ray workers of these process groups that are running a unit now."""
    return [pid for pid in family(pgids) if cmdline(pid) == UNIT_TITLE]


def kill_a_running_unit(pgids, timeout: float = 120.0) -> int:
    """SIGKILL the first Ray worker found running a unit; its pid."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in running_units(pgids):
            os.kill(pid, signal.SIGKILL)
            return pid
        time.sleep(0.05)
    raise AssertionError(f"no Ray worker ran a unit within {timeout} s")


class TwoNodes:
    def __init__(self) -> None:
        self.temp = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))  # Ray's socket paths are short
        self.port = free_port("127.0.0.2")
        self.address = f"127.0.0.2:{self.port}"
        self.pgids: list[int] = []

    def _start(self, *args: str) -> None:
        log = open(self.temp / f"start-{len(self.pgids)}.log", "wb")
        proc = subprocess.Popen([RAY, "start", *args, "--num-cpus", "1",
                                 "--object-store-memory", str(100 << 20), "--temp-dir", str(self.temp)],
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=ray_env(), start_new_session=True)
        self.pgids.append(proc.pid)
        rc = proc.wait(timeout=180)
        log.close()
        if rc != 0:
            raise RuntimeError(f"ray start {' '.join(args)} failed:\n"
                               + (self.temp / f"start-{len(self.pgids) - 1}.log").read_text()[-3000:])

    def start(self) -> "TwoNodes":
        self._start("--head", "--node-ip-address", "127.0.0.2", "--port", str(self.port),
                    "--include-dashboard", "false", "--disable-usage-stats", "--include-log-monitor", "false")
        self._start("--address", self.address, "--node-ip-address", "127.0.0.3", "--include-log-monitor", "false")
        return self

    def stop(self) -> None:
        end_groups(self.pgids)
        shutil.rmtree(self.temp, ignore_errors=True)


def children(pid: int) -> list[int]:
    return [p for p, (ppid, _) in _table().items() if ppid == pid]


def busiest(pids: list[int], window: float = 0.3) -> int:
    """The one of `pids` that used the most CPU over `window` seconds."""
    before = {p: cpu_ticks(p) for p in pids}
    time.sleep(window)
    return max(pids, key=lambda p: cpu_ticks(p) - before[p])
