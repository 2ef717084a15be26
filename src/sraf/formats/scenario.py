"""Scenario files: a map, threats, formation(s), criteria and start/goal in one TOML file.

A scenario is everything ``sraf plan`` needs, so a run can be repeated,
shared and versioned.  ``load_scenario(path)`` reads one (``tomllib``),
``save_scenario(scenario, path)`` writes one (``tomli_w``), and
``Scenario.to_dict`` / ``Scenario.from_dict`` round-trip.  Every key is
checked: an unknown key or a wrong value is a :class:`ScenarioError` naming
the file and the field.  The format is described in ``docs/scenarios.md``::

    name = "gap-in-the-wall"

    [map]
    shape = [12, 16]                 # or: file = "map.csv"  or: generator = "paper", seed = 3
    obstacles = [[6, 0, 6, 6], [6, 9, 6, 15]]   # cells [r, c] or rectangles [r0, c0, r1, c1]

    [[threats]]
    position = [3, 8]
    range = 4.0
    profile = "gaussian"
    p_exist = 0.9
    p_harm = 0.8

    [formation]
    name = "column"                  # or: offsets = [[0, 0], [1, 0]]  or: candidates = ["column", "line"]
    robots = 3
    rotation_step = 90               # or a list, [0, 90], to choose among them

    [criteria]
    team = "tspr"
    path = "pts"
    model = "continuous"

    [plan]
    start = "bottom"                 # or [r, c]
    goal = "top"
    connectivity = 8
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import SettingsError, SrafError
from ..model.formation import BUILTINS, make_formation
from ..model.maps import PROFILES, Threat, ThreatMap, paper_environment, threat_field
from ..model.moves import MODELS, TEAM_CRITERIA
from ..search.planner import PlanResult, run_plan
from ..search.ranking import Choice, candidates, compare
from ..settings import PATH_CRITERIA, SIDES, PlanSettings, candidate_formations
from .files import atomic_write
from .mapfiles import load_map

__all__ = ["Scenario", "ScenarioError", "load_scenario", "save_scenario", "GENERATORS"]

#: map generators a scenario may name
GENERATORS = ("paper",)

_SECTIONS = {
    "name": None,
    "description": None,
    "map": ("file", "generator", "seed", "size", "shape", "obstacles"),
    "threats": ("position", "range", "profile", "p_exist", "p_harm"),
    "formation": ("name", "offsets", "candidates", "robots", "spacing", "sensing_range", "rotation_step"),
    "criteria": ("team", "path", "model"),
    "plan": ("start", "goal", "connectivity"),
}


class ScenarioError(SettingsError):
    """A scenario file or field is invalid (the message names the file and field)."""


# ----------------------------------------------------------------------------- field checks
# Each check returns the normalised value or raises ScenarioError(f"{label} ...").


def _fail(label: str, what: str) -> ScenarioError:
    return ScenarioError(f"{label} {what}")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(label, v, *, lo=None) -> int:
    if isinstance(v, str):
        try:
            v = int(v.strip())
        except ValueError:
            raise _fail(label, f"must be an integer, got {v!r}") from None
    if not _is_int(v):
        raise _fail(label, f"must be an integer, got {v!r}")
    if lo is not None and v < lo:
        raise _fail(label, f"must be at least {lo}, got {v}")
    return int(v)


def _num(label, v) -> float:
    if not _is_num(v):
        raise _fail(label, f"must be a finite number, got {v!r}")
    return float(v)


def _choice(label, v, options, what: str) -> str:
    if not isinstance(v, str) or v.strip().lower() not in options:
        raise ScenarioError(f"{label}: {what} {v!r} is unknown; choose one of {', '.join(options)}")
    return v.strip().lower()


def _end(label, v) -> str | tuple[int, int]:
    """A start/goal: a side name, 'R,C', or [r, c]."""
    if isinstance(v, str):
        s = v.strip().lower()
        if s in SIDES:
            return s
        parts = s.split(",")
        if len(parts) == 2 and all(p.strip().lstrip("-").isdigit() for p in parts):
            v = [int(p) for p in parts]
        else:
            raise _fail(label, f"{v!r} is neither a cell 'R,C' / [r, c] nor a side ({', '.join(SIDES)})")
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_int(x) for x in v):
        if v[0] < 0 or v[1] < 0:
            raise _fail(label, f"cell {list(v)} has a negative row or column")
        return (int(v[0]), int(v[1]))
    raise _fail(label, f"{v!r} is neither a cell [r, c] nor a side ({', '.join(SIDES)})")


def _rotation(label, v) -> int | tuple[int, ...]:
    def one(x):
        x = _int(label, x)
        if not (0 <= x <= 360 and (x == 0 or 360 % x == 0)):
            raise _fail(label, f"{x} does not divide 360; use 0 (rigid), 90, 45 or another divisor of 360")
        return x

    if isinstance(v, (list, tuple)):
        if not v:
            raise _fail(label, "is an empty list")
        return tuple(one(x) for x in v)
    return one(v)


def _offsets(label, v) -> tuple[tuple[int, int], ...]:
    if isinstance(v, str):
        try:
            v = [[int(a) for a in p.split(",")] for p in v.strip().strip(";").split(";")]
        except ValueError:
            raise _fail(label, f"{v!r} is not of the form 'r,c;r,c;...' with integers") from None
    if (not isinstance(v, (list, tuple)) or not v
            or not all(isinstance(p, (list, tuple)) and len(p) == 2 and all(_is_int(x) for x in p) for p in v)):
        raise _fail(label, f"must be a non-empty list of [row, col] integer pairs, got {v!r}")
    return tuple((int(a), int(b)) for a, b in v)


def _candidates(label, v) -> str | tuple[str, ...]:
    if isinstance(v, str):
        s = v.strip().lower()
        if s == "all":
            return "all"
        v = [x for x in s.split(",") if x.strip()]
    if not isinstance(v, (list, tuple)) or not v or not all(isinstance(x, str) for x in v):
        raise _fail(label, f"must be \"all\" or a non-empty list of built-in names, got {v!r}")
    return tuple(_choice(label, x, BUILTINS, "formation") for x in v)


def _shape(label, v) -> tuple[int, int]:
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_int(x) and x > 0 for x in v)):
        raise _fail(label, f"must be [rows, cols] with positive integers, got {v!r}")
    return (int(v[0]), int(v[1]))


def _obstacles(label, v) -> tuple[tuple[int, ...], ...]:
    if not isinstance(v, (list, tuple)):
        raise _fail(label, f"must be a list of cells [r, c] or rectangles [r0, c0, r1, c1], got {v!r}")
    out = []
    for i, o in enumerate(v):
        if not (isinstance(o, (list, tuple)) and len(o) in (2, 4) and all(_is_int(x) and x >= 0 for x in o)):
            raise _fail(f"{label}[{i}]", f"must be a cell [r, c] or a rectangle [r0, c0, r1, c1] of "
                                         f"non-negative integers, got {o!r}")
        if len(o) == 4 and (o[2] < o[0] or o[3] < o[1]):
            raise _fail(f"{label}[{i}]", f"rectangle {list(o)} has r1 < r0 or c1 < c0")
        out.append(tuple(int(x) for x in o))
    return tuple(out)


def _threat(label, t) -> Threat:
    if isinstance(t, Threat):
        return t
    if not isinstance(t, dict):
        raise _fail(label, f"must be a table of {', '.join(_SECTIONS['threats'])}, got {t!r}")
    _no_unknown(label, t, _SECTIONS["threats"])
    for k in ("position", "range"):
        if k not in t:
            raise _fail(label, f"is missing {k!r}")
    pos = t["position"]
    if not (isinstance(pos, (list, tuple)) and len(pos) == 2 and all(_is_num(x) for x in pos)):
        raise _fail(f"{label}.position", f"must be [row, col] numbers, got {pos!r}")
    kw = {"position": (float(pos[0]), float(pos[1])), "range": _num(f"{label}.range", t["range"])}
    if "profile" in t:
        kw["profile"] = _choice(f"{label}.profile", t["profile"], PROFILES, "threat profile")
    for k in ("p_exist", "p_harm"):
        if k in t:
            kw[k] = _num(f"{label}.{k}", t[k])
    try:
        return Threat(**kw)
    except SrafError as exc:
        raise ScenarioError(f"{label}: {exc}") from None


def _no_unknown(label, table: dict, allowed) -> None:
    for k in table:
        if k not in allowed:
            where = f"{label}: " if label else ""
            raise ScenarioError(f"{where}unknown key {k!r} (allowed: {', '.join(allowed)})")


def _path(label, v) -> str:
    if not isinstance(v, (str, os.PathLike)) or not str(v).strip():
        raise _fail(label, f"must be a file name, got {v!r}")
    return str(v)


def _str(label, v) -> str:
    if not isinstance(v, str):
        raise _fail(label, f"must be a string, got {v!r}")
    return v


#: field -> (dotted name in the file, check)
_CHECKS = {
    "name": ("name", _str),
    "description": ("description", _str),
    "map_file": ("map.file", lambda lab, v: _path(lab, v)),
    "generator": ("map.generator", lambda lab, v: _choice(lab, v, GENERATORS, "map generator")),
    "seed": ("map.seed", lambda lab, v: _int(lab, v, lo=0)),
    "size": ("map.size", lambda lab, v: _int(lab, v, lo=1)),
    "shape": ("map.shape", _shape),
    "obstacles": ("map.obstacles", _obstacles),
    "threats": ("threats", lambda lab, v: tuple(_threat(f"{lab}[{i}]", t) for i, t in enumerate(_list(lab, v)))),
    "formation": ("formation.name", None),  # name or offsets, see _formation_field
    "candidates": ("formation.candidates", _candidates),
    "robots": ("formation.robots", lambda lab, v: _int(lab, v, lo=1)),
    "spacing": ("formation.spacing", lambda lab, v: _int(lab, v, lo=1)),
    "sensing_range": ("formation.sensing_range", lambda lab, v: _positive(lab, v)),
    "rotation_step": ("formation.rotation_step", _rotation),
    "team": ("criteria.team", lambda lab, v: _choice(lab, v, TEAM_CRITERIA, "team criterion")),
    "path": ("criteria.path", lambda lab, v: _choice(lab, v, PATH_CRITERIA, "path criterion")),
    "model": ("criteria.model", lambda lab, v: _choice(lab, v, MODELS, "model")),
    "start": ("plan.start", _end),
    "goal": ("plan.goal", _end),
    "connectivity": ("plan.connectivity", lambda lab, v: _connectivity(lab, v)),
}


def _list(label, v):
    if not isinstance(v, (list, tuple)):
        raise _fail(label, f"must be a list ([[threats]] tables), got {v!r}")
    return v


def _positive(label, v) -> float:
    x = _num(label, v)
    if x <= 0:
        raise _fail(label, f"must be positive, got {v!r}")
    return x


def _connectivity(label, v) -> int:
    x = _int(label, v)
    if x not in (4, 8):
        raise _fail(label, f"must be 4 or 8, got {x}")
    return x


def _formation_field(label, v) -> str | tuple[tuple[int, int], ...]:
    if isinstance(v, str) and not any(ch.isdigit() for ch in v):
        if v.strip().lower() not in BUILTINS:
            raise ScenarioError(f"{label}: formation {v!r} is unknown; choose one of {', '.join(BUILTINS)} "
                                "or give offsets 'r,c;r,c;...'")
        return v.strip().lower()
    return _offsets(label, v)


# ----------------------------------------------------------------------------- the scenario


@dataclass(frozen=True)
class Scenario:
    """Everything one planning run needs, validated; build it with :func:`load_scenario` or :meth:`from_dict`.

    The map is exactly one of ``map_file`` (a path usable from the current
    directory; relative paths in a file are relative to that file),
    ``generator`` (``"paper"`` with ``seed`` and ``size``) or ``shape`` (an
    empty ``[rows, cols]`` map).  ``obstacles`` and ``threats`` are added on
    top of it: ``harm = 1 - (1 - harm_map) * prod(1 - harm_threat)``.

    ``formation`` is a built-in name or offsets; ``candidates`` (names or
    ``"all"``) or a list of ``rotation_step`` values makes the run a formation
    choice (:func:`sraf.choose`) instead of one plan.

    Examples
    --------
    >>> sc = Scenario.from_dict({"map": {"shape": [6, 5]}, "formation": {"name": "line", "robots": 2},
    ...                          "criteria": {"model": "continuous"}})
    >>> sc.formation, sc.robots, sc.model, sc.threat_map().shape
    ('line', 2, 'continuous', (6, 5))
    >>> Scenario.from_dict(sc.to_dict()) == sc
    True
    """

    name: str | None = None
    description: str | None = None
    map_file: str | None = None
    generator: str | None = None
    seed: int | None = None
    size: int | None = None
    shape: tuple[int, int] | None = None
    obstacles: tuple[tuple[int, ...], ...] = ()
    threats: tuple[Threat, ...] = ()
    formation: str | tuple[tuple[int, int], ...] | None = "column"
    candidates: str | tuple[str, ...] | None = None
    robots: int | None = None
    spacing: int = 1
    sensing_range: float | None = None
    rotation_step: int | tuple[int, ...] = 0
    team: str = "tspr"
    path: str = "pts"
    model: str = "discrete"
    start: str | tuple[int, int] = "bottom"
    goal: str | tuple[int, int] = "top"
    connectivity: int = 8
    #: directory relative paths are written relative to (the scenario file's directory)
    base_dir: str = field(default=".", compare=False)
    #: where the scenario came from, for messages
    source: str = field(default="scenario", compare=False)

    # -- construction
    @classmethod
    def from_dict(cls, data: dict, *, base_dir=".", source: str = "scenario") -> Scenario:
        """Validate a dict in the file's layout (``[map]``, ``[[threats]]``, ``[formation]``, ...).

        Relative ``map.file`` paths are taken relative to ``base_dir``.
        Unknown keys and wrong values raise :class:`ScenarioError` naming
        ``source`` and the field.
        """
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: a scenario must be a table of sections, got {type(data).__name__}")
        _no_unknown(source, data, tuple(_SECTIONS))
        kw: dict = {}
        for key in ("name", "description"):
            if key in data:
                kw[key] = data[key]
        for section in ("map", "formation", "criteria", "plan"):
            if section not in data:
                continue
            table = data[section]
            if not isinstance(table, dict):
                raise ScenarioError(f"{source}: [{section}] must be a table, got {table!r}")
            _no_unknown(f"{source}: [{section}]", table, _SECTIONS[section])
            for key, value in table.items():
                fname = {("map", "file"): "map_file", ("formation", "name"): "formation",
                         ("formation", "offsets"): "offsets"}.get((section, key), key)
                kw[fname] = value
        if "threats" in data:
            kw["threats"] = data["threats"]
        if "offsets" in kw:
            if "formation" in kw:
                raise ScenarioError(f"{source}: [formation] give either 'name' or 'offsets', not both")
            kw["formation"] = _offsets(f"{source}: formation.offsets", kw.pop("offsets"))
        if "candidates" in kw and "formation" in kw:
            raise ScenarioError(f"{source}: [formation] give 'candidates' or one formation ('name'/'offsets'), not both")
        if "candidates" in kw:
            kw["formation"] = None
        if "map_file" in kw and isinstance(kw["map_file"], str) and not os.path.isabs(kw["map_file"]):
            kw["map_file"] = os.path.normpath(os.path.join(str(base_dir), kw["map_file"]))
        return cls(base_dir=str(base_dir), source=source).updated(**kw)

    def updated(self, labels: dict | None = None, **changes) -> Scenario:
        """A copy with ``changes`` applied and validated.

        ``labels`` maps a field to the name to use in error messages (the CLI
        passes its flag names, e.g. ``{"start": "--start"}``); by default a
        field is named by the file it came from and its dotted key.
        """
        labels = labels or {}
        clean = {}
        for key, value in changes.items():
            if key not in _CHECKS:
                raise TypeError(f"Scenario has no field {key!r}")
            dotted, check = _CHECKS[key]
            label = labels.get(key, f"{self.source}: {dotted}")
            if value is None and key in ("formation", "candidates", "robots", "sensing_range", "map_file",
                                         "generator", "seed", "size", "shape", "name", "description"):
                clean[key] = None
            elif key == "formation":
                clean[key] = _formation_field(label, value)
            else:
                clean[key] = check(label, value)
        new = replace(self, **clean)
        new._check_consistency(labels)
        return new

    def _check_consistency(self, labels: dict) -> None:
        src = self.source
        given = [k for k in ("map_file", "generator", "shape") if getattr(self, k) is not None]
        if len(given) > 1:
            names = [labels.get(k, _CHECKS[k][0]) for k in given]
            raise ScenarioError(f"{src}: [map] give exactly one of file, generator, shape; got {' and '.join(names)}")
        if self.generator is None and (self.seed is not None or self.size is not None):
            raise ScenarioError(f"{src}: [map] 'seed' and 'size' go with generator = \"paper\"")
        if self.formation is None and self.candidates is None:
            raise ScenarioError(f"{src}: [formation] needs 'name', 'offsets' or 'candidates'")
        if self.formation is not None and self.candidates is None:
            steps = self.rotation_step if isinstance(self.rotation_step, tuple) else (self.rotation_step,)
            shown = self.formation if isinstance(self.formation, str) else ";".join(f"{r},{c}" for r, c in self.formation)
            label = f"{labels.get('formation', f'{src}: formation')} {shown!r}"
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # dropped layers are reported when planning
                    for step in steps:
                        make_formation(self.formation, robots=self.robots, spacing=self.spacing,
                                       sensing_range=self.sensing_range, rotation_step=step)
            except SrafError as exc:
                raise ScenarioError(f"{label}: {exc}") from None

    @property
    def has_map(self) -> bool:
        """True when the scenario names a map (file, generator or shape)."""
        return any(getattr(self, k) is not None for k in ("map_file", "generator", "shape"))

    @property
    def is_choice(self) -> bool:
        """True when running it chooses among several formations or rotation steps."""
        return self.candidates is not None or isinstance(self.rotation_step, tuple)

    # -- serialisation
    def to_dict(self, *, relative_to=None) -> dict:
        """The scenario in the file's layout (TOML-ready: no ``None`` values).

        A relative ``map_file`` is written relative to ``relative_to``
        (default: the scenario's own ``base_dir``), so
        ``Scenario.from_dict(s.to_dict(), base_dir=s.base_dir) == s``.
        """
        out: dict = {}
        for key in ("name", "description"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        mp: dict = {}
        if self.map_file is not None:
            f = self.map_file
            if not os.path.isabs(f):
                f = os.path.relpath(f, str(self.base_dir if relative_to is None else relative_to))
            mp["file"] = Path(f).as_posix()
        for key in ("generator", "seed", "size"):
            if getattr(self, key) is not None:
                mp[key] = getattr(self, key)
        if self.shape is not None:
            mp["shape"] = list(self.shape)
        if self.obstacles:
            mp["obstacles"] = [list(o) for o in self.obstacles]
        if mp:
            out["map"] = mp
        if self.threats:
            out["threats"] = [{"position": list(t.position), "range": t.range, "profile": t.profile,
                               "p_exist": t.p_exist, "p_harm": t.p_harm} for t in self.threats]
        form: dict = {}
        if self.candidates is not None:
            form["candidates"] = self.candidates if isinstance(self.candidates, str) else list(self.candidates)
        elif isinstance(self.formation, str):
            form["name"] = self.formation
        else:
            form["offsets"] = [list(o) for o in self.formation]
        if self.robots is not None:
            form["robots"] = self.robots
        form["spacing"] = self.spacing
        if self.sensing_range is not None:
            form["sensing_range"] = self.sensing_range
        form["rotation_step"] = list(self.rotation_step) if isinstance(self.rotation_step, tuple) else self.rotation_step
        out["formation"] = form
        out["criteria"] = {"team": self.team, "path": self.path, "model": self.model}
        out["plan"] = {"start": self.start if isinstance(self.start, str) else list(self.start),
                       "goal": self.goal if isinstance(self.goal, str) else list(self.goal),
                       "connectivity": self.connectivity}
        return out

    # -- running
    def threat_map(self) -> ThreatMap:
        """The scenario's map: the file / generator / empty grid, plus obstacles and threats."""
        src = self.source
        if self.map_file is not None:
            base = load_map(self.map_file)
        elif self.generator is not None:
            base = paper_environment(0 if self.seed is None else self.seed, size=20 if self.size is None else self.size)
        elif self.shape is not None:
            base = ThreatMap(np.zeros(self.shape), name=self.name or "scenario")
        else:
            raise ScenarioError(f"{src}: no map; give [map] file, generator or shape (or --map FILE)")
        h, w = base.shape
        obstacles = np.zeros((h, w), bool) if base.obstacles is None else np.array(base.obstacles)
        for i, o in enumerate(self.obstacles):
            r0, c0, r1, c1 = o if len(o) == 4 else (o[0], o[1], o[0], o[1])
            if r1 >= h or c1 >= w:
                raise ScenarioError(f"{src}: map.obstacles[{i}] {list(o)} is off the {h}x{w} map")
            obstacles[r0:r1 + 1, c0:c1 + 1] = True
        harm = base.harm
        if self.threats:
            extra = threat_field((h, w), self.threats).harm
            harm = np.clip(1.0 - (1.0 - harm) * (1.0 - extra), 0.0, 1.0)
        if not self.threats and not self.obstacles:
            return base
        name = base.name if self.map_file is not None or not self.name else self.name
        return ThreatMap(harm, obstacles if obstacles.any() else None, resolution=base.resolution,
                         origin=base.origin, name=name, meta=dict(base.meta))

    def plan_settings(self) -> PlanSettings:
        """The settings of one plan (the first rotation step and, for a choice, the first candidate)."""
        steps = self.rotation_steps
        spec = self.formation if self.candidates is None else candidate_formations(self.candidates, self.robots)[0]
        return PlanSettings.build(spec, robots=self.robots if isinstance(spec, str) else None, spacing=self.spacing,
                                  sensing_range=self.sensing_range, rotation_step=steps[0], team=self.team,
                                  path=self.path, model=self.model, start=self.start, goal=self.goal,
                                  connectivity=self.connectivity)

    @property
    def rotation_steps(self) -> tuple[int, ...]:
        """The rotation steps to plan (one unless the scenario chooses among several)."""
        return self.rotation_step if isinstance(self.rotation_step, tuple) else (self.rotation_step,)

    def candidate_settings(self) -> list[PlanSettings]:
        """Every candidate's settings: the formations x rotation steps the scenario names."""
        forms = (self.formation,) if self.candidates is None else candidate_formations(self.candidates, self.robots)
        return candidates(self.plan_settings(), forms, robots=self.robots, spacing=self.spacing,
                          rotation_steps=self.rotation_steps)

    def poses_estimate(self, shape) -> int:
        """Roughly how many poses the lattice (or all the candidates' lattices) hold on a map of ``shape``."""
        forms = 1 if self.candidates is None else len(candidate_formations(self.candidates, self.robots))
        layers = sum((1 if s == 0 else 360 // s) for s in self.rotation_steps) * forms
        return int(layers * shape[0] * shape[1])

    def solve(self, tmap: ThreatMap | None = None) -> tuple[PlanResult, Choice | None]:
        """Plan the scenario: ``(best plan, Choice or None)``; ``tmap`` defaults to :meth:`threat_map`."""
        tmap = self.threat_map() if tmap is None else tmap
        if not self.is_choice:
            return run_plan(tmap, self.plan_settings()), None
        cmp = compare(tmap, self.candidate_settings())
        return cmp.best, Choice(cmp.best, cmp.rows)


def _cell_or_side(v):
    return v if isinstance(v, str) else tuple(v)


# ----------------------------------------------------------------------------- files


def load_scenario(path) -> Scenario:
    """Read and validate a scenario ``.toml`` file.

    Raises
    ------
    ScenarioError
        One line naming the file and the key or value that is wrong.
    """
    path = Path(path)
    if path.suffix.lower() != ".toml":
        raise ScenarioError(f"{path}: a scenario file must end in .toml")
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text TOML file (not UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML ({str(exc).splitlines()[0]})") from None
    return Scenario.from_dict(data, base_dir=path.parent, source=str(path))


def save_scenario(scenario: Scenario, path) -> None:
    """Write ``scenario`` as TOML (atomically); a relative map file is rewritten relative to ``path``."""
    import tomli_w

    path = Path(path)
    text = tomli_w.dumps(scenario.to_dict(relative_to=path.parent))
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))

