"""User-study mode and `gaitpref report`: a trial through the API, then the report."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _rank_all(client, s):
    ids = [c["id"] for c in s["candidates"]]
    r = client.post(f"/api/sessions/{s['session_id']}/ranking", json={"order": [[i] for i in ids]})
    assert r.status_code == 200, r.text


def test_study_trial_and_report(server, client, tmp_path):
    info = client.get("/api/study").json()
    assert info == {"title": "Test study", "n": 3, "tasks": ["a fearful dog", "a playful dog"]}
    assert client.get("/study").status_code == 200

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
            _rank_all(client, s)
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
    assert "2 trials, 2 participants" in out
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
