"""Scenario files: a map, threats, formation(s), criteria and start/goal in one TOML file.

A scenario is everything ``sraf plan`` needs, so a run can be repeated,
shared and versioned.  ``load_scenario(path)`` reads one (``tomllib``),
``save_scenario(scenario, path)`` writes one (``tomli_w``), and
``Scenario.to_dict`` / ``Scenario.from_dict`` round-trip.  Every key is
checked (:mod:`.fields`, with the parsers of :mod:`sraf.settings`): an unknown
key or a wrong value is a :class:`ScenarioError` naming the file and the
field.  The map is built by :mod:`.maps`; planning goes through
:class:`~sraf.settings.PlanSettings` and :mod:`sraf.search.ranking`.  The
format is described in ``docs/scenarios.md``::

    name = "gap-in-the-wall"
    shielding = 0.5                  # teammates in between cover from line-of-sight threats (discrete model)
    target_height = 0.5              # metres above the ground at which threats look at a robot (with an elevation)
    vulnerability = [1.0, 2.0, 1.0]  # one per robot: multiplies every harm it meets (default all 1)

    [map]
    shape = [12, 16]                 # or: file = "map.csv"  or: generator = "paper", seed = 3
    obstacles = [[6, 0, 6, 6], [6, 9, 6, 15]]   # cells [r, c] or rectangles [r0, c0, r1, c1]
    elevation_file = "dem.npy"       # optional: the ground in metres (a raster, .csv, .npy), seen over by line of sight

    [[threats]]
    position = [3, 8]
    range = 4.0
    profile = "gaussian"
    p_exist = 0.9
    p_harm = 0.8
    line_of_sight = true             # harms only where it sees past the obstacles (default false)
    height = 2.0                     # with an elevation: its eye above its cell's ground (or eye_elevation = M)

    [formation]
    name = "column"                  # or: offsets = [[0, 0], [1, 0]]  or: candidates = ["column", "line"]
    robots = 3
    rotation_step = 90               # or a list, [0, 90], to choose among them
    reshape = ["line", "wedge"]      # optional: shapes the team may change into (docs/model.md §5.4)
    reshape_reach = 1
    reshape_cost = 0.0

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

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from ...errors import SrafError
from ...files import atomic_write
from ...model.formation import DEFAULT_FORMATION, Formation, make_formation
from ...model.maps import Threat, ThreatMap
from ...model.moves import move_model, shielding_refused
from ...model.timeline import MapStack, Patrol, patrol_stack
from ...settings import PlanSettings, candidate_formations, candidates, end_to_json, parse_reshape, setting_specs
from .fields import (
    FIELDS,
    GENERATORS,
    NULLABLE,
    SECTIONS,
    ScenarioError,
    check_offsets,
    formation_table,
    no_unknown,
)
from .maps import add_obstacles_and_threats, base_map
from .tomlfile import read_toml

__all__ = ["Scenario", "ScenarioError", "load_scenario", "save_scenario", "GENERATORS"]

#: the library's defaults, which a scenario's unset fields take
_DEFAULT = PlanSettings()

#: (section, key) in the file -> Scenario field, where the names differ
_RENAMED = {("map", "file"): "map_file", ("map", "files"): "map_files", ("formation", "name"): "formation",
            ("formation", "offsets"): "offsets"}

#: the [mission] table (docs/model.md section 6.4): ``sraf mission`` reads it, planning ignores it
_MISSION_FIELDS = ("prior", "sensing_radius", "replan")

_MAP_FIELDS = ("map_file", "map_files", "generator", "shape")

#: the keys of the file's top level that are Scenario fields of the same name: names, threats, and the
#: planner settings without a table (shielding, vulnerability)
_TOP_LEVEL = ("name", "description", "threats") + tuple(
    spec.key for spec in setting_specs().values() if spec.table is None)

#: the planner settings :meth:`Scenario.to_dict` writes by hand (the others it writes under their keys
#: when they differ from the default): the team is written as a formation table, a library with its
#: reach and cost, the criteria and the ends always (a saved scenario says what it planned)
_WRITTEN_BY_HAND = frozenset({"formation", "reshape", "reshape_reach", "reshape_cost", "team", "path", "model",
                              "start", "goal", "connectivity"})


def _shown(spec) -> str:
    """A formation as the user would type it, for messages."""
    if isinstance(spec, Formation):
        return spec.name
    return spec if isinstance(spec, str) else ";".join(f"{r},{c}" for r, c in spec)


def _with_plan_settings(cls):
    """Give the class every planner setting it does not declare, as a field of the same name and default.

    They go before the fields that are no setting of the file (``base_dir``, ``source``), in the
    order of :class:`~sraf.settings.PlanSettings`' fields; a scenario holds them as parsed values.
    """
    declared = cls.__dict__["__annotations__"]
    added = {name: spec for name, spec in setting_specs().items() if name not in declared}
    ann: dict = {}
    for name, kind in declared.items():
        if name == "base_dir":
            ann |= {n: "object" for n in added}
        ann[name] = kind
    cls.__annotations__ = ann
    for name, spec in added.items():
        setattr(cls, name, spec.default)
    return cls


@dataclass(frozen=True)
@_with_plan_settings
class Scenario:
    """Everything one planning run needs, validated; build it with :func:`load_scenario` or :meth:`from_dict`.

    The map is exactly one of ``map_file`` (a path usable from the current
    directory; relative paths in a file are relative to that file),
    ``generator`` (``"paper"`` with ``seed`` and ``size``) or ``shape`` (an
    empty ``[rows, cols]`` map).  ``obstacles`` and ``threats`` are added on
    top of it: ``harm = 1 - (1 - harm_map) * prod(1 - harm_threat)``.

    ``formation`` is a built-in name, offsets or a
    :class:`~sraf.model.formation.Formation` (whose robots, spacing, sensing
    range and rotation step then fill those fields); ``candidates`` (``"all"``,
    or names, offsets and Formations) or a list of ``rotation_step`` values
    makes the run a formation choice (:func:`sraf.choose`) instead of one plan.
    Unset fields take the library's defaults (:class:`~sraf.settings.PlanSettings`).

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
    formation: str | tuple[tuple[int, int], ...] | Formation | None = DEFAULT_FORMATION
    candidates: str | tuple | None = None
    robots: int | None = None
    spacing: int = _DEFAULT.formation.spacing
    sensing_range: float | None = None
    rotation_step: int | tuple[int, ...] = _DEFAULT.formation.rotation_step
    #: a library of other shapes (names, offsets or Formations), built with the team's robots and spacing
    reshape: tuple = ()
    #: a stack of maps, one file per step (docs/model.md section 5.2)
    map_files: tuple[str, ...] | None = None
    #: how many maps a stack of patrolling threats has (default: the longest patrol's period)
    steps: int | None = None
    #: [mission]: the prior's map file, the sensing radius and the replanning policy (``sraf mission``)
    prior: str | None = None
    sensing_radius: float | None = None
    replan: str | None = None
    #: georeferenced layers (docs/model.md §6.1): an obstacle raster (non-zero = obstacle), an elevation
    #: raster, and a CRS to put the map into (a lon/lat raster into metres)
    obstacle_file: str | None = None
    elevation_file: str | None = None
    to_crs: str | None = None
    # every other planner setting (team, path, model, start, goal, connectivity, shielding,
    # vulnerability, reshape_reach, reshape_cost, horizon, after, wait, ...) is a field of the same
    # name and default, added here from its SettingSpec (_with_plan_settings)
    #: directory relative paths are written relative to (the scenario file's directory)
    base_dir: str = field(default=".", compare=False)
    #: where the scenario came from, for messages
    source: str = field(default="scenario", compare=False)

    # ------------------------------------------------------------------------- building and checking
    @classmethod
    def from_dict(cls, data: dict, *, base_dir=".", source: str = "scenario") -> Scenario:
        """Validate a dict in the file's layout (``[map]``, ``[[threats]]``, ``[formation]``, ...).

        Relative ``map.file`` paths are taken relative to ``base_dir``.
        Unknown keys and wrong values raise :class:`ScenarioError` naming
        ``source`` and the field.
        """
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: a scenario must be a table of sections, got {type(data).__name__}")
        no_unknown(source, data, tuple(SECTIONS))
        kw = {key: data[key] for key in _TOP_LEVEL if key in data}
        for section in ("map", "formation", "criteria", "plan", "mission"):
            if section not in data:
                continue
            table = data[section]
            if not isinstance(table, dict):
                raise ScenarioError(f"{source}: [{section}] must be a table, got {table!r}")
            no_unknown(f"{source}: [{section}]", table, SECTIONS[section])
            kw |= {_RENAMED.get((section, key), key): value for key, value in table.items()}
        if "offsets" in kw:
            if "formation" in kw:
                raise ScenarioError(f"{source}: [formation] give either 'name' or 'offsets', not both")
            kw["formation"] = check_offsets(f"{source}: formation.offsets", kw.pop("offsets"))
        if "candidates" in kw:
            if "formation" in kw:
                raise ScenarioError(
                    f"{source}: [formation] give 'candidates' or one formation ('name'/'offsets'), not both")
            kw["formation"] = None
        for key in ("map_file", "obstacle_file", "elevation_file"):
            if isinstance(kw.get(key), str) and not os.path.isabs(kw[key]):
                kw[key] = os.path.normpath(os.path.join(str(base_dir), kw[key]))
        if isinstance(kw.get("prior"), str) and not os.path.isabs(kw["prior"]):
            kw["prior"] = os.path.normpath(os.path.join(str(base_dir), kw["prior"]))
        if isinstance(kw.get("map_files"), list):
            kw["map_files"] = [os.path.normpath(os.path.join(str(base_dir), f)) if isinstance(f, str)
                               and not os.path.isabs(f) else f for f in kw["map_files"]]
        return cls(base_dir=str(base_dir), source=source).updated(**kw)

    def updated(self, labels: dict | None = None, **changes) -> Scenario:
        """A copy with ``changes`` applied and validated.

        ``labels`` maps a field to the name to use in error messages (the CLI
        passes its flag names, e.g. ``{"start": "--start"}``); by default a
        field is named by the file it came from and its dotted key.  A
        :class:`~sraf.model.formation.Formation` given as ``formation`` sets
        ``robots``, ``spacing``, ``sensing_range`` and ``rotation_step`` to its
        own, unless they are changed too (a contradiction is an error).
        """
        labels = labels or {}
        clean = {}
        for key, value in changes.items():
            if key not in FIELDS:
                raise TypeError(f"Scenario has no field {key!r}")
            if value is None and key in NULLABLE:
                clean[key] = None
            else:
                dotted, check = FIELDS[key]
                clean[key] = check(labels.get(key, f"{self.source}: {dotted}"), value)
        team = clean.get("formation")
        if isinstance(team, Formation):
            clean = {"robots": team.robots, "spacing": team.spacing, "sensing_range": team.sensing_range,
                     "rotation_step": team.rotation_step} | clean
        new = replace(self, **clean)
        new._check_consistency(labels)
        return new

    def _check_consistency(self, labels: dict) -> None:
        src = self.source
        given = [k for k in _MAP_FIELDS if getattr(self, k) is not None]
        if len(given) > 1:
            names = [labels.get(k, FIELDS[k][0]) for k in given]
            raise ScenarioError(f"{src}: [map] give exactly one of file, generator, shape (or files); got "
                                f"{' and '.join(names)}")
        if self.generator is None and (self.seed is not None or self.size is not None):
            raise ScenarioError(f"{src}: [map] 'seed' and 'size' go with generator = \"paper\"")
        if self.steps is not None and not any(isinstance(t, Patrol) for t in self.threats):
            label = labels.get("steps", f"{src}: map.steps")
            raise ScenarioError(f"{label} is the number of maps of threats on patrol, and no threat has a patrol; "
                                "remove it, or give a threat 'patrol' and 'speed'")
        if self.formation is None and self.candidates is None:
            raise ScenarioError(f"{src}: [formation] needs 'name', 'offsets' or 'candidates'")
        # every team is built now, so that a bad one is reported before any map is read
        where = (labels.get("formation", f"{src}: formation") if self.candidates is None
                 else labels.get("candidates", f"{src}: formation.candidates"))
        for spec in self._formation_specs():
            try:
                team = self._team(spec)
            except SrafError as exc:
                raise ScenarioError(f"{where} {_shown(spec)!r}: {exc}") from None
            if self.vulnerability is not None and len(self.vulnerability) != self._team(spec).robots:
                label = labels.get("vulnerability", f"{src}: vulnerability")
                raise ScenarioError(f"{label} has {len(self.vulnerability)} values for the {self._team(spec).robots} "
                                    f"robots of {_shown(spec)!r}; give one per robot")
            if self.reshape:  # every shape of the library must fit the team (its robots, connected)
                try:
                    parse_reshape(labels.get("reshape", f"{src}: formation.reshape"), self.reshape, team)
                except SrafError as exc:
                    raise ScenarioError(str(exc)) from None
        if self.shielding > 0 and not move_model(self.model).shields:
            label = labels.get("shielding", f"{src}: shielding")
            raise ScenarioError(f"{label}: {shielding_refused(self.shielding, self.model)}")

    @property
    def has_map(self) -> bool:
        """True when the scenario names a map (file, generator or shape; or a raster layer, whose grid it takes)."""
        return any(getattr(self, k) is not None for k in _MAP_FIELDS + ("obstacle_file", "elevation_file"))

    @property
    def is_choice(self) -> bool:
        """True when running it chooses among several formations or rotation steps."""
        return self.candidates is not None or isinstance(self.rotation_step, tuple)

    # ------------------------------------------------------------------------- the file's layout
    def to_dict(self, *, relative_to=None) -> dict:
        """The scenario in the file's layout (TOML-ready: no ``None`` values).

        A relative ``map_file`` is written relative to ``relative_to``
        (default: the scenario's own ``base_dir``), so
        ``Scenario.from_dict(s.to_dict(), base_dir=s.base_dir) == s``
        (a :class:`~sraf.model.formation.Formation` is written as the keys
        that rebuild the same team, so it loads as a name or offsets).
        """
        out = {key: getattr(self, key) for key in ("name", "description") if getattr(self, key) is not None}
        # every other planner setting under its key, when it differs from the default
        tables: dict = {}
        for name, spec in setting_specs().items():
            value = getattr(self, name)
            if name not in _WRITTEN_BY_HAND and value != spec.default:
                (out if spec.table is None else tables.setdefault(spec.table, {}))[spec.key] = _to_toml(value)
        mp: dict = {}
        if self.map_file is not None:
            f = self.map_file
            if not os.path.isabs(f):
                f = os.path.relpath(f, str(self.base_dir if relative_to is None else relative_to))
            mp["file"] = Path(f).as_posix()
        if self.map_files is not None:
            base = str(self.base_dir if relative_to is None else relative_to)
            mp["files"] = [Path(f if os.path.isabs(f) else os.path.relpath(f, base)).as_posix() for f in self.map_files]
        mp |= {key: getattr(self, key) for key in ("generator", "seed", "size") if getattr(self, key) is not None}
        if self.shape is not None:
            mp["shape"] = list(self.shape)
        for key in ("obstacle_file", "elevation_file"):
            if getattr(self, key) is not None:
                f = getattr(self, key)
                mp[key] = Path(f if os.path.isabs(f) else os.path.relpath(
                    f, str(self.base_dir if relative_to is None else relative_to))).as_posix()
        if self.to_crs is not None:
            mp["to_crs"] = self.to_crs
        if self.obstacles:
            mp["obstacles"] = [list(o) for o in self.obstacles]
        if self.steps is not None:
            mp["steps"] = self.steps
        if mp:
            out["map"] = mp
        if self.threats:
            out["threats"] = [_threat_to_toml(t) for t in self.threats]
        if isinstance(self.formation, Formation) and self.candidates is None:
            form = formation_table(self.formation)
        else:
            form = {"candidates": _candidates_to_toml(self.candidates)} if self.candidates is not None else (
                {"name": self.formation} if isinstance(self.formation, str)
                else {"offsets": [list(o) for o in self.formation]})
            if self.robots is not None:
                form["robots"] = self.robots
            form["spacing"] = self.spacing
            if self.sensing_range is not None:
                form["sensing_range"] = self.sensing_range
        form["rotation_step"] = list(self.rotation_step) if isinstance(self.rotation_step, tuple) else self.rotation_step
        if self.reshape:
            form["reshape"] = [_shape_to_toml(x) for x in self.reshape]
        if self.reshape or self.reshape_reach != _DEFAULT.reshape_reach or self.reshape_cost != _DEFAULT.reshape_cost:
            form["reshape_reach"] = self.reshape_reach
            form["reshape_cost"] = self.reshape_cost
        out["formation"] = form | tables.pop("formation", {})
        out["criteria"] = {"team": self.team, "path": self.path, "model": self.model} | tables.pop("criteria", {})
        out["plan"] = {"start": end_to_json(self.start), "goal": end_to_json(self.goal),
                       "connectivity": self.connectivity} | tables.pop("plan", {})
        mission = {k: getattr(self, k) for k in _MISSION_FIELDS if getattr(self, k) is not None}
        if "prior" in mission and not os.path.isabs(mission["prior"]):
            base = str(self.base_dir if relative_to is None else relative_to)
            mission["prior"] = Path(os.path.relpath(mission["prior"], base)).as_posix()
        if mission:
            out["mission"] = mission
        return out | tables

    # ------------------------------------------------------------------------- the map
    def threat_map(self) -> ThreatMap | MapStack:
        """The scenario's map (:meth:`_threat_map`); a stack's maps all stand on its ``elevation_file``."""
        tmap = self._threat_map()
        if self.elevation_file is None or not isinstance(tmap, MapStack):
            return tmap
        from ..raster import with_layers

        ground = with_layers(None, None, elevation_file=self.elevation_file).elevation
        if ground.shape != tmap.shape:
            raise ScenarioError(f"{self.source}: the elevation {self.elevation_file} has shape {ground.shape}, the "
                                f"map {tmap.name} {tuple(tmap.shape)}; they must agree")
        try:
            return MapStack(tuple(m.with_elevation(ground) for m in tmap.maps), name=tmap.name, patrols=tmap.patrols)
        except SrafError as exc:  # a line-of-sight threat off the map without its eye_elevation
            raise ScenarioError(f"{self.source}: threats: {exc}") from None

    def _threat_map(self) -> ThreatMap | MapStack:
        """The scenario's map: the file / generator / empty grid, plus obstacles and threats.

        Threats are combined into the harm grid (as before threat sources existed) where that is
        exact: without line of sight and with every robot's vulnerability 1 (none given, or all
        1); the map still lists them (:attr:`ThreatMap.merged_threats`), so that plans report and
        pictures draw them.  The others stay threat sources of the map (:attr:`ThreatMap.threats`).
        A stack of maps (a ``(T, H, W)``
        ``.npy`` file, ``[map] files``, or threats on patrol) is a
        :class:`~sraf.model.timeline.MapStack`, obstacles and threats added to every map.
        """
        layered = self.obstacle_file is not None or self.elevation_file is not None or self.to_crs is not None
        if self.map_files is not None:
            if self.obstacle_file is not None or self.to_crs is not None:
                raise ScenarioError(f"{self.source}: [map] obstacle_file and to_crs go with one map "
                                    "(a file), not a stack of map files")
            base = MapStack(tuple(base_map(self.source, map_file=f) for f in self.map_files),
                            name=self.name or "stack")
        elif layered:
            from ..raster import with_layers

            only_layers = not any(getattr(self, k) is not None for k in _MAP_FIELDS)
            base = with_layers(None if only_layers else base_map(
                self.source, map_file=self.map_file, generator=self.generator, seed=self.seed, size=self.size,
                shape=self.shape, name=self.name), self.map_file, obstacle_file=self.obstacle_file,
                elevation_file=self.elevation_file, to_crs=self.to_crs, name=self.name)
        else:
            base = base_map(self.source, map_file=self.map_file, generator=self.generator, seed=self.seed,
                            size=self.size, shape=self.shape, name=self.name)
        name = base.name if self.map_file is not None or not self.name else self.name
        fixed = tuple(_placed(base, t, f"{self.source}: threats[{i}]") for i, t in enumerate(self.threats)
                      if not isinstance(t, Patrol))
        patrols = tuple(t for t in self.threats if isinstance(t, Patrol))
        # combined into the grid only where that is exact: every robot reads the one field
        uniform = self.vulnerability is None or all(v == 1.0 for v in self.vulnerability)
        # per_threat (docs/model.md section 6.3) reads each threat apart: none is baked
        per_cell = getattr(self, "existence", "per_cell") == "per_cell"
        bake = tuple(t for t in fixed if not t.line_of_sight) if uniform and per_cell else ()
        sources = tuple(t for t in fixed if t not in bake)
        maps = base.maps if isinstance(base, MapStack) else (base,)
        maps = tuple(add_obstacles_and_threats(m, self.source, self.obstacles, bake, m.name if len(maps) > 1 else name)
                     for m in maps)
        if sources:
            maps = tuple(m.with_threats(sources) for m in maps)
        maps = tuple(_merged(m, bake) for m in maps)
        if patrols:
            if len(maps) > 1:
                raise ScenarioError(f"{self.source}: threats with a patrol go on one map (a file, generator or "
                                    "shape), not on a stack of map files")
            try:
                # threat sources (line of sight, or any threat when robots differ in vulnerability) stay
                # sources of each step's map, the patrolling ones where they are at that step
                stack = patrol_stack(maps[0].shape, patrols, threats=sources, background=maps[0].harm,
                                     obstacles=maps[0].obstacles, steps=self.steps, name=name, separate=not uniform)
            except SrafError as exc:
                raise ScenarioError(f"{self.source}: threats: {exc}") from None
            # each step's map holds the baked threats in its background: it lists them too
            return MapStack(tuple(_merged(m, bake) for m in stack.maps), name=stack.name, patrols=stack.patrols)
        return MapStack(maps, name=name) if isinstance(base, MapStack) else maps[0]

    # ------------------------------------------------------------------------- planning
    def _formation_specs(self) -> tuple:
        return (self.formation,) if self.candidates is None else candidate_formations(self.candidates, self.robots)

    def _team(self, spec) -> Formation:
        """``spec`` built with the scenario's team fields, rigid (each rotation step re-layers it)."""
        if self.candidates is not None and isinstance(spec, Formation):
            return spec  # a candidate Formation is its own team
        # the one formation gets every team field (a Formation's own were copied into them, so they agree);
        # a candidate gets the team size only if it is a built-in name
        robots = self.robots if self.candidates is None or isinstance(spec, str) else None
        return make_formation(spec, robots=robots, spacing=self.spacing, sensing_range=self.sensing_range)

    def formations(self) -> tuple[Formation, ...]:
        """The team the scenario plans, or every candidate team it chooses among."""
        return tuple(self._team(spec) for spec in self._formation_specs())

    @property
    def rotation_steps(self) -> tuple[int, ...]:
        """The rotation steps to plan (one unless the scenario chooses among several)."""
        return self.rotation_step if isinstance(self.rotation_step, tuple) else (self.rotation_step,)

    def plan_settings(self) -> PlanSettings:
        """The settings of one plan (the first rotation step and, for a choice, the first candidate)."""
        return self._settings(self.formations()[0]).replace(rotation_step=self.rotation_steps[0])

    def _settings(self, formation: Formation) -> PlanSettings:
        # every planner setting the scenario holds, under its own name (formation and library built here)
        given = {k: getattr(self, k) for k in setting_specs() if k not in ("formation", "reshape")}
        return PlanSettings(formation=formation, reshape=parse_reshape("reshape", self.reshape, formation), **given)

    def candidate_settings(self, *, rotation_steps=None, teams=None, paths=None, models=None) -> list[PlanSettings]:
        """Every candidate's settings: the formations x rotation steps the scenario names.

        The lists given replace the scenario's own value (``rotation_steps``)
        or add criteria to try (``teams``, ``paths``, ``models``, as
        :func:`sraf.settings.candidates` takes them).
        """
        forms = self.formations()
        steps = self.rotation_steps if rotation_steps is None else rotation_steps
        return candidates(self._settings(forms[0]), forms, rotation_steps=steps, teams=teams, paths=paths,
                          models=models)

    def poses_estimate(self, shape) -> int:
        """Roughly how many poses the lattice (or all the candidates' lattices) hold on a map of ``shape``."""
        layers = sum((1 if s == 0 else 360 // s) for s in self.rotation_steps) * len(self._formation_specs())
        layers *= 1 + len(self.reshape)  # a library's union lattice holds every shape's layers
        return int(layers * shape[0] * shape[1])


def _placed(base, t: Threat, label: str) -> Threat:
    """A world threat (a world position, ``range_m``) placed on the scenario's map, in cells."""
    if t.placed:
        return t
    try:
        return (base.first if isinstance(base, MapStack) else base).place(t)
    except SrafError as exc:
        raise ScenarioError(f"{label}: {exc}") from None


def _to_toml(value):
    """A planner setting's value as TOML: tuples as lists (``None`` is never written: it is a default)."""
    return [_to_toml(v) for v in value] if isinstance(value, (tuple, list)) else value


def _merged(tmap: ThreatMap, threats: tuple) -> ThreatMap:
    """``tmap`` listing ``threats`` as combined into its grid (:attr:`ThreatMap.merged_threats`)."""
    if not threats:
        return tmap
    return tmap.replace(meta=dict(tmap.meta), merged_threats=tmap.merged_threats + tuple(threats))


def _shape_to_toml(spec):
    """One shape of a library as TOML: a name, offsets, or the name / offsets that rebuild a Formation."""
    if isinstance(spec, Formation):
        table = formation_table(spec)
        return table.get("name", table.get("offsets"))
    return spec if isinstance(spec, str) else [list(o) for o in spec]


def _threat_to_toml(t) -> dict:
    """A ``[[threats]]`` table: the threat, and for one on patrol its waypoints and speed."""
    if isinstance(t, Patrol):
        return _threat_to_toml(t.threat) | {"patrol": [list(p) for p in t.waypoints], "speed": t.speed}
    # line_of_sight only when set, so that older scenarios save as they did (height, eye_elevation: to_dict's own)
    return {k: v for k, v in t.to_dict().items() if k != "line_of_sight" or v}


def _candidates_to_toml(spec):
    """``candidates`` as TOML: ``"all"``, or a list of names, offset lists and tables (for Formations)."""
    if isinstance(spec, str):
        return spec
    return [c if isinstance(c, str) else formation_table(c) if isinstance(c, Formation) else [list(o) for o in c]
            for c in spec]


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
    data = read_toml(path, "scenario file", ScenarioError)
    return Scenario.from_dict(data, base_dir=path.parent, source=str(path))


def save_scenario(scenario: Scenario, path) -> None:
    """Write ``scenario`` as TOML (atomically); a relative map file is rewritten relative to ``path``."""
    import tomli_w

    path = Path(path)
    text = tomli_w.dumps(scenario.to_dict(relative_to=path.parent))
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))
