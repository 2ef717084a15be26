"""Parameter sweeps: every combination of maps, formations and settings, one SQLite row per run.

A sweep is described by a TOML file (see ``docs/experiments.md``); it expands
into runs, each with a deterministic *run key* (the SHA-256 of its canonical
settings JSON).  :func:`run_sweep` plans the runs that are not yet in the
database, on local processes or a Dask cluster, and the parent process alone
commits each finished run in its own transaction, so a sweep killed at any
moment (even ``kill -9``) and started again redoes no finished run and loses
none.  :func:`report` summarises a database into tables and a figure.

Everything a run computes derives from its settings (the seed included), so
the results are identical whatever the parallelism; only the timing columns
differ.

>>> sweep = parse_config({"maps": [{"generator": "paper", "size": 6}],
...                       "formations": ["column", "line"], "models": ["discrete", "continuous"],
...                       "seeds": [0, 1]})
>>> len(sweep.runs), sweep.runs[0].settings["map"]["seed"]
(8, 0)
>>> sweep.runs[0].key == parse_config({"maps": [{"generator": "paper", "size": 6}],
...     "formations": ["column"], "seeds": [0]}).runs[0].key
True
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import math
import multiprocessing
import os
import sqlite3
import time
import tomllib
import warnings
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SrafError
from ..evaluate.exposure import DEFAULT_N_POINTS, DEFAULT_N_TIME, body_offsets, sampled_exposure
from ..formats.files import atomic_write
from ..formats.mapfiles import load_map
from ..model.formation import BUILTINS, make_formation
from ..model.maps import ThreatMap, paper_environment
from ..model.moves import MODELS, TEAM_CRITERIA
from ..progress import progress as progress_bar
from ..search.planner import plan
from ..settings import PATH_CRITERIA, SIDES

__all__ = [
    "ConfigError",
    "SweepError",
    "RunSpec",
    "Sweep",
    "SweepOutcome",
    "Report",
    "COLUMNS",
    "TIMING_COLUMNS",
    "SCHEMA_VERSION",
    "load_config",
    "parse_config",
    "run_key",
    "execute_run",
    "open_db",
    "read_runs",
    "run_sweep",
    "report",
    "summarise",
]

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
)
COLUMN_NAMES = tuple(c[0] for c in COLUMNS)
#: Columns that legitimately differ between two computations of the same run.
TIMING_COLUMNS = ("seconds_plan", "seconds_metric", "seconds_total", "finished_at")

_TOP_KEYS = {"name", "maps", "formations", "robots", "spacing", "rotation_steps", "teams", "paths", "models",
             "seeds", "start", "goal", "connectivity", "metric"}
_METRIC_DEFAULTS = {"n_time": DEFAULT_N_TIME, "n_points": DEFAULT_N_POINTS}


class ConfigError(SrafError):
    """The sweep configuration is invalid (the message names the key)."""


class SweepError(SrafError):
    """Some runs failed with an unexpected error; they were not recorded and are retried next time."""


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its key, its canonical settings, and where its map file is."""

    key: str
    index: int
    settings: dict = field(compare=False)
    #: absolute path of a map file (not part of the key: the file's SHA-256 is)
    map_path: str | None = None
    sweep: str = "sweep"


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its name and its runs in expansion order (keys unique)."""

    name: str
    runs: tuple[RunSpec, ...]
    config: dict = field(compare=False, default_factory=dict)


def run_key(settings: dict) -> str:
    """The deterministic key of a run: SHA-256 (first 32 hex digits) of its canonical settings JSON.

    >>> run_key({"b": 1, "a": [1, 2]}) == run_key({"a": [1, 2], "b": 1})
    True
    """
    return hashlib.sha256(_canonical(settings).encode()).hexdigest()[:32]


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _list(cfg: dict, key: str, default, kind, where: str = "") -> list:
    """``cfg[key]`` as a non-empty list of ``kind`` (a scalar is a one-element list)."""
    name = f"{where}{key}"
    value = cfg.get(key, default)
    values = value if isinstance(value, list) else [value]
    if not values:
        raise ConfigError(f"{name}: must not be empty")
    for v in values:
        if kind is int and (isinstance(v, bool) or not isinstance(v, int)):
            raise ConfigError(f"{name}: expected integers, got {v!r}")
        if kind is str and not isinstance(v, str):
            raise ConfigError(f"{name}: expected strings, got {v!r}")
    return list(values)


def _choices(cfg: dict, key: str, default: str, options) -> list[str]:
    values = [v.lower() for v in _list(cfg, key, default, str)]
    for v in values:
        if v not in options:
            raise ConfigError(f"{key}: {v!r} is not one of {', '.join(options)}")
    return _unique(values)


def _unique(values: list) -> list:
    out = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def _endpoint(cfg: dict, key: str, default: str) -> str:
    v = cfg.get(key, default)
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in v):
        return f"{v[0]},{v[1]}"
    if not isinstance(v, str):
        raise ConfigError(f"{key}: expected a side ({', '.join(SIDES)}), 'random', 'R,C' or [R, C], got {v!r}")
    s = v.strip().lower()
    if s in SIDES or s == "random":
        return s
    parts = s.split(",")
    if len(parts) == 2 and all(p.strip().lstrip("-").isdigit() for p in parts):
        return f"{int(parts[0])},{int(parts[1])}"
    raise ConfigError(f"{key}: expected a side ({', '.join(SIDES)}), 'random', 'R,C' or [R, C], got {v!r}")


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _parse_maps(cfg: dict, base: Path) -> list[tuple[dict, str | None]]:
    """Map entries -> list of (key settings, absolute file path or None); seed None = the run seed."""
    entries = cfg.get("maps")
    if entries is None:
        raise ConfigError("maps: missing; give [[maps]] tables with generator = \"paper\" or file = \"...\"")
    if isinstance(entries, dict):
        entries = [entries]
    if not isinstance(entries, list) or not entries:
        raise ConfigError("maps: expected a non-empty list of tables ([[maps]])")
    out: list[tuple[dict, str | None]] = []
    for i, entry in enumerate(entries):
        where = f"maps[{i}]."
        if not isinstance(entry, dict):
            raise ConfigError(f"maps[{i}]: expected a table with generator = \"paper\" or file(s), got {entry!r}")
        if "generator" in entry:
            unknown = set(entry) - {"generator", "size", "seeds", "n_threats"}
            if unknown:
                raise ConfigError(f"{where}{sorted(unknown)[0]}: unknown key for a generated map "
                                  "(allowed: generator, size, seeds, n_threats)")
            if entry["generator"] != "paper":
                raise ConfigError(f"{where}generator: unknown generator {entry['generator']!r}; the only one is 'paper'")
            size = entry.get("size", 20)
            if isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise ConfigError(f"{where}size: must be a positive integer, got {size!r}")
            n_threats = entry.get("n_threats")
            if n_threats is not None and (isinstance(n_threats, bool) or not isinstance(n_threats, int)
                                          or n_threats < 0):
                raise ConfigError(f"{where}n_threats: must be a non-negative integer, got {n_threats!r}")
            seeds = _unique(_list(entry, "seeds", [None], int, where)) if "seeds" in entry else [None]
            for s in seeds:
                out.append(({"generator": "paper", "size": size, "n_threats": n_threats, "seed": s}, None))
        elif "file" in entry or "files" in entry:
            unknown = set(entry) - {"file", "files"}
            if unknown:
                raise ConfigError(f"{where}{sorted(unknown)[0]}: unknown key for a map file (allowed: file, files)")
            files = (_list(entry, "file", None, str, where) if "file" in entry else []) + \
                    (_list(entry, "files", None, str, where) if "files" in entry else [])
            for f in files:
                path = (base / f).resolve()
                try:
                    load_map(path)  # validate now: a bad file is a config error, not a thousand run errors
                except SrafError as exc:
                    raise ConfigError(f"{where}file: {exc}") from None
                out.append(({"file": f, "sha256": _sha256_file(path)}, str(path)))
        else:
            raise ConfigError(f"maps[{i}]: give generator = \"paper\" or file = \"PATH\"")
    return out


def _parse_formations(cfg: dict) -> list[dict]:
    entries = cfg.get("formations", ["column"])
    if not isinstance(entries, list) or not entries:
        raise ConfigError("formations: expected a non-empty list of names or tables")
    robots = cfg.get("robots", 3)
    spacing = cfg.get("spacing", 1)
    for key, v in (("robots", robots), ("spacing", spacing)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{key}: must be a positive integer, got {v!r}")
    out = []
    for i, entry in enumerate(entries):
        where = f"formations[{i}]"
        if isinstance(entry, str):
            entry = {"name": entry}
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a built-in name or a table, got {entry!r}")
        unknown = set(entry) - {"name", "robots", "offsets", "spacing"}
        if unknown:
            raise ConfigError(f"{where}.{sorted(unknown)[0]}: unknown key (allowed: name, robots, offsets, spacing)")
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{where}.name: missing or not a string")
        name = name.strip()
        sp = entry.get("spacing", spacing)
        if isinstance(sp, bool) or not isinstance(sp, int) or sp < 1:
            raise ConfigError(f"{where}.spacing: must be a positive integer, got {sp!r}")
        if "offsets" in entry:
            if "robots" in entry:
                raise ConfigError(f"{where}.robots: not allowed with offsets (the offsets fix the team size)")
            offs = entry["offsets"]
            if (not isinstance(offs, list) or not offs or not all(
                    isinstance(o, list) and len(o) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                                for x in o) for o in offs)):
                raise ConfigError(f"{where}.offsets: expected a list of [dr, dc] integer pairs, got {offs!r}")
            out.append({"name": name, "robots": len(offs), "offsets": [list(o) for o in offs], "spacing": sp})
        else:
            if name.lower() not in BUILTINS:
                raise ConfigError(f"{where}.name: {name!r} is not a built-in ({', '.join(BUILTINS)}); "
                                  "give offsets for a custom formation")
            k = entry.get("robots", 4 if name.lower() == "diamond" and "robots" not in cfg else robots)
            if isinstance(k, bool) or not isinstance(k, int) or k < 1:
                raise ConfigError(f"{where}.robots: must be a positive integer, got {k!r}")
            out.append({"name": name.lower(), "robots": k, "offsets": None, "spacing": sp})
    return out


def parse_config(cfg: dict, *, base: Path | str = ".", name: str = "sweep") -> Sweep:
    """Validate a sweep configuration (the parsed TOML) and expand it into runs.

    Parameters
    ----------
    cfg : dict
        The configuration; keys are documented in ``docs/experiments.md``.
    base : path
        Directory that map files are relative to (the config file's directory).
    name : str
        Sweep name used when ``cfg`` has no ``name``.

    Returns
    -------
    Sweep

    Raises
    ------
    ConfigError
        One line naming the offending key.
    """
    if not isinstance(cfg, dict):
        raise ConfigError("the configuration must be a table")
    unknown = set(cfg) - _TOP_KEYS
    if unknown:
        raise ConfigError(f"{sorted(unknown)[0]}: unknown key (allowed: {', '.join(sorted(_TOP_KEYS))})")
    sweep_name = cfg.get("name", name)
    if not isinstance(sweep_name, str) or not sweep_name:
        raise ConfigError(f"name: expected a non-empty string, got {sweep_name!r}")
    maps = _parse_maps(cfg, Path(base))
    formations = _parse_formations(cfg)
    rotation_steps = _unique(_list(cfg, "rotation_steps", 0, int))
    for r in rotation_steps:
        if r < 0 or (r and 360 % r):
            raise ConfigError(f"rotation_steps: {r} is not 0 or a divisor of 360")
    teams = _choices(cfg, "teams", "tspr", TEAM_CRITERIA)
    paths = _choices(cfg, "paths", "pts", PATH_CRITERIA)
    models = _choices(cfg, "models", "discrete", MODELS)
    seeds = _unique(_list(cfg, "seeds", 0, int))
    connectivity = cfg.get("connectivity", 8)
    if connectivity not in (4, 8) or isinstance(connectivity, bool):
        raise ConfigError(f"connectivity: must be 4 or 8, got {connectivity!r}")
    start = _endpoint(cfg, "start", "bottom")
    goal = _endpoint(cfg, "goal", "top")
    metric = cfg.get("metric", {})
    if not isinstance(metric, dict):
        raise ConfigError("metric: expected a table with n_time and n_points")
    if set(metric) - set(_METRIC_DEFAULTS):
        raise ConfigError(f"metric.{sorted(set(metric) - set(_METRIC_DEFAULTS))[0]}: unknown key "
                          "(allowed: n_time, n_points)")
    metric = {**_METRIC_DEFAULTS, **metric}
    for k, v in metric.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"metric.{k}: must be a positive integer, got {v!r}")
    try:
        body_offsets(metric["n_points"])
    except SrafError as exc:
        raise ConfigError(f"metric.n_points: {exc}") from None

    # Build every formation x rotation once now so that a bad one is a config error naming its entry.
    for i, f in enumerate(formations):
        for r in rotation_steps:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # dropped layers are reported by the runs, not here
                    _formation_of(f, r)
            except SrafError as exc:
                raise ConfigError(f"formations[{i}] ({f['name']}) at rotation step {r}: {exc}") from None

    runs: list[RunSpec] = []
    seen: set[str] = set()
    for m, map_path in maps:
        for f in formations:
            for rot in rotation_steps:
                for team in teams:
                    for path in paths:
                        for model in models:
                            for seed in seeds:
                                map_settings = dict(m)
                                if "generator" in m and m["seed"] is None:
                                    map_settings["seed"] = seed  # no map seeds given: the run seed makes the map
                                settings = {
                                    "map": map_settings, "formation": f, "rotation_step": rot, "team": team,
                                    "path": path, "model": model, "seed": seed, "start": start, "goal": goal,
                                    "connectivity": connectivity, "metric": metric,
                                }
                                key = run_key(settings)
                                if key in seen:  # e.g. the same file listed twice
                                    continue
                                seen.add(key)
                                runs.append(RunSpec(key, len(runs), settings, map_path, sweep_name))
    return Sweep(sweep_name, tuple(runs), cfg)


def load_config(path) -> Sweep:
    """Read and validate a sweep TOML file; map files are relative to its directory."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            cfg = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        return parse_config(cfg, base=path.resolve().parent, name=path.stem)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


# --------------------------------------------------------------------------- one run


def _formation_of(f: dict, rotation_step: int):
    spec = f["offsets"] if f["offsets"] is not None else f["name"]
    robots = None if f["offsets"] is not None else f["robots"]
    return make_formation(spec, robots=robots, spacing=f["spacing"], rotation_step=rotation_step)


@functools.lru_cache(maxsize=16)
def _generated_map(size: int, seed: int, n_threats: int | None) -> ThreatMap:
    return paper_environment(seed, size=size, n_threats=n_threats)


@functools.lru_cache(maxsize=16)
def _file_map(path: str, sha256: str) -> ThreatMap:
    # A missing or changed file on a worker is an environment problem, not a result: raise a non-SrafError
    # so that the run is not recorded and is retried next time.
    try:
        if _sha256_file(Path(path)) != sha256:
            raise RuntimeError(f"{path}: map file changed since the sweep was configured")
        return load_map(path)
    except (OSError, SrafError) as exc:
        raise RuntimeError(f"{path}: map file not readable on this worker ({exc})") from None


def _map_of(spec: RunSpec) -> ThreatMap:
    m = spec.settings["map"]
    if "generator" in m:
        return _generated_map(m["size"], m["seed"], m["n_threats"])
    return _file_map(spec.map_path, m["sha256"])


def _random_endpoint(tmap: ThreatMap, offsets, target_col: int, edge: str) -> str:
    """Anchor cell putting the layer-0 formation on ``edge`` with its centre nearest ``target_col``."""
    h, w = tmap.shape
    drs = [o[0] for o in offsets]
    dcs = [o[1] for o in offsets]
    row = h - 1 - max(drs) if edge == "bottom" else -min(drs)
    free = tmap.free
    best = None
    for c in range(-min(dcs), w - max(dcs)):
        cells = [(row + dr, c + dc) for dr, dc in offsets]
        if all(0 <= r < h and free[r, cc] for r, cc in cells):
            d = abs(c + (min(dcs) + max(dcs)) / 2 - target_col)
            if best is None or d < best[0]:
                best = (d, c)
    if best is None:
        from ..errors import NoPathError

        raise NoPathError(f"random {'start' if edge == 'bottom' else 'goal'}: the formation fits nowhere on the "
                          f"{edge} edge")
    return f"{row},{best[1]}"


def execute_run(spec: RunSpec) -> dict:
    """Compute one run and return its row (column -> value); a SrafError is recorded in ``error``.

    Everything derives from ``spec.settings``: the same spec gives the same row in any process
    (the timing columns aside).  Other exceptions propagate: such runs are not recorded.
    """
    from .. import __version__

    t0 = time.perf_counter()
    s = spec.settings
    f = s["formation"]
    m = s["map"]
    row = {c: None for c in COLUMN_NAMES}
    row.update(
        run_key=spec.key, run_index=spec.index, sweep=spec.sweep, settings=_canonical(s),
        map=f"paper:{m['size']}:{m['seed']}" if "generator" in m else m["file"],
        map_seed=m.get("seed"), formation=f["name"], robots=f["robots"], spacing=f["spacing"],
        rotation_step=s["rotation_step"], team=s["team"], path=s["path"], model=s["model"],
        connectivity=s["connectivity"], seed=s["seed"], start=s["start"], goal=s["goal"],
        sraf_version=__version__,
    )
    tmap = _map_of(spec)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # dropped rotation layers: the kept ones are in the row's result
            form = _formation_of(f, s["rotation_step"])
            row["offsets"] = json.dumps([list(o) for o in form.offsets])
            start, goal = s["start"], s["goal"]
            if "random" in (start, goal):
                # The seed draws a target column for each end, independent of the map and the formation, so
                # that every formation on a map starts and ends at the same place.
                rng = np.random.default_rng([s["seed"], 0x5EED])
                cols = rng.integers(0, tmap.shape[1], size=2)
                if start == "random":
                    start = _random_endpoint(tmap, form.layers[0], int(cols[0]), "bottom")
                if goal == "random":
                    goal = _random_endpoint(tmap, form.layers[0], int(cols[1]), "top")
            row["start_cell"], row["goal_cell"] = start, goal
            t_plan = time.perf_counter()
            res = plan(tmap, form.offsets if f["offsets"] is not None else f["name"],
                       robots=None if f["offsets"] is not None else f["robots"], spacing=f["spacing"],
                       start=_endpoint_arg(start), goal=_endpoint_arg(goal), team=s["team"], path=s["path"],
                       model=s["model"], rotation_step=s["rotation_step"], connectivity=s["connectivity"])
            row["seconds_plan"] = time.perf_counter() - t_plan
        row.update(
            objective=res.objective, log_objective=res.log_objective, team_survival=res.team_survival,
            log_team_survival=res.log_team_survival, expected_survivors=res.expected_survivors,
            robot_survival=json.dumps(list(res.robot_survival)), steps=res.steps,
            poses=json.dumps([list(p) for p in res.poses]),
        )
        t_metric = time.perf_counter()
        row["metric"] = sampled_exposure(res, tmap, n_time=s["metric"]["n_time"],
                                         n_points=s["metric"]["n_points"]).metric
        row["seconds_metric"] = time.perf_counter() - t_metric
    except SrafError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
    row["seconds_total"] = time.perf_counter() - t0
    return row


def _endpoint_arg(spec: str):
    if spec in SIDES:
        return spec
    r, c = spec.split(",")
    return (int(r), int(c))


# --------------------------------------------------------------------------- database


def open_db(path) -> sqlite3.Connection:
    """Open (creating if needed) a sweep database in WAL mode; each statement is its own transaction."""
    path = Path(path)
    try:
        con = sqlite3.connect(path, isolation_level=None, timeout=60)
        con.execute("PRAGMA busy_timeout = 60000")
        mode = con.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        # WAL + NORMAL: a killed process never loses a committed transaction nor corrupts the file.
        con.execute("PRAGMA synchronous = NORMAL")
        cols = ",\n  ".join(f"{n} {t}" for n, t, _ in COLUMNS)
        con.execute(f"CREATE TABLE IF NOT EXISTS runs (\n  {cols}\n)")
        have = [r[1] for r in con.execute("PRAGMA table_info(runs)")]
    except sqlite3.DatabaseError as exc:
        raise SrafError(f"{path}: not a usable SQLite database ({exc})") from None
    if mode.lower() != "wal":
        raise SrafError(f"{path}: cannot use WAL journal mode (got {mode}); put the database on a local disk")
    missing = [c for c in COLUMN_NAMES if c not in have]
    if missing:
        con.close()
        raise SrafError(f"{path}: table 'runs' lacks column {missing[0]!r}; not an sraf sweep database "
                        f"(schema version {SCHEMA_VERSION})")
    if con.execute("PRAGMA user_version").fetchone()[0] == 0:
        con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
    return con


def _insert(con: sqlite3.Connection, row: dict) -> None:
    row = dict(row, finished_at=time.time())
    values = [None if isinstance(row[c], float) and math.isnan(row[c]) else row[c] for c in COLUMN_NAMES]
    # One statement in autocommit mode = one transaction per finished run.
    con.execute(f"INSERT OR IGNORE INTO runs ({', '.join(COLUMN_NAMES)}) "
                f"VALUES ({', '.join('?' * len(COLUMN_NAMES))})", values)


def read_runs(db) -> list[dict]:
    """Every row of a sweep database, as dicts, ordered by sweep and run index."""
    path = Path(db)
    if not path.is_file():
        raise SrafError(f"{path}: no such database")
    con = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True, timeout=60)
    try:
        con.row_factory = sqlite3.Row
        return [dict(r) for r in con.execute("SELECT * FROM runs ORDER BY sweep, run_index, run_key")]
    except sqlite3.DatabaseError as exc:
        raise SrafError(f"{path}: not an sraf sweep database ({exc})") from None
    finally:
        con.close()


# --------------------------------------------------------------------------- running


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did: runs in the sweep, skipped as done, computed, failed with a recorded error."""

    total: int
    skipped: int
    computed: int
    errors: int
    seconds: float


def _serial(pending: list[RunSpec]) -> Iterator[tuple[RunSpec, dict | BaseException]]:
    for spec in pending:
        try:
            yield spec, execute_run(spec)
        except Exception as exc:  # noqa: BLE001 - reported after the sweep, run retried next time
            yield spec, exc


def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    # fork would copy numba's and threads' state into the children; forkserver/spawn start clean.
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _watch_parent(pid: int) -> None:
    """Worker initializer: exit when the sweep's process is gone (e.g. killed with ``kill -9``).

    Without it the pool's workers wait for work forever once their parent is killed.
    """
    import threading

    def watch() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pragma: no cover - pid reused by another user's process
                os._exit(1)

    threading.Thread(target=watch, name="sraf-parent-watch", daemon=True).start()


def _processes(pending: list[RunSpec], workers: int) -> Iterator[tuple[RunSpec, dict | BaseException]]:
    # A bounded window of runs in flight: a kill loses at most these, and memory stays flat for huge sweeps.
    window = 2 * workers
    todo = iter(pending)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                               initializer=_watch_parent, initargs=(os.getpid(),))
    try:
        running = {}
        for spec in todo:
            running[pool.submit(execute_run, spec)] = spec
            if len(running) >= window:
                break
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                spec = running.pop(fut)
                exc = fut.exception()
                yield spec, (exc if exc is not None else fut.result())
                nxt = next(todo, None)
                if nxt is not None:
                    running[pool.submit(execute_run, nxt)] = nxt
    finally:
        # Interrupted (Ctrl-C, an error in the parent): drop the queued runs, wait only for those running.
        pool.shutdown(wait=True, cancel_futures=True)


def _dask(pending: list[RunSpec], workers: int | None, scheduler: str) -> Iterator[tuple[RunSpec, dict | BaseException]]:
    import logging

    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SrafError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or _cpu_count(), threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise SrafError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        # Keys from the run keys: resubmitting a run after a restart names the same task.
        futures = [client.submit(execute_run, spec, key=f"sraf-run-{spec.key}", pure=False) for spec in pending]
        by_key = {fut.key: spec for fut, spec in zip(futures, pending)}
        for fut in as_completed(futures):
            spec = by_key[fut.key]
            try:
                yield spec, fut.result()
            except Exception as exc:  # noqa: BLE001
                yield spec, exc
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_sweep(sweep: Sweep, db, *, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True) -> SweepOutcome:
    """Compute every run of ``sweep`` that is not yet in ``db`` and record it there.

    Parameters
    ----------
    sweep : Sweep
        From :func:`load_config` or :func:`parse_config`.
    db : path
        SQLite file (created if missing).  Runs whose key is already there are skipped.
    workers : int, optional
        Local processes (default: the usable CPUs); 1 runs serially in this process.  With a Dask
        ``scheduler="local"`` it is the number of Dask workers.
    scheduler : str, optional
        ``None`` for local processes, ``"local"`` for a local Dask cluster, or a Dask scheduler
        address (``tcp://host:8786``).  Map files must be readable at the same path on the workers.
    progress : bool
        Show a progress bar.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    SweepError
        When runs failed with an unexpected (non-SrafError) exception; every other run is recorded
        and the failed ones are retried by the next invocation.
    """
    if workers is not None and workers < 1:
        raise SrafError(f"--workers must be at least 1, got {workers}")
    t0 = time.perf_counter()
    con = open_db(db)
    try:
        done = {k for (k,) in con.execute("SELECT run_key FROM runs")}
        pending = [spec for spec in sweep.runs if spec.key not in done]
        skipped = len(sweep.runs) - len(pending)
        computed = errors = 0
        failures: list[tuple[RunSpec, BaseException]] = []
        if scheduler is not None:
            results: Iterable = _dask(pending, workers, scheduler) if pending else ()
        else:
            n = _cpu_count() if workers is None else workers
            n = min(n, len(pending))
            results = _serial(pending) if n <= 1 else _processes(pending, n)
        desc = f"sweep {sweep.name}" + (f" ({skipped} already done)" if skipped else "")
        with progress_bar(len(pending), desc, progress) as bar:
            for spec, row in results:
                if isinstance(row, BaseException):
                    failures.append((spec, row))
                else:
                    _insert(con, row)
                    computed += 1
                    errors += row["error"] is not None
                bar.update(1)
    finally:
        con.close()
    if failures:
        spec, exc = failures[0]
        raise SweepError(f"{len(failures)} run(s) failed unexpectedly and were not recorded (first: run "
                         f"{spec.index}: {type(exc).__name__}: {exc}); run the sweep again to retry them")
    return SweepOutcome(len(sweep.runs), skipped, computed, errors, time.perf_counter() - t0)


# --------------------------------------------------------------------------- report

GROUP_BY = ("formation", "rotation_step", "model", "team", "path")
SUMMARY_FIELDS = GROUP_BY + ("runs", "errors", "mean_objective", "mean_team_survival", "mean_log_team_survival",
                             "mean_expected_survivors", "mean_metric", "mean_seconds")


@dataclass(frozen=True)
class Report:
    """Summary of a sweep database: one row per formation x rotation x model x criteria, and the text table."""

    rows: tuple[dict, ...]
    text: str
    files: tuple[str, ...] = ()


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(vals) / len(vals) if vals else None


def summarise(runs: list[dict]) -> list[dict]:
    """Group rows by formation x rotation step x model x team x path; means over the runs without error."""
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault(tuple(r[g] for g in GROUP_BY), []).append(r)
    out = []
    for key in sorted(groups, key=lambda k: tuple(str(x) if not isinstance(x, int) else f"{x:06d}" for x in k)):
        rows = groups[key]
        ok = [r for r in rows if r["error"] is None]
        out.append({
            **dict(zip(GROUP_BY, key)), "runs": len(rows), "errors": len(rows) - len(ok),
            "mean_objective": _mean(r["objective"] for r in ok),
            "mean_team_survival": _mean(r["team_survival"] for r in ok),
            "mean_log_team_survival": _mean(r["log_team_survival"] for r in ok),
            "mean_expected_survivors": _mean(r["expected_survivors"] for r in ok),
            "mean_metric": _mean(r["metric"] for r in ok),
            "mean_seconds": _mean(r["seconds_total"] for r in rows),
        })
    return out


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _table(rows: list[dict]) -> str:
    heads = ("formation", "rot", "model", "team", "path", "runs", "err", "objective", "team surv", "ln surv",
             "survivors", "metric", "s/run")
    cells = [[_fmt(r[f]) for f in SUMMARY_FIELDS] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(heads)]
    lines = ["  ".join(h.ljust(w) if i < 5 else h.rjust(w) for i, (h, w) in enumerate(zip(heads, widths)))]
    for c in cells:
        lines.append("  ".join(x.ljust(w) if i < 5 else x.rjust(w) for i, (x, w) in enumerate(zip(c, widths))))
    return "\n".join(lines) + "\n"


def _figure(rows: list[dict], title: str):
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    labels = [f"{r['formation']} r{r['rotation_step']}\n{r['model'][:4]} {r['team']}/{r['path']}" for r in rows]
    # Survival spans orders of magnitude between settings: the mean log (geometric mean) compares them.
    panels = [("mean_log_team_survival", "mean ln(team survival)\n(higher is better)"),
              ("mean_metric", "mean sampled exposure\n(lower is better)")]
    panels = [p for p in panels if any(r[p[0]] is not None for r in rows)] or panels[:1]
    fig = Figure(figsize=(max(6.0, 0.9 * len(rows) + 2), 3.2 * len(panels)), layout="constrained")
    axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    x = np.arange(len(rows))
    colors = {"discrete": "tab:blue", "continuous": "tab:orange"}
    for ax, (fld, ylabel) in zip(axes, panels):
        vals = [np.nan if r[fld] is None or not math.isfinite(r[fld]) else r[fld] for r in rows]
        ax.bar(x, vals, color=[colors.get(r["model"], "tab:gray") for r in rows])
        ax.set_ylabel(ylabel, fontsize=8)
        ax.set_xticks(x, labels, fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_title(title)
    models = [m for m in colors if any(r["model"] == m for r in rows)]
    axes[0].legend(handles=[Patch(color=colors[m], label=m) for m in models], fontsize=7, loc="best")
    return fig


def report(db, out=None) -> Report:
    """Summarise a sweep database: a text table, and (with ``out``) ``summary.csv`` and ``summary.png``.

    Parameters
    ----------
    db : path
        A database written by :func:`run_sweep`.
    out : path, optional
        Directory for the files (created if needed); nothing is written without it.
    """
    runs = read_runs(db)
    rows = summarise(runs)
    n_err = sum(r["error"] is not None for r in runs)
    text = (f"{db}: {len(runs)} run(s), {n_err} with an error, {len({r['sweep'] for r in runs})} sweep(s)\n"
            + _table(rows))
    files: list[str] = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)

        def write_csv(p: Path) -> None:
            with open(p, "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=SUMMARY_FIELDS, lineterminator="\n")
                w.writeheader()
                w.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)

        atomic_write(out / "summary.csv", write_csv)
        files.append(str(out / "summary.csv"))
        if rows:
            fig = _figure(rows, f"{Path(db).name}: {len(runs)} runs")
            atomic_write(out / "summary.png", lambda p: fig.savefig(p, format="png", dpi=110))
            files.append(str(out / "summary.png"))
    return Report(tuple(rows), text, tuple(files))

