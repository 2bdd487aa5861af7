"""`gaitpref bench app`: the app's latency as a person feels it, against the real server.

Starts `gaitpref serve` (offline prior, controller, default 10 s rollouts) on a free loopback
port with a fresh data directory, then per run: description -> every candidate's playback
data fetched (`candidates_s`), and ranking -> the learned behaviour's playback data fetched
(`learn_s`). Last line: `candidates_s=<median> learn_s=<median>` (targets 5 s and 2 s)."""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DESCRIPTIONS = ("a happy dog", "a nervous dog", "proud and bouncy", "a tired old dog walking home",
                "an excited puppy", "a sneaky cat", "a dog that is scared of the vacuum")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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

    import httpx

    with tempfile.TemporaryDirectory(prefix="gaitpref-bench-app-") as tmp:
        port = _free_port()
        url = f"http://127.0.0.1:{port}"
        log = open(Path(tmp) / "server.log", "wb")
        cmd = [sys.executable, "-m", "gaitpref.cli.main", "serve", "--port", str(port),
               "--data-dir", str(Path(tmp) / "data"), "--backend", "offline",
               "--seconds", str(args.seconds)] + (["--no-videos"] if args.no_videos else [])
        started = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
        try:
            with httpx.Client(base_url=url, timeout=120) as c:
                while True:
                    if proc.poll() is not None:
                        log.flush()
                        print((Path(tmp) / "server.log").read_text(), file=sys.stderr)
                        print("gaitpref bench app: the server did not start", file=sys.stderr)
                        return 1
                    try:
                        if c.get("/api/health").status_code == 200:
                            break
                    except httpx.HTTPError:
                        time.sleep(0.2)
                print(f"server ready in {time.perf_counter() - started:.1f} s "
                      f"(n={args.n}, {args.seconds:g} s rollouts, {os.cpu_count()} cpus)", flush=True)
                c.get("/api/model")
                cand_times, learn_times = [], []
                for run, description in enumerate(DESCRIPTIONS[:args.runs]):
                    t0 = time.perf_counter()
                    r = c.post("/api/sessions", json={"description": description, "n": args.n})
                    r.raise_for_status()
                    data = r.json()
                    for cand in data["candidates"]:
                        c.get(cand["video_url"]).raise_for_status()
                    t1 = time.perf_counter()
                    ids = [cand["id"] for cand in data["candidates"]]
                    # last best, first worst, the middle ones tied
                    order = [[ids[-1]], ids[1:-1], [ids[0]]] if len(ids) > 2 else [[ids[1]], [ids[0]]]
                    t2 = time.perf_counter()
                    r = c.post(f"/api/sessions/{data['session_id']}/ranking", json={"order": order})
                    r.raise_for_status()
                    c.get(r.json()["video_url"]).raise_for_status()
                    t3 = time.perf_counter()
                    cand_times.append(t1 - t0)
                    learn_times.append(t3 - t2)
                    print(f"run {run + 1} {description!r}: candidates {t1 - t0:.2f} s, "
                          f"learn {t3 - t2:.2f} s", flush=True)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
            log.close()
    print(f"candidates_s={statistics.median(cand_times):.3f} learn_s={statistics.median(learn_times):.3f}")
    return 0
