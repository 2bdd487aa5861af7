"""The server's defences against what a browser on another site, or a careless or hostile
client, can send it; each against the real server on loopback."""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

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


def _rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def _connect(server) -> socket.socket:
    return socket.create_connection(("127.0.0.1", server.port), timeout=30)


def _status(raw: bytes) -> int:
    return int(raw.split(b" ", 2)[1]) if raw.startswith(b"HTTP/1.1 ") else 0


def test_huge_chunked_body_is_refused_early(server):
    """300 MB sent chunked (no Content-Length to refuse it by): the server reads up to its
    64 KB limit, answers 413 and closes; it neither buffers the body nor drains it."""
    rss_before = _rss_mb(server.proc.pid)
    s = _connect(server)
    s.sendall(b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
              b"Transfer-Encoding: chunked\r\n\r\n")
    piece = 1 << 16
    chunk = b"%x\r\n" % piece + b"x" * piece + b"\r\n"
    sent, total, peak = 0, 300 << 20, rss_before
    s.settimeout(5)  # a server that stops reading without answering blocks sendall
    while sent < total:
        readable, _, _ = select.select([s], [], [], 0)
        if readable:
            break
        try:
            s.sendall(chunk)
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            break
        sent += piece
        if sent % (8 << 20) == 0:
            peak = max(peak, _rss_mb(server.proc.pid))
    s.settimeout(10)
    raw, closed = b"", False
    try:
        while not closed:
            data = s.recv(4096)
            raw += data
            closed = not data
    except ConnectionResetError:
        closed = True
    except TimeoutError:
        pass
    s.close()
    peak = max(peak, _rss_mb(server.proc.pid))
    assert _status(raw) == 413, raw[:300]
    assert b"limit" in raw
    assert closed, "the connection was left open to take the rest of the body"
    assert sent < 64 << 20, f"the server went on reading: {sent >> 20} MB sent"
    assert peak - rss_before < 64, f"RSS {rss_before:.0f} -> {peak:.0f} MB"
    assert httpx.get(server.url + "/api/health", timeout=30).status_code == 200


def test_client_leaving_mid_body_logs_nothing(server):
    offset = server.log.stat().st_size
    for _ in range(3):
        s = _connect(server)
        s.sendall(b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json"
                  b"\r\nContent-Length: 5000\r\n\r\n" + b'{"description": "a do')
        time.sleep(0.2)
        s.close()
    time.sleep(1.0)
    assert httpx.get(server.url + "/api/health", timeout=30).status_code == 200
    log = _log_after(server, offset)
    assert "Traceback" not in log and "Exception" not in log and "ERROR" not in log, log[-2000:]


REQUEST_TIMEOUT = 10  # seconds: gaitpref.app.guard.REQUEST_TIMEOUT
KEEP_ALIVE = 5  # seconds: uvicorn's timeout_keep_alive, as serve sets it


def _held_open(server, first: bytes, drip: bytes, limit: float) -> float:
    """Seconds until the server closes a connection that sent `first` and then one `drip`
    every 0.5 s (nothing, for b""); `limit` if it is still open then."""
    s = _connect(server)
    t0 = time.monotonic()
    try:
        if first:
            s.sendall(first)
        while time.monotonic() - t0 < limit:
            readable, _, _ = select.select([s], [], [], 0.5)
            if readable:
                while s.recv(65536):  # a response (e.g. 408) then the close
                    pass
                return time.monotonic() - t0
            if drip:
                s.sendall(drip)
    except (BrokenPipeError, ConnectionResetError):
        return time.monotonic() - t0
    finally:
        s.close()
    return limit


def test_idle_and_trickling_connections_are_closed(server):
    limit = REQUEST_TIMEOUT + 10
    cases = {
        "idle": (b"", b""),
        "trickled head": (b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n", b"X-Slow: 1\r\n"),
        "trickled body": (b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                          b"application/json\r\nContent-Length: 4000\r\n\r\n", b" "),
        "kept alive": (b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", b""),
    }
    with ThreadPoolExecutor(len(cases)) as pool:
        futures = {name: pool.submit(_held_open, server, first, drip, limit)
                   for name, (first, drip) in cases.items()}
        held = {name: f.result() for name, f in futures.items()}
    print("seconds each connection was held:", {k: round(v, 1) for k, v in held.items()})
    # "kept alive" got its response at once, then uvicorn's keep-alive closed it
    assert KEEP_ALIVE - 1 < held["kept alive"] < KEEP_ALIVE + 3, held
    for name in ("idle", "trickled head", "trickled body"):
        assert 1 < held[name] < REQUEST_TIMEOUT + 3, held
    assert httpx.get(server.url + "/api/health", timeout=30).status_code == 200


KEY = "sk-test-0123456789abcdefSECRETKEY"
PASSWORD = "hunter2pass"


class _EchoingLLM(BaseHTTPRequestHandler):
    """An OpenAI-compatible server that refuses every request and echoes what it was sent,
    headers included (some proxies and servers do)."""

    status = 400
    body: bytes | None = None  # sent as it is (with a 200: an answer off the protocol)
    seen: list[str] = []  # the headers of each request

    def do_POST(self):
        self.rfile.read(int(self.headers.get("content-length") or 0))
        echo = "; ".join(f"{k}: {v}" for k, v in self.headers.items())
        type(self).seen.append(echo)
        body = type(self).body or json.dumps(
            {"error": {"message": f"bad request to {self.path}, headers {echo}",
                       "type": "invalid_request_error"}}).encode()
        self.send_response(type(self).status)
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture()
def echoing_llm():
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _EchoingLLM)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield httpd
    httpd.shutdown()
    httpd.server_close()


def test_an_llm_error_never_puts_credentials_in_the_502(tmp_path, echoing_llm):
    port = echoing_llm.server_address[1]
    env = {"OPENAI_API_KEY": KEY, "GAITPREF_LLM_CACHE": "off", "GAITPREF_LLM_MAX_RETRIES": "0",
           "GAITPREF_LLM_BASE_URL": f"http://127.0.0.1:{port}/v1"}
    srv = Server(tmp_path / "data", extra=["--backend", "openai"], env=env).start()
    try:
        with srv.client() as c:
            for status in (400, 401):  # a refused request, a refused key
                _EchoingLLM.status = status
                r = c.post("/api/sessions", json={"description": "a happy dog", "n": 2})
                assert r.status_code == 502, r.text
                message = r.json()["error"]
                assert "language backend" in message
                for secret in (KEY, KEY[:12], "Bearer", "uthorization"):
                    assert secret not in r.text, (secret, r.text)
            # a 200 that is not JSON, and one of the wrong shape: 502, no traceback
            for status, body in ((200, b"<html>gateway</html>"), (200, b'{"choices": "none"}')):
                _EchoingLLM.status, _EchoingLLM.body = status, body
                r = c.post("/api/sessions", json={"description": "a calm dog", "n": 2})
                assert r.status_code == 502, r.text
                assert "no usable answer" in r.json()["error"]
    finally:
        _EchoingLLM.status, _EchoingLLM.body = 400, None
        srv.stop()
    log = srv.log.read_text()
    assert "Traceback" not in log and "internal error" not in log, log[-2000:]
    assert KEY not in log and "chat-completions protocol" in log


def test_basic_credentials_in_the_url_are_sent_as_basic_and_never_shown(tmp_path, echoing_llm):
    import base64

    port = echoing_llm.server_address[1]
    basic = base64.b64encode(f"pupper:{PASSWORD}".encode()).decode()
    env = {"GAITPREF_LLM_CACHE": "off", "GAITPREF_LLM_MAX_RETRIES": "0",
           "GAITPREF_LLM_BASE_URL": f"http://pupper:{PASSWORD}@127.0.0.1:{port}/v1"}
    srv = Server(tmp_path / "data", extra=["--backend", "openai"], env=env).start()
    try:
        with srv.client() as c:
            _EchoingLLM.status = 400
            r = c.post("/api/sessions", json={"description": "a happy dog", "n": 2})
            assert r.status_code == 502, r.text
    finally:
        srv.stop()
    assert f"Basic {basic}" in _EchoingLLM.seen[-1]  # what the LLM server was sent
    for text in (r.text, srv.log.read_text()):
        for secret in (basic, PASSWORD, f"pupper:{PASSWORD}"):
            assert secret not in text, (secret, text[-500:])


def test_credentials_in_the_url_beside_a_key_are_refused_at_start(tmp_path):
    env = {**os.environ, "OPENAI_API_KEY": KEY,
           "GAITPREF_LLM_BASE_URL": f"http://pupper:{PASSWORD}@127.0.0.1:9/v1"}
    proc = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "serve", "--port", "0",
                           "--backend", "openai", "--data-dir", str(tmp_path / "data")],
                          capture_output=True, text=True, timeout=120, env=env)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "one Authorization header" in lines[0]
    assert PASSWORD not in proc.stderr and KEY not in proc.stderr


def test_sessions_and_disk_are_capped(tmp_path):
    srv = Server(tmp_path / "a", extra=["--max-sessions", "2"]).start()
    try:
        with srv.client() as c:
            for i in range(2):
                r = c.post("/api/sessions", json={"description": f"dog number {i}", "n": 2})
                assert r.status_code == 201, r.text
            made = len(list((srv.data_dir / "rollouts").iterdir()))
            r = c.post("/api/sessions", json={"description": "one dog too many", "n": 2})
            assert r.status_code == 507, r.text
            assert "2 sessions" in r.json()["error"] and "--max-sessions" in r.json()["error"]
            assert len(list((srv.data_dir / "rollouts").iterdir())) == made  # refused first
    finally:
        srv.stop()
    srv = Server(tmp_path / "b", extra=["--min-free-mb", "100000000"]).start()
    try:
        with srv.client() as c:
            r = c.post("/api/sessions", json={"description": "a dog", "n": 2})
            assert r.status_code == 507, r.text
            assert "free" in r.json()["error"] and "--min-free-mb" in r.json()["error"]
    finally:
        srv.stop()


@pytest.mark.parametrize("kind", ["text", "binary", "directory"])
def test_serve_refuses_a_db_that_is_not_a_database(tmp_path, kind):
    bad = tmp_path / "notes.sqlite3"
    if kind == "directory":
        bad.mkdir()
    else:
        bad.write_bytes(b"# my notes\n" * 50 if kind == "text" else bytes(range(256)) * 8)
        os.chmod(bad, 0o644)
        before = bad.read_bytes()
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "serve", "--port", "0",
                           "--db", str(bad), "--data-dir", str(tmp_path / "data")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(bad) in lines[0] and ("not an SQLite database" in lines[0] or "directory" in lines[0])
    assert time.monotonic() - t0 < 30  # before the models load
    if kind != "directory":  # left as it was
        assert bad.read_bytes() == before and os.stat(bad).st_mode & 0o777 == 0o644


def test_compute_queue_is_bounded_and_reads_stay_quick(tmp_path):
    """Simulations run one at a time; at most --max-queue requests wait for them and the next
    is told 503 with Retry-After, while health and reads, which never wait on the compute,
    stay quick."""
    srv = Server(tmp_path / "data", extra=["--max-queue", "2"]).start()
    try:
        with srv.client() as c:
            first = c.post("/api/sessions", json={"description": "a calm dog", "n": 2}).json()
        sid = first["session_id"]
        stop = threading.Event()
        latencies: dict[str, list[float]] = {"health": [], "session": [], "behaviours": []}

        def read_loop():
            with httpx.Client(base_url=srv.url, timeout=60) as c:
                while not stop.is_set():
                    for name, path in (("health", "/api/health"), ("session", f"/api/sessions/{sid}"),
                                       ("behaviours", "/api/behaviours")):
                        t0 = time.monotonic()
                        assert c.get(path).status_code == 200
                        latencies[name].append(time.monotonic() - t0)
                    time.sleep(0.05)

        def create(i):
            with httpx.Client(base_url=srv.url, timeout=300) as c:
                return c.post("/api/sessions", json={"description": f"a busy dog {i}", "n": 4})

        reader = threading.Thread(target=read_loop)
        reader.start()
        try:
            with ThreadPoolExecutor(6) as pool:
                responses = list(pool.map(create, range(6)))
        finally:
            stop.set()
            reader.join(timeout=60)
        codes = sorted(r.status_code for r in responses)
        assert set(codes) <= {201, 503} and codes.count(201) >= 2 and 503 in codes, codes
        for r in responses:
            if r.status_code == 503:
                assert int(r.headers["retry-after"]) >= 1
                assert "busy" in r.json()["error"]
        for name, values in latencies.items():
            values.sort()
            p95 = values[int(0.95 * (len(values) - 1))]
            print(f"{name}: {len(values)} reads, p95 {p95:.3f} s, max {values[-1]:.3f} s; {codes}")
            assert len(values) >= 5 and p95 < 1.0 and values[-1] < 3.0, (name, p95, values[-5:])
        with srv.client() as c:  # the queue drained: room again
            assert c.post("/api/sessions", json={"description": "a patient dog", "n": 2}).status_code == 201
    finally:
        srv.stop()


# issue 20 ---------------------------------------------------------------------------------------
def _saved_behaviour(client, name: str) -> tuple[str, str]:
    session = client.post("/api/sessions", json={"description": "a tidy dog", "n": 2}).json()
    sid, ids = session["session_id"], [c["id"] for c in session["candidates"]]
    assert client.post(f"/api/sessions/{sid}/ranking", json={"order": [[ids[0]], [ids[1]]]}).status_code == 200
    r = client.post("/api/behaviours", json={"name": name, "session_id": sid})
    assert r.status_code == 201, r.text
    return r.json()["id"], sid


def test_the_two_500s_a_surrogate_key_and_a_non_latin1_export(server, client):
    """A lone surrogate as a behaviour's session key (PATCH, DELETE) could not be encoded for
    the key comparison; a name with letters outside Latin-1 could not be put in the export's
    Content-Disposition. Both were 500s."""
    offset = server.log.stat().st_size
    name = "Хвост 小狗 ünï dog"
    bid, sid = _saved_behaviour(client, name)
    for method, body in (("PATCH", '{"name": "x", "session_id": "\\ud800"}'),
                         ("DELETE", '{"session_id": "\\udfff%s"}' % sid)):
        r = client.request(method, f"/api/behaviours/{bid}", content=body.encode(),
                           headers={"content-type": "application/json"})
        assert r.status_code == 400, (method, r.text)
        assert "session_id" in r.json()["error"] and "surrogate" in r.json()["error"]
    r = client.get(f"/api/behaviours/{bid}/export")
    assert r.status_code == 200, r.text
    disposition = r.headers["content-disposition"]
    assert 'filename="____' in disposition and disposition.isascii()
    from urllib.parse import unquote

    assert unquote(disposition.split("filename*=UTF-8''")[1]) == name + ".json"
    assert r.json()["name"] == name
    assert client.get(f"/api/behaviours/{bid}").json()["name"] == name  # left as it was
    log = _log_after(server, offset)
    assert "Traceback" not in log and "internal error" not in log, log[-2000:]


def test_the_data_directory_is_private_under_umask_000(tmp_path):
    old = os.umask(0)
    try:
        srv = Server(tmp_path / "harness", extra=["--data-dir", str(tmp_path / "private")]).start()
    finally:
        os.umask(old)
    try:
        with srv.client() as c:
            assert c.post("/api/sessions", json={"description": "a private dog", "n": 2}).status_code == 201
    finally:
        srv.stop()
    root = tmp_path / "private"
    paths = [root, *root.rglob("*")]
    assert any(p.suffix == ".json" for p in paths) and any("sqlite" in p.name for p in paths)
    loose = {str(p.relative_to(tmp_path)): oct(p.stat().st_mode & 0o777) for p in paths
             if p.stat().st_mode & 0o077}
    assert not loose, loose
    assert root.stat().st_mode & 0o777 == 0o700


def _serve(*args, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "serve", *args],
                          capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize("case", ["unknown host", "foreign address", "busy port", "damaged db",
                                  "fifo db", "log level"])
def test_serve_start_up_errors_are_one_line_exit_2(tmp_path, case):
    data = ["--data-dir", str(tmp_path / "data")]
    holder = None
    if case == "unknown host":
        args = ["--host", "no-such-host.invalid", "--port", "0"]
    elif case == "foreign address":  # TEST-NET-1: not an address of this machine
        args = ["--host", "192.0.2.1", "--port", "0"]
    elif case == "busy port":
        holder = socket.socket()
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        args = ["--port", str(holder.getsockname()[1])]
    elif case == "damaged db":
        bad = tmp_path / "damaged.sqlite3"
        import sqlite3

        conn = sqlite3.connect(bad)
        conn.execute("CREATE TABLE t (x TEXT)")
        conn.executemany("INSERT INTO t VALUES (?)", [("x" * 500,)] * 200)
        conn.commit()
        conn.close()
        raw = bytearray(bad.read_bytes())
        raw[4096:8192] = os.urandom(4096)  # a page torn, the header intact
        bad.write_bytes(bytes(raw))
        args = ["--port", "0", "--db", str(bad)]
    elif case == "fifo db":
        os.mkfifo(tmp_path / "fifo.sqlite3")
        args = ["--port", "0", "--db", str(tmp_path / "fifo.sqlite3")]
    else:
        args = ["--port", "0", "--log-level", "loud"]
    t0 = time.monotonic()
    try:
        proc = _serve(*args, *data)
    finally:
        if holder is not None:
            holder.close()
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("gaitpref serve: error: ")
    assert time.monotonic() - t0 < 30  # before the models load
    assert "ready" not in proc.stdout
