"""`gaitpref bench app`: the app's latency as a person feels it, against the real server.

Starts `gaitpref serve` (offline prior, the server's default policy, default 10 s rollouts) on
a free loopback port with a fresh data directory, then per run, through the streamed API the
page uses (Accept: application/x-ndjson):
- candidates_playing_s: Show candidates -> every card's first pose frames delivered (the
  "preview" event, received and parsed): when the cards start playing (target < 2.5 s);
- candidates_s: -> the whole round answered and every candidate's full playback data fetched;
- learned_playing_s: Learn -> the learned behaviour's first pose frames delivered (target < 1 s);
- learn_s: -> the result answered and its full playback data fetched.
Then, where Playwright and Chromium are installed (scripts/install --test), the same through
the page in headless Chromium (software WebGL), as a person sees it: the time from the click
to the first frame drawn with motion (a second, different pose on every card's canvas; on the
learned behaviour's), which the page records itself (body[data-candidates-playing-ms],
[data-learned-playing-ms]):
- page_candidates_moving_s: Show candidates -> every card moving;
- page_learned_moving_s: Learn -> the learned behaviour moving.
Last line: the medians, `candidates_playing_s=... learned_playing_s=... candidates_s=...
learn_s=... page_candidates_moving_s=... page_learned_moving_s=...` (the page's two are
"n/a" without a browser). Targets are for a quiet machine; load from other processes shows
up in full."""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from gaitpref.task.envelope import ROLLOUT_SECONDS

DESCRIPTIONS = ("a happy dog", "a nervous dog", "proud and bouncy", "a tired old dog walking home",
                "an excited puppy", "a sneaky cat", "a dog that is scared of the vacuum")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def streamed(c, path: str, body: dict) -> tuple[float, dict]:
    """POST as the page does; (seconds to the first "preview" event, the final answer)."""
    import json

    t0 = time.perf_counter()
    first = None
    with c.stream("POST", path, json=body, headers={"Accept": "application/x-ndjson"}) as r:
        if r.status_code >= 400:
            raise RuntimeError(f"{path}: HTTP {r.status_code}: {r.read()[:200]!r}")
        for line in r.iter_lines():
            if not line.strip():
                continue
            event = json.loads(line)  # parsed, as the page parses it, before it is timed
            if event["event"] == "preview" and first is None:
                first = time.perf_counter() - t0
            elif event["event"] == "error":
                raise RuntimeError(f"{path}: {event['error']}")
            elif event["event"] == "done":
                return (first if first is not None else time.perf_counter() - t0), event["body"]
    raise RuntimeError(f"{path}: the stream ended without an answer")


@contextmanager
def running_server(tmp: Path, seconds: float, videos: bool = True, extra: tuple[str, ...] = ()):
    """`gaitpref serve` on a free loopback port with a fresh data directory under tmp: an
    httpx client on it once it answers health, and its start-up time in seconds."""
    import httpx

    port = _free_port()
    log_path = tmp / f"server-{port}.log"
    log = open(log_path, "wb")
    cmd = [sys.executable, "-m", "gaitpref.cli.main", "serve", "--port", str(port),
           "--data-dir", str(tmp / f"data-{port}"), "--backend", "offline",
           "--seconds", str(seconds), *([] if videos else ["--no-videos"]), *extra]
    started = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=600) as c:
            while True:
                if proc.poll() is not None:
                    log.flush()
                    raise RuntimeError(f"the server did not start:\n{log_path.read_text()}")
                try:
                    if c.get("/api/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.2)
            yield c, time.perf_counter() - started
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def load_line() -> str:
    try:
        load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    return f"load average {load} ({os.cpu_count()} cpus)"


def main(argv: list[str] | None = None) -> int:
    from gaitpref.app.requests import N_MAX, N_MIN
    from gaitpref.cli.checks import bounded
    from gaitpref.cli.main import Parser
    from gaitpref.errors import ConfigError

    parser = Parser(prog="gaitpref bench app", description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=bounded(int, 1, len(DESCRIPTIONS)), default=5)
    parser.add_argument("-n", type=bounded(int, N_MIN, N_MAX), default=4, help="candidates per round (default 4)")
    parser.add_argument("--seconds", type=bounded(float, 0.5, 60), default=ROLLOUT_SECONDS,
                        help="rollout length (default %(default)g)")
    parser.add_argument("--no-videos", action="store_true",
                        help="serve without background MP4 rendering")
    args = parser.parse_args(argv)

    try:
        import httpx  # noqa: F401  (the HTTP client of the test extra, not of the app)
    except ModuleNotFoundError:
        raise ConfigError("bench app needs httpx, a test dependency: install it with "
                          "`scripts/install --test` (or pip install 'gaitpref[test]')") from None

    figures: dict[str, list[float]] = {"candidates_playing_s": [], "learned_playing_s": [],
                                       "candidates_s": [], "learn_s": []}
    with tempfile.TemporaryDirectory(prefix="gaitpref-bench-app-") as tmp:
        try:
            with running_server(Path(tmp), args.seconds, videos=not args.no_videos) as (c, ready_s):
                print(f"server ready in {ready_s:.1f} s "
                      f"(n={args.n}, {args.seconds:g} s rollouts, {os.cpu_count()} cpus)", flush=True)
                c.get("/api/model")
                for run, description in enumerate(DESCRIPTIONS[:args.runs]):
                    for key, value in _api_run(c, description, args.n, run).items():
                        figures[key].append(value)
                page_figures = _page_runs(str(c.base_url).rstrip("/"), DESCRIPTIONS[:args.runs], args.n)
                if page_figures is None:
                    figures["page_candidates_moving_s"] = figures["page_learned_moving_s"] = []
                else:
                    figures.update(page_figures)
        except RuntimeError as exc:
            print(exc, file=sys.stderr)
            print("gaitpref bench app: the server did not start or failed", file=sys.stderr)
            return 1
    print(f"{load_line()}; targets on a quiet machine: "
          "candidates_playing_s < 2.5, learned_playing_s < 1")
    print(" ".join(f"{k}={statistics.median(v):.3f}" if v else f"{k}=n/a" for k, v in figures.items()))
    return 0


def _api_run(c, description: str, n: int, run: int) -> dict[str, float]:
    """One session through the HTTP API: candidates, then a ranking and the learned result;
    the seconds until each played and until each was whole."""
    t0 = time.perf_counter()
    playing, data = streamed(c, "/api/sessions", {"description": description, "n": n})
    for cand in data["candidates"]:
        c.get(cand["poses_url"]).raise_for_status()
    t1 = time.perf_counter()
    ids = [cand["id"] for cand in data["candidates"]]
    # last best, first worst, the middle ones tied
    order = [[ids[-1]], ids[1:-1], [ids[0]]] if len(ids) > 2 else [[ids[1]], [ids[0]]]
    t2 = time.perf_counter()
    learned_playing, result = streamed(c, f"/api/sessions/{data['session_id']}/ranking", {"order": order})
    c.get(result["poses_url"]).raise_for_status()
    t3 = time.perf_counter()
    print(f"run {run + 1} {description!r}: candidates playing {playing:.2f} s, whole "
          f"{t1 - t0:.2f} s; learned playing {learned_playing:.2f} s, whole "
          f"{t3 - t2:.2f} s", flush=True)
    return {"candidates_playing_s": playing, "learned_playing_s": learned_playing,
            "candidates_s": t1 - t0, "learn_s": t3 - t2}


def _page_runs(url: str, descriptions, n: int) -> dict[str, list[float]] | None:
    """Show candidates and Learn through the page, per description in a fresh page; the
    page's own first-motion figures. None (and a line saying why) without a browser."""
    from pathlib import Path

    from gaitpref.bench.browser import ARGS, CHROMIUM

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("page: skipped (playwright is not installed: scripts/install --test)", flush=True)
        return None
    if not Path(CHROMIUM).exists():
        print(f"page: skipped (no Chromium at {CHROMIUM}: scripts/install --test)", flush=True)
        return None
    out: dict[str, list[float]] = {"page_candidates_moving_s": [], "page_learned_moving_s": []}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS,
                                    chromium_sandbox=False)
        try:
            for run, description in enumerate(descriptions):
                page = browser.new_page(viewport={"width": 1280, "height": 900})
                page.goto(url + "/")
                page.wait_for_function("document.body.dataset.app === 'ready'")
                page.fill("#description", description)
                page.fill("#n", str(n))
                page.click("#propose")
                page.wait_for_selector("body[data-candidates-playing-ms]", timeout=180_000)
                page.wait_for_selector("#cards[data-ready='1']", timeout=180_000)
                cands = int(page.get_attribute("body", "data-candidates-playing-ms")) / 1000
                page.focus("#cards .card >> nth=1")
                page.keyboard.press("ArrowLeft")  # a ranking of one's own: no confirmation
                page.click("#learn")
                page.wait_for_selector("body[data-learned-playing-ms]", timeout=180_000)
                learned = int(page.get_attribute("body", "data-learned-playing-ms")) / 1000
                page.wait_for_function("!document.body.dataset.busy", timeout=180_000)
                page.close()
                out["page_candidates_moving_s"].append(cands)
                out["page_learned_moving_s"].append(learned)
                print(f"page run {run + 1} {description!r}: candidates moving {cands:.2f} s, "
                      f"learned moving {learned:.2f} s", flush=True)
        finally:
            browser.close()
    return out
