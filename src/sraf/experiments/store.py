"""The sweep database: one SQLite table ``runs``, one row per run, keyed by the hash of the run's settings.

The parent process of a sweep alone writes, one transaction per finished run
(WAL journal), so a sweep killed at any moment loses no committed run and
leaves a usable file.  The columns are documented in ``docs/experiments.md``.

>>> run_key({"b": 1, "a": [1, 2]}) == run_key({"a": [1, 2], "b": 1})
True
"""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
import time
from pathlib import Path

from ..errors import SrafError
from ..formats.mapfiles import check_input_file

__all__ = ["COLUMNS", "COLUMN_NAMES", "TIMING_COLUMNS", "SCHEMA_VERSION", "RESULTS_VERSION", "canonical", "run_key", "open_db",
           "done_keys", "insert_run", "read_runs"]

SCHEMA_VERSION = 1

#: Columns of the ``runs`` table: (name, SQL type, meaning).  Documented in docs/experiments.md.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("run_key", "TEXT PRIMARY KEY", "first 32 hex digits of the SHA-256 of the canonical settings JSON"),
    ("run_index", "INTEGER", "position of the run in the sweep's expansion order"),
    ("sweep", "TEXT", "the sweep's name (config key `name`, default the config file's stem)"),
    ("settings", "TEXT", "the canonical settings JSON the key is the hash of"),
    ("map", "TEXT", "map label: `paper:SIZE:SEED` or the file path relative to the config"),
    ("map_seed", "INTEGER", "seed of a generated map (NULL for a file)"),
    ("formation", "TEXT", "formation label (built-in name or the custom formation's name)"),
    ("robots", "INTEGER", "team size"),
    ("offsets", "TEXT", "JSON offsets of layer 0, robot 0 first"),
    ("spacing", "INTEGER", "formation spacing"),
    ("rotation_step", "INTEGER", "0 = rigid, else degrees per rotation"),
    ("team", "TEXT", "team criterion: tspr | tsvi"),
    ("path", "TEXT", "path criterion: pts | pmm"),
    ("model", "TEXT", "discrete | continuous"),
    ("connectivity", "INTEGER", "4 or 8"),
    ("seed", "INTEGER", "the run seed"),
    ("start", "TEXT", "start as configured (a side, `R,C`, or `random`)"),
    ("goal", "TEXT", "goal as configured"),
    ("start_cell", "TEXT", "the start handed to the planner (a side or `R,C`; resolves `random`)"),
    ("goal_cell", "TEXT", "the goal handed to the planner"),
    ("objective", "REAL", "value of the plan under team x path criteria (NULL on error)"),
    ("log_objective", "REAL", "its natural log (-inf stored as -Inf)"),
    ("team_survival", "REAL", "probability that every robot comes through"),
    ("log_team_survival", "REAL", "its natural log"),
    ("expected_survivors", "REAL", "expected number of robots that come through"),
    ("robot_survival", "TEXT", "JSON list: each robot's survival probability"),
    ("steps", "INTEGER", "moves in the plan"),
    ("poses", "TEXT", "JSON list of [j, r, c] poses (rotation index, robot 0's cell)"),
    ("metric", "REAL", "sampled exposure of the plan (paper IV-E, sraf.evaluate.exposure.sampled_exposure; lower is better)"),
    ("seconds_plan", "REAL", "wall time of sraf.plan (timing)"),
    ("seconds_metric", "REAL", "wall time of the metric (timing)"),
    ("seconds_total", "REAL", "wall time of the whole run in the worker (timing)"),
    ("finished_at", "REAL", "Unix time the parent committed the row (timing)"),
    ("error", "TEXT", "`ErrorType: message` when the run failed with a SrafError, else NULL"),
    ("sraf_version", "TEXT", "sraf version that computed the run"),
    ("mission", "TEXT", "a mission run's JSON (docs/mission.md): sensing_radius, replan, omniscient_survival, "
                        "first_plan_survival, plans, replans, seconds_planning; NULL for a plan"),
)
#: columns added after schema version 1: an older database lacks them until it is next opened for writing
ADDED_COLUMNS = ("mission",)
COLUMN_NAMES = tuple(c[0] for c in COLUMNS)
#: Columns that legitimately differ between two computations of the same run.
TIMING_COLUMNS = ("seconds_plan", "seconds_metric", "seconds_total", "finished_at")


def canonical(settings: dict) -> str:
    """The canonical JSON of a run's settings (keys sorted, no spaces): what its key hashes."""
    return json.dumps(settings, sort_keys=True, separators=(",", ":"), allow_nan=False)


#: Raised when the same settings give other results: 2 = the sampled exposure at constant speed and
#: the discrete model's least-travel tie-break that holds (sraf 0.2).  Rows of an earlier version are
#: not reused: their keys differ, so a resumed sweep recomputes them.
RESULTS_VERSION = 2


def run_key(settings: dict) -> str:
    """The deterministic key of a run: SHA-256 (first 32 hex digits) of its canonical settings JSON.

    Version 1's keys hashed the settings alone; later versions hash them with :data:`RESULTS_VERSION`.
    """
    return hashlib.sha256(canonical({"results_version": RESULTS_VERSION, **settings}).encode()).hexdigest()[:32]


def _check(con: sqlite3.Connection, path: Path) -> bool:
    """Refuse a corrupt or foreign database; True when it already holds the ``runs`` table."""
    report = [r[0] for r in con.execute("PRAGMA quick_check(3)")]
    if report != ["ok"]:
        problems = [line for r in report for line in r.splitlines() if line and not line.startswith("***")]
        raise SrafError(f"{path}: the sweep database is corrupt (SQLite: {(problems or report)[0]}); nothing was "
                        "changed. "
                        f"Move it aside to recompute the sweep, or save what is readable with "
                        f"`sqlite3 {path} .recover`")
    tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
    if tables and "runs" not in tables:
        raise SrafError(f"{path}: not an sraf sweep database (it has table{'s' if len(tables) > 1 else ''} "
                        f"{', '.join(repr(t) for t in tables[:3])} and no 'runs'); nothing was changed")
    if not tables:
        return False
    have = [r[1] for r in con.execute("PRAGMA table_info(runs)")]
    missing = [c for c in COLUMN_NAMES if c not in have and c not in ADDED_COLUMNS]
    if missing:
        raise SrafError(f"{path}: table 'runs' lacks column {missing[0]!r}; not an sraf sweep database "
                        f"(schema version {SCHEMA_VERSION}); nothing was changed")
    return True


def _read_only(path: Path) -> sqlite3.Connection:
    """A connection that writes nothing, not even the ``-wal``/``-shm`` files a WAL database's reader creates.

    Without a ``-wal`` file no connection has the database open in WAL mode and
    there is no WAL content to read, so the file can be opened as immutable;
    with one, a plain read-only open reads the committed runs it holds.
    """
    wal = path.with_name(path.name + "-wal")
    return sqlite3.connect(path.resolve().as_uri() + ("?mode=ro" if wal.exists() else "?mode=ro&immutable=1"),
                           uri=True, timeout=60)


def _inspect(path: Path, query: str | None = None) -> list | None:
    """Open an existing database read-only, check it (:func:`_check`) and run ``query``; None if it has no runs table.

    Nothing is written: a foreign or damaged file is refused exactly as it was found.
    """
    check_input_file(path, "sweep database", SrafError)
    con = _read_only(path)
    try:
        con.execute("PRAGMA busy_timeout = 60000")
        if not _check(con, path):
            return None
        if query is None:
            return []
        con.row_factory = sqlite3.Row
        return con.execute(query).fetchall()
    except sqlite3.DatabaseError as exc:
        raise SrafError(f"{path}: not a usable SQLite database ({exc}); nothing was changed") from None
    finally:
        con.close()


def done_keys(path) -> set[str]:
    """The run keys a sweep database already holds (none if it does not exist yet); read-only.

    Raises :class:`~sraf.errors.SrafError` for a file that is corrupt or not a
    sweep database, before anything is touched.
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return set()
    rows = _inspect(path, "SELECT run_key FROM runs")
    return {r["run_key"] for r in rows or ()}


def open_db(path, *, checked: bool = False) -> sqlite3.Connection:
    """Open (creating if needed) a sweep database in WAL mode; each statement is its own transaction.

    An existing file is first checked read-only (:func:`done_keys` does the
    same; ``checked=True`` says the caller just did): a corrupt or foreign
    database is refused before its journal mode or anything else is changed.
    """
    path = Path(path)
    if not checked and (path.exists() or path.is_symlink()):
        _inspect(path)
    try:
        con = sqlite3.connect(path, isolation_level=None, timeout=60)
        con.execute("PRAGMA busy_timeout = 60000")
        mode = con.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        # WAL + NORMAL: a killed process never loses a committed transaction nor corrupts the file.
        con.execute("PRAGMA synchronous = NORMAL")
        cols = ",\n  ".join(f"{n} {t}" for n, t, _ in COLUMNS)
        con.execute(f"CREATE TABLE IF NOT EXISTS runs (\n  {cols}\n)")
        have = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
        for name, sql_type, _ in COLUMNS:
            if name in ADDED_COLUMNS and name not in have:
                con.execute(f"ALTER TABLE runs ADD COLUMN {name} {sql_type}")
        if con.execute("PRAGMA user_version").fetchone()[0] == 0:
            con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
    except sqlite3.DatabaseError as exc:
        raise SrafError(f"{path}: not a usable SQLite database ({exc})") from None
    if mode.lower() != "wal":
        con.close()
        raise SrafError(f"{path}: cannot use WAL journal mode (got {mode}); put the database on a local disk")
    return con


def insert_run(con: sqlite3.Connection, row: dict) -> None:
    """Commit one finished run (a row from :func:`~sraf.experiments.runs.execute_run`), stamped ``finished_at``."""
    row = dict(row, finished_at=time.time())
    values = [None if isinstance(row[c], float) and math.isnan(row[c]) else row[c] for c in COLUMN_NAMES]
    # One statement in autocommit mode = one transaction per finished run.
    con.execute(f"INSERT OR IGNORE INTO runs ({', '.join(COLUMN_NAMES)}) "
                f"VALUES ({', '.join('?' * len(COLUMN_NAMES))})", values)


def read_runs(db) -> list[dict]:
    """Every row of a sweep database, as dicts, ordered by sweep and run index (read-only; checked first)."""
    path = Path(db)
    if not path.exists():
        raise SrafError(f"{path}: no such database")
    rows = _inspect(path, "SELECT * FROM runs ORDER BY sweep, run_index, run_key")
    if rows is None:
        raise SrafError(f"{path}: not an sraf sweep database (it has no 'runs' table)")
    return [dict(r) for r in rows]
