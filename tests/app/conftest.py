"""Fixtures: the real server (see app_server.Server), once for the API tests."""

from __future__ import annotations

import pytest

from app_server import Server


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    srv = Server(tmp_path_factory.mktemp("gaitpref-app")).start()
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
