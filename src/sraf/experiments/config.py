"""Sweep configurations: every combination of maps, formations and settings, expanded into runs.

A sweep is described by a TOML file (see ``docs/experiments.md``) or the same
table from Python; :func:`parse_config` checks every key with the parsers of
:mod:`sraf.settings` (so a sweep spells, defaults and checks a setting as
``sraf plan`` does), builds each formation at each rotation step, and expands
the product into :class:`RunSpec` values, each with a deterministic *run key*
(:func:`~sraf.experiments.store.run_key` of its canonical settings).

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

import hashlib
import inspect
import itertools
import math
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

from .. import budget
from ..budget import check_grid_fits, check_memory
from ..errors import SettingsError, SrafError
from ..evaluate.exposure import DEFAULT_N_POINTS, DEFAULT_N_TIME, body_offsets
from ..formats.mapfiles import check_input_file, load_map
from ..formats.movingai import read_scen
from ..formats.scenario.fields import FIELDS as SCENARIO_FIELDS
from ..formats.scenario.fields import check_seed
from ..formats.scenario.tomlfile import read_toml
from ..model.formation import BUILTINS, DEFAULT_FORMATION, Formation, builtin_offsets, make_formation
from ..model.maps import paper_environment
from ..search.timed import check_time_budget
from ..settings import (
    PlanSettings,
    candidate_formations,
    parse_choice,
    parse_connectivity,
    parse_end,
    parse_int,
    parse_offsets,
    parse_path,
    parse_reshape,
    parse_rotation_steps,
    parse_shielding,
    parse_vulnerability,
    setting_specs,
)
from .store import run_key

__all__ = ["ConfigError", "RunSpec", "Sweep", "RANDOM", "parse_config", "load_config", "sha256_file"]

#: The sweep-only endpoint: a start or goal drawn from the run seed (see docs/experiments.md).
RANDOM = "random"

#: The planner settings whose sweep keys are read by hand in :func:`parse_config`, because they are
#: no plain list of values run by run: ``formations`` (names, offsets, tables, built with robots and
#: spacing), ``start``/``goal`` (one value, or ``random``: drawn from the run seed), ``connectivity``
#: (one value), ``shieldings``/``vulnerabilities`` (with the threat sets: the harm axes),
#: ``reshapes``/``reshape_reach``/``reshape_cost`` (a library's reach and cost only with a library),
#: and ``teams``/``paths``/``models`` (always in a run's settings, in their loops of their own: the
#: runs' order).  Every other setting is a generated axis (:func:`_setting_axes`).
_AXES_BY_HAND = frozenset({"formation", "start", "goal", "connectivity", "shielding", "vulnerability", "reshape",
                           "reshape_reach", "reshape_cost", "team", "path", "model"})
_TOP_KEYS = {"name", "maps", "robots", "spacing", "rotation_steps", "seeds", "metric", "threat_sets"} | {
    spec.sweep for spec in setting_specs().values()}
_METRIC_DEFAULTS = {"n_time": DEFAULT_N_TIME, "n_points": DEFAULT_N_POINTS}
#: What a sweep leaves out is what a plan leaves out.
_PLAN = PlanSettings()
#: A generated map is as large as paper_environment makes it by default (the paper's 20 x 20).
_MAP_SIZE = inspect.signature(paper_environment).parameters["size"].default


class ConfigError(SrafError):
    """The sweep configuration is invalid (the message names the key)."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its key, its canonical settings, the formation it plans, and where its map file is."""

    key: str
    index: int
    settings: dict = field(compare=False)
    #: the formation of ``settings["formation"]`` at ``settings["rotation_step"]``, named by its label
    formation: Formation = field(compare=False)
    #: absolute path of a map file (not part of the key: the file's SHA-256 is)
    map_path: str | None = None
    sweep: str = "sweep"
    #: the library of shapes of ``settings["reshape"]`` built for ``formation`` (empty: a fixed formation)
    reshape: tuple[Formation, ...] = field(compare=False, default=())


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its name and its runs in expansion order (keys unique)."""

    name: str
    runs: tuple[RunSpec, ...]
    config: dict = field(compare=False, default_factory=dict)


def _parse(parser, label: str, value, *args, **kwargs):
    """``parser(label, value, ...)`` from :mod:`sraf.settings`, its error a ConfigError."""
    try:
        return parser(label, value, *args, **kwargs)
    except SettingsError as exc:
        raise ConfigError(str(exc)) from None


def _values(cfg: dict, key: str, default, where: str = "") -> list:
    """``cfg[key]`` as a non-empty list (a scalar is a one-element list)."""
    value = cfg.get(key, default)
    values = list(value) if isinstance(value, (list, tuple)) else [value]
    if not values:
        raise ConfigError(f"{where}{key}: must not be empty")
    return values


def _seeds(cfg: dict, key: str, default, where: str = "") -> list[int]:
    # checked before any run: numpy takes no negative seed, the database's INTEGER column none above 2**63 - 1
    return list(dict.fromkeys(check_seed(f"{where}{key}", v, ConfigError) for v in _values(cfg, key, default, where)))


def _axis(cfg: dict, name: str) -> list:
    """The values a sweep tries of the planner setting ``name``: its sweep key's list (or one value), parsed, without repeats."""
    spec = setting_specs()[name]
    return list(dict.fromkeys(_parse(spec.parse, spec.sweep, v) for v in _values(cfg, spec.sweep, spec.default)))


def _setting_axes(cfg: dict) -> list[dict]:
    """Every combination of the generated axes (the settings not in :data:`_AXES_BY_HAND`: horizons, afters,
    waits, ...), each as the settings that differ from the default: a run's key holds only those, so the
    keys of sweeps without them do not change."""
    names = [name for name in setting_specs() if name not in _AXES_BY_HAND]
    defaults = {name: setting_specs()[name].default for name in names}
    return [{k: v for k, v in zip(names, values) if v != defaults[k]}
            for values in itertools.product(*(_axis(cfg, name) for name in names))]


def _endpoint(cfg: dict, key: str, default) -> str:
    """A start or goal as the key stores it: a side, ``"R,C"``, or ``"random"``."""
    v = cfg.get(key, default)
    if isinstance(v, str) and v.strip().lower() == RANDOM:
        return RANDOM
    try:
        end = parse_end(key, v)
    except SettingsError as exc:
        raise ConfigError(f"{exc}; a sweep also takes {RANDOM!r}") from None
    return end if isinstance(end, str) else f"{end[0]},{end[1]}"


def sha256_file(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex): what a run's key holds of its map file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


#: bytes held per sample point while sraf.evaluate.exposure.sampled_exposure reads one robot's trajectory
#: (row and column indices, their clipped copies, the off-map mask and the values read)
_BYTES_PER_SAMPLE = 41


def _check_metric_fits(n_time: int, n_points: int) -> None:
    """Refuse a metric whose samples for one robot over one plan step already exceed the available memory."""
    check_memory("metric", f"the samples of one robot over one plan step (n_time = {n_time} x n_points = "
                 f"{n_points}) need", n_time * n_points * _BYTES_PER_SAMPLE, "lower n_time or n_points", ConfigError)


def _parse_maps(cfg: dict, base: Path) -> tuple[list[tuple[dict, str | None]], dict[str, tuple[tuple[int, int], int]]]:
    """Map entries -> (list of (key settings, absolute file path or None), each file's map shape and number of
    maps (a stack's steps, else 1)); seed None = the run seed."""
    entries = cfg.get("maps")
    if entries is None:
        raise ConfigError("maps: missing; give [[maps]] tables with generator = \"paper\" or file = \"...\"")
    if isinstance(entries, dict):
        entries = [entries]
    if not isinstance(entries, list) or not entries:
        raise ConfigError("maps: expected a non-empty list of tables ([[maps]])")
    out: list[tuple[dict, str | None]] = []
    shapes: dict[str, tuple[tuple[int, int], int]] = {}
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
            size = _parse(parse_int, f"{where}size", entry.get("size", _MAP_SIZE), lo=1)
            check_grid_fits(f"{where}size", (size, size), ConfigError)
            n_threats = entry.get("n_threats")
            if n_threats is not None:
                n_threats = _parse(parse_int, f"{where}n_threats", n_threats, lo=0)
            seeds = _seeds(entry, "seeds", None, where) if "seeds" in entry else [None]
            for s in seeds:
                out.append(({"generator": "paper", "size": size, "n_threats": n_threats, "seed": s}, None))
        elif "file" in entry or "files" in entry:
            unknown = set(entry) - {"file", "files", *_SCEN_KEYS}
            if unknown:
                raise ConfigError(f"{where}{sorted(unknown)[0]}: unknown key for a map file "
                                  f"(allowed: file, files, {', '.join(_SCEN_KEYS)})")
            files = [_parse(parse_path, f"{where}{key}", f) for key in ("file", "files") if key in entry
                     for f in _values(entry, key, None, where)]
            for f in files:
                path = (base / f).resolve()
                try:
                    # validate now: a bad file is a config error, not a thousand run errors
                    loaded = load_map(path)
                    shapes[str(path)] = (loaded.shape, getattr(loaded, "steps", 1))
                except SrafError as exc:
                    raise ConfigError(f"{where}file: {exc}") from None
                m = {"file": f, "sha256": sha256_file(path)}
                if "scen" in entry:  # one map entry per pair, which parse_config takes apart again
                    out += [(m | {"scen": pair}, str(path)) for pair in _scen_pairs(entry, base, f, loaded, where)]
                else:
                    out.append((m, str(path)))
        else:
            raise ConfigError(f"maps[{i}]: give generator = \"paper\" or file = \"PATH\"")
    return out, shapes


#: keys of a [[maps]] file entry whose runs are the start/goal pairs of a MovingAI .scen (docs/experiments.md)
_SCEN_KEYS = ("scen", "scen_rows", "scen_buckets")


def _scen_pairs(entry: dict, base: Path, map_file: str, tmap, where: str) -> list[dict]:
    """The pairs of a map entry's ``scen`` that ``scen_rows`` / ``scen_buckets`` select, each
    ``{file, row, bucket, optimal, start, goal}`` (``"R,C"`` cells: row = the file's y, column = x)."""
    if "files" in entry:
        raise ConfigError(f"{where}scen: a .scen belongs to one map; give it with file = \"...\", not files")
    scen = _parse(parse_path, f"{where}scen", entry["scen"])
    path = (base / scen).resolve()
    try:
        check_input_file(path, "MovingAI .scen file", ConfigError)
        pairs = read_scen(path, ConfigError)
    except OSError as exc:
        raise ConfigError(f"{where}scen: {path}: cannot read ({exc.strerror or exc})") from None
    except SrafError as exc:
        raise ConfigError(f"{where}scen: {exc}") from None
    h, w = tmap.shape
    name = Path(map_file).name
    for p in pairs:
        if p.map.replace("\\", "/").rsplit("/", 1)[-1] != name or (p.height, p.width) != (h, w):
            raise ConfigError(f"{where}scen: {path}: line {p.line} is a pair on map {p.map!r} of height "
                              f"{p.height}, width {p.width}; the entry's map is {name!r} of height {h}, width {w}")
    rows = None if "scen_rows" not in entry else _scen_rows(entry["scen_rows"], len(pairs), f"{where}scen_rows")
    buckets = None if "scen_buckets" not in entry else {
        _parse(parse_int, f"{where}scen_buckets", b, lo=0) for b in _values(entry, "scen_buckets", None, where)}
    chosen = [{"file": scen, "row": p.row, "bucket": p.bucket, "optimal": p.optimal, "start": f"{p.start_y},{p.start_x}",
               "goal": f"{p.goal_y},{p.goal_x}"} for p in pairs
              if (rows is None or p.row in rows) and (buckets is None or p.bucket in buckets)]
    if not chosen:
        raise ConfigError(f"{where}scen_buckets: no pair of {path} is in buckets {sorted(buckets)}"
                          + (" among the rows scen_rows selects" if rows is not None else ""))
    return chosen


def _scen_rows(value, n: int, label: str) -> set[int]:
    """``scen_rows``: 0-based rows of a .scen, as whole numbers and ``"A-B"`` ranges (both ends included)."""
    out: set[int] = set()
    for v in value if isinstance(value, (list, tuple)) else [value]:
        if isinstance(v, str) and "-" in v.strip()[1:]:
            a, _, b = v.strip().partition("-")
            lo, hi = _parse(parse_int, label, a.strip(), lo=0), _parse(parse_int, label, b.strip(), lo=0)
            if hi < lo:
                raise ConfigError(f"{label}: range {v!r} ends before it starts")
        else:
            lo = hi = _parse(parse_int, label, v, lo=0)
        if hi >= n:
            raise ConfigError(f"{label}: row {hi} is past the file's {n} pairs (rows 0..{n - 1})")
        out.update(range(lo, hi + 1))
    if not out:
        raise ConfigError(f"{label}: must not be empty")
    return out


def _scen_ends(pair: dict | None) -> dict:
    """A run's start and goal from its .scen pair, and the pair (file, row, bucket, optimal) in its settings."""
    if pair is None:
        return {}
    return {"start": pair["start"], "goal": pair["goal"], "scen": {k: pair[k] for k in ("file", "row", "bucket",
                                                                                         "optimal")}}


def _described(f: Formation, where: str) -> dict:
    """The key settings of a Formation value: the table that describes it (a built-in's has no offsets)."""
    sp = f.spacing
    if any(x % sp for o in f.offsets for x in o):
        raise ConfigError(f"{where}: offsets {[list(o) for o in f.offsets]} are not multiples of the spacing {sp}")
    base = tuple((dr // sp, dc // sp) for dr, dc in f.offsets)
    try:
        builtin = builtin_offsets(f.name, f.robots) == base
    except SrafError:  # not a built-in name, or not its team size
        builtin = False
    entry = {"name": f.name, "robots": f.robots, "offsets": None if builtin else [list(o) for o in base],
             "spacing": sp}
    if f.sensing_range != sp:
        entry["sensing_range"] = f.sensing_range
    return entry


def _parse_harm_axes(cfg: dict) -> tuple[list, list, list]:
    """The sweep axes of docs/model.md section 5.1: shieldings, vulnerabilities, named threat sets.

    Each value is ``(key settings, value)``; the key settings are empty for the paper's model
    (shielding 0, every vulnerability 1, no threat set), so that sweeps without these axes keep
    their run keys.
    """
    shieldings = [_parse(parse_shielding, "shieldings", v) for v in _values(cfg, "shieldings", 0.0)]
    shieldings = [({"shielding": x} if x else {}, x) for x in dict.fromkeys(shieldings)]
    vuls = cfg.get("vulnerabilities", [None])
    if not isinstance(vuls, (list, tuple)) or not vuls:
        raise ConfigError("vulnerabilities: expected a non-empty list of lists (one number per robot each)")
    vuls = [None if v is None else _parse(parse_vulnerability, f"vulnerabilities[{i}]", v) for i, v in enumerate(vuls)]
    vuls = [({"vulnerability": list(v)} if v is not None else {}, v) for v in dict.fromkeys(vuls)]
    sets = cfg.get("threat_sets")
    if sets is None:
        return shieldings, vuls, [({}, ())]
    if not isinstance(sets, dict) or not sets:
        raise ConfigError("threat_sets: expected a table of named lists of threats ([[threat_sets.NAME]] tables)")
    check = SCENARIO_FIELDS["threats"][1]
    out = []
    for name, threats in sets.items():
        try:
            ts = check(f"threat_sets.{name}", threats)
        except SrafError as exc:
            raise ConfigError(str(exc)) from None
        out.append(({"threat_set": name, "threats": [t.to_dict() for t in ts]}, ts))
    return shieldings, vuls, out


def _parse_formations(cfg: dict) -> list[tuple[dict, Formation]]:
    """Formation entries -> list of (key settings, the rigid Formation they describe)."""
    robots = _parse(parse_int, "robots", cfg["robots"], lo=1) if "robots" in cfg else None
    spacing = _parse(parse_int, "spacing", cfg.get("spacing", _PLAN.formation.spacing), lo=1)
    entries = cfg.get("formations", [DEFAULT_FORMATION])
    if isinstance(entries, str) and entries.strip().lower() == "all":
        entries = list(candidate_formations("all", robots))
    if isinstance(entries, (str, dict, Formation)):
        entries = [entries]
    if not isinstance(entries, (list, tuple)) or not entries:
        raise ConfigError("formations: expected \"all\" or a non-empty list of names, tables or Formations")
    out = []
    for i, entry in enumerate(entries):
        where = f"formations[{i}]"
        if isinstance(entry, Formation):
            out.append((_described(entry, where), entry))
            continue
        if isinstance(entry, str):
            entry = {"name": entry}
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a built-in name, a table or a Formation, got {entry!r}")
        unknown = set(entry) - {"name", "robots", "offsets", "spacing"}
        if unknown:
            raise ConfigError(f"{where}.{sorted(unknown)[0]}: unknown key (allowed: name, robots, offsets, spacing)")
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{where}.name: missing or not a string")
        name = name.strip()
        sp = _parse(parse_int, f"{where}.spacing", entry.get("spacing", spacing), lo=1)
        if "offsets" in entry:
            if "robots" in entry:
                raise ConfigError(f"{where}.robots: not allowed with offsets (the offsets fix the team size)")
            try:
                offsets = parse_offsets(entry["offsets"])
            except SrafError as exc:
                raise ConfigError(f"{where}.offsets: {exc}") from None
            described = {"name": name, "robots": len(offsets), "offsets": [list(o) for o in offsets], "spacing": sp}
            spec, k = offsets, None
        else:
            try:
                spec = parse_choice(f"{where}.name", name, BUILTINS, "formation")
            except SettingsError as exc:
                raise ConfigError(f"{exc}; give offsets for a custom formation") from None
            k = entry.get("robots", robots)
            if k is not None:
                k = _parse(parse_int, f"{where}.robots", k, lo=1)
            described = {"name": spec, "robots": k, "offsets": None, "spacing": sp}
        try:
            form = replace(make_formation(spec, robots=k, spacing=sp), name=described["name"])
        except SrafError as exc:
            raise ConfigError(f"{where} ({name}): {exc}") from None
        # a built-in's team size, when not given, is the formation's own (the diamond's is 4)
        out.append((described | {"robots": form.robots}, form))
    return out


def _parse_reshapes(cfg: dict) -> list[list]:
    """The ``reshapes`` axis: libraries of shapes (each a list of names / offsets, or ``"line,wedge"``); ``[]`` = fixed."""
    entries = cfg.get("reshapes", [[]])
    if not isinstance(entries, (list, tuple)) or not entries:
        raise ConfigError("reshapes: expected a non-empty list of libraries, e.g. [[], [\"line\"], [\"line\", \"wedge\"]]")
    out = []
    for i, lib in enumerate(entries):
        if isinstance(lib, str):
            lib = [x.strip() for x in lib.split(",") if x.strip()]
        if not isinstance(lib, (list, tuple)):
            raise ConfigError(f"reshapes[{i}]: expected a list of shapes (names or offsets), got {lib!r}")
        shapes = []
        for j, x in enumerate(lib):
            if isinstance(x, str):
                shapes.append(x.strip().lower())
            else:
                try:
                    shapes.append([list(o) for o in parse_offsets(x)])
                except SrafError as exc:
                    raise ConfigError(f"reshapes[{i}][{j}]: {exc}") from None
        out.append(shapes)
    return out


def parse_config(cfg: dict, *, base: Path | str = ".", name: str = "sweep") -> Sweep:
    """Validate a sweep configuration (the parsed TOML) and expand it into runs.

    Parameters
    ----------
    cfg : dict
        The configuration; keys are documented in ``docs/experiments.md``.  From Python,
        ``formations`` may also hold :class:`~sraf.model.formation.Formation` values (planned
        with their own robots, offsets, spacing and sensing range, at each of ``rotation_steps``).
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
    maps, map_shapes = _parse_maps(cfg, Path(base))
    formations = _parse_formations(cfg)
    rotation_steps = _parse(parse_rotation_steps, "rotation_steps",
                            cfg.get("rotation_steps", _PLAN.formation.rotation_step))
    teams, paths, models = _axis(cfg, "team"), _axis(cfg, "path"), _axis(cfg, "model")
    seeds = _seeds(cfg, "seeds", 0)
    connectivity = _parse(parse_connectivity, "connectivity", cfg.get("connectivity", _PLAN.connectivity))
    reshapes = _parse_reshapes(cfg)
    reaches, costs = _axis(cfg, "reshape_reach"), _axis(cfg, "reshape_cost")
    # the generated axes (docs/model.md section 5.2's horizons, afters, waits, and any new setting)
    times = _setting_axes(cfg)
    start = _endpoint(cfg, "start", _PLAN.start)
    goal = _endpoint(cfg, "goal", _PLAN.goal)
    metric = cfg.get("metric", {})
    if not isinstance(metric, dict):
        raise ConfigError("metric: expected a table with n_time and n_points")
    if set(metric) - set(_METRIC_DEFAULTS):
        raise ConfigError(f"metric.{sorted(set(metric) - set(_METRIC_DEFAULTS))[0]}: unknown key "
                          "(allowed: n_time, n_points)")
    metric = {k: _parse(parse_int, f"metric.{k}", metric.get(k, v), lo=1) for k, v in _METRIC_DEFAULTS.items()}
    try:
        body_offsets(metric["n_points"])
    except SrafError as exc:
        raise ConfigError(f"metric.n_points: {exc}") from None
    _check_metric_fits(metric["n_time"], metric["n_points"])
    shieldings, vulnerabilities, threat_sets = _parse_harm_axes(cfg)

    # Every formation at every rotation step is built now, so that a bad one is a config error naming its entry.
    layered: dict[tuple[int, int], Formation] = {}
    libraries: dict[tuple[int, int, int], tuple[Formation, ...]] = {}
    for i, (f, form) in enumerate(formations):
        for r in rotation_steps:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # dropped layers show in the runs' poses, not as noise here
                    layered[i, r] = form.with_rotation_step(r)
            except SrafError as exc:
                raise ConfigError(f"formations[{i}] ({f['name']}) at rotation step {r}: {exc}") from None
            for n, lib in enumerate(reshapes):  # each library built for each team, a bad shape named by its entry
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        libraries[i, r, n] = parse_reshape(f"reshapes[{n}]", [
                            x if isinstance(x, str) else tuple(map(tuple, x)) for x in lib], layered[i, r])
                except SettingsError as exc:
                    raise ConfigError(f"formations[{i}] ({f['name']}): {exc}") from None
    # a fixed formation's settings (and run key) are what they were before libraries: no reshape keys
    options = [(n, reach, cost) for n, lib in enumerate(reshapes) for reach, cost in
               ([(reaches[0], costs[0])] if not lib else [(a, b) for a in reaches for b in costs])]

    # the product is counted, and refused, before a run is expanded (40 M runs took minutes, then all memory)
    axes = {"maps": len(maps), "formations": len(formations), "rotation_steps": len(rotation_steps),
            "teams": len(teams), "paths": len(paths), "models": len(models), "seeds": len(seeds),
            "shieldings": len(shieldings), "vulnerabilities": len(vulnerabilities), "threat_sets": len(threat_sets),
            "reshapes": len(options), "time axes": len(times)}
    total = math.prod(axes.values())
    if total > budget.MAX_RUNS:
        product = " x ".join(f"{v} {k}" for k, v in axes.items() if v > 1)
        raise ConfigError(f"the sweep expands to {total} runs ({product}); a sweep holds at most {budget.MAX_RUNS} "
                          "runs: split it into smaller sweeps or give fewer values")
    runs: list[RunSpec] = []
    seen: set[str] = set()
    for m, map_path in maps:
        for i, (f, _) in enumerate(formations):
            for rot in rotation_steps:
                for team in teams:
                    for path in paths:
                        for model in models:
                            for seed, (sh, _), (vu, v), (ts, _), (n, reach, cost), time_axes in itertools.product(
                                    seeds, shieldings, vulnerabilities, threat_sets, options, times):
                                if v is not None and len(v) != f["robots"]:
                                    raise ConfigError(f"vulnerabilities: {list(v)} has {len(v)} values for the "
                                                      f"{f['robots']} robots of formations[{i}] ({f['name']})")
                                map_settings = dict(m)
                                pair = map_settings.pop("scen", None)  # a MovingAI .scen pair's run
                                if "generator" in m and m["seed"] is None:
                                    map_settings["seed"] = seed  # no map seeds given: the run seed makes the map
                                settings = {
                                    "map": map_settings, "formation": f, "rotation_step": rot, "team": team,
                                    "path": path, "model": model, "seed": seed, "start": start, "goal": goal,
                                    "connectivity": connectivity, "metric": metric,
                                } | sh | vu | ts | time_axes | _scen_ends(pair)
                                if reshapes[n]:
                                    settings |= {"reshape": reshapes[n], "reshape_reach": reach,
                                                 "reshape_cost": cost}
                                key = run_key(settings)
                                if key in seen:  # e.g. the same file listed twice
                                    continue
                                seen.add(key)
                                runs.append(RunSpec(key, len(runs), settings, layered[i, rot], map_path, sweep_name,
                                                    libraries[i, rot, n]))
    _check_runs_fit(runs, map_shapes)
    return Sweep(sweep_name, tuple(runs), cfg)


def _check_runs_fit(runs: list[RunSpec], map_shapes: dict[str, tuple[tuple[int, int], int]]) -> None:
    """Refuse a sweep one of whose plans cannot fit in memory, before its first run starts (not hours into it)."""
    checked: set = set()
    for spec in runs:
        s = spec.settings
        shape, n_maps = ((s["map"]["size"],) * 2, 1) if spec.map_path is None else map_shapes[spec.map_path]
        what = (shape, id(spec.formation), s["model"], s["path"], s["connectivity"], str(s.get("vulnerability")),
                s.get("threat_set"), bool(s.get("shielding")), id(spec.reshape), s.get("reshape_reach"),
                s.get("reshape_cost"), n_maps, s.get("horizon"), s.get("wait"))
        if what in checked:
            continue
        checked.add(what)
        # shielding only where the model takes it: the others are runs with an error, not a refused sweep
        plan = PlanSettings(formation=spec.formation, team=s["team"], path=s["path"], model=s["model"],
                            connectivity=s["connectivity"], vulnerability=s.get("vulnerability"), reshape=spec.reshape,
                            reshape_reach=s.get("reshape_reach", 1), reshape_cost=s.get("reshape_cost", 0.0))
        threats = SCENARIO_FIELDS["threats"][1]("threats", s.get("threats", []))
        if s.get("shielding"):
            plan = plan.replace(model="discrete", shielding=s["shielding"])
        try:
            budget.check(shape, plan, threats=threats)
            if n_maps > 1 or s.get("horizon") is not None or s.get("wait"):
                # over time: the time states multiply the poses (docs/model.md §5.2)
                horizon = s.get("horizon")
                check_time_budget(shape, n_maps, plan.replace(horizon=horizon, after=s.get("after", "hold"),
                                                              wait=s.get("wait")),
                                  horizon + 1 if horizon is not None else n_maps, horizon is not None)
        except SrafError as exc:
            raise ConfigError(f"formation {s['formation']['name']} at rotation step {s['rotation_step']}, "
                              f"{s['model']} model, on the {shape[0]}x{shape[1]} map: {exc}") from None


def load_config(path) -> Sweep:
    """Read and validate a sweep TOML file; map files are relative to its directory."""
    path = Path(path)
    cfg = read_toml(path, "config file", ConfigError)
    try:
        return parse_config(cfg, base=path.resolve().parent, name=path.stem)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
