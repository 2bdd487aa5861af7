"""`gaitpref serve --workers N` and `--ray ADDRESS`: several sessions simulate at once, the
bounded queue still answers 503 when every worker is busy and the queue is full, and a
worker killed under a request fails that request with 503 while the next one succeeds and
nothing acknowledged is lost. The real server on loopback (tests/app/app_server.py)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import httpx

from app_server import Server
from ray_nodes import busiest, children, cmdline, kill_a_running_unit, ray_env

NDJSON = {"Accept": "application/x-ndjson"}


def acknowledged(c: httpx.Client) -> tuple[str, dict]:
    """A session ranked and learned: what the server has acknowledged."""
    s = c.post("/api/sessions", json={"description": "a calm dog", "n": 2})
    assert s.status_code == 201, s.text
    ids = [x["id"] for x in s.json()["candidates"]]
    r = c.post(f"/api/sessions/{s.json()['session_id']}/ranking", json={"order": [[ids[1]], [ids[0]]]})
    assert r.status_code == 200, r.text
    return s.json()["session_id"], r.json()


def still_there(c: httpx.Client, session_id: str, learned: dict) -> None:
    history = c.get(f"/api/sessions/{session_id}").json()
    assert history["result"]["omega"] == learned["omega"]
    assert history["rounds"][0]["ranking"] is not None


def stream(url: str, body: dict, log: list, name: str, on_preview=None) -> int:
    """POST /api/sessions streamed; (time, name, event) for each line into `log`; the status."""
    with httpx.Client(base_url=url, timeout=300) as c:
        with c.stream("POST", "/api/sessions", json=body, headers=NDJSON) as r:
            if r.status_code != 201:
                log.append((time.monotonic(), name, {"event": "refused", "status": r.status_code,
                                                      "headers": dict(r.headers),
                                                      "body": json.loads(r.read())}))
                return r.status_code
            for line in r.iter_lines():
                if line.strip():
                    event = json.loads(line)
                    log.append((time.monotonic(), name, event))
                    if event["event"] == "preview" and on_preview:
                        on_preview()
            return r.status_code


def lost_request(url: str, kill) -> dict:
    """A streamed request (9 candidates: seconds of simulation after their first 2 s) during
    which `kill()`, called at the preview, ends the worker running it; its last event."""
    log: list = []
    stream(url, {"description": "a dog that gets lost", "n": 9}, log, "lost", on_preview=kill)
    kinds = [e["event"] for _, _, e in log]
    assert "preview" in kinds and "done" not in kinds, kinds
    return log[-1][2]


def test_two_workers_run_two_sessions_at_once_and_a_killed_one_fails_only_its_request(
        tmp_path, two_nodes_starting):  # (the next test's cluster starts meanwhile)
    # --max-queue 1: the two workers' requests and none waiting
    srv = Server(tmp_path / "data", extra=["--workers", "2", "--max-queue", "1", "--seconds", "6"]).start()
    try:
        assert "simulating on 2 worker processes on this machine" in srv.log.read_text()
        workers = [p for p in children(srv.proc.pid) if "spawn_main" in cmdline(p)]
        assert len(workers) == 2, [cmdline(p) for p in children(srv.proc.pid)]
        with srv.client() as c:
            session_id, learned = acknowledged(c)

        # three at once: two simulate side by side (both play their first seconds before
        # either is done: one lock would finish one before the other began), one is told 503
        log: list = []
        threads = [threading.Thread(target=stream, args=(srv.url, {"description": f"a dog {i}", "n": 3},
                                                           log, i)) for i in range(3)]
        for t in threads:
            t.start()
        health = []
        while any(t.is_alive() for t in threads):
            t0 = time.monotonic()
            assert httpx.get(srv.url + "/api/health", timeout=10).status_code == 200
            health.append(time.monotonic() - t0)
            time.sleep(0.1)
        for t in threads:
            t.join()
        refused = [e for _, _, e in log if e["event"] == "refused"]
        assert len(refused) == 1 and refused[0]["status"] == 503, log
        assert int(refused[0]["headers"]["retry-after"]) >= 1 and "busy" in refused[0]["body"]["error"]
        previews = [t for t, _, e in log if e["event"] == "preview"]
        dones = [t for t, _, e in log if e["event"] == "done"]
        assert len(previews) == 2 and len(dones) == 2 and max(previews) < min(dones), log
        assert not [e for _, _, e in log if e.get("stage") == "waiting"]
        assert max(health) < 3.0, health  # health never waits for a worker

        def kill() -> None:
            os.kill(busiest(workers), signal.SIGKILL)

        lost_cleanly_then_served(srv, kill, session_id, learned, "died while it ran this")
    finally:
        srv.stop()


def lost_cleanly_then_served(srv, kill, session_id, learned, says: str) -> None:
    """The request whose worker `kill` ends fails with a 503 that says so and asks for it again;
    the next request succeeds, and the acknowledged session and result are still there."""
    last = lost_request(srv.url, kill)
    assert last["event"] == "error" and last["status"] == 503, last
    assert says in last["error"] and "send it again" in last["error"], last["error"]
    with srv.client() as c:
        again = c.post("/api/sessions", json={"description": "a dog that gets lost", "n": 9})
        assert again.status_code == 201, again.text
        still_there(c, session_id, learned)


def test_serve_on_a_two_node_ray_cluster_fails_a_request_whose_worker_died(tmp_path, two_nodes):
    env = {k: v for k, v in ray_env().items() if k.startswith("RAY_")}
    srv = Server(tmp_path / "data", extra=["--ray", two_nodes.address, "--seconds", "6"], env=env).start()
    try:
        assert (f"simulating on the Ray cluster at {two_nodes.address}: 2 CPUs on 2 nodes"
                in srv.log.read_text())
        with srv.client() as c:
            session_id, learned = acknowledged(c)
        def kill() -> None:
            time.sleep(0.3)  # the preview's task has handed its worker back; the whole one runs
            kill_a_running_unit(two_nodes.pgids, timeout=30)

        lost_cleanly_then_served(srv, kill, session_id, learned, "a Ray worker died while it ran this")
    finally:
        srv.stop()
