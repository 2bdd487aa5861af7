"""The store hands back records with their JSON decoded, so nothing above it parses JSON: an
omega comes back as the Omega written, a summary, ranking or trial order as the value written."""

from __future__ import annotations

import sqlite3

from gaitpref.app.store import NewCandidate, NewResult, Store
from gaitpref.task.omega import Omega

OMEGA = Omega.make(0.2, -0.1, "pace")


def test_records_come_back_decoded(tmp_path):
    store = Store(tmp_path / "db.sqlite3")
    summary = {"mean_velocity": 0.19, "gait": "pace", "gait_match": {"pace": 0.9}}
    store.create_session("s1", "a dog", 2, "offline", "controller", "interactive",
                         [NewCandidate("c1", OMEGA, "why", "h" * 24, summary),
                          NewCandidate("c2", OMEGA.to_list(), "", "g" * 24, {})],
                         understanding={"understood": True, "match": 0.8, "nearest": "a dog"})
    assert store.session("s1")["understanding"] == {"understood": True, "match": 0.8,
                                                    "nearest": "a dog"}
    first, second = store.candidates("s1", 1)
    assert first["omega"] == OMEGA and second["omega"] == OMEGA  # an Omega or its list: the same
    assert first["summary"] == summary and first["rationale"] == "why"
    ranking = store.add_ranking("s1", 1, [["c2"], ["c1"]])
    assert store.latest_ranking("s1", 1)["ranking"] == [["c2"], ["c1"]]
    store.add_result(ranking, "s1", 1, NewResult(OMEGA, OMEGA.deployed(), {"velocity": 0.1,
                                                                           "pitch": None},
                                                 0.5, None, "h" * 24, summary, None))
    result = store.result_for(ranking)
    assert result["omega_deployed"] == OMEGA.deployed() and result["gait_probabilities"] is None
    assert result["uncertainty"] == {"velocity": 0.1, "pitch": None}
    store.add_trial("t1", "p1", "a dog", "s1", "s1", ["PL", "LGPL"], OMEGA, "h" * 24, summary)
    trial = store.trial("t1")
    assert trial["set_order"] == ["PL", "LGPL"] and trial["l2r_omega"] == OMEGA
    assert trial["final_order"] is None and trial["ratings"] is None
    assert store.fix_final_order("t1", ["L2R", "PL", "LGPL", "L2RF"]) == ["L2R", "PL", "LGPL", "L2RF"]
    # on disk, the same JSON text as before the store decoded its records
    raw = sqlite3.connect(tmp_path / "db.sqlite3").execute(
        "SELECT omega, summary FROM candidates WHERE id = 'c1'").fetchone()
    assert raw == ("[0.2,-0.1,0.0,1.0,0.0]",
                   '{"mean_velocity":0.19,"gait":"pace","gait_match":{"pace":0.9}}')
