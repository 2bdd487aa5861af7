"""The HTTP API against the real server (uvicorn in a subprocess on loopback)."""

from __future__ import annotations

import json

import pytest

from gaitpref.task.omega import Omega


def _ids(round_json):
    return [c["id"] for c in round_json["candidates"]]


def _check_round(data, n, round_):
    assert data["round"] == round_ and isinstance(data["session_id"], str)
    assert len(data["candidates"]) == n
    assert len({c["id"] for c in data["candidates"]}) == n
    for c in data["candidates"]:
        assert set(c) >= {"id", "omega", "video_url", "summary"}
        Omega.from_sequence(c["omega"])  # valid, in bounds
        assert c["summary"]["omega"] == pytest.approx(c["omega"])
        assert c["video_url"].startswith("/api/rollouts/")


def _check_poses(client, url, model):
    r = client.get(url)
    assert r.status_code == 200, r.text
    p = r.json()
    nb = len(model["bodies"])
    assert p["n_bodies"] == nb and p["fps"] == pytest.approx(25)
    assert p["n_frames"] > 10
    assert len(p["pos"]) == p["n_frames"] * nb * 3 and len(p["quat"]) == p["n_frames"] * nb * 4
    # the base moves: the robot is not a still picture
    xs = p["pos"][0::nb * 3]
    assert max(xs) - min(xs) > 0.01 or p["n_frames"] < 50
    return p


def test_page_static_files_and_model(client):
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    assert 'id="description"' in r.text and "/static/app.js" in r.text
    # one document: the shared head (static/head.html), then the page's body
    assert r.text.startswith("<!doctype html>") and r.text.count("<head>") == r.text.count("<body>") == 1
    assert "<title>gaitpref: shape how the robot moves</title>" in r.text and "$" not in r.text
    for path in ("/static/app.js", "/static/viewer.js", "/static/style.css",
                 "/static/vendor/three/three.module.js", "/static/vendor/three/three.core.js",
                 "/static/vendor/three/LICENSE"):
        assert client.get(path).status_code == 200, path
    assert "MIT" in client.get("/static/vendor/three/LICENSE").text
    model = client.get("/api/model").json()
    assert {g["type"] for g in model["geoms"]} >= {"box", "sphere", "capsule", "cylinder"}
    for g in model["geoms"]:
        assert set(g) >= {"type", "size", "rgba", "body", "pos", "quat"}
        assert 0 <= g["body"] < len(model["bodies"])
    from gaitpref.robot.model import BASE_BODY

    assert model["bodies"][0] == BASE_BODY  # the viewer follows the first body


def test_whole_loop(client):
    model = client.get("/api/model").json()
    r = client.post("/api/sessions", json={"description": "a proud and bouncy dog", "n": 4})
    assert r.status_code == 201, r.text
    first = r.json()
    _check_round(first, 4, 1)
    sid = first["session_id"]
    for c in first["candidates"]:
        _check_poses(client, c["video_url"], model)
    ids = _ids(first)

    # rank with a tie: ids[2] best, ids[0] = ids[3], ids[1] worst
    order = [[ids[2]], [ids[0], ids[3]], [ids[1]]]
    r = client.post(f"/api/sessions/{sid}/ranking", json={"order": order})
    assert r.status_code == 200, r.text
    learned = r.json()
    assert set(learned) >= {"omega", "omega_deployed", "uncertainty", "video_url", "summary"}
    raw, dep = Omega.from_sequence(learned["omega"]), Omega.from_sequence(learned["omega_deployed"])
    assert dep == raw.deployed() and dep.is_deployed()
    assert set(learned["uncertainty"]) == {"velocity", "pitch", "trot", "pace", "bound"}
    assert all(u is None or u >= 0 for u in learned["uncertainty"].values())
    assert learned["summary"]["omega"] == pytest.approx(learned["omega_deployed"])
    assert isinstance(learned["omega_words"], str) and learned["omega_words"]
    _check_poses(client, learned["video_url"], model)

    # refine: a new round centred on what was learned
    r = client.post(f"/api/sessions/{sid}/refine", json={})
    assert r.status_code == 200, r.text
    second = r.json()
    # four new candidates, then round one's four shown again in its ranking's order (the tie
    # in the order it was given), with the very rollouts round one showed
    _check_round(second, 4 + 4, 2)
    assert second["candidates"][0]["omega"] == pytest.approx(learned["omega_deployed"])
    by_id = {c["id"]: c for c in first["candidates"]}
    again = [by_id[cid] for group in order for cid in group]
    for shown, old, place in zip(second["candidates"][4:], again, ("1st", "2nd", "2nd", "4th")):
        assert shown["omega"] == old["omega"] and shown["video_url"] == old["video_url"]
        assert shown["rationale"].startswith(f"shown again from round 1, where you ranked it {place}")
        assert shown["again"] == f"round 1, ranked {place}"
    assert all(c["again"] is None for c in second["candidates"][:4] + first["candidates"])
    centre = dep
    for c in second["candidates"][:4]:
        o = Omega.from_sequence(c["omega"])
        assert abs(o.velocity - centre.velocity) <= 0.5 and abs(o.pitch - centre.pitch) <= 0.3
    ids2 = _ids(second)
    r = client.post(f"/api/sessions/{sid}/ranking", json={"order": [[i] for i in reversed(ids2)]})
    assert r.status_code == 200, r.text
    learned2 = r.json()
    assert learned2["round"] == 2

    # the whole history
    h = client.get(f"/api/sessions/{sid}").json()
    assert h["description"] == "a proud and bouncy dog" and h["n"] == 4
    assert [x["round"] for x in h["rounds"]] == [1, 2]
    assert h["rounds"][0]["ranking"] == order
    assert h["rounds"][0]["result"]["omega"] == pytest.approx(learned["omega"])
    assert h["rounds"][1]["result"]["omega"] == pytest.approx(learned2["omega"])
    assert h["result"]["round"] == 2

    # save, list, replay, export
    r = client.post("/api/behaviours", json={"name": "proud bounce", "session_id": sid})
    assert r.status_code == 201, r.text
    saved = r.json()
    assert saved["name"] == "proud bounce" and saved["omega"] == pytest.approx(learned2["omega"])
    listed = client.get("/api/behaviours").json()["behaviours"]
    assert saved["id"] in [b["id"] for b in listed]
    entry = next(b for b in listed if b["id"] == saved["id"])
    _check_poses(client, entry["video_url"], model)
    exp = client.get(entry["export_url"])
    assert exp.status_code == 200 and "attachment" in exp.headers["content-disposition"]
    doc = json.loads(exp.text)
    assert doc["name"] == "proud bounce" and doc["omega"] == pytest.approx(learned2["omega"])
    assert doc["description"] == "a proud and bouncy dog"
    assert client.get(f"/api/behaviours/{saved['id']}").json()["id"] == saved["id"]


def test_n_bounds_and_default(client):
    r = client.post("/api/sessions", json={"description": "a tiny shy puppy", "n": 2})
    assert r.status_code == 201 and len(r.json()["candidates"]) == 2
    r = client.post("/api/sessions", json={"description": "a dog that wants to play"})
    assert r.status_code == 201 and len(r.json()["candidates"]) == 4  # the default n
    r = client.post("/api/sessions", json={"description": "nine ways to walk", "n": 9})
    assert r.status_code == 201, r.text
    assert [c["label"] for c in r.json()["candidates"]] == list("ABCDEFGHI")


# every bad input: 4xx with {"error": "..."} --------------------------------------------------
BAD_SESSIONS = [
    ({}, "description is missing"),
    ({"description": ""}, "empty"),
    ({"description": "   \n "}, "empty"),
    ({"description": "x" * 501}, "501"),
    ({"description": 42}, "string"),
    ({"description": ["a dog"]}, "string"),
    ({"description": "a dog", "n": 1}, "n must"),
    ({"description": "a dog", "n": 10}, "n must"),
    ({"description": "a dog", "n": -3}, "n must"),
    ({"description": "a dog", "n": "4"}, "n must"),
    ({"description": "a dog", "n": 4.5}, "n must"),
    ({"description": "a dog", "n": True}, "n must"),
    ({"description": "a dog", "n": None}, None),  # null n = the default: accepted
    ({"description": "a dog", "backend": "gpt-9"}, "backend"),
    ({"description": "a dog", "backend": 3}, "backend"),
]


@pytest.mark.parametrize("body,message", BAD_SESSIONS)
def test_bad_session_requests(client, body, message):
    r = client.post("/api/sessions", json=body)
    if message is None:
        assert r.status_code == 201
        return
    assert 400 <= r.status_code < 500, r.text
    assert message in r.json()["error"]


def test_description_of_500_chars_is_accepted(client):
    r = client.post("/api/sessions", json={"description": ("a calm dog " * 50)[:500], "n": 2})
    assert r.status_code == 201, r.text


@pytest.mark.parametrize("raw,ctype", [
    (b"", "application/json"),
    (b"{not json", "application/json"),
    (b"[1, 2]", "application/json"),
    (b'"a dog"', "application/json"),
    (b"description=a+dog", "application/x-www-form-urlencoded"),
    (b"\xff\xfe\x00", "application/json"),
])
def test_malformed_bodies(client, raw, ctype):
    r = client.post("/api/sessions", content=raw, headers={"content-type": ctype})
    assert 400 <= r.status_code < 500 and isinstance(r.json()["error"], str)


def test_oversized_body(client):
    r = client.post("/api/sessions", content=b'{"description": "' + b"x" * 70000 + b'"}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 413 and "limit" in r.json()["error"]


def bad_orders(ids):
    a, b, c = ids
    return [
        ({}, "order is missing"),
        ({"order": None}, "order"),
        ({"order": "a,b,c"}, "list"),
        ({"order": {"a": 1}}, "list"),
        ({"order": []}, "empty"),
        ({"order": [[a], [], [b, c]]}, "order[1] is empty"),
        ({"order": [[a], 7, [b, c]]}, "must be a list"),
        ({"order": [[0], [1], [2]]}, "must be a string"),
        ({"order": [[a], [b], [c], ["nope"]]}, "not a candidate"),
        ({"order": [[a], [b], [a], [c]]}, "more than once"),
        ({"order": [[a, a], [b], [c]]}, "more than once"),
        ({"order": [[a], [b]]}, "incomplete"),
        ({"order": [[a, b, c]]}, "ties every"),
    ]


def test_bad_rankings(client, session_round):
    sid, ids = session_round["session_id"], _ids(session_round)
    for body, message in bad_orders(ids):
        r = client.post(f"/api/sessions/{sid}/ranking", json=body)
        assert 400 <= r.status_code < 500, (body, r.text)
        assert message in r.json()["error"], (body, r.json())
    # none of them was stored
    assert client.get(f"/api/sessions/{sid}").json()["rounds"][0]["rankings"] == []


def test_ranking_from_another_round_is_rejected(client, session_round):
    other = client.post("/api/sessions", json={"description": "a lazy cat", "n": 3}).json()
    r = client.post(f"/api/sessions/{session_round['session_id']}/ranking",
                    json={"order": [[i] for i in _ids(other)]})
    assert r.status_code == 400 and "not a candidate" in r.json()["error"]


def test_unknown_ids_and_state_errors(client, session_round):
    assert client.get("/api/sessions/deadbeef0000").status_code == 404
    for path in ("/api/sessions/deadbeef0000/ranking", "/api/sessions/deadbeef0000/refine"):
        r = client.post(path, json={"order": [["x"], ["y"]]})
        assert r.status_code == 404 and "no session" in r.json()["error"]
    sid = session_round["session_id"]
    # refine or save before any ranking of the session: a conflict, not a crash
    fresh = client.post("/api/sessions", json={"description": "a bored dog", "n": 2}).json()
    r = client.post(f"/api/sessions/{fresh['session_id']}/refine", json={})
    assert r.status_code == 409 and "rank" in r.json()["error"]
    r = client.post("/api/behaviours", json={"name": "x", "session_id": fresh["session_id"]})
    assert r.status_code == 409
    r = client.post(f"/api/sessions/{sid}/refine", content=b"[1]",
                    headers={"content-type": "application/json"})
    assert r.status_code == 400
    for body, message in [({}, "name is missing"), ({"name": "", "session_id": sid}, "empty"),
                          ({"name": 5, "session_id": sid}, "string"),
                          ({"name": "n" * 101, "session_id": sid}, "limit"),
                          ({"name": "ok"}, "session_id is missing"),
                          ({"name": "ok", "session_id": 12}, "string"),
                          ({"name": "ok", "session_id": "nope"}, "no session")]:
        r = client.post("/api/behaviours", json=body)
        assert 400 <= r.status_code < 500 and message in r.json()["error"], (body, r.text)
    for path in ("/api/behaviours/bnope", "/api/behaviours/bnope/export",
                 "/api/rollouts/0123456789abcdef01234567/poses",
                 "/api/rollouts/../../etc/passwd/poses", "/api/rollouts/zz/video.mp4",
                 "/api/rollouts/0123456789abcdef01234567/summary", "/api/nothing-here"):
        r = client.get(path)
        assert r.status_code == 404, path
        assert isinstance(r.json()["error"], str)
    r = client.delete("/api/behaviours")
    assert r.status_code == 405 and "not allowed" in r.json()["error"]
    r = client.get("/api/sessions")
    assert r.status_code == 405 and "error" in r.json()
    assert client.get("/api/health").json()["ok"] is True  # still serving


def test_reranking_a_round_replaces_its_result(client):
    data = client.post("/api/sessions", json={"description": "an excited dog", "n": 2}).json()
    sid, (a, b) = data["session_id"], _ids(data)
    r1 = client.post(f"/api/sessions/{sid}/ranking", json={"order": [[a], [b]]}).json()
    r2 = client.post(f"/api/sessions/{sid}/ranking", json={"order": [b, a]}).json()  # bare ids
    h = client.get(f"/api/sessions/{sid}").json()
    assert [k["order"] for k in h["rounds"][0]["rankings"]] == [[[a], [b]], [[b], [a]]]
    assert h["rounds"][0]["ranking"] == [[b], [a]]
    assert h["result"]["omega"] == pytest.approx(r2["omega"])
    assert r1["round"] == r2["round"] == 1


def test_public_listings_give_out_no_session_ids(client):
    """A session id is the key to change that session (rank, refine, save): the library,
    which anyone who can reach the server may read, must not list it."""
    data = client.post("/api/sessions", json={"description": "a cheeky dog", "n": 2}).json()
    sid, (a, b) = data["session_id"], _ids(data)
    assert len(sid) >= 32 and int(sid, 16) >= 0  # 128 random bits, not guessable
    assert client.post(f"/api/sessions/{sid}/ranking", json={"order": [[a], [b]]}).status_code == 200
    r = client.post("/api/behaviours", json={"name": "cheeky", "session_id": sid})
    assert r.status_code == 201, r.text
    bid = r.json()["id"]
    for response in (r, client.get("/api/behaviours"), client.get(f"/api/behaviours/{bid}"),
                     client.get(f"/api/behaviours/{bid}/export")):
        assert response.status_code in (200, 201)
        assert sid not in response.text and "session_id" not in response.text, response.text[:200]
