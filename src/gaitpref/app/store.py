"""SQLite persistence (WAL): sessions, rounds, candidates, rankings, results, behaviours, the
user study's trials. Every read and every write the app makes is a method here.

Each write is one transaction; rollouts are files by content hash (see pipeline), referenced
here by hash and written before the rows that name them. A ranking is committed before its
fit starts and its result after, so a server killed between the two keeps the ranking and
fits it again on the next start (`pending_rankings`)."""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

from gaitpref.errors import ConfigError
from gaitpref.task.omega import Omega

SCHEMA = """
CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY,
    description TEXT NOT NULL,
    n INTEGER NOT NULL,
    backend TEXT NOT NULL,
    policy TEXT NOT NULL,
    kind TEXT NOT NULL DEFAULT 'interactive',  -- or 'study-lgpl' / 'study-pl'
    created REAL NOT NULL,
    understanding TEXT                 -- JSON: how well the generator understood it, or NULL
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
    created REAL NOT NULL,
    gait_probabilities TEXT            -- JSON {trot, pace, bound}, where the learner gives them
);
CREATE TABLE IF NOT EXISTS behaviours (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    session_id TEXT NOT NULL REFERENCES sessions(id),
    result_id INTEGER NOT NULL REFERENCES results(id),
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS study_trials (
    id TEXT PRIMARY KEY,
    participant TEXT NOT NULL,
    description TEXT NOT NULL,
    lgpl_session TEXT NOT NULL,
    pl_session TEXT NOT NULL,
    set_order TEXT NOT NULL,           -- JSON: which method each blinded set is
    l2r_omega TEXT NOT NULL, l2r_rollout TEXT NOT NULL, l2r_summary TEXT NOT NULL,
    feedback TEXT, l2rf_omega TEXT, l2rf_rollout TEXT, l2rf_summary TEXT,
    final_order TEXT,                  -- JSON: the method behind each blinded final label
    ratings TEXT,                      -- JSON {method: 1-7}
    best TEXT,                         -- method picked as best
    created REAL NOT NULL,
    completed REAL
);
CREATE TABLE IF NOT EXISTS renders (  -- background MP4s still to make; survives a stop
    rollout TEXT PRIMARY KEY,
    queued REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS behaviours_name ON behaviours(name COLLATE NOCASE);
CREATE INDEX IF NOT EXISTS candidates_round ON candidates(session_id, round);
CREATE INDEX IF NOT EXISTS rankings_round ON rankings(session_id, round);
"""

MAX_NAME = 100  # characters in a behaviour's name (the API checks it; suggestions keep to it)

# Columns added after a database's tables may have been made: (table, column, declaration).
MIGRATIONS = (("results", "gait_probabilities", "TEXT"), ("sessions", "understanding", "TEXT"))

_BEHAVIOUR = ("SELECT b.id, b.name, b.session_id, b.created, r.round, r.omega, r.omega_deployed, "
              "r.uncertainty, r.gait_probabilities, r.rollout, r.summary, s.description "
              "FROM behaviours b "
              "JOIN results r ON r.id = b.result_id JOIN sessions s ON s.id = b.session_id ")


class StoreConflict(Exception):
    """A write lost a race with another request (e.g. two refines of one round)."""


class NameTaken(StoreConflict):
    """A behaviour of that name (ignoring case and surrounding space) is in the library."""

    def __init__(self, name: str, suggestion: str) -> None:
        super().__init__(f"a behaviour named {name!r} is in the library already")
        self.name = name
        self.suggestion = suggestion


@dataclass(frozen=True)
class NewCandidate:
    id: str
    omega: Omega | list[float]
    rationale: str
    rollout: str
    summary: dict


@dataclass(frozen=True)
class NewResult:
    omega: Omega | list[float]
    omega_deployed: Omega | list[float]
    uncertainty: dict
    loss: float
    accuracy: float | None
    rollout: str
    summary: dict
    gait_probabilities: dict | None = None


Record = dict  # a row by column name, its JSON columns decoded (see decode)

# Columns that hold JSON text: omegas (lists of COMPONENTS) are read as Omega, the rest as the
# lists and dicts they were written from.
OMEGA_COLUMNS = frozenset({"omega", "omega_deployed", "l2r_omega", "l2rf_omega"})
JSON_COLUMNS = frozenset({"understanding", "summary", "ranking", "uncertainty",
                          "gait_probabilities", "set_order", "l2r_summary", "l2rf_summary",
                          "final_order", "ratings"})


def decode(row: sqlite3.Row) -> Record:
    """A row as a dict, JSON columns decoded and NULL kept as None."""
    record = {}
    for key in row.keys():
        value = row[key]
        if value is not None and key in OMEGA_COLUMNS:
            value = Omega.from_sequence(json.loads(value))
        elif value is not None and key in JSON_COLUMNS:
            value = json.loads(value)
        record[key] = value
    return record


SQLITE_HEADER = b"SQLite format 3\x00"  # the first 16 bytes of every database file


def prepare_database(path: Path) -> None:
    """Check that `path` is an SQLite database or can become one, and make it private (0600,
    its -wal and -shm too: participant names and descriptions live in it). A new file is
    created 0600; SQLite then creates -wal and -shm with the database file's permissions,
    whatever the umask (os_unix.c robust_open/findCreateFileMode; its test journal3.test).
    ConfigError, with one line to print, for anything else."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"the database {path} is a directory; give --db a file")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            if not path.is_file():  # a FIFO blocks the read below; a device is no database
                raise ConfigError(f"the database {path} is not a regular file; give --db a file")
            with open(path, "rb") as f:
                header = f.read(len(SQLITE_HEADER))
            if header and header != SQLITE_HEADER:
                raise ConfigError(f"{path} is not an SQLite database (it does not start with "
                                  f"SQLite's header); give --db a new path or a gaitpref database")
            if header:
                _check_intact(path)
        else:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        for file in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
            if file.exists() and file.stat().st_mode & 0o077:
                os.chmod(file, 0o600)  # left readable by an older version
    except OSError as exc:
        raise ConfigError(f"cannot use the database {path}: {exc.strerror or exc}") from None


def _check_intact(path: Path) -> None:
    """SQLite's quick_check, read-only: a damaged database is refused at start-up rather than
    failing (or losing rankings) at some later request."""
    try:
        conn = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True, timeout=30)
        try:
            problems = [r[0] for r in conn.execute("PRAGMA quick_check").fetchall()]
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        problems = [str(exc)]
    if problems != ["ok"]:
        raise ConfigError(f"the database {path} is damaged (SQLite's quick_check: "
                          f"{problems[0][:200]}); restore it from a copy or give --db a new path")


class Store:
    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        prepare_database(self.path)
        self._local = threading.local()
        try:
            conn = self._conn()
            # an older database: its tables lack the newer columns the index and queries name
            for table, column, decl in MIGRATIONS:
                cols = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
                if cols and column not in cols:
                    conn.execute(f"ALTER TABLE {table} ADD COLUMN {column} {decl}")
            conn.executescript(SCHEMA)  # idempotent; executescript commits by itself
        except sqlite3.DatabaseError as exc:  # e.g. a damaged file with a good header
            raise ConfigError(f"cannot use the database {self.path}: {exc}") from None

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
    def _tx(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        else:
            conn.execute("COMMIT")

    def _one(self, sql: str, args: Sequence = ()) -> Record | None:
        row = self._conn().execute(sql, args).fetchone()
        return None if row is None else decode(row)

    def _all(self, sql: str, args: Sequence = ()) -> list[Record]:
        return [decode(row) for row in self._conn().execute(sql, args).fetchall()]

    def _column(self, sql: str, args: Sequence = ()) -> list:
        return [row[0] for row in self._conn().execute(sql, args).fetchall()]

    # sessions and rounds --------------------------------------------------------------------
    def create_session(self, session_id: str, description: str, n: int, backend: str,
                       policy: str, kind: str, candidates: Sequence[NewCandidate] | None = None,
                       understanding: dict | None = None) -> None:
        """The session, with its first round in the same transaction if `candidates` is given
        (else add_round adds it once simulated: the session exists, and can be reloaded,
        from the moment it is created)."""
        with self._tx() as db:
            db.execute("INSERT INTO sessions (id, description, n, backend, policy, kind, created, "
                       "understanding) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                       (session_id, description, n, backend, policy, kind, now(),
                        None if understanding is None else dumps(understanding)))
            if candidates is not None:
                _insert_round(db, session_id, 1, "language", candidates)

    def add_round(self, session_id: str, round_: int, source: str,
                  candidates: Sequence[NewCandidate]) -> None:
        """Round `round_` of a session whose latest round is `round_ - 1`; StoreConflict if
        another request added it first."""
        with self._tx() as db:
            latest = db.execute("SELECT MAX(round) FROM rounds WHERE session_id = ?",
                                (session_id,)).fetchone()[0] or 0
            if latest != round_ - 1:
                raise StoreConflict(f"round {round_} of session {session_id} exists already")
            _insert_round(db, session_id, round_, source, candidates)

    def sessions_without_rounds(self) -> list[Record]:
        """Sessions whose first round a stop cut off (created, never simulated)."""
        return self._all("SELECT s.* FROM sessions s WHERE NOT EXISTS "
                         "(SELECT 1 FROM rounds r WHERE r.session_id = s.id) ORDER BY s.created")

    def count_sessions(self) -> int:
        return int(self._column("SELECT COUNT(*) FROM sessions")[0])

    def session(self, session_id: str) -> Record | None:
        return self._one("SELECT * FROM sessions WHERE id = ?", (session_id,))

    def latest_round(self, session_id: str) -> int:
        return int(self._column("SELECT MAX(round) FROM rounds WHERE session_id = ?",
                                (session_id,))[0] or 0)

    def rounds(self, session_id: str) -> list[Record]:
        return self._all("SELECT * FROM rounds WHERE session_id = ? ORDER BY round", (session_id,))

    def candidates(self, session_id: str, round_: int) -> list[Record]:
        return self._all("SELECT * FROM candidates WHERE session_id = ? AND round = ? ORDER BY idx",
                         (session_id, round_))

    # rankings and results ---------------------------------------------------------------------
    def add_ranking(self, session_id: str, round_: int, ranking: list[list[str]]) -> int:
        """StoreConflict if the session is a study set whose trial showed its finals."""
        with self._tx() as db:
            _check_trial_open(db, session_id)
            cur = db.execute("INSERT INTO rankings (session_id, round, ranking, created) "
                             "VALUES (?, ?, ?, ?)", (session_id, round_, dumps(ranking), now()))
            return int(cur.lastrowid)

    def drop_ranking(self, ranking_id: int) -> None:
        """Take back a ranking whose fit failed on its own terms (not a crash)."""
        with self._tx() as db:
            db.execute("DELETE FROM rankings WHERE id = ? AND NOT EXISTS "
                       "(SELECT 1 FROM results WHERE ranking_id = ?)", (ranking_id, ranking_id))

    def add_result(self, ranking_id: int, session_id: str, round_: int, result: NewResult) -> None:
        """StoreConflict, and nothing written, if the session is a study set whose trial showed
        its finals since the ranking came in: the finals were fixed from the results before."""
        with self._tx() as db:
            _check_trial_open(db, session_id)
            db.execute("INSERT OR IGNORE INTO results (ranking_id, session_id, round, omega, "
                       "omega_deployed, uncertainty, loss, accuracy, rollout, summary, created, "
                       "gait_probabilities) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (ranking_id, session_id, round_, dumps(result.omega),
                        dumps(result.omega_deployed), dumps(result.uncertainty), result.loss,
                        result.accuracy, result.rollout, dumps(result.summary), now(),
                        None if result.gait_probabilities is None
                        else dumps(result.gait_probabilities)))

    def rankings(self, session_id: str, round_: int) -> list[Record]:
        return self._all("SELECT * FROM rankings WHERE session_id = ? AND round = ? ORDER BY id",
                         (session_id, round_))

    def latest_ranking(self, session_id: str, round_: int) -> Record | None:
        return self._one("SELECT * FROM rankings WHERE session_id = ? AND round = ? "
                         "ORDER BY id DESC LIMIT 1", (session_id, round_))

    def pending_rankings(self) -> list[Record]:
        """The latest ranking of each round that has no result: a fit cut off by a stop."""
        return self._all(
            "SELECT k.* FROM rankings k LEFT JOIN results r ON r.ranking_id = k.id "
            "WHERE r.id IS NULL AND k.id = (SELECT MAX(id) FROM rankings "
            "WHERE session_id = k.session_id AND round = k.round) ORDER BY k.id")

    def result_for(self, ranking_id: int) -> Record | None:
        return self._one("SELECT * FROM results WHERE ranking_id = ?", (ranking_id,))

    def latest_result(self, session_id: str) -> Record | None:
        return self._one("SELECT * FROM results WHERE session_id = ? ORDER BY round DESC, id DESC "
                         "LIMIT 1", (session_id,))

    # behaviours -------------------------------------------------------------------------------
    def add_behaviour(self, behaviour_id: str, name: str, session_id: str, result_id: int) -> None:
        """NameTaken if the library has that name already (names are unique, ignoring case)."""
        with self._tx() as db:
            _check_name_free(db, name)
            db.execute("INSERT INTO behaviours (id, name, session_id, result_id, created) "
                       "VALUES (?, ?, ?, ?, ?)", (behaviour_id, name, session_id, result_id, now()))

    def rename_behaviour(self, behaviour_id: str, name: str) -> None:
        with self._tx() as db:
            _check_name_free(db, name, behaviour_id)
            db.execute("UPDATE behaviours SET name = ? WHERE id = ?", (name, behaviour_id))

    def delete_behaviour(self, behaviour_id: str) -> bool:
        """Take a behaviour out of the library (its session and result stay)."""
        with self._tx() as db:
            return db.execute("DELETE FROM behaviours WHERE id = ?", (behaviour_id,)).rowcount == 1

    def behaviours(self) -> list[Record]:
        return self._all(_BEHAVIOUR + "ORDER BY b.created DESC, b.rowid DESC")

    def behaviour_ids_of(self, session_id: str) -> list[str]:
        """The library entries saved from a session (whoever holds its id may change them)."""
        return self._column("SELECT id FROM behaviours WHERE session_id = ?", (session_id,))

    def behaviour(self, behaviour_id: str) -> Record | None:
        return self._one(_BEHAVIOUR + "WHERE b.id = ?", (behaviour_id,))

    # the user study ---------------------------------------------------------------------------
    def add_trial(self, trial_id: str, participant: str, description: str, lgpl_session: str,
                  pl_session: str, set_order: list[str], l2r_omega: Omega | list[float], l2r_rollout: str,
                  l2r_summary: dict) -> None:
        with self._tx() as db:
            db.execute("INSERT INTO study_trials (id, participant, description, lgpl_session, "
                       "pl_session, set_order, l2r_omega, l2r_rollout, l2r_summary, created) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (trial_id, participant, description, lgpl_session, pl_session,
                        dumps(set_order), dumps(l2r_omega), l2r_rollout, dumps(l2r_summary), now()))

    def trial(self, trial_id: str) -> Record | None:
        return self._one("SELECT * FROM study_trials WHERE id = ?", (trial_id,))

    def set_feedback(self, trial_id: str, text: str, omega: Omega | list[float], rollout: str,
                     summary: dict) -> None:
        """StoreConflict if the trial's finals were shown meanwhile (they are fixed)."""
        with self._tx() as db:
            cur = db.execute("UPDATE study_trials SET feedback = ?, l2rf_omega = ?, l2rf_rollout = ?, "
                             "l2rf_summary = ? WHERE id = ? AND final_order IS NULL",
                             (text, dumps(omega), rollout, dumps(summary), trial_id))
            if cur.rowcount != 1:
                raise StoreConflict(f"trial {trial_id} showed its finals; it takes no more feedback")

    def fix_final_order(self, trial_id: str, order: list[str]) -> list[str]:
        """Store the order of the final behaviours unless one is stored; return the stored one."""
        with self._tx() as db:
            db.execute("UPDATE study_trials SET final_order = ? "
                       "WHERE id = ? AND final_order IS NULL", (dumps(order), trial_id))
            row = db.execute("SELECT final_order FROM study_trials WHERE id = ?",
                             (trial_id,)).fetchone()
        return decode(row)["final_order"]

    def set_ratings(self, trial_id: str, ratings: dict[str, int], best: str) -> bool:
        """Complete the trial with its ratings; False if it was complete already."""
        with self._tx() as db:
            cur = db.execute("UPDATE study_trials SET ratings = ?, best = ?, completed = ? "
                             "WHERE id = ? AND completed IS NULL",
                             (dumps(ratings), best, now(), trial_id))
            return cur.rowcount == 1


    # the background video queue ---------------------------------------------------------------
    def queue_renders(self, digests: Sequence[str]) -> None:
        with self._tx() as db:
            db.executemany("INSERT OR IGNORE INTO renders (rollout, queued) VALUES (?, ?)",
                           [(d, now()) for d in digests])

    def next_render(self) -> str | None:
        return next(iter(self._column("SELECT rollout FROM renders ORDER BY queued, rowid LIMIT 1")),
                    None)

    def render_done(self, digest: str) -> None:
        with self._tx() as db:
            db.execute("DELETE FROM renders WHERE rollout = ?", (digest,))


def _check_trial_open(db: sqlite3.Connection, session_id: str) -> None:
    """Inside the write's transaction, so that a ranking and a trial's finals are ordered: the
    finals are fixed from the results before them, and nothing after changes them."""
    closed = db.execute("SELECT 1 FROM study_trials WHERE (lgpl_session = ? OR pl_session = ?) "
                        "AND final_order IS NOT NULL", (session_id, session_id)).fetchone()
    if closed is not None:
        raise StoreConflict("the final behaviours of this study trial have been shown; its "
                            "rankings are fixed")


def _check_name_free(db: sqlite3.Connection, name: str, behaviour_id: str | None = None) -> None:
    """NameTaken unless no other behaviour has `name` (case-insensitive); its suggestion is
    the first free "name 2", "name 3", ..."""
    def taken(candidate: str) -> bool:
        return db.execute("SELECT 1 FROM behaviours WHERE name = ? COLLATE NOCASE AND id IS NOT ?",
                          (candidate, behaviour_id)).fetchone() is not None

    if not taken(name):
        return
    k = 2
    while taken(suggestion := f"{name[:MAX_NAME - len(str(k)) - 1].rstrip()} {k}"):
        k += 1
    raise NameTaken(name, suggestion)


def _insert_round(db: sqlite3.Connection, session_id: str, round_: int, source: str,
                  candidates: Sequence[NewCandidate]) -> None:
    db.execute("INSERT INTO rounds (session_id, round, source, created) VALUES (?, ?, ?, ?)",
               (session_id, round_, source, now()))
    for idx, c in enumerate(candidates):
        db.execute("INSERT INTO candidates (id, session_id, round, idx, omega, rationale, rollout, "
                   "summary) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                   (c.id, session_id, round_, idx, dumps(c.omega), c.rationale, c.rollout,
                    dumps(c.summary)))


def now() -> float:
    return time.time()


def dumps(value) -> str:
    """JSON text of a column's value; an Omega is written as its list of COMPONENTS."""
    return json.dumps(value, separators=(",", ":"), default=_omega_list)


def _omega_list(value) -> list[float]:
    if isinstance(value, Omega):
        return value.to_list()
    raise TypeError(f"a {type(value).__name__} is not stored as JSON")
