"""Fixtures: the real server (see app_server.Server), once for the API tests."""

from __future__ import annotations

import pytest

from app_server import Server


STUDY_TOML = """
[study]
title = "Test study"
n = 3
tasks = ["a fearful dog", "a playful dog"]
"""


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    # One server for all API, browser and study tests (each start costs ~10 s of torch and
    # model loading): study mode only adds the /study routes to the same app.
    data = tmp_path_factory.mktemp("gaitpref-app")
    (data / "study.toml").write_text(STUDY_TOML)
    srv = Server(data, extra=["--study", str(data / "study.toml")]).start()
    yield srv
    srv.stop()


@pytest.fixture()
def client(server):
    with server.client() as c:
        yield c


@pytest.fixture(scope="session")
def session_round(server):
    """One session created once for the tests that only need candidates to rank."""
    with server.client() as c:
        r = c.post("/api/sessions", json={"description": "a nervous dog", "n": 3})
        assert r.status_code == 201, r.text
        return r.json()
