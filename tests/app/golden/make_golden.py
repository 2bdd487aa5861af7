"""Writes the app's golden set (run once, with the code whose behaviour is pinned):

- pre23.sqlite3: a database the app wrote (an interactive session through a ranking, a refine
  and a second ranking, a saved behaviour; one user-study trial rated, one with a set ranked);
- responses.json: what the API answers for it (reads, a few refused requests) and, on the
  same server, a new session and its ranking with ids and times replaced (app_golden.normalise).

test_app_golden.py starts the app on a copy of the database and asks the same again.

    PYTHONPATH=src python tests/app/golden/make_golden.py            # both, afresh
    PYTHONPATH=src python tests/app/golden/make_golden.py --answers  # responses.json only, for
                                                       # a change meant to move the answers
"""

from __future__ import annotations

import json
import sqlite3
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

from app_server import Server  # noqa: E402
from app_golden import STUDY_TOML, ask_all, read_only  # noqa: E402


def _ok(r, status=200):
    assert r.status_code == status, r.text
    return r.json()


def fill(c) -> None:
    s = _ok(c.post("/api/sessions", json={"description": "a playful dog", "n": 3}), 201)
    ids = [x["id"] for x in s["candidates"]]
    sid = s["session_id"]
    _ok(c.post(f"/api/sessions/{sid}/ranking", json={"order": [[ids[0]], [ids[1], ids[2]]]}))
    r2 = _ok(c.post(f"/api/sessions/{sid}/refine", json={}))
    ids2 = [x["id"] for x in r2["candidates"]]
    _ok(c.post(f"/api/sessions/{sid}/ranking", json={"order": [[i] for i in reversed(ids2)]}))
    _ok(c.post("/api/behaviours", json={"name": "Golden dog", "session_id": sid}), 201)
    for participant, complete in (("p1", True), ("p2", False)):
        t = _ok(c.post("/api/study/trials", json={"participant": participant,
                                                  "description": "a fearful dog"}), 201)
        tid = t["trial_id"]
        for s_ in t["sets"][: 2 if complete else 1]:
            order = [[x["id"]] for x in s_["candidates"]]
            _ok(c.post(f"/api/study/trials/{tid}/sets/{s_['set']}/ranking", json={"order": order}))
        if complete:
            _ok(c.post(f"/api/study/trials/{tid}/feedback", json={"text": "slower and head down"}))
            _ok(c.get(f"/api/study/trials/{tid}/finals"))
            _ok(c.post(f"/api/study/trials/{tid}/ratings",
                       json={"ratings": {"1": 7, "2": 5, "3": 3, "4": 1}, "best": "2"}))


def write_database(tmp: Path, target: Path) -> None:
    data = tmp / "fill"
    data.mkdir()
    (data / "study.toml").write_text(STUDY_TOML)
    srv = Server(data, extra=["--study", str(data / "study.toml")]).start()
    try:
        with srv.client() as c:
            fill(c)
    finally:
        srv.stop()
    src = sqlite3.connect(data / "gaitpref.sqlite3")
    target.unlink(missing_ok=True)
    dst = sqlite3.connect(target)
    src.backup(dst)
    dst.close()
    src.close()


def main(answers_only: bool) -> None:
    target = HERE / "pre23.sqlite3"
    with tempfile.TemporaryDirectory() as tmp:
        if not answers_only:
            write_database(Path(tmp), target)
        replay = Path(tmp) / "replay"
        replay.mkdir()
        (replay / "study.toml").write_text(STUDY_TOML)
        (replay / "gaitpref.sqlite3").write_bytes(target.read_bytes())
        srv = Server(replay, extra=["--study", str(replay / "study.toml")]).start()
        try:
            with srv.client() as c:
                answers = ask_all(c, read_only(target))
        finally:
            srv.stop()
    (HERE / "responses.json").write_text(json.dumps(answers, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:] == ["--answers"])
