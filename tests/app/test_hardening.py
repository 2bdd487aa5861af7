"""The server's defences against what a browser on another site, or a careless or hostile
client, can send it; each against the real server on loopback."""

from __future__ import annotations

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
