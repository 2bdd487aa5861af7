"""The server's defences against what a browser on another site, or a careless or hostile
client, can send it; each against the real server on loopback."""

from __future__ import annotations

import time

import httpx
import pytest

from app_server import Server


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "127.0.0.1.evil.example",
                                  "localhost.evil.example:80", ""])
def test_foreign_host_header_is_refused(server, host):
    """DNS rebinding: a page on evil.example whose name now resolves to 127.0.0.1 reaches the
    server with Host: evil.example. A loopback server answers only to loopback names."""
    for path in ("/api/behaviours", "/", "/api/health"):
        r = httpx.get(server.url + path, headers={"Host": host}, timeout=30)
        assert r.status_code == 400, (path, host, r.text[:200])
        assert "Host" in r.json()["error"]


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "[::1]", "LOCALHOST"])
def test_loopback_host_headers_are_served(server, host):
    r = httpx.get(server.url + "/api/health", headers={"Host": f"{host}:{server.port}"}, timeout=30)
    assert r.status_code == 200, r.text


@pytest.mark.parametrize("ctype", [None, "text/plain", "text/plain; charset=utf-8",
                                   "application/x-www-form-urlencoded",
                                   "multipart/form-data; boundary=xyz"])
def test_posts_must_say_json(client, ctype):
    """A cross-site page may POST text/plain, form or multipart bodies without a CORS
    preflight (a "simple" request); JSON is the only body the API takes."""
    headers = {} if ctype is None else {"content-type": ctype}
    body = b'{"description": "a dog", "n": 2}'
    for path in ("/api/sessions", "/api/behaviours", "/api/sessions/0123/refine"):
        r = client.post(path, content=body, headers=headers)
        assert r.status_code == 415, (path, ctype, r.text[:200])
        assert "application/json" in r.json()["error"]


@pytest.mark.parametrize("ctype", ["application/json", "application/json; charset=utf-8",
                                   "Application/JSON"])
def test_json_content_types_are_taken(client, ctype):
    r = client.post("/api/sessions", content=b'{"description": "a calm dog", "n": 2}',
                    headers={"content-type": ctype})
    assert r.status_code == 201, r.text


def test_serving_beyond_loopback_warns(tmp_path):
    srv = Server(tmp_path / "data", extra=["--host", "0.0.0.0"]).start()
    try:
        # no Host allow-list then (the names it is reached by are not known), but a warning
        assert httpx.get(srv.url + "/api/health", headers={"Host": "pupper.lan"},
                         timeout=30).status_code == 200
    finally:
        srv.stop()
    log = srv.log.read_text()
    warnings = [line for line in log.splitlines() if "warning" in line and "0.0.0.0" in line]
    assert warnings, log
    assert "loopback" in warnings[0]


def _log_after(server, offset: int) -> str:
    return server.log.read_bytes()[offset:].decode("utf-8", "replace")


def _rollout_dirs(server) -> set[str]:
    return {p.name for p in (server.data_dir / "rollouts").iterdir()}


def test_lone_surrogates_are_refused_before_any_work(server, client):
    """JSON may escape half a UTF-16 pair ("\\ud800"); Python decodes it to a str that SQLite,
    the tokenizer and every encoder refuse. Each text field says so with a 400, before any
    simulation (the random backend once ran 6 s of rollouts first and left them behind)."""
    offset = server.log.stat().st_size
    before = _rollout_dirs(server)
    session = client.post("/api/sessions", json={"description": "a tidy dog", "n": 2}).json()
    sid, ids = session["session_id"], [c["id"] for c in session["candidates"]]
    client.post(f"/api/sessions/{sid}/ranking", json={"order": [[ids[0]], [ids[1]]]})
    trial = client.post("/api/study/trials", json={"description": "a tidy dog"}).json()
    made = _rollout_dirs(server)
    bodies = [
        ("/api/sessions", '{"description": "dog \\ud800", "n": 2}'),
        ("/api/sessions", '{"description": "dog \\ud800", "n": 2, "backend": "random"}'),
        ("/api/sessions", '{"description": "\\udfff a dog", "backend": "offline"}'),
        ("/api/behaviours", '{"name": "dog \\udc00", "session_id": "%s"}' % sid),
        ("/api/study/trials", '{"participant": "p\\ud800", "description": "a dog"}'),
        ("/api/study/trials", '{"description": "a dog \\ud800"}'),
        (f"/api/study/trials/{trial['trial_id']}/feedback", '{"text": "slower \\ud83d"}'),
    ]
    for path, body in bodies:
        t0 = time.monotonic()
        r = client.post(path, content=body.encode(), headers={"content-type": "application/json"})
        assert r.status_code == 400, (path, body, r.text)
        assert "surrogate" in r.json()["error"], r.text
        assert time.monotonic() - t0 < 3, "validated only after the work"
    # an id with a surrogate is just not a candidate
    r = client.post(f"/api/sessions/{sid}/ranking", content=b'{"order": [["\\ud800"], ["c1"]]}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 400 and "not a candidate" in r.json()["error"]
    assert _rollout_dirs(server) == made and before <= made
    log = _log_after(server, offset)
    assert "Traceback" not in log and "internal error" not in log, log[-2000:]


@pytest.mark.parametrize("body", [b"[" * 20000 + b"]" * 20000,
                                  b'{"description": ' + b"[" * 20000 + b"]" * 20000 + b"}",
                                  b'{"order": ' + b'{"a":' * 8000 + b"1" + b"}" * 8000 + b"}"])
def test_deep_nesting_is_a_clean_400(server, client, body):
    offset = server.log.stat().st_size
    for path in ("/api/sessions", "/api/sessions/0123/ranking"):
        r = client.post(path, content=body, headers={"content-type": "application/json"})
        assert r.status_code == 400, r.text[:300]
        assert "nested too deeply" in r.json()["error"]
    log = _log_after(server, offset)
    assert "Traceback" not in log and "RecursionError" not in log, log[-2000:]
