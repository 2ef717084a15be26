"""Scenario fields: where each one lives in the file, and how it is checked.

The planner's settings are checked by the parsers of :mod:`sraf.settings`, so
a scenario accepts and rejects exactly what :func:`sraf.plan` and the CLI do;
only what has no planner setting (the map, obstacles, threats, names) is
checked here.  Every check takes the label of the field as the user wrote it
(``"gap.toml: plan.start"``, ``"--start"``) and raises a
:class:`ScenarioError` whose message starts with it.
"""

from __future__ import annotations

from ...budget import check_grid_fits
from ...errors import FormationError, SettingsError, SrafError
from ...model.formation import BUILTINS, Formation, make_formation
from ...model.maps import PROFILES, WORLD_KINDS, Threat, normalise_crs, parse_world_point
from ...model.timeline import Patrol
from ...settings import (
    parse_candidates,
    parse_choice,
    parse_formation,
    parse_int,
    parse_number,
    parse_offsets,
    parse_path,
    parse_positive,
    parse_replan,
    parse_rotation_step,
    parse_rotation_steps,
    parse_sensing_radius,
    setting_specs,
)

__all__ = ["ScenarioError", "GENERATORS", "SECTIONS", "FIELDS", "NULLABLE", "MAX_SEED", "check_offsets",
           "check_seed", "formation_table", "no_unknown", "parse_threat_flag"]

#: the largest seed: seeds are stored as SQLite INTEGER (signed 64-bit) in sweep databases, so every seed
#: (scenario, sweep) is checked against it before anything is computed
MAX_SEED = 2**63 - 1

#: map generators a scenario may name
GENERATORS = ("paper",)

#: the file's layout written by hand: what is not a planner setting (names, the map, threats, the team's
#: parts), and the tables in their order; every planner setting's key (its SettingSpec's ``toml``) is added
#: to its table (or to the top level) below, in the order of PlanSettings' fields
_LAYOUT = {
    "name": None,
    "description": None,
    "map": ("file", "files", "generator", "seed", "size", "shape", "obstacles", "steps", "obstacle_file",
            "elevation_file", "to_crs"),
    "threats": ("position", "range", "profile", "p_exist", "p_harm", "line_of_sight", "patrol", "speed", "range_m",
                "height", "eye_elevation"),
    "formation": ("name", "offsets", "candidates", "robots", "spacing", "sensing_range", "rotation_step"),
    "criteria": (),
    "plan": (),
    "mission": ("prior", "sensing_radius", "replan"),
}


def _sections() -> dict:
    top = [k for k, v in _LAYOUT.items() if v is None]
    tables = {k: list(v) for k, v in _LAYOUT.items() if v is not None}
    for spec in setting_specs().values():
        keys = top if spec.table is None else tables.setdefault(spec.table, [])
        if spec.key not in keys:
            keys.append(spec.key)
    return {k: None for k in top} | {k: tuple(v) for k, v in tables.items()}


#: the file's layout: top-level key -> the keys of its table (``None``: a plain value)
SECTIONS = _sections()

#: keys of a candidate given as a table (its rotation steps are the scenario's)
_CANDIDATE_KEYS = ("name", "offsets", "robots", "spacing", "sensing_range")


class ScenarioError(SettingsError):
    """A scenario file or field is invalid (the message names the file and field)."""


def _fail(label: str, what: str) -> ScenarioError:
    return ScenarioError(f"{label} {what}")


def _setting(parse, *args, **kwargs):
    """A field check from a :mod:`sraf.settings` parser: same message, as a ScenarioError."""
    def check(label, v):
        try:
            return parse(label, v, *args, **kwargs)
        except SettingsError as exc:
            raise ScenarioError(str(exc)) from None
    return check


def no_unknown(label: str, table: dict, allowed) -> None:
    """Refuse a key of ``table`` that is not ``allowed``."""
    for k in table:
        if k not in allowed:
            where = f"{label}: " if label else ""
            raise ScenarioError(f"{where}unknown key {k!r} (allowed: {', '.join(allowed)})")


def check_offsets(label: str, v) -> tuple[tuple[int, int], ...]:
    """Custom formation offsets, ``[[r, c], ...]`` or ``"r,c;r,c"``."""
    try:
        return parse_offsets(v)
    except FormationError as exc:
        raise _fail(label, str(exc)) from None


# ----------------------------------------------------------------------------- fields without a planner setting


def _text(label, v) -> str:
    if not isinstance(v, str):
        raise _fail(label, f"must be a string, got {v!r}")
    return v


def check_seed(label: str, v, error: type[SrafError] = SettingsError) -> int:
    """A random seed: an integer in ``0 .. MAX_SEED`` (numpy takes no negative seed, SQLite no larger one)."""
    try:
        seed = parse_int(label, v, lo=0)
    except SettingsError as exc:
        raise error(str(exc)) from None
    if seed > MAX_SEED:
        raise error(f"{label} must be at most 2**63 - 1 = {MAX_SEED}, got {seed}")
    return seed


def _seed(label, v) -> int:
    return check_seed(label, v, ScenarioError)


def _size(label, v) -> int:
    size = _setting(parse_int, lo=1)(label, v)
    check_grid_fits(label, (size, size), ScenarioError)
    return size


def _is_cell_index(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _shape(label, v) -> tuple[int, int]:
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_cell_index(x) and x > 0 for x in v)):
        raise _fail(label, f"must be [rows, cols] with positive integers, got {v!r}")
    check_grid_fits(label, v, ScenarioError)
    return (int(v[0]), int(v[1]))


def _obstacles(label, v) -> tuple[tuple[int, ...], ...]:
    if not isinstance(v, (list, tuple)):
        raise _fail(label, f"must be a list of cells [r, c] or rectangles [r0, c0, r1, c1], got {v!r}")
    out = []
    for i, o in enumerate(v):
        if not (isinstance(o, (list, tuple)) and len(o) in (2, 4) and all(_is_cell_index(x) and x >= 0 for x in o)):
            raise _fail(f"{label}[{i}]", f"must be a cell [r, c] or a rectangle [r0, c0, r1, c1] of "
                                         f"non-negative integers, got {o!r}")
        if len(o) == 4 and (o[2] < o[0] or o[3] < o[1]):
            raise _fail(f"{label}[{i}]", f"rectangle {list(o)} has r1 < r0 or c1 < c0")
        out.append(tuple(int(x) for x in o))
    return tuple(out)


_number = _setting(parse_number)


def _waypoints(label, v) -> tuple[tuple[float, float], ...]:
    if not (isinstance(v, (list, tuple)) and v and all(isinstance(p, (list, tuple)) and len(p) == 2 for p in v)):
        raise _fail(label, f"must be a non-empty list of waypoints [[row, col], ...], got {v!r}")
    return tuple((_number(label, p[0]), _number(label, p[1])) for p in v)


def _patrol(label, t: dict) -> Patrol:
    """A threat with ``patrol = [[r, c], ...]`` and ``speed`` (cells per step); it starts at the first waypoint."""
    if "speed" not in t:
        raise _fail(label, "has a patrol but no 'speed' (cells per step)")
    waypoints = _waypoints(f"{label}.patrol", t["patrol"])
    speed = _setting(parse_positive)(f"{label}.speed", t["speed"])
    rest = {k: v for k, v in t.items() if k not in ("patrol", "speed")}
    return Patrol(_threat(label, {"position": list(waypoints[0])} | rest), waypoints, speed)


def _threat(label, t) -> Threat | Patrol:
    if isinstance(t, (Threat, Patrol)):
        return t
    if not isinstance(t, dict):
        raise _fail(label, f"must be a table of {', '.join(SECTIONS['threats'])}, got {t!r}")
    no_unknown(label, t, SECTIONS["threats"])
    if "patrol" in t:
        return _patrol(label, t)
    if "speed" in t:
        raise _fail(label, "has a 'speed' but no 'patrol' waypoints")
    if "position" not in t:
        raise _fail(label, "is missing 'position'")
    if "range" not in t and "range_m" not in t:
        raise _fail(label, "is missing 'range' (cells; or 'range_m', metres)")
    if "range" in t and "range_m" in t:
        raise _fail(label, "gives both 'range' (cells) and 'range_m' (metres); give one of them")
    pos = t["position"]
    if isinstance(pos, str):  # a world point, placed on the map (docs/model.md §6.1)
        try:
            point = parse_world_point(pos)
        except SrafError as exc:
            raise _fail(f"{label}.position", str(exc)) from None
        if point is None:
            raise _fail(f"{label}.position", f"must be [row, col] or a world point 'xy:X,Y' / 'lonlat:LON,LAT', "
                                             f"got {pos!r}")
        kw = {"position": pos}
    elif not (isinstance(pos, (list, tuple)) and len(pos) == 2):
        raise _fail(f"{label}.position", f"must be [row, col] numbers, got {pos!r}")
    else:
        kw = {"position": tuple(_number(f"{label}.position", x) for x in pos)}
    for k in ("range", "range_m"):
        if k in t:
            kw[k] = _number(f"{label}.{k}", t[k])
    if "profile" in t:
        kw["profile"] = _setting(parse_choice, PROFILES, "threat profile")(f"{label}.profile", t["profile"])
    for k in ("p_exist", "p_harm"):
        if k in t:
            kw[k] = _number(f"{label}.{k}", t[k])
    if "line_of_sight" in t:
        if not isinstance(t["line_of_sight"], bool):
            raise _fail(f"{label}.line_of_sight", f"must be true or false, got {t['line_of_sight']!r}")
        kw["line_of_sight"] = t["line_of_sight"]
    for k in ("height", "eye_elevation"):  # docs/model.md section 6.2: over a map with an elevation
        if k in t:
            kw[k] = _number(f"{label}.{k}", t[k])
    try:
        return Threat(**kw)
    except SrafError as exc:
        raise ScenarioError(f"{label}: {exc}") from None


def parse_threat_flag(label: str, text: str) -> Threat:
    """A threat from ``ROW,COL,RANGE[,PROFILE][,p_exist=X][,p_harm=X][,los][,height=M][,eye_elevation=M]``
    (the CLI's ``--threat``).

    >>> parse_threat_flag("--threat", "3,8,4,gaussian,p_harm=0.8,los")
    Threat(position=(3.0, 8.0), range=4.0, profile='gaussian', p_exist=1.0, p_harm=0.8, line_of_sight=True)
    >>> parse_threat_flag("--threat", "3,8,4,los,height=10").height
    10.0
    """
    form = "ROW,COL,RANGE[,PROFILE][,p_exist=X][,p_harm=X][,los][,height=M][,eye_elevation=M]"
    items = [x.strip() for x in str(text).split(",")]
    if len(items) < 3:
        raise _fail(label, f"{text!r} must be {form}")
    table: dict = {}
    world = items[0].partition(":")[0].strip().lower() in WORLD_KINDS
    if world:  # xy:X,Y or lonlat:LON,LAT, then RANGE (cells) or range_m=M
        table["position"] = f"{items[0]},{items[1]}"
    key, _, value = items[2].partition("=")
    try:
        if not world:
            table["position"] = [float(items[0]), float(items[1])]
        if key.strip().lower() == "range_m" and value:
            table["range_m"] = float(value)
        else:
            table["range"] = float(items[2])
    except ValueError:
        raise _fail(label, f"{text!r}: row, column and range must be numbers ({form}; a world threat: "
                           "xy:X,Y or lonlat:LON,LAT, then RANGE or range_m=METRES)") from None
    for item in items[3:]:
        key, _, value = item.partition("=")
        key = key.strip().lower()
        field = "profile" if key in PROFILES and not value else "line_of_sight" if key == "los" else key
        if field in table:  # the last would win silently
            twice = "two profiles" if field == "profile" else f"{key} twice"
            raise _fail(label, f"{text!r} gives {twice}; give each at most once ({form})")
        if key == "los" and not value:
            table["line_of_sight"] = True
        elif key in ("p_exist", "p_harm", "height", "eye_elevation") and value:
            try:
                table[key] = float(value)
            except ValueError:
                raise _fail(label, f"{text!r}: {key} must be a number, got {value!r}") from None
        elif key in PROFILES and not value:
            table["profile"] = key
        else:
            raise _fail(label, f"{text!r}: {item!r} is neither a profile ({', '.join(PROFILES)}), p_exist=X, "
                               f"p_harm=X, los, height=M nor eye_elevation=M ({form})")
    return _threat(label, table)


def _crs(label, v) -> str:
    """A CRS to put the map into (``"EPSG:32616"``, anything pyproj accepts), as the user wrote it."""
    if not isinstance(v, str) or not v.strip():
        raise _fail(label, f"must be a CRS such as \"EPSG:32616\", got {v!r}")
    try:
        normalise_crs(v.strip())
    except SrafError as exc:
        raise _fail(label, str(exc)) from None
    return v.strip()


def _files(label, v) -> tuple[str, ...]:
    if not (isinstance(v, (list, tuple)) and v):
        raise _fail(label, f"must be a non-empty list of map files (one per step), got {v!r}")
    return tuple(_setting(parse_path)(f"{label}[{i}]", x) for i, x in enumerate(v))


def _threats(label, v) -> tuple[Threat | Patrol, ...]:
    if not isinstance(v, (list, tuple)):
        raise _fail(label, f"must be a list ([[threats]] tables), got {v!r}")
    return tuple(_threat(f"{label}[{i}]", t) for i, t in enumerate(v))


# ----------------------------------------------------------------------------- formations


def _candidate_table(label, t: dict) -> Formation:
    """A candidate written as a table (``{offsets = ..., spacing = 2}``): its own team."""
    no_unknown(label, t, _CANDIDATE_KEYS)
    if ("name" in t) == ("offsets" in t):
        raise ScenarioError(f"{label}: give either 'name' or 'offsets'")
    spec = (_setting(parse_choice, BUILTINS, "formation")(f"{label}.name", t["name"]) if "name" in t
            else check_offsets(f"{label}.offsets", t["offsets"]))
    team = {k: FIELDS[k][1](f"{label}.{k}", t[k]) for k in ("robots", "spacing", "sensing_range") if k in t}
    try:
        return make_formation(spec, **team)
    except SrafError as exc:
        raise ScenarioError(f"{label}: {exc}") from None


def _candidates(label, v):
    if isinstance(v, (list, tuple)):
        v = [_candidate_table(f"{label}[{i}]", x) if isinstance(x, dict) else x for i, x in enumerate(v)]
    return _setting(parse_candidates)(label, v)


def _shapes(label, v) -> tuple:
    """A library of shapes: ``["line", [[0, 0], [1, 0], [1, 1]]]`` or ``"line,wedge"`` (built with the team later)."""
    if isinstance(v, str):
        v = [v] if any(ch.isdigit() for ch in v) else [x.strip() for x in v.split(",") if x.strip()]
    if isinstance(v, Formation):
        v = [v]
    if not isinstance(v, (list, tuple)):
        raise _fail(label, f"must be a list of shapes (names or offsets), got {v!r}")
    return tuple(_setting(parse_formation)(f"{label}[{i}]", x) for i, x in enumerate(v))


def _rotation(label, v) -> int | tuple[int, ...]:
    """One rotation step, or a list of them to choose among (a list of one is still a choice)."""
    if isinstance(v, (list, tuple)):
        return _setting(parse_rotation_steps)(label, v)
    return _setting(parse_rotation_step)(label, v)


def formation_table(f: Formation) -> dict:
    """The ``[formation]`` keys that rebuild the team ``f`` (its rotation step aside).

    A built-in is written as its name and robots, anything else as its offsets
    before spacing; spacing and sensing range follow, so loading the table
    gives the same robots on the same cells seeing each other at the same range.
    """
    sp = f.spacing
    if any(a % sp or b % sp for a, b in f.offsets):
        raise ScenarioError(f"formation {f.name!r}: offsets {[list(o) for o in f.offsets]} are not multiples of "
                            f"its spacing {sp}, which a scenario file cannot describe")
    unspaced = tuple((a // sp, b // sp) for a, b in f.offsets)
    try:
        builtin = f.name in BUILTINS and make_formation(f.name, robots=f.robots).offsets == unspaced
    except FormationError:  # a Formation named like a built-in but not one (e.g. a 3-robot "diamond")
        builtin = False
    out = {"name": f.name, "robots": f.robots} if builtin else {"offsets": [list(o) for o in unspaced]}
    return out | {"spacing": sp, "sensing_range": f.sensing_range}


#: Scenario field -> (its dotted key in the file, its check): by hand, what is not a planner setting and
#: the two settings a scenario holds as specs (``formation``: a name or offsets, built with the team's
#: fields; ``reshape``: the library's shapes, built with the team later); every other planner setting
#: from its SettingSpec (its key, its parser), below
FIELDS = {
    "name": ("name", _text),
    "description": ("description", _text),
    "map_file": ("map.file", _setting(parse_path)),
    "generator": ("map.generator", _setting(parse_choice, GENERATORS, "map generator")),
    "seed": ("map.seed", _seed),
    "size": ("map.size", _size),
    "shape": ("map.shape", _shape),
    "obstacles": ("map.obstacles", _obstacles),
    "threats": ("threats", _threats),
    "formation": ("formation.name", _setting(parse_formation)),
    "candidates": ("formation.candidates", _candidates),
    "robots": ("formation.robots", _setting(parse_int, lo=1)),
    "spacing": ("formation.spacing", _setting(parse_int, lo=1)),
    "sensing_range": ("formation.sensing_range", _setting(parse_positive)),
    "rotation_step": ("formation.rotation_step", _rotation),
    "reshape": ("formation.reshape", _shapes),
    "map_files": ("map.files", _files),
    "steps": ("map.steps", _setting(parse_int, lo=1)),
    "prior": ("mission.prior", _setting(parse_path)),
    "sensing_radius": ("mission.sensing_radius", _setting(parse_sensing_radius)),
    "replan": ("mission.replan", _setting(parse_replan)),
    "obstacle_file": ("map.obstacle_file", _setting(parse_path)),
    "elevation_file": ("map.elevation_file", _setting(parse_path)),
    "to_crs": ("map.to_crs", _crs),
} | {name: (spec.toml, _setting(spec.parse)) for name, spec in setting_specs().items() if spec.parse is not None}

#: fields that ``None`` clears (the others always have a value)
NULLABLE = frozenset({"name", "description", "map_file", "generator", "seed", "size", "shape", "formation",
                      "candidates", "robots", "sensing_range", "map_files", "steps", "prior", "sensing_radius", "replan",
                      "obstacle_file", "elevation_file", "to_crs"}
                     | {name for name, spec in setting_specs().items() if spec.default is None})
