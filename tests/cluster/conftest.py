"""Fixtures: a two-node Ray cluster for the session, and the process groups of commands a
test starts (see ray_nodes)."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import pytest

from ray_nodes import TwoNodes, end_groups

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "app"))  # app_server.Server


@pytest.fixture(scope="session")
def two_nodes_starting():
    """The two-node cluster, started in the background (about half a minute on a busy 2-core
    machine) while the tests before its first user run."""
    cluster = TwoNodes()
    failure: list[BaseException] = []

    def start() -> None:
        try:
            cluster.start()
        except BaseException as exc:  # noqa: BLE001 (raised again by two_nodes)
            failure.append(exc)

    thread = threading.Thread(target=start, name="two-nodes", daemon=True)
    thread.start()
    try:
        yield cluster, thread, failure
    finally:
        thread.join(timeout=300)
        cluster.stop()


@pytest.fixture(scope="session")
def two_nodes(two_nodes_starting):
    cluster, thread, failure = two_nodes_starting
    thread.join(timeout=300)
    if failure:
        raise failure[0]
    assert not thread.is_alive(), "the two-node cluster did not start in 300 s"
    return cluster


@pytest.fixture()
def own_session():
    """Process groups of commands a test starts in sessions of their own (Popen with
    start_new_session=True: pgid = pid), ended whatever the test's outcome: a command that
    starts a local Ray cluster takes its GCS, raylet and workers with it."""
    pgids: list[int] = []
    yield pgids
    end_groups(pgids)
