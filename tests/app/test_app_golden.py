"""The app's golden set (golden/make_golden.py): a database written before the app was split
along its seams opens, and the API answers for it exactly as it did; a new session and its
ranking answer as they did, ids and times aside."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden"
sys.path.insert(0, str(GOLDEN))

from app_server import Server  # noqa: E402
from app_golden import STUDY_TOML, ask_all, read_only  # noqa: E402


@pytest.fixture(scope="module")
def answers(tmp_path_factory):
    data = tmp_path_factory.mktemp("golden")
    (data / "study.toml").write_text(STUDY_TOML)
    shutil.copyfile(GOLDEN / "pre23.sqlite3", data / "gaitpref.sqlite3")
    db = read_only(GOLDEN / "pre23.sqlite3")
    srv = Server(data, extra=["--study", str(data / "study.toml")]).start()
    try:
        with srv.client() as c:
            yield ask_all(c, db)
    finally:
        srv.stop()
        db.close()


EXPECTED = json.loads((GOLDEN / "responses.json").read_text())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_answer_unchanged(answers, name):
    assert answers[name] == EXPECTED[name]
