"""The streamed form of the compute requests (Accept: application/x-ndjson), refine lineage,
results' confidence and robot commands, and the library's names, rename and delete, against
the real server."""

from __future__ import annotations

import json
import sqlite3

import pytest

from gaitpref.app.store import SCHEMA, NameTaken, NewResult, Store
from gaitpref.app.views import relation_words
from gaitpref.task.omega import Omega

NDJSON = {"Accept": "application/x-ndjson"}
PREVIEW_FRAMES = 50  # PREVIEW_SECONDS (2 s) at 25 fps; the test server's rollouts are 4 s


def streamed(client, path, body, status=200):
    with client.stream("POST", path, json=body, headers=NDJSON) as r:
        assert r.status_code == status, r.read()
        assert r.headers["content-type"].startswith("application/x-ndjson")
        events = [json.loads(line) for line in r.iter_lines() if line.strip()]
    assert events[-1]["event"] == "done" and events[-1]["status"] == status, events[-1]
    return events


def kinds(events):
    return [e["event"] if e["event"] != "progress" else f"progress:{e['stage']}" for e in events]


def assert_prefix(preview, full):
    """The preview is exactly the whole rollout's beginning: the page plays on without a seam."""
    nb = full["n_bodies"]
    assert preview["n_bodies"] == nb and preview["fps"] == full["fps"]
    assert preview["n_frames"] == PREVIEW_FRAMES < full["n_frames"]
    assert preview["pos"] == full["pos"][:PREVIEW_FRAMES * nb * 3]
    assert preview["quat"] == full["quat"][:PREVIEW_FRAMES * nb * 4]


def test_streamed_round_learn_and_refine(client):
    events = streamed(client, "/api/sessions", {"description": "a proud and bouncy dog", "n": 3},
                      status=201)
    assert kinds(events) == ["session", "progress:simulating", "preview", "progress:finishing",
                             "done"]
    preview, first = events[2], events[-1]["body"]
    assert events[0]["session_id"] == first["session_id"] and events[0]["round"] == 1
    assert preview["kind"] == "round" and preview["session_id"] == first["session_id"]
    assert [c["id"] for c in preview["candidates"]] == [c["id"] for c in first["candidates"]]
    assert [c["label"] for c in preview["candidates"]] == ["A", "B", "C"]
    for pc, c in zip(preview["candidates"], first["candidates"]):
        assert pc["omega"] == c["omega"] and pc["relation"] is None  # round 1: no last result
        assert_prefix(pc["poses"], client.get(c["video_url"]).json())
    sid, ids = first["session_id"], [c["id"] for c in first["candidates"]]

    events = streamed(client, f"/api/sessions/{sid}/ranking", {"order": [[ids[2]], [ids[0]], [ids[1]]]})
    assert kinds(events) == ["progress:learning", "learned", "progress:simulating", "preview",
                             "progress:finishing", "done"]
    learned, result = events[1], events[-1]["body"]
    assert learned["omega"] == result["omega"] and learned["confidence"] == result["confidence"]
    assert_prefix(events[3]["poses"], client.get(result["video_url"]).json())
    deployed = Omega.from_sequence(result["omega_deployed"])
    assert [i["name"] for i in result["confidence"]["items"]] == ["speed", "head angle", "gait"]
    assert all(0 <= i["certainty"] <= 1 for i in result["confidence"]["items"])
    assert "gait_probabilities" in result  # None until the learner gives them
    robot = result["robot"]
    assert robot["controller"] == f"neural_controller_{deployed.gait}"
    assert robot["cmd_vel"]["msg"]["linear"]["x"] == pytest.approx(deployed.velocity)
    assert robot["cmd_pose"]["topic"] == "/cmd_pose" and any("/cmd_vel" in s for s in robot["shell"])

    events = streamed(client, f"/api/sessions/{sid}/refine", {})
    assert kinds(events) == ["progress:simulating", "preview", "progress:finishing", "done"]
    second = events[-1]["body"]
    assert second["round"] == 2 and second["relative_to"]["round"] == 1
    assert second["relative_to"]["omega"] == pytest.approx(result["omega_deployed"])
    # the preview shows every card of the round, those shown again from round one too
    first_round = client.get(f"/api/sessions/{sid}").json()["rounds"][0]["candidates"]
    assert len(events[1]["candidates"]) == len(second["candidates"]) == 2 * len(first_round)
    # every card says how it differs from the last result, from the two omegas alone
    for pc, c in zip(events[1]["candidates"], second["candidates"]):
        assert c["relation"] == pc["relation"] == relation_words(Omega.from_sequence(c["omega"]), deployed)
        if Omega.from_sequence(c["omega"]) == deployed:
            assert c["relation"] == "your last result"
    history = client.get(f"/api/sessions/{sid}").json()
    assert history["rounds"][1]["relative_to"]["round"] == 1
    assert [c["relation"] for c in history["rounds"][1]["candidates"]] == \
        [c["relation"] for c in second["candidates"]]
    assert history["rounds"][0]["relative_to"] is None


def test_a_stream_that_cannot_start_is_an_ordinary_error(client, session_round):
    """What fails before any work (validation, an unknown session) is a plain JSON error, with
    its status; a client asking for a stream gets no half stream."""
    sid = session_round["session_id"]
    for path, body, status in [(f"/api/sessions/{sid}/ranking", {"order": [["nope"], ["x"]]}, 400),
                               ("/api/sessions/deadbeef00/ranking", {"order": [["a"], ["b"]]}, 404),
                               ("/api/sessions", {"description": ""}, 400)]:
        r = client.post(path, json=body, headers=NDJSON)
        assert r.status_code == status and r.headers["content-type"] == "application/json", r.text
        assert isinstance(r.json()["error"], str)


def _learned_session(client, description):
    data = client.post("/api/sessions", json={"description": description, "n": 2}).json()
    a, b = (c["id"] for c in data["candidates"])
    assert client.post(f"/api/sessions/{data['session_id']}/ranking",
                       json={"order": [[a], [b]]}).status_code == 200
    return data["session_id"]


def test_library_names_rename_and_delete(client):
    one, two = _learned_session(client, "a sneaky dog"), _learned_session(client, "a sly dog")
    r = client.post("/api/behaviours", json={"name": "sneaky pup", "session_id": one})
    assert r.status_code == 201, r.text
    first = r.json()["id"]
    # names are unique, ignoring case; the 409 suggests a free one
    r = client.post("/api/behaviours", json={"name": "Sneaky Pup", "session_id": two})
    assert r.status_code == 409 and "already" in r.json()["error"]
    assert r.json()["suggestion"] == "Sneaky Pup 2"
    r = client.post("/api/behaviours", json={"name": r.json()["suggestion"], "session_id": two})
    assert r.status_code == 201
    second = r.json()["id"]
    names = [b["name"] for b in client.get("/api/behaviours").json()["behaviours"]]
    assert names.count("sneaky pup") == 1 and "Sneaky Pup 2" in names

    # rename: by the saving session only, validated like a save, unique too
    r = client.patch(f"/api/behaviours/{second}", json={"name": "SNEAKY PUP", "session_id": two})
    assert r.status_code == 409 and r.json()["suggestion"] == "SNEAKY PUP 2"
    r = client.patch(f"/api/behaviours/{second}", json={"name": "sly pup", "session_id": one})
    assert r.status_code == 403 and "session" in r.json()["error"]
    for body, message in [({"name": "", "session_id": two}, "empty"),
                          ({"name": "n" * 101, "session_id": two}, "limit"),
                          ({"session_id": two}, "name is missing"),
                          ({"name": "sly pup"}, "session_id is missing")]:
        r = client.patch(f"/api/behaviours/{second}", json=body)
        assert r.status_code == 400 and message in r.json()["error"], (body, r.text)
    r = client.patch(f"/api/behaviours/{second}", json={"name": "sly pup", "session_id": two})
    assert r.status_code == 200 and r.json()["name"] == "sly pup"
    r = client.patch(f"/api/behaviours/{second}", json={"name": "sly pup", "session_id": two})
    assert r.status_code == 200  # its own name is no conflict
    assert client.patch("/api/behaviours/bnope", json={"name": "x", "session_id": two}).status_code == 404
    r = client.patch(f"/api/behaviours/{second}", content=b"name=x",
                     headers={"content-type": "text/plain"})
    assert r.status_code == 415

    # the export says how to run it on the robot
    doc = client.get(f"/api/behaviours/{second}/export").json()
    assert doc["name"] == "sly pup" and doc["robot"]["controller"].startswith("neural_controller_")

    # delete: by the saving session only; the name is free again
    r = client.request("DELETE", f"/api/behaviours/{first}", json={"session_id": two})
    assert r.status_code == 403
    assert client.request("DELETE", f"/api/behaviours/{first}").status_code == 400  # no key
    r = client.request("DELETE", f"/api/behaviours/{first}", json={"session_id": one})
    assert r.status_code == 200 and r.json() == {"id": first, "name": "sneaky pup", "deleted": True}
    assert client.get(f"/api/behaviours/{first}").status_code == 404
    assert client.request("DELETE", f"/api/behaviours/{first}", json={"session_id": one}).status_code == 404
    assert first not in [b["id"] for b in client.get("/api/behaviours").json()["behaviours"]]
    r = client.post("/api/behaviours", json={"name": "sneaky pup", "session_id": one})
    assert r.status_code == 201
    assert client.get(f"/api/sessions/{one}").json()["result"] is not None  # the session stays


def test_suggested_names_keep_to_the_limit(tmp_path):
    store = Store(tmp_path / "db.sqlite3")
    store.create_session("s1", "a dog", 2, "offline", "learned", "interactive", [])
    ranking = store.add_ranking("s1", 1, [["a"], ["b"]])
    store.add_result(ranking, "s1", 1, NewResult([0.1, 0, 1, 0, 0], [0.1, 0, 1, 0, 0], {}, 0.5,
                                                 None, "0" * 24, {}))
    long = "p" * 100
    store.add_behaviour("b1", long, "s1", store.result_for(ranking)["id"])
    with pytest.raises(NameTaken) as info:
        store.add_behaviour("b2", long.upper(), "s1", store.result_for(ranking)["id"])
    assert len(info.value.suggestion) == 100 and info.value.suggestion.endswith(" 2")


def test_an_older_database_gains_the_new_column(tmp_path):
    path = tmp_path / "old.sqlite3"
    old = SCHEMA.replace(",\n    gait_probabilities TEXT", "").replace(
        "CREATE INDEX IF NOT EXISTS behaviours_name ON behaviours(name COLLATE NOCASE);\n", "")
    assert "gait_probabilities" not in old.split("CREATE TABLE IF NOT EXISTS behaviours")[0].split("results")[-1]
    conn = sqlite3.connect(path)
    conn.executescript(old)
    conn.close()
    Store(path)
    conn = sqlite3.connect(path)
    try:
        cols = {r[1] for r in conn.execute("PRAGMA table_info(results)")}
    finally:
        conn.close()
    assert "gait_probabilities" in cols


def test_a_session_is_there_and_says_what_it_does_from_its_first_line(server, client):
    """The session's row is stored before anything is simulated, and its history says what
    its request is doing ("working", with the preview so far), so a page reloaded at any point
    of the wait finds both; the understanding of the description is kept with it."""
    import threading

    busy = threading.Thread(target=lambda: server.client().post(
        "/api/sessions", json={"description": "someone else's nine dogs", "n": 9}))
    busy.start()  # the simulator is taken: ours waits, long enough to look at
    try:
        seen = {}
        with client.stream("POST", "/api/sessions", json={"description": "一只紧张的狗", "n": 2},
                           headers=NDJSON) as r:
            for line in r.iter_lines():
                event = json.loads(line)
                if event["event"] == "session":
                    with server.client() as other:  # another tab: a reload
                        seen["session"] = other.get(f"/api/sessions/{event['session_id']}").json()
                        seen["rank"] = other.post(f"/api/sessions/{event['session_id']}/ranking",
                                                  json={"order": [["a"], ["b"]]})
                elif event["event"] == "preview" and "preview" not in seen:
                    with server.client() as other:
                        seen["preview"] = other.get(f"/api/sessions/{event['session_id']}").json()
                elif event["event"] == "done":
                    body = event["body"]
    finally:
        busy.join()
    first = seen["session"]
    assert first["session_id"] == body["session_id"] and first["rounds"] == [] and first["round"] == 0
    assert first["working"]["kind"] == "round" and first["working"]["round"] == 1
    assert first["working"]["text"]  # words for the wait
    assert first["understanding"]["understood"] is False  # Chinese: far from every entry
    during = seen["preview"]["working"]["preview"]
    assert [c["id"] for c in during["candidates"]] == [c["id"] for c in body["candidates"]]
    after = client.get(f"/api/sessions/{body['session_id']}").json()
    assert after["working"] is None and len(after["rounds"]) == 1 and after["saved"] == []
    # ranking before the candidates exist is a clear conflict, not a confusing 400
    assert seen["rank"].status_code == 409 and "still being made" in seen["rank"].json()["error"]
    r = client.post("/api/sessions", json={"description": "a calm dog walking", "n": 2})
    assert r.status_code == 201
    assert client.get(f"/api/sessions/{r.json()['session_id']}").json()["understanding"]["understood"] is True
