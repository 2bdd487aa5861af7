"""`gaitpref report DB`: a user study's results (from `gaitpref serve --study`).

Prints each method's win rate (how often participants picked it as the best of the four)
and Likert mean +- standard error, in the layout of the paper's Likert table, and writes a
plot (default: study-report.png beside the database)."""

from __future__ import annotations

import argparse
import json
import math
import sqlite3
from pathlib import Path

COLUMNS = ("PL", "LGPL", "LPL", "L2R", "L2RF")  # the paper's column order; LPL is offline-only


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("db", type=Path, help="the app's SQLite database")
    parser.add_argument("--plot", type=Path, default=None,
                        help="where to write the plot (default DB_DIR/study-report.png)")


def _mean_se(values: list[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, math.sqrt(var / n)


def load_trials(db: Path) -> list[dict]:
    from gaitpref.errors import ConfigError

    if not db.is_file():
        raise ConfigError(f"no database at {db}")
    conn = sqlite3.connect(db.resolve().as_uri() + "?mode=ro", uri=True)
    try:
        rows = conn.execute("SELECT participant, description, ratings, best FROM study_trials "
                            "WHERE completed IS NOT NULL ORDER BY created").fetchall()
    except sqlite3.DatabaseError as exc:
        raise ConfigError(f"{db} has no user-study results ({exc})") from None
    finally:
        conn.close()
    trials = []
    for p, d, r, b in rows:
        try:
            ratings = json.loads(r)
        except (TypeError, ValueError):
            ratings = None
        if not (isinstance(ratings, dict) and all(
                m in COLUMNS and isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 7
                for m, v in ratings.items()) and b in ratings):
            raise ConfigError(f"{db}: a completed trial of participant {p!r} holds malformed ratings "
                              f"{str(r)[:80]!r} (best {b!r})")
        trials.append({"participant": p, "description": d, "ratings": ratings, "best": b})
    return trials


def summarise(trials: list[dict]) -> dict[str, dict]:
    out = {}
    for method in COLUMNS:
        ratings = [t["ratings"][method] for t in trials if method in t["ratings"]]
        if not ratings:
            continue
        mean, se = _mean_se([float(r) for r in ratings])
        wins = [1.0 if t["best"] == method else 0.0 for t in trials if method in t["ratings"]]
        win, _ = _mean_se(wins)
        win_se = math.sqrt(win * (1 - win) / len(wins)) if wins else float("nan")
        out[method] = {"likert": mean, "likert_se": se, "win": win, "win_se": win_se,
                       "n": len(ratings)}
    return out


def _cell(value: float | None, fmt: str) -> str:
    return "x" if value is None or (isinstance(value, float) and math.isnan(value)) else fmt.format(value)


def format_table(stats: dict[str, dict], n_trials: int, n_participants: int) -> str:
    width = 8
    head = f"{'Condition':<14}" + "".join(f"{c:>{width}}" for c in COLUMNS)
    rule = "-" * len(head)

    def row(name, key, fmt):
        return f"{name:<14}" + "".join(
            f"{_cell(stats[c][key] if c in stats else None, fmt):>{width}}" for c in COLUMNS)

    lines = [f"User study: {n_trials} trials, {n_participants} participants",
             "", "Likert scores (1-7), mean and standard error", head, rule,
             row("Active Study", "likert", "{:.2f}"), row("S.E.", "likert_se", "±{:.2f}"),
             "", "Win rate (% of trials picked best of the four)", head, rule,
             row("Active Study", "win", "{:.0%}"), row("S.E.", "win_se", "±{:.0%}")]
    return "\n".join(lines)


def plot(stats: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [c for c in COLUMNS if c in stats]
    colours = {"PL": "#e9b92f", "LGPL": "#e0701c", "LPL": "#1f4e9a", "L2R": "#7fb3e0", "L2RF": "#4a8fc9"}
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2))
    nan0 = lambda v: 0.0 if math.isnan(v) else v  # noqa: E731
    a.bar(methods, [100 * stats[m]["win"] for m in methods],
          yerr=[100 * nan0(stats[m]["win_se"]) for m in methods],
          color=[colours[m] for m in methods], capsize=4)
    a.set_ylabel("% picked best")
    a.set_ylim(0, 100)
    a.set_title("Win rate")
    b.bar(methods, [stats[m]["likert"] for m in methods],
          yerr=[nan0(stats[m]["likert_se"]) for m in methods],
          color=[colours[m] for m in methods], capsize=4)
    b.set_ylim(1, 7)
    b.set_ylabel("Likert (1-7)")
    b.set_title("Match to the description")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from gaitpref.errors import ConfigError

    from gaitpref.cli.checks import prepare_output_file

    trials = load_trials(args.db)
    if not trials:
        raise ConfigError(f"{args.db} has no completed user-study trials")
    out = prepare_output_file(args.plot or args.db.parent / "study-report.png", "--plot")
    if out.suffix.lower() not in (".png", ".pdf", ".svg", ".jpg", ".jpeg"):
        raise ConfigError(f"--plot {out} must end in .png, .pdf, .svg or .jpg (the format is its suffix)")
    stats = summarise(trials)
    print(format_table(stats, len(trials), len({t["participant"] for t in trials})))
    plot(stats, out)
    print(f"\nplot: {out}")
    return 0
