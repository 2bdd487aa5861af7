"""SQLite persistence (WAL): sessions, rounds, candidates, rankings, results, behaviours.

Every write a request makes is one transaction (`with store.tx() as db:`); rollouts are files
by content hash (see pipeline), referenced here by hash, written before the rows that name
them. So a server killed at any moment leaves either the old state or the new one."""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

SCHEMA = """
CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY,
    description TEXT NOT NULL,
    n INTEGER NOT NULL,
    backend TEXT NOT NULL,
    policy TEXT NOT NULL,
    kind TEXT NOT NULL DEFAULT 'interactive',
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS rounds (
    session_id TEXT NOT NULL REFERENCES sessions(id),
    round INTEGER NOT NULL,
    source TEXT NOT NULL,              -- 'language' or 'refine'
    created REAL NOT NULL,
    PRIMARY KEY (session_id, round)
);
CREATE TABLE IF NOT EXISTS candidates (
    id TEXT PRIMARY KEY,
    session_id TEXT NOT NULL,
    round INTEGER NOT NULL,
    idx INTEGER NOT NULL,
    omega TEXT NOT NULL,               -- JSON list
    rationale TEXT NOT NULL DEFAULT '',
    rollout TEXT NOT NULL,             -- content hash
    summary TEXT NOT NULL,             -- JSON
    UNIQUE (session_id, round, idx),
    FOREIGN KEY (session_id, round) REFERENCES rounds(session_id, round)
);
CREATE TABLE IF NOT EXISTS rankings (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    session_id TEXT NOT NULL,
    round INTEGER NOT NULL,
    ranking TEXT NOT NULL,             -- JSON [[candidate ids best first]]
    created REAL NOT NULL,
    FOREIGN KEY (session_id, round) REFERENCES rounds(session_id, round)
);
CREATE TABLE IF NOT EXISTS results (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    ranking_id INTEGER NOT NULL UNIQUE REFERENCES rankings(id),
    session_id TEXT NOT NULL,
    round INTEGER NOT NULL,
    omega TEXT NOT NULL,
    omega_deployed TEXT NOT NULL,
    uncertainty TEXT NOT NULL,
    loss REAL NOT NULL,
    accuracy REAL,
    rollout TEXT NOT NULL,
    summary TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS behaviours (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    session_id TEXT NOT NULL REFERENCES sessions(id),
    result_id INTEGER NOT NULL REFERENCES results(id),
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS study_entries (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    participant TEXT NOT NULL,
    task TEXT NOT NULL,
    session_id TEXT,
    payload TEXT NOT NULL,            -- JSON: methods' omegas, ratings, best pick
    created REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS candidates_round ON candidates(session_id, round);
CREATE INDEX IF NOT EXISTS rankings_round ON rankings(session_id, round);
"""


class Store:
    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        self._conn().executescript(SCHEMA)  # idempotent; executescript commits by itself

    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, timeout=30, isolation_level=None)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")  # a committed ranking survives power loss
            conn.execute("PRAGMA foreign_keys=ON")
            self._local.conn = conn
        return conn

    @contextmanager
    def tx(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        else:
            conn.execute("COMMIT")

    def read(self) -> sqlite3.Connection:
        return self._conn()

    # reads --------------------------------------------------------------------------------
    def session(self, session_id: str) -> sqlite3.Row | None:
        return self.read().execute("SELECT * FROM sessions WHERE id = ?", (session_id,)).fetchone()

    def latest_round(self, session_id: str) -> int:
        row = self.read().execute("SELECT MAX(round) FROM rounds WHERE session_id = ?",
                                  (session_id,)).fetchone()
        return int(row[0] or 0)

    def candidates(self, session_id: str, round_: int) -> list[sqlite3.Row]:
        return self.read().execute(
            "SELECT * FROM candidates WHERE session_id = ? AND round = ? ORDER BY idx",
            (session_id, round_)).fetchall()

    def latest_ranking(self, session_id: str, round_: int) -> sqlite3.Row | None:
        return self.read().execute(
            "SELECT * FROM rankings WHERE session_id = ? AND round = ? ORDER BY id DESC LIMIT 1",
            (session_id, round_)).fetchone()

    def result_for(self, ranking_id: int) -> sqlite3.Row | None:
        return self.read().execute("SELECT * FROM results WHERE ranking_id = ?",
                                   (ranking_id,)).fetchone()

    def latest_result(self, session_id: str) -> sqlite3.Row | None:
        return self.read().execute(
            "SELECT * FROM results WHERE session_id = ? ORDER BY round DESC, id DESC LIMIT 1",
            (session_id,)).fetchone()

    def rounds(self, session_id: str) -> list[sqlite3.Row]:
        return self.read().execute("SELECT * FROM rounds WHERE session_id = ? ORDER BY round",
                                   (session_id,)).fetchall()

    def rankings(self, session_id: str, round_: int) -> list[sqlite3.Row]:
        return self.read().execute(
            "SELECT * FROM rankings WHERE session_id = ? AND round = ? ORDER BY id",
            (session_id, round_)).fetchall()

    def behaviours(self) -> list[sqlite3.Row]:
        return self.read().execute(
            "SELECT b.id, b.name, b.session_id, b.created, r.round, r.omega, r.omega_deployed, "
            "r.uncertainty, r.rollout, r.summary, s.description FROM behaviours b "
            "JOIN results r ON r.id = b.result_id JOIN sessions s ON s.id = b.session_id "
            "ORDER BY b.created DESC, b.rowid DESC").fetchall()

    def behaviour(self, behaviour_id: str) -> sqlite3.Row | None:
        return self.read().execute(
            "SELECT b.id, b.name, b.session_id, b.created, r.round, r.omega, r.omega_deployed, "
            "r.uncertainty, r.rollout, r.summary, s.description FROM behaviours b "
            "JOIN results r ON r.id = b.result_id JOIN sessions s ON s.id = b.session_id "
            "WHERE b.id = ?", (behaviour_id,)).fetchone()


def now() -> float:
    return time.time()


def dumps(value) -> str:
    return json.dumps(value, separators=(",", ":"))
