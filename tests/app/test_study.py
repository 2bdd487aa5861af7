"""User-study mode and `gaitpref report`: a trial through the API, then the report."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys

import pytest


def _rank_all(client, trial_id, s):
    ids = [c["id"] for c in s["candidates"]]
    r = client.post(f"/api/study/trials/{trial_id}/sets/{s['set']}/ranking",
                    json={"order": [[i] for i in ids]})
    assert r.status_code == 200, r.text


def test_study_trial_and_report(server, client, tmp_path):
    info = client.get("/api/study").json()
    assert info == {"title": "Test study", "n": 3, "tasks": ["a fearful dog", "a playful dog"]}
    page = client.get("/study")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert '<script type="module" src="/static/study.js">' in page.text and 'id="title"' in page.text

    for participant, best in (("p1", "1"), ("p2", "2")):
        r = client.post("/api/study/trials", json={"participant": participant,
                                                   "description": "a fearful dog"})
        assert r.status_code == 201, r.text
        trial = r.json()
        tid = trial["trial_id"]
        assert [s["set"] for s in trial["sets"]] == [1, 2]
        assert all(len(s["candidates"]) == 3 for s in trial["sets"])
        # finals before the rankings / feedback: a conflict
        assert client.get(f"/api/study/trials/{tid}/finals").status_code == 409
        for s in trial["sets"]:
            _rank_all(client, tid, s)
        assert client.get(f"/api/study/trials/{tid}/finals").status_code == 409
        assert client.post(f"/api/study/trials/{tid}/feedback", json={"text": ""}).status_code == 400
        r = client.post(f"/api/study/trials/{tid}/feedback", json={"text": "slower and head down"})
        assert r.status_code == 200, r.text
        finals = client.get(f"/api/study/trials/{tid}/finals").json()
        assert [b["label"] for b in finals["behaviours"]] == ["1", "2", "3", "4"]
        assert client.get(f"/api/study/trials/{tid}/finals").json() == finals  # stable order
        for bad in ({"ratings": {"1": 5}, "best": "1"},
                    {"ratings": {"1": 8, "2": 1, "3": 1, "4": 1}, "best": "1"},
                    {"ratings": {"1": 2, "2": 1, "3": 1, "4": 1}, "best": "9"}):
            assert client.post(f"/api/study/trials/{tid}/ratings", json=bad).status_code == 400
        r = client.post(f"/api/study/trials/{tid}/ratings",
                        json={"ratings": {"1": 7, "2": 5, "3": 3, "4": 1}, "best": best})
        assert r.status_code == 200 and r.json()["done"]
    assert client.get("/api/study/trials/tnope/finals").status_code == 404

    plot = tmp_path / "report.png"
    proc = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "report",
                           str(server.data_dir / "gaitpref.sqlite3"), "--plot", str(plot)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    # every completed trial of the shared server's database (other tests complete some too)
    conn = sqlite3.connect(f"file:{server.data_dir / 'gaitpref.sqlite3'}?mode=ro", uri=True)
    try:
        trials, participants = conn.execute(
            "SELECT COUNT(*), COUNT(DISTINCT participant) FROM study_trials "
            "WHERE completed IS NOT NULL").fetchone()
    finally:
        conn.close()
    assert trials >= 2 and f"{trials} trials, {participants} participants" in out
    for column in ("PL", "LGPL", "LPL", "L2R", "L2RF", "Active Study", "S.E.", "Win rate"):
        assert column in out
    assert plot.stat().st_size > 5000


def test_report_errors(tmp_path):
    missing = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "report",
                              str(tmp_path / "nope.sqlite3")], capture_output=True, text=True)
    assert missing.returncode == 2 and "no database" in missing.stderr
    empty = tmp_path / "empty.sqlite3"
    import sqlite3

    sqlite3.connect(empty).close()
    proc = subprocess.run([sys.executable, "-m", "gaitpref.cli.main", "report", str(empty)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "no user-study results" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("text,message", [
    ("[study]\nn = 12\n", "n must"),
    ("[study]\nwhat = 1\n", "unknown"),
    ("[study\n", "cannot read"),
])
def test_bad_study_files(tmp_path, text, message):
    path = tmp_path / "study.toml"
    path.write_text(text)
    proc = subprocess.run([sys.executable, "-c",
                           "import sys; from gaitpref.app.study import load_study; "
                           f"load_study({str(path)!r})"], capture_output=True, text=True)
    assert proc.returncode != 0 and message in proc.stderr


BLINDING_WORDS = ("study-pl", "study-lgpl", "random", "offline", "uniform", "LGPL", "L2R")


def _trial_row(server, trial_id):
    conn = sqlite3.connect(f"file:{server.data_dir / 'gaitpref.sqlite3'}?mode=ro", uri=True)
    conn.row_factory = sqlite3.Row
    try:
        trial = conn.execute("SELECT * FROM study_trials WHERE id = ?", (trial_id,)).fetchone()
        results = {sid: [r["rollout"] for r in conn.execute(
            "SELECT rollout FROM results WHERE session_id = ?", (sid,))]
            for sid in (trial["lgpl_session"], trial["pl_session"])}
        return dict(trial), results
    finally:
        conn.close()


def test_study_is_blinded_and_a_done_trial_is_closed(server, client):
    r = client.post("/api/study/trials", json={"participant": "p3", "description": "a playful dog"})
    assert r.status_code == 201, r.text
    trial, seen = r.json(), [r.text]
    tid = trial["trial_id"]
    row, _ = _trial_row(server, tid)
    sessions = [row["lgpl_session"], row["pl_session"]]
    # the participant is never given the sets' session ids ...
    assert not any(sid in r.text for sid in sessions)
    # ... and the sessions, asked for by id, do not say which method made them
    views = [client.get(f"/api/sessions/{sid}").json() for sid in sessions]
    for view in views:
        text = json.dumps(view)
        assert not [w for w in BLINDING_WORDS if w in text], text[:300]
        assert all(c["rationale"] == "" for c in view["rounds"][0]["candidates"])
    assert {k: views[0][k] for k in ("kind", "backend", "policy")} == \
        {k: views[1][k] for k in ("kind", "backend", "policy")}

    for s in trial["sets"]:
        # a candidate is an id, a label and trial URLs: no omega, words, summary or rationale
        # (the prior's cluster, random ones do not) and no rollout hash
        for c in s["candidates"]:
            assert set(c) == {"id", "label", "index", "video_url", "poses_url", "mp4_url"}, c
            assert c["poses_url"].startswith(f"/api/study/trials/{tid}/sets/{s['set']}/candidates/")
            _assert_blind_response(client.get(c["poses_url"]))
        ids = [c["id"] for c in s["candidates"]]
        r = client.post(f"/api/study/trials/{tid}/sets/{s['set']}/ranking",
                        json={"order": [[i] for i in ids]})
        assert r.status_code == 200, r.text
        seen.append(r.text)
    r = client.post(f"/api/study/trials/{tid}/feedback", json={"text": "faster and head up"})
    assert r.status_code == 200, r.text
    seen.append(r.text)
    r = client.get(f"/api/study/trials/{tid}/finals")
    assert r.status_code == 200, r.text
    finals = r.json()
    seen.append(r.text)
    seen += [client.get(f"/api/study/trials/{tid}/finals").text]

    # no final behaviour can be matched to a set or a method by its rollout hash
    row, results = _trial_row(server, tid)
    hashes = [h for hs in results.values() for h in hs] + [row["l2rf_rollout"]]
    assert len(hashes) == 3
    for text in seen:
        assert not [h for h in hashes if h in text]
        assert not [w for w in BLINDING_WORDS if w in text]
    # L2R is the prior's best guess, which the offline prior puts first among its candidates: with
    # the gait controller (batch-independent) its rollout is that candidate's; no answer, the
    # sets' included, carries its hash
    for text in seen:
        assert row["l2r_rollout"] not in text
    # the L2R URL closes with the finals: it cannot be fetched beside them to compare
    assert client.get(trial["l2r"]["poses_url"]).status_code == 409
    # each blinded label plays its method's rollout
    method_rollout = {"LGPL": results[row["lgpl_session"]][-1], "PL": results[row["pl_session"]][-1],
                      "L2R": row["l2r_rollout"], "L2RF": row["l2rf_rollout"]}
    for label, method in zip(("1", "2", "3", "4"), json.loads(row["final_order"])):
        b = next(b for b in finals["behaviours"] if b["label"] == label)
        played = client.get(b["video_url"])
        _assert_blind_response(played)
        assert played.content == client.get(f"/api/rollouts/{method_rollout[method]}/poses").content

    ratings = {"ratings": {"1": 6, "2": 4, "3": 2, "4": 1}, "best": "1"}
    r = client.post(f"/api/study/trials/{tid}/ratings", json=ratings)
    assert r.status_code == 200, r.text
    done, _ = _trial_row(server, tid)

    # a completed trial takes nothing more: no second ratings, feedback or ranking
    again = {"ratings": {"1": 1, "2": 1, "3": 1, "4": 7}, "best": "4"}
    assert client.post(f"/api/study/trials/{tid}/ratings", json=again).status_code == 409
    assert client.post(f"/api/study/trials/{tid}/feedback",
                       json={"text": "much slower"}).status_code == 409
    for s in trial["sets"]:
        ids = [c["id"] for c in s["candidates"]]
        r = client.post(f"/api/study/trials/{tid}/sets/{s['set']}/ranking",
                        json={"order": [[i] for i in reversed(ids)]})
        assert r.status_code == 409, r.text
    for sid, s in zip(sessions, trial["sets"]):
        ids = [c["id"] for c in client.get(f"/api/sessions/{sid}").json()["rounds"][0]["candidates"]]
        r = client.post(f"/api/sessions/{sid}/ranking", json={"order": [[i] for i in reversed(ids)]})
        assert r.status_code == 409, r.text
        assert client.post(f"/api/sessions/{sid}/refine", json={}).status_code == 409
    after, results_after = _trial_row(server, tid)
    assert after == done and results_after == results


def _assert_blind_response(r) -> None:
    """A trial URL's answer: nothing that gives it an identity shared with another URL."""
    assert r.status_code == 200, r.text[:300]
    for header in ("etag", "last-modified", "content-location"):
        assert header not in r.headers, (header, r.headers)
    assert r.headers["cache-control"] == "no-store"


def _count(server, sql: str, args=()) -> int:
    conn = sqlite3.connect(f"file:{server.data_dir / 'gaitpref.sqlite3'}?mode=ro", uri=True)
    try:
        return conn.execute(sql, args).fetchone()[0]
    finally:
        conn.close()


def test_a_ranking_that_loses_the_race_to_the_finals_is_409_and_changes_nothing(server, client):
    """A set ranked again while the simulator works, the finals shown meanwhile: the ranking's
    result would change a final after it was shown (and rated). It is refused and dropped."""
    import threading
    import time

    trial = client.post("/api/study/trials", json={"participant": "p9",
                                                   "description": "a fearful dog"}).json()
    tid = trial["trial_id"]
    for s in trial["sets"]:
        _rank_all(client, tid, s)
    assert client.post(f"/api/study/trials/{tid}/feedback", json={"text": "slower"}).status_code == 200
    row, results = _trial_row(server, tid)
    rankings_sql = "SELECT COUNT(*) FROM rankings WHERE session_id IN (?, ?)"
    sessions = (row["lgpl_session"], row["pl_session"])
    before = _count(server, rankings_sql, sessions)

    s = trial["sets"][0]
    late: dict = {}

    def rank_again():
        with server.client() as c:
            late["r"] = c.post(f"/api/study/trials/{tid}/sets/{s['set']}/ranking",
                               json={"order": [[c_["id"]] for c_ in reversed(s["candidates"])]})

    thread = threading.Thread(target=rank_again)
    thread.start()
    deadline = time.monotonic() + 60
    while _count(server, rankings_sql, sessions) == before:  # it is in: being fitted now
        assert time.monotonic() < deadline and thread.is_alive(), "the ranking never came in"
        time.sleep(0.02)
    finals = client.get(f"/api/study/trials/{tid}/finals")
    assert finals.status_code == 200, finals.text
    shown = {b["label"]: client.get(b["poses_url"]).content for b in finals.json()["behaviours"]}
    thread.join(timeout=120)
    assert late["r"].status_code == 409, late["r"].text
    assert "not kept" in late["r"].json()["error"]
    # nothing changed: the ranking dropped, no new result, the finals play what they showed
    assert _count(server, rankings_sql, sessions) == before
    assert _trial_row(server, tid)[1] == results
    again = client.get(f"/api/study/trials/{tid}/finals").json()
    assert {b["label"]: client.get(b["poses_url"]).content for b in again["behaviours"]} == shown
