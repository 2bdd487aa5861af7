"""`gaitpref bench app`: the app's latency as a person feels it, against the real server.

Starts `gaitpref serve` (offline prior, the server's default policy, default 10 s rollouts) on
a free loopback port with a fresh data directory, then per run, through the streamed API the
page uses (Accept: application/x-ndjson):
- candidates_playing_s: Show candidates -> every card's first pose frames delivered (the
  "preview" event, received and parsed): when the cards start playing (target < 2.5 s);
- candidates_s: -> the whole round answered and every candidate's full playback data fetched;
- learned_playing_s: Learn -> the learned behaviour's first pose frames delivered (target < 1 s);
- learn_s: -> the result answered and its full playback data fetched.
Last line: the four medians, `candidates_playing_s=... learned_playing_s=... candidates_s=...
learn_s=...`. Targets are for a quiet machine; load from other processes shows up in full."""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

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
    parser = argparse.ArgumentParser(prog="gaitpref bench app", description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("-n", type=int, default=4, help="candidates per round (default 4)")
    parser.add_argument("--seconds", type=float, default=10.0, help="rollout length (default 10)")
    parser.add_argument("--no-videos", action="store_true",
                        help="serve without background MP4 rendering")
    args = parser.parse_args(argv)
    if not 1 <= args.runs <= len(DESCRIPTIONS):
        parser.error(f"--runs must be in [1, {len(DESCRIPTIONS)}]")

    figures: dict[str, list[float]] = {"candidates_playing_s": [], "learned_playing_s": [],
                                       "candidates_s": [], "learn_s": []}
    with tempfile.TemporaryDirectory(prefix="gaitpref-bench-app-") as tmp:
        try:
            with running_server(Path(tmp), args.seconds, videos=not args.no_videos) as (c, ready_s):
                print(f"server ready in {ready_s:.1f} s "
                      f"(n={args.n}, {args.seconds:g} s rollouts, {os.cpu_count()} cpus)", flush=True)
                c.get("/api/model")
                for run, description in enumerate(DESCRIPTIONS[:args.runs]):
                    t0 = time.perf_counter()
                    playing, data = streamed(c, "/api/sessions", {"description": description, "n": args.n})
                    for cand in data["candidates"]:
                        c.get(cand["video_url"]).raise_for_status()
                    t1 = time.perf_counter()
                    ids = [cand["id"] for cand in data["candidates"]]
                    # last best, first worst, the middle ones tied
                    order = [[ids[-1]], ids[1:-1], [ids[0]]] if len(ids) > 2 else [[ids[1]], [ids[0]]]
                    t2 = time.perf_counter()
                    learned_playing, result = streamed(c, f"/api/sessions/{data['session_id']}/ranking",
                                                       {"order": order})
                    c.get(result["video_url"]).raise_for_status()
                    t3 = time.perf_counter()
                    figures["candidates_playing_s"].append(playing)
                    figures["learned_playing_s"].append(learned_playing)
                    figures["candidates_s"].append(t1 - t0)
                    figures["learn_s"].append(t3 - t2)
                    print(f"run {run + 1} {description!r}: candidates playing {playing:.2f} s, whole "
                          f"{t1 - t0:.2f} s; learned playing {learned_playing:.2f} s, whole "
                          f"{t3 - t2:.2f} s", flush=True)
        except RuntimeError as exc:
            print(exc, file=sys.stderr)
            print("gaitpref bench app: the server did not start or failed", file=sys.stderr)
            return 1
    print(f"{load_line()}; targets on a quiet machine: "
          "candidates_playing_s < 2.5, learned_playing_s < 1")
    print(" ".join(f"{k}={statistics.median(v):.3f}" for k, v in figures.items()))
    return 0
