"""A server killed with SIGKILL loses no submitted ranking; restarted on the same data it
fits the rankings whose fit was cut off, serves every session again and goes on from where
it was."""

from __future__ import annotations

import os
import sqlite3
import threading
import time

import httpx

from app_server import Server


def _rankings_in_db(db_path) -> int:
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5)
    try:
        return conn.execute("SELECT COUNT(*) FROM rankings").fetchone()[0]
    finally:
        conn.close()


def _results_of(db_path, session_id) -> int:
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5)
    try:
        return conn.execute("SELECT COUNT(*) FROM results WHERE session_id = ?",
                            (session_id,)).fetchone()[0]
    finally:
        conn.close()


def test_kill_between_ranking_and_refine_then_restart(tmp_path):
    data = tmp_path / "data"
    db = data / "gaitpref.sqlite3"
    srv = Server(data).start()
    try:
        with srv.client() as c:
            # session A: ranked and learned, not yet refined
            first = c.post("/api/sessions", json={"description": "a nervous dog", "n": 3}).json()
            sid = first["session_id"]
            ids = [x["id"] for x in first["candidates"]]
            order = [[ids[1]], [ids[0], ids[2]]]
            learned = c.post(f"/api/sessions/{sid}/ranking", json={"order": order}).json()
            before = c.get(f"/api/sessions/{sid}").json()
            # session B: its ranking is being learned when the server dies
            other = c.post("/api/sessions", json={"description": "a sleepy dog", "n": 3}).json()
        oid = other["session_id"]
        other_ids = [x["id"] for x in other["candidates"]]
        other_order = [[other_ids[2]], [other_ids[0]], [other_ids[1]]]
        n_before = _rankings_in_db(db)

        def post():
            try:
                httpx.post(f"{srv.url}/api/sessions/{oid}/ranking", json={"order": other_order},
                           timeout=60)
            except httpx.HTTPError:
                pass  # the server dies under it

        t = threading.Thread(target=post)
        t.start()
        deadline = time.monotonic() + 60
        while _rankings_in_db(db) == n_before and time.monotonic() < deadline:
            time.sleep(0.002)
        srv.kill()  # SIGKILL the moment B's ranking is committed
        t.join(timeout=60)
        assert _rankings_in_db(db) == n_before + 1
        assert _results_of(db, oid) == 0  # killed between the ranking and its result

        srv = Server(data, port=srv.port).start()
        with srv.client() as c:
            after = c.get(f"/api/sessions/{sid}").json()
            assert after == before
            assert after["rounds"][0]["ranking"] == order
            assert after["result"]["omega"] == learned["omega"]
            assert c.get(learned["video_url"]).status_code == 200
            for cand in after["rounds"][0]["candidates"]:
                assert c.get(cand["video_url"]).status_code == 200
            # refine goes on from the stored result
            r = c.post(f"/api/sessions/{sid}/refine", json={})
            assert r.status_code == 200, r.text
            assert r.json()["round"] == 2
            assert r.json()["candidates"][0]["omega"] == learned["omega_deployed"]

            # B's ranking survived, and the restarted server fitted it before it answered
            h = c.get(f"/api/sessions/{oid}").json()
            assert h["rounds"][0]["ranking"] == other_order
            assert h["rounds"][0]["result"] is not None, "the cut-off fit was not recovered"
            assert h["result"]["round"] == 1
            r = c.post(f"/api/sessions/{oid}/refine", json={})
            assert r.status_code == 200, r.text
            h = c.get(f"/api/sessions/{oid}").json()
            assert h["rounds"][0]["result"] is not None and len(h["rounds"]) == 2
            assert c.get(f"/api/sessions/{sid}").json()["rounds"][0]["ranking"] == order
    finally:
        srv.stop()


def _unfinished(rollouts) -> list[str]:
    """Entries of the rollout directory that are not a whole rollout."""
    out = []
    for entry in os.scandir(rollouts):
        try:
            names = set(os.listdir(entry.path)) if entry.is_dir() else set()
        except FileNotFoundError:  # renamed into place meanwhile
            continue
        whole = {"trajectory.npz", "poses.json", "summary.json"} <= names
        if entry.name.startswith(".") or not whole or any("tmp" in n for n in names):
            out.append(entry.name)
    return out


def test_kill_mid_write_leaves_no_half_rollout(tmp_path):
    data = tmp_path / "data"
    rollouts = data / "rollouts"
    srv = Server(data).start()
    caught: list[str] = []
    try:
        for attempt in range(3):  # catch the server between a rollout's first and last file
            done = threading.Event()

            def post(description=f"a dog in a hurry, take {attempt}"):
                try:
                    httpx.post(f"{srv.url}/api/sessions", json={"description": description, "n": 9},
                               timeout=120)
                except httpx.HTTPError:
                    pass
                done.set()

            t = threading.Thread(target=post)
            t.start()
            while not done.is_set() and not caught:
                caught = _unfinished(rollouts)
            if caught:
                srv.kill()
            t.join(timeout=120)
            if caught:
                break
        assert caught, "never caught a rollout being written"
    finally:
        srv.stop()
    # what an older server leaves too: a half directory and a render's temp file
    legacy = rollouts / ("ab" * 12)
    legacy.mkdir()
    (legacy / "trajectory.npz").write_bytes(b"half")
    (legacy / "video.tmp.mp4").write_bytes(b"half")
    srv = Server(data, port=srv.port).start()
    try:
        assert _unfinished(rollouts) == [], (caught, _unfinished(rollouts))
        assert not legacy.exists()
        with srv.client() as c:  # and it goes on working
            r = c.post("/api/sessions", json={"description": "a dog in a hurry, take 0", "n": 2})
            assert r.status_code == 201, r.text
            assert c.get(r.json()["candidates"][0]["video_url"]).status_code == 200
    finally:
        srv.stop()


def _pending_renders(db_path) -> list[str]:
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5)
    try:
        return [r[0] for r in conn.execute("SELECT rollout FROM renders")]
    finally:
        conn.close()


def test_video_queue_survives_a_restart(tmp_path):
    """Background MP4s are queued in SQLite: a stop with renders pending loses none of them,
    the next start renders the rest."""
    data = tmp_path / "data"
    db = data / "gaitpref.sqlite3"
    srv = Server(data, videos=True).start()
    try:
        with srv.client() as c:
            r = c.post("/api/sessions", json={"description": "a dog showing off", "n": 4})
            assert r.status_code == 201, r.text
        srv.kill()
    finally:
        srv.stop()
    digests = [cand["rollout"] for cand in r.json()["candidates"]]
    videos = [data / "rollouts" / d / "video.mp4" for d in digests]
    pending = _pending_renders(db)
    assert pending and set(pending) <= set(digests), pending
    assert not all(v.exists() for v in videos)
    srv = Server(data, port=srv.port, videos=True).start()
    try:
        # a wait limit, not a speed target: the loop ends as soon as the renders are done
        # (seconds on an idle machine); 180 s ran out with the CPUs shared three ways
        deadline = time.monotonic() + 600
        while (_pending_renders(db) or not all(v.exists() for v in videos)) \
                and time.monotonic() < deadline:
            time.sleep(0.5)
        assert all(v.exists() and v.stat().st_size > 1000 for v in videos), _pending_renders(db)
        assert _pending_renders(db) == []
    finally:
        srv.stop()


def _mode(path) -> int:
    return os.stat(path).st_mode & 0o777


def test_database_files_are_private(server, client, tmp_path):
    """Participant names and descriptions: the database and its -wal and -shm are 0600, for a
    new database and for one an older version left 0644."""
    client.post("/api/sessions", json={"description": "a private dog", "n": 2})
    db = server.data_dir / "gaitpref.sqlite3"
    for path in (db, f"{db}-wal", f"{db}-shm"):
        assert _mode(path) == 0o600, (path, oct(_mode(path)))
    old = tmp_path / "old.sqlite3"
    conn = sqlite3.connect(old)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    os.chmod(old, 0o644)
    srv = Server(tmp_path / "data", extra=["--db", str(old)]).start()
    try:
        with srv.client() as c:
            assert c.post("/api/sessions", json={"description": "a dog", "n": 2}).status_code == 201
        for path in (old, f"{old}-wal", f"{old}-shm"):
            assert _mode(path) == 0o600, (path, oct(_mode(path)))
    finally:
        srv.stop()


def test_kill_before_a_new_sessions_first_round_then_restart(tmp_path):
    """A session is stored from its first streamed line; a server killed before its
    candidates exist makes them at its next start, so the page's link to it still works."""
    import json

    data = tmp_path / "data"
    srv = Server(data).start()
    try:
        with srv.client() as c, c.stream("POST", "/api/sessions", json={"description": "a calm dog", "n": 2},
                                         headers={"Accept": "application/x-ndjson"}) as r:
            first = json.loads(next(r.iter_lines()))
            assert first["event"] == "session"
            srv.kill()  # before the candidates are stored
        sid = first["session_id"]
        srv = Server(data, port=srv.port).start()
        with srv.client() as c:
            h = c.get(f"/api/sessions/{sid}").json()
        assert h["description"] == "a calm dog" and len(h["rounds"]) == 1
        assert len(h["rounds"][0]["candidates"]) == 2 and h["working"] is None
    finally:
        srv.stop()
