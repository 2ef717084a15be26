"""Planner settings: the one place where every setting is parsed, checked and given its default.

Every entry point — :func:`sraf.plan`, :func:`sraf.choose`, the CLI, scenario
files, sweeps — turns what it was given into a :class:`PlanSettings` with the
parsers below, so a setting is spelt, defaulted and checked in exactly one
place.  A new setting is a new field here (with its parser), then whatever
stage of the flow reads it.

Parsers take a ``label`` (the name of the field as the user wrote it:
``"start"``, ``"--start"``, ``"sweep.toml: plan.start"``) and raise
:class:`~sraf.errors.SettingsError` with a message that starts with it.

>>> s = PlanSettings.build("wedge", robots=5, rotation_step=45, path="PMM", start="3,4")
>>> s.path, s.start, s.formation.robots, s.formation.rotation_step
('pmm', (3, 4), 5, 45)
>>> PlanSettings.from_dict(s.to_dict()) == s
True
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
import warnings
from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields, replace
from functools import lru_cache, partial

from .errors import SettingsError, SrafError
from .model.criteria import PATH_CRITERIA, TEAM_CRITERIA, path_criterion, team_criterion
from .model.formation import BUILTINS, DEFAULT_FORMATION, DEFAULT_ROBOTS, Formation, make_formation, parse_offsets
from .model.maps import parse_world_point, world_point_text
from .model.moves import MODELS, MOVE_MODELS, shielding_refused
from .model.terrain import TARGET_HEIGHT
from .model.timeline import AFTER

__all__ = [
    "PlanSettings",
    "EXISTENCES",
    "parse_k",
    "parse_tolerance",
    "SettingSpec",
    "setting_specs",
    "SIDES",
    "TEAM_CRITERIA",
    "PATH_CRITERIA",
    "MODELS",
    "CONNECTIVITIES",
    "parse_int",
    "parse_number",
    "parse_positive",
    "parse_choice",
    "parse_end",
    "parse_start",
    "parse_rotation_step",
    "parse_rotation_steps",
    "parse_offsets",
    "parse_formation",
    "parse_candidates",
    "parse_connectivity",
    "parse_path",
    "parse_shielding",
    "parse_vulnerability",
    "parse_target_height",
    "parse_reshape",
    "parse_reshape_reach",
    "parse_reshape_cost",
    "parse_horizon",
    "parse_after",
    "parse_wait",
    "REPLANS",
    "parse_sensing_radius",
    "parse_replan",
    "AFTER",
    "candidate_formations",
    "candidates",
    "settings_of",
    "end_to_json",
]

SIDES = ("bottom", "top", "left", "right")
#: translations per layer: the 4 orthogonal steps, the 8 unit steps, or those and the 8 knight moves
CONNECTIVITIES = (4, 8, 16)

Cell = tuple[int, int]
End = str | Cell
#: a start pose: ``(j, r, c)`` as in ``res.poses`` (rotation index j of the formation), or with a library of
#: shapes ``(j, r, c, shape)`` as ``res.poses[n] + (res.shapes[n],)``
Pose = tuple[int, ...]


def _fail(label: str, what: str) -> SettingsError:
    return SettingsError(f"{label} {what}" if label else what)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# ----------------------------------------------------------------------------- scalar parsers


def parse_int(label: str, v, *, lo: int | None = None) -> int:
    """An integer (also from a string of digits), at least ``lo``."""
    if isinstance(v, str):
        try:
            v = int(v.strip())
        except ValueError:
            raise _fail(label, f"must be an integer, got {v!r}") from None
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if not _is_int(v):
        raise _fail(label, f"must be an integer, got {v!r}")
    if lo is not None and v < lo:
        raise _fail(label, f"must be at least {lo}, got {v}")
    return int(v)


def _finite(v) -> bool:
    """``v`` is an int or float that is a finite float (an integer past 1.8e308 is not: it overflows)."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def parse_number(label: str, v) -> float:
    """A finite number."""
    if not _finite(v):
        raise _fail(label, f"must be a finite number, got {v!r}")
    return float(v)


def parse_positive(label: str, v) -> float:
    """A finite number above 0."""
    x = parse_number(label, v)
    if x <= 0:
        raise _fail(label, f"must be positive, got {v!r}")
    return x


def _number_or_text(label: str, v, what: str = "a number") -> float:
    """A finite number, also written as text (a CLI flag, a TOML string): what :func:`parse_number` takes."""
    if isinstance(v, str):
        try:
            v = float(v.strip())
        except ValueError:
            raise _fail(label, f"must be {what}, got {v!r}") from None
    return parse_number(label, v)


def parse_shielding(label: str, v) -> float:
    """Shielding ``sigma``: a number in ``[0, 1]`` (each teammate in between multiplies a threat's harm by ``1 - sigma``)."""
    x = _number_or_text(label, v, "a number in [0, 1]")
    if not 0.0 <= x <= 1.0:
        raise _fail(label, f"must be in [0, 1], got {v!r}")
    return x


def parse_vulnerability(label: str, v, robots: int | None = None) -> tuple[float, ...] | None:
    """Each robot's vulnerability: numbers >= 0 (``"1,2,1"`` too), one per robot when ``robots`` is given.

    ``None`` is every robot 1.
    """
    if v is None:
        return None
    if isinstance(v, str):
        v = [x for x in v.split(",")]
    if not isinstance(v, (list, tuple)) or not v:
        raise _fail(label, f"must be a list of numbers >= 0, one per robot, got {v!r}")
    out = []
    for x in v:
        if isinstance(x, str):
            try:
                x = float(x.strip())
            except ValueError:
                raise _fail(label, f"must be numbers >= 0, got {x!r}") from None
        if not (_finite(x) and x >= 0):
            raise _fail(label, f"must be finite numbers >= 0, got {x!r}")
        out.append(float(x))
    if robots is not None and len(out) != robots:
        raise _fail(label, f"has {len(out)} value{'s' if len(out) != 1 else ''} for {robots} robots; give one per robot")
    return tuple(out)


def parse_target_height(label: str, v) -> float:
    """A robot's target height above its cell's ground, in metres: a number >= 0 (docs/model.md section 6.2)."""
    x = _number_or_text(label, v, "a number of metres >= 0")
    if x < 0:
        raise _fail(label, f"must be at least 0 (metres above the cell's ground), got {v!r}")
    return x + 0.0  # -0.0 is 0


def parse_choice(label: str, v, options, what: str) -> str:
    """One of ``options`` (case-insensitive); ``what`` names the kind of thing in the message."""
    if not isinstance(v, str) or v.strip().lower() not in options:
        lead = f"{label}: " if label and label != what else ""
        raise SettingsError(f"{lead}{what} {v!r} is unknown; choose one of {', '.join(options)}")
    return v.strip().lower()


def parse_path(label: str, v) -> str:
    """A file name."""
    if not isinstance(v, (str, os.PathLike)) or not str(v).strip():
        raise _fail(label, f"must be a file name, got {v!r}")
    return str(v)


def parse_connectivity(label: str, v) -> int:
    """4, 8 or 16 translations per layer (16: the unit steps and the knight moves)."""
    x = parse_int(label, v)
    if x not in CONNECTIVITIES:
        raise _fail(label, f"must be {', '.join(map(str, CONNECTIVITIES[:-1]))} or {CONNECTIVITIES[-1]}, got {x}")
    return x


def parse_reshape_reach(label: str, v) -> int:
    """How far (Chebyshev cells) each robot may move in a reshape move: an integer, at least 1."""
    return parse_int(label, v, lo=1)


def parse_reshape_cost(label: str, v) -> float:
    """The reshape cost ``c >= 0`` (a reshape move's team value is multiplied by ``e^-c``)."""
    x = _number_or_text(label, v)
    if x < 0:
        raise _fail(label, f"must be at least 0, got {v!r}")
    return x + 0.0  # -0.0 is 0


#: the existence models of docs/model.md section 6.3
EXISTENCES = ("per_cell", "per_threat")


def parse_k(label: str, v) -> int | None:
    """k of ``k_of_n``: an integer >= 1 (checked against the team's robots with the criteria), or ``None``."""
    if v is None or (isinstance(v, str) and v.strip().lower() in ("", "none")):
        return None
    return parse_int(label, v, lo=1)


def parse_tolerance(label: str, v) -> float:
    """The tolerance ``eps >= 0`` of k_of_n / per_threat plans (log objective >= log optimum - eps)."""
    try:
        return parse_reshape_cost(label, v)
    except SettingsError:
        raise _fail(label, f"must be a finite number >= 0, got {v!r}") from None


def parse_horizon(label: str, v) -> int | None:
    """The step by which the goal must be reached: an integer >= 0, or ``None`` (no horizon)."""
    if v is None or (isinstance(v, str) and v.strip().lower() in ("", "none")):
        return None
    return parse_int(label, v, lo=0)


def parse_after(label: str, v) -> str:
    """What follows a map stack's last map: ``hold`` or ``cycle``."""
    return parse_choice(label, v, AFTER, "after")


def parse_wait(label: str, v) -> bool | None:
    """Waiting allowed: ``True``/``False``, or ``None`` (the default: on for a map stack, off for a 2-D map)."""
    if v is None or isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "yes", "on", "1", "false", "no", "off", "0"):
        return v.strip().lower() in ("true", "yes", "on", "1")
    raise _fail(label, f"must be true or false, got {v!r}")


#: when a mission replans after step 0 (docs/model.md section 6.4)
REPLANS = ("on_change", "every_step", "never")


def parse_sensing_radius(label: str, v) -> float:
    """A mission's sensing radius: a number >= 0 (cells, Euclidean; ``inf``: the whole map in sight), also as text."""
    x = v
    if isinstance(v, str):
        try:
            x = float(v.strip())
        except ValueError:
            raise _fail(label, f"must be a number >= 0 (cells), got {v!r}") from None
    if isinstance(x, bool) or not isinstance(x, (int, float)) or math.isnan(x) or x < 0:
        raise _fail(label, f"must be a number >= 0 (cells), got {v!r}")
    return float(x)


def parse_replan(label: str, v) -> str:
    """A mission's replanning policy: ``on_change``, ``every_step`` or ``never``."""
    return parse_choice(label, v, REPLANS, "replan policy")


def parse_end(label: str, v, shape: tuple[int, int] | None = None, *, tmap=None) -> End:
    """A start or goal: a side name, ``"R,C"`` or ``(r, c)``; with ``shape``, the cell must be on the map.

    A world point ``"xy:X,Y"`` / ``"lonlat:LON,LAT"`` (docs/model.md §6.1) is kept as its normal text
    until ``tmap`` (the map planned on) names the cell that contains it.
    """
    if isinstance(v, str):
        s = v.strip().lower()
        if s in SIDES:
            return s
        try:
            point = parse_world_point(v.strip())
            if point is not None:
                return world_point_text(*point) if tmap is None else tmap.cell_of(world_point_text(*point))
        except SrafError as exc:
            raise _fail(label, str(exc)) from None
        parts = s.split(",")
        if len(parts) == 2 and all(p.strip().lstrip("-").isdigit() for p in parts):
            v = [int(p) for p in parts]
        else:
            raise _fail(label, f"{v!r} is neither a cell 'R,C' nor a side ({', '.join(SIDES)})")
    try:
        r, c = v
    except (TypeError, ValueError):
        raise _fail(label, f"{v!r} is neither a cell (row, col) nor a side ({', '.join(SIDES)})") from None
    if not all(_is_int(x) or (isinstance(x, float) and x.is_integer()) for x in (r, c)):
        raise _fail(label, f"{v!r} is neither a cell (row, col) nor a side ({', '.join(SIDES)})")
    r, c = int(r), int(c)
    if shape is None:
        if r < 0 or c < 0:
            raise _fail(label, f"cell {[r, c]} has a negative row or column")
    else:
        h, w = shape
        if not (0 <= r < h and 0 <= c < w):
            raise _fail(label, f"cell ({r}, {c}) is off the {h}x{w} map")
    return (r, c)


def parse_start(label: str, v, shape: tuple[int, int] | None = None, *, tmap=None) -> End | Pose:
    """A start: what :func:`parse_end` takes, or a pose ``(j, r, c)`` / ``(j, r, c, shape)`` (also ``"j,r,c"``).

    A pose is robot 0 at ``(r, c)`` in rotation layer ``j`` (of shape ``shape`` of a library, 0 the
    formation), as in ``res.poses``: the plan starts from exactly that pose.
    """
    if isinstance(v, str) and len(v.split(",")) in (3, 4):
        parts = v.split(",")
        if not all(p.strip().lstrip("-").isdigit() for p in parts):
            raise _fail(label, f"{v!r} is neither a pose 'J,R,C' nor a cell 'R,C' nor a side ({', '.join(SIDES)})")
        v = [int(p) for p in parts]
    if isinstance(v, (tuple, list)) and len(v) in (3, 4):
        if not all(_is_int(x) or (isinstance(x, float) and x.is_integer()) for x in v):
            raise _fail(label, f"pose {v!r} must be integers (j, r, c) or (j, r, c, shape)")
        pose = tuple(int(x) for x in v)
        if pose[0] < 0 or (len(pose) == 4 and pose[3] < 0):
            raise _fail(label, f"pose {list(pose)} has a negative layer or shape")
        parse_end(label, pose[1:3], shape)  # the anchor on the map
        return pose
    return parse_end(label, v, shape, tmap=tmap)


def end_to_json(v: End | Pose):
    """A start/goal as plain data: the side name, or ``[r, c]`` (a start pose: ``[j, r, c]``, ``[j, r, c, shape]``)."""
    return v if isinstance(v, str) else [int(x) for x in v]


def parse_rotation_step(label: str, v) -> int:
    """0 (rigid) or a divisor of 360, in degrees."""
    x = parse_int(label, v)
    if not (0 <= x <= 360 and (x == 0 or 360 % x == 0)):
        raise _fail(label, f"{x} does not divide 360; use 0 (rigid), 90, 45 or another divisor of 360")
    return 0 if x == 360 else x


def parse_rotation_steps(label: str, v) -> tuple[int, ...]:
    """One rotation step or a list of them (``"0,90"`` too), without repeats."""
    if isinstance(v, str):
        v = [x for x in v.split(",") if x.strip()]
    if not isinstance(v, (list, tuple)):
        v = [v]
    if not v:
        raise _fail(label, "is an empty list")
    return tuple(dict.fromkeys(parse_rotation_step(label, x) for x in v))


# ----------------------------------------------------------------------------- formations


def parse_formation(label: str, v) -> str | Formation | tuple[Cell, ...]:
    """A formation: a :class:`Formation`, a built-in name, or offsets (``"r,c;r,c"`` or pairs)."""
    if isinstance(v, Formation):
        return v
    if isinstance(v, str) and not any(ch.isdigit() for ch in v):
        name = v.strip().lower()
        if name not in BUILTINS:
            lead = f"{label}: " if label else ""
            raise SettingsError(f"{lead}formation {v!r} is unknown; choose one of {', '.join(BUILTINS)} "
                                "or give offsets 'r,c;r,c;...'")
        return name
    try:
        return parse_offsets(v)
    except SrafError as exc:
        raise SettingsError(f"{label}: {exc}" if label else str(exc)) from None


def parse_candidates(label: str, v) -> str | tuple:
    """Candidate formations: ``"all"``, ``"a,b"``, or a list of names, offsets or :class:`Formation` values."""
    if isinstance(v, str):
        s = v.strip().lower()
        if s == "all":
            return "all"
        if any(ch.isdigit() for ch in s):
            return (parse_formation(label, v),)
        v = [x for x in s.split(",") if x.strip()]
    if isinstance(v, Formation):
        v = [v]
    if not isinstance(v, (list, tuple)) or not v:
        raise _fail(label, f"must be \"all\" or a non-empty list of formations, got {v!r}")
    return tuple(parse_formation(label, x) for x in v)


def parse_reshape(label: str, v, formation: Formation) -> tuple[Formation, ...]:
    """The library of shapes besides ``formation``: names, offsets or :class:`Formation` values.

    ``"line,wedge"``, ``["line", [[0, 0], [1, 0], [1, 1]]]``, ``"0,0;1,0;1,1"`` (one shape of
    offsets), or ``[]``.  Names are built for ``formation``'s robots; names and offsets get its
    spacing, sensing range and rotation step.  Every shape must have as many robots and a
    connected control graph.
    """
    if v is None:
        return ()
    if isinstance(v, str):
        s = v.strip()
        if not s:
            return ()
        items = [s] if any(ch.isdigit() for ch in s) else [x for x in s.split(",") if x.strip()]
    elif isinstance(v, Formation):
        items = [v]
    elif isinstance(v, (list, tuple)):
        items = list(v)
    else:
        raise _fail(label, f"must be a list of shapes (names or offsets), got {v!r}")
    out = []
    for n, item in enumerate(items):
        where = f"{label}[{n}]" if label else f"shape {n}"
        spec = parse_formation(where, item)
        shown = spec.name if isinstance(spec, Formation) else spec if isinstance(spec, str) else \
            ";".join(f"{r},{c}" for r, c in spec)
        try:
            if isinstance(spec, Formation):
                shape = spec.with_rotation_step(formation.rotation_step)
            else:
                shape = make_formation(spec, robots=formation.robots if isinstance(spec, str) else None,
                                       spacing=formation.spacing, sensing_range=formation.sensing_range,
                                       rotation_step=formation.rotation_step)
        except SrafError as exc:
            raise SettingsError(f"{where} {shown!r}: {exc}") from None
        if shape.robots != formation.robots:
            raise SettingsError(f"{where} {shown!r} has {shape.robots} robots, the formation {formation.robots}; "
                                "every shape of the library needs as many robots")
        out.append(shape)
    return tuple(out)


def candidate_formations(spec, robots: int | None = None) -> tuple:
    """The candidates ``spec`` names (``"all"``: every built-in for ``robots``; diamond only for 4)."""
    if spec is None or spec == "all":
        k = DEFAULT_ROBOTS if robots is None else robots
        return tuple(b for b in BUILTINS if b != "diamond" or k == 4)
    return tuple(spec)


# ----------------------------------------------------------------------------- the settings


@dataclass(frozen=True)
class SettingSpec:
    """What every entry point needs to know of one :class:`PlanSettings` field, declared once with the field.

    ``flag``: the CLI flag (``sraf plan``, ``compare``, ``front``, ``simulate``); ``toml``: the
    scenario file's key (``table.key``, or a top-level ``key``); ``sweep``: the sweep file's key (a
    list of values to try, or one value); ``doc``: one line for the docs; ``default``: the
    field's default.  The entry points are generated from these (the CLI's
    :func:`sraf.cli.plan.add_plan_arguments`, the scenario's ``FIELDS``/``SECTIONS``, the sweep
    axes of :func:`sraf.experiments.config.parse_config`):

    - ``parse(label, value)``: the entry points' parser (its message starts with ``label``: the
      flag, the file and key, the sweep key); ``None`` for the fields whose entry points parse
      them by hand (``formation``, ``reshape``: a scenario or a sweep holds specs of shapes, built
      with the team later);
    - ``help``: the CLI help, formatted with ``{default}``, ``{choices}`` (the live ``options``
      joined by `` | ``) and ``{many}`` (what ``sraf compare``'s lists add, with ``lists``);
      default: ``doc`` and the default;
    - ``metavar``, ``cli``: the flag's argparse metavar and other keywords (``type``, ``choices``, ``default``);
    - ``options``: the values offered (a live view, so that a registered criterion or model is offered);
    - ``lists``: ``sraf compare`` takes a comma list of values to try.
    """

    name: str
    doc: str
    flag: str
    toml: str
    sweep: str
    default: object = None
    parse: Callable | None = None
    help: str | None = None
    metavar: str | None = None
    cli: dict = field(default_factory=dict)
    options: object = None
    lists: bool = False

    @property
    def table(self) -> str | None:
        """The scenario file's table of the key (``None``: a top-level key)."""
        return self.toml.split(".")[0] if "." in self.toml else None

    @property
    def key(self) -> str:
        """The key within its table (or the top-level key)."""
        return self.toml.split(".")[-1]

    def help_text(self, lists: bool = False) -> str:
        """The CLI help (``lists``: ``sraf compare``, whose list-taking flags try each value of a comma list)."""
        if self.help is None:
            return f"{self.doc} (default {self.default})"
        many = " (a comma list: each is tried)" if lists and self.lists else ""
        choices = " | ".join(map(str, self.options)) if self.options is not None else ""
        return self.help.format(default=self.default, choices=choices, many=many)


def _setting(doc: str, default=None, *, flag: str, toml: str, sweep: str, factory=None, parse=None, help=None,
             metavar=None, cli=None, options=None, lists=False):
    meta = {"sraf": {"doc": doc, "flag": flag, "toml": toml, "sweep": sweep, "parse": parse, "help": help,
                     "metavar": metavar, "cli": dict(cli or {}), "options": options, "lists": lists}}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def setting_specs() -> dict[str, SettingSpec]:
    """Every planner setting's :class:`SettingSpec`, in the order of :class:`PlanSettings`' fields."""
    return dict(_specs())


@lru_cache(maxsize=1)
def _specs() -> tuple[tuple[str, SettingSpec], ...]:
    out = []
    for f in fields(PlanSettings):
        default = f.default_factory() if f.default is MISSING else f.default
        out.append((f.name, SettingSpec(f.name, default=default, **f.metadata["sraf"])))
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class PlanSettings:
    """Everything one plan needs besides the map, validated and normalised.

    Build one with :meth:`build` (names and flags as :func:`sraf.plan` takes them)
    or :meth:`from_dict` (the ``settings`` of a result's JSON).  The formation
    is a :class:`~sraf.model.formation.Formation`: it carries its robots,
    spacing, sensing range and rotation layers.
    """

    formation: Formation = _setting(
        "the team: its robots, offsets, spacing, sensing range and rotation layers",
        flag="--formation", toml="formation.name", sweep="formations",
        factory=lambda: _quiet_formation(DEFAULT_FORMATION))
    team: str = _setting("team criterion: tspr (every robot survives) or tsvi (the weakest robot)", "tspr",
                         flag="--team", toml="criteria.team", sweep="teams",
                         parse=partial(parse_choice, options=TEAM_CRITERIA, what="team criterion"),
                         help="{choices}{many} (default {default})", options=TEAM_CRITERIA, lists=True)
    path: str = _setting("path criterion: pts (product over the path) or pmm (its weakest step)", "pts",
                         flag="--path", toml="criteria.path", sweep="paths",
                         parse=partial(parse_choice, options=PATH_CRITERIA, what="path criterion"),
                         help="{choices}{many} (default {default})", options=PATH_CRITERIA, lists=True)
    model: str = _setting("move model: discrete (cells entered) or continuous (bodies swept)", "discrete",
                          flag="--model", toml="criteria.model", sweep="models",
                          parse=partial(parse_choice, options=MODELS, what="model"),
                          help="{choices}{many} (default {default})", options=MODELS, lists=True)
    start: End | Pose = _setting("robot 0's cell in layer 0, a side of the map, or a pose (j, r, c)", "bottom",
                          flag="--start", toml="plan.start", sweep="start", parse=parse_start,
                          help="R,C, a side ({choices}), a world point xy:X,Y / lonlat:LON,LAT, or a pose J,R,C "
                                "(default {default})", options=SIDES)
    goal: End = _setting("robot 0's cell in any layer, or a side of the map", "top",
                         flag="--goal", toml="plan.goal", sweep="goal", parse=parse_end,
                         help="R,C, a side or a world point (default {default})")
    connectivity: int = _setting("translations per layer: 4, 8, or 16 (with the knight moves)", 8,
                                 flag="--connectivity", toml="plan.connectivity", sweep="connectivity",
                                 parse=parse_connectivity, cli={"type": int, "choices": CONNECTIVITIES},
                                 help="moves per step: 4 (no diagonals), 8, or 16 (and the knight moves) "
                                      "(default {default})")
    #: sigma in [0, 1]: each teammate between a line-of-sight threat and a robot multiplies its harm by 1 - sigma
    shielding: float = _setting("sigma in [0, 1]: each teammate in a threat's line of sight multiplies its harm "
                                "by 1 - sigma", 0.0, flag="--shielding", toml="shielding", sweep="shieldings",
                                parse=parse_shielding, metavar="SIGMA",
                                help="0..1: each teammate between a line-of-sight threat and a robot multiplies "
                                     "that threat's harm by 1 - SIGMA (discrete model only; default {default:g})")
    #: each robot's vulnerability (multiplies every harm it meets, capped at 1); None = every robot 1
    vulnerability: tuple[float, ...] | None = _setting(
        "each robot's vulnerability, multiplying every harm it meets (capped at 1); None: every robot 1", None,
        flag="--vulnerability", toml="vulnerability", sweep="vulnerabilities", parse=parse_vulnerability,
        metavar="V,V,...", help="one number >= 0 per robot, multiplying every harm it meets, capped at 1 (default all 1)")
    #: metres above its cell's ground at which a line-of-sight threat looks at a robot (over an elevation)
    target_height: float = _setting("metres above its cell's ground at which a line-of-sight threat looks at a "
                                    "robot, over a map with an elevation", TARGET_HEIGHT,
                                    flag="--target-height", toml="target_height", sweep="target_heights",
                                    parse=parse_target_height, metavar="METRES",
                                    help="metres above its cell's ground at which a line-of-sight threat looks at "
                                         "a robot, over --elevation (default {default:g})")
    reshape: tuple[Formation, ...] = _setting(
        "a library of other shapes the team may change into", (), flag="--reshape", toml="formation.reshape",
        sweep="reshapes", metavar="SHAPE[,SHAPE...]", cli={"default": None},
        help="a library of shapes the team may change into on the way: names (line,wedge) for as many robots, or "
             "one shape's offsets 'r,c;r,c;...' (default: none, a fixed formation)")
    reshape_reach: int = _setting("how far (Chebyshev cells) a robot may move to its slot in a reshape", 1,
                                  flag="--reshape-reach", toml="formation.reshape_reach", sweep="reshape_reach",
                                  parse=parse_reshape_reach, metavar="CELLS",
                                  help="how far each robot may move in a reshape move (default {default})")
    reshape_cost: float = _setting("c >= 0: a reshape move's team value is multiplied by e^-c", 0.0,
                                   flag="--reshape-cost", toml="formation.reshape_cost", sweep="reshape_cost",
                                   parse=parse_reshape_cost, metavar="C",
                                   help="a reshape move's team value is multiplied by e^-C (default {default:g})")
    #: the goal must be reached by this step (None: no horizon; docs/model.md section 5.2)
    horizon: int | None = _setting("the goal must be reached by this step (None: no horizon)", None,
                                   flag="--horizon", toml="plan.horizon", sweep="horizons", parse=parse_horizon,
                                   metavar="STEPS", help="reach the goal by this step (default: no horizon); every "
                                                         "move and wait takes one step")
    #: after a map stack's last map: "hold" it or "cycle" the stack
    after: str = _setting("after a map stack's last map: hold it or cycle the stack", "hold",
                          flag="--after", toml="plan.after", sweep="afters", parse=parse_after,
                          help="after a map stack's last map: {choices} (default {default})", options=AFTER)
    #: waiting allowed (None: on for a map stack, off for a 2-D map)
    wait: bool | None = _setting("waiting allowed (None: on for a map stack, off for a 2-D map)", None,
                                 flag="--wait", toml="plan.wait", sweep="waits", parse=parse_wait)
    #: k_of_n's k: at least k of the n robots must survive (docs/model.md section 6.3); None with other criteria
    k: int | None = _setting("k_of_n: at least k of the n robots survive (1 <= k <= n; only with team k_of_n)", None,
                             flag="--k", toml="k", sweep="ks", parse=parse_k, metavar="K",
                             help="with --team k_of_n: at least K of the robots must survive (1..robots)")
    #: "per_cell" (the paper's: a fresh harm event at every exposure) or "per_threat" (each threat exists once)
    existence: str = _setting("per_cell (a harm event at every exposure) or per_threat (each threat source exists "
                              "once, with p_exist)", "per_cell", flag="--existence", toml="existence",
                              sweep="existences", parse=partial(parse_choice, options=EXISTENCES, what="existence"),
                              help="{choices}: a harm event at every exposure, or each threat source existing once "
                                   "for the whole mission with its p_exist (default {default})", options=EXISTENCES)
    #: eps >= 0: the exact Pareto search may stop within eps of the optimum's log (log objective >= log optimum - eps)
    tolerance: float = _setting("eps >= 0: k_of_n / per_threat plans guarantee log objective >= log optimum - eps",
                                0.0, flag="--tolerance", toml="tolerance", sweep="tolerances", parse=parse_tolerance,
                                metavar="EPS", help="k_of_n / per_threat: stop within EPS of the optimum's ln "
                                                    "objective (default {default:g}: exact)")

    def __post_init__(self) -> None:
        clean = {
            "team": parse_choice("team criterion", self.team, TEAM_CRITERIA, "team criterion"),
            "path": parse_choice("path criterion", self.path, PATH_CRITERIA, "path criterion"),
            "model": parse_choice("model", self.model, MODELS, "model"),
            "start": parse_start("start", self.start),
            "goal": parse_end("goal", self.goal),
            "connectivity": parse_connectivity("connectivity", self.connectivity),
            "reshape_reach": parse_reshape_reach("reshape_reach", self.reshape_reach),
            "reshape_cost": parse_reshape_cost("reshape_cost", self.reshape_cost),
            "horizon": parse_horizon("horizon", self.horizon),
            "after": parse_after("after", self.after),
            "wait": parse_wait("wait", self.wait),
        }
        if not isinstance(self.formation, Formation):
            raise SettingsError(f"formation must be a Formation (see make_formation), got {self.formation!r}")
        clean["shielding"] = parse_shielding("shielding", self.shielding)
        clean["vulnerability"] = parse_vulnerability("vulnerability", self.vulnerability, self.formation.robots)
        clean["target_height"] = parse_target_height("target_height", self.target_height)
        if clean["shielding"] > 0 and not MOVE_MODELS[clean["model"]].shields:
            raise SettingsError(shielding_refused(clean["shielding"], clean["model"]))
        clean.update(_mission_objective(self, clean["team"], clean["path"]))
        if self.reshape:
            # every shape plans with the formation's rotation step (re-layered if it has another)
            clean["reshape"] = parse_reshape("reshape", self.reshape, self.formation)
        elif self.reshape != ():
            clean["reshape"] = ()
        for k, v in clean.items():
            object.__setattr__(self, k, v)

    @classmethod
    def build(cls, formation=DEFAULT_FORMATION, *, robots=None, spacing=None, sensing_range=None,
              rotation_step=None, **settings) -> PlanSettings:
        """Settings from :func:`sraf.plan`'s arguments; ``None`` means the default (or the Formation's own)."""
        form = make_formation(parse_formation("formation", formation), robots=robots, spacing=spacing,
                              sensing_range=sensing_range, rotation_step=rotation_step)
        unknown = set(settings) - {f.name for f in fields(cls)}
        if unknown:
            raise TypeError(f"unknown planner setting(s): {', '.join(sorted(unknown))}")
        if settings.get("reshape") is not None:
            settings["reshape"] = parse_reshape("reshape", settings["reshape"], form)
        return cls(formation=form, **{k: v for k, v in settings.items() if v is not None})

    def replace(self, **changes) -> PlanSettings:
        """A copy with ``changes`` (validated); ``rotation_step=`` re-layers the formation."""
        if "rotation_step" in changes:
            step = changes.pop("rotation_step")
            changes["formation"] = make_formation(changes.get("formation", self.formation), rotation_step=step)
        if "formation" in changes and "reshape" not in changes and self.reshape:
            # the library follows the formation's rotation step (and must keep its team size)
            changes["reshape"] = parse_reshape("reshape", self.reshape, changes["formation"])
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain data (the ``settings`` of ``--json`` output and sweep rows, without the map)."""
        f = self.formation
        return {
            "team": self.team, "path": self.path, "model": self.model, "rotation_step": f.rotation_step,
            "connectivity": self.connectivity, "start": end_to_json(self.start), "goal": end_to_json(self.goal),
            "formation": f.name, "robots": f.robots, "spacing": f.spacing, "sensing_range": f.sensing_range,
            "offsets": [list(o) for o in f.offsets],
        } | self._harm_dict() | self._reshape_dict() | self._time_dict() | self._objective_dict()

    def _harm_dict(self) -> dict:
        # only when set, so that the paper's model keeps its JSON to the byte
        out: dict = {}
        if self.shielding:
            out["shielding"] = self.shielding
        if self.vulnerability is not None:
            out["vulnerability"] = list(self.vulnerability)
        if self.target_height != TARGET_HEIGHT:
            out["target_height"] = self.target_height
        return out

    def _reshape_dict(self) -> dict:
        # only with a library (or its settings changed), so a fixed formation's dict keeps its keys
        if not self.reshape and self.reshape_reach == 1 and self.reshape_cost == 0.0:
            return {}
        return {"reshape": [{"formation": g.name, "offsets": [list(o) for o in g.offsets]} for g in self.reshape],
                "reshape_reach": self.reshape_reach, "reshape_cost": self.reshape_cost}

    def _time_dict(self) -> dict:
        # only what differs from the default: a plan without time keeps the bytes of its --json
        out = {"horizon": self.horizon} if self.horizon is not None else {}
        out |= {"after": self.after} if self.after != "hold" else {}
        return out | ({"wait": self.wait} if self.wait is not None else {})

    def _objective_dict(self) -> dict:
        # only when set (docs/model.md section 6.3), so that other plans keep their JSON to the byte
        out = {"k": self.k} if self.k is not None else {}
        out |= {"existence": self.existence} if self.existence != "per_cell" else {}
        return out | ({"tolerance": self.tolerance} if self.tolerance else {})

    @property
    def move(self):
        """The move model (:class:`~sraf.model.moves.MoveModel`), looked up once here for every reader."""
        return MOVE_MODELS[self.model]

    @property
    def timed(self) -> bool:
        """The plan needs the time-expanded search on a 2-D map (a horizon, or waits asked for)."""
        return self.horizon is not None or bool(self.wait)

    @classmethod
    def from_dict(cls, data: dict) -> PlanSettings:
        """Inverse of :meth:`to_dict` (other keys, such as ``map``, are ignored)."""
        form = Formation.from_dict({k: data[k] for k in ("offsets", "spacing", "sensing_range", "rotation_step")}
                                   | {"name": data.get("formation", "custom")})
        lib = data.get("reshape") or ()
        if not isinstance(lib, (list, tuple)) or not all(isinstance(g, dict) and "offsets" in g for g in lib):
            raise SettingsError(f"settings: reshape must be a list of {{formation, offsets}} tables, got {lib!r}")
        shapes = tuple(Formation.from_dict({"offsets": g["offsets"], "spacing": form.spacing,
                                            "sensing_range": form.sensing_range, "rotation_step": form.rotation_step,
                                            "name": g.get("formation", "custom")}) for g in lib)
        return cls(formation=form, reshape=shapes,
                   **{k: data[k] for k in setting_specs() if k not in ("formation", "reshape") and k in data})



def _mission_objective(s: PlanSettings, team: str, path: str) -> dict:
    """``k``, ``existence`` and ``tolerance`` validated against the criteria (docs/model.md section 6.3)."""
    n = s.formation.robots if isinstance(s.formation, Formation) else None
    existence = parse_choice("existence", s.existence, EXISTENCES, "existence")
    k = s.k
    if team_criterion(team).takes_k:
        if k is None:
            raise SettingsError(f"k: team k_of_n needs k, an integer in 1..{n} (at least k of the {n} robots survive)")
        if isinstance(k, bool) or not (isinstance(k, numbers.Integral) or isinstance(k, float) and k.is_integer()):
            raise SettingsError(f"k must be an integer in 1..{n}, got {k!r}")
        k = int(k)
        if n is not None and not 1 <= k <= n:
            raise SettingsError(f"k must be in 1..{n} (the team has {n} robots), got {k}")
        if path_criterion(path).bottleneck:
            raise SettingsError(f"team k_of_n takes path criterion pts only, not {path} (docs/model.md section 6.3)")
    elif k is not None:
        raise SettingsError(f"k is only for team k_of_n, not team {team}")
    if existence == "per_threat" and team_criterion(team).weakest:
        raise SettingsError(f"existence per_threat cannot be used with team {team}: its per-step minimum has no "
                            "once-per-mission form; use tspr or k_of_n")
    tol = parse_tolerance("tolerance", s.tolerance)
    return {"k": k, "existence": existence, "tolerance": tol}


def settings_of(obj) -> PlanSettings:
    """The :class:`PlanSettings` a result was planned with (``obj.settings``), or the defaults for bare cells."""
    s = getattr(obj, "settings", None)
    return s if isinstance(s, PlanSettings) else _default_settings()


@lru_cache(maxsize=1)
def _default_settings() -> PlanSettings:
    return PlanSettings()


def _quiet_formation(spec) -> Formation:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make_formation(spec)


def candidates(base: PlanSettings, formations=None, *, robots: int | None = None, spacing: int | None = None,
               sensing_range: float | None = None, rotation_steps=None, teams=None, paths=None,
               models=None, reshape=None) -> list[PlanSettings]:
    """Every combination of the lists given, on top of ``base`` (a list left out keeps ``base``'s value).

    ``formations`` are names (``"all"``: every built-in for ``robots``), offsets or
    :class:`~sraf.model.formation.Formation` values; names and offsets are built with
    ``robots`` (names only), ``spacing`` and ``sensing_range``; each formation x rotation step is
    built once (so dropped rotation layers are warned about once, not once per criterion).

    ``reshape`` (default ``base.reshape``): a library of shapes is one more candidate per
    rotation step and criteria, starting in the first formation and changing into the
    library's shapes (with ``base``'s reach and cost); every formation is also a fixed candidate.
    """
    forms = [base.formation] if formations is None else candidate_formations(formations, robots)
    teams, paths, models = teams or [base.team], paths or [base.path], models or [base.model]
    built = [make_formation(f if isinstance(f, Formation) else
                            make_formation(f, robots=robots if isinstance(f, str) else None, spacing=spacing,
                                           sensing_range=sensing_range), rotation_step=step)
             for f in forms for step in ([None] if rotation_steps is None else rotation_steps)]
    # every other setting (ends, connectivity, harm model, time) is base's: each candidate is base.replace(...)
    fixed = {"reshape": (), "reshape_reach": PlanSettings.reshape_reach, "reshape_cost": PlanSettings.reshape_cost}
    out = [base.replace(formation=form, team=team, path=path, model=model, **fixed)
           for form, team, path, model in itertools.product(built, teams, paths, models)]
    library = base.reshape if reshape is None else reshape
    if library:
        n_steps = len(built) // len(forms)
        for first, team, path, model in itertools.product(built[:n_steps], teams, paths, models):
            out.append(base.replace(formation=first, team=team, path=path, model=model,
                                    reshape=parse_reshape("reshape", library, first)))
    return out
