"""The results of planning, as data: :class:`PlanResult`, the front (:class:`Front`, :class:`FrontPoint`)
and the rankings (:class:`Row`, :class:`Comparison`, :class:`Choice`).

Frozen values with their JSON form (``to_dict``: the keys of the CLI's ``--json``).  They import
no search, no plotting and no file format: the engines build them, the file formats write them,
the pictures draw them; what Jupyter shows is looked up in :mod:`sraf.notebook` (filled by
:mod:`sraf.plot`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from .errors import MapError, NoPathError
from .model.formation import Formation
from .model.maps import ThreatMap
from .notebook import render
from .numbers import json_float
from .settings import PlanSettings

__all__ = ["PlanResult", "FrontPoint", "Front", "Row", "Comparison", "Choice"]


@dataclass(frozen=True)
class PlanResult:
    """An optimal plan, re-evaluated from its poses.

    Attributes
    ----------
    objective : float
        Value of the path under the chosen team and path criteria (a probability).
    log_objective : float
        Its natural log; finite even where ``objective`` underflows to 0.0
        (``-inf`` only when the value is exactly 0).
    pts_value, log_pts_value : float
        The path's ``pts`` value under the same team criterion and model (for
        ``path="pmm"`` this is the tie-break that was maximised).
    poses : tuple of (j, r, c)
        Rotation index ``j`` of the layer and robot 0's cell, one per step.
    cells : tuple of tuple of (r, c)
        Each robot's cell at each step.
    team_survival, log_team_survival : float
        Probability that every robot comes through (robots' harms independent).
    robot_survival : tuple of float
        Each robot's own survival probability.
    formation : Formation
        The formation planned for, with its kept layers.
    settings : PlanSettings
        The settings planned with (criteria, model, start, goal, ...), typed: ``res.settings.model``,
        ``res.settings.move`` (the move model), ``res.settings.after``.
    map_info : dict
        The map planned on: its name and shape (over a stack: the number of maps, and the waits as
        resolved).  ``to_dict()["settings"]`` is ``settings.to_dict() | map_info``.
    stats : dict
        Search statistics: poses in the lattice, poses settled, seconds.
    step_log_survival : ndarray (steps, robots)
        Each robot's ``ln`` survivability at each step under the plan's move model: the
        poses visited (discrete, start included) or the moves made (continuous).  Read-only.
    threat_map : ThreatMap or None
        The map planned on (what Jupyter draws the plan on); not part of :meth:`to_dict`.
    threats : tuple of Threat
        The map's threat sources (positions, ranges, line of sight), kept apart from its
        harm grid, then the threats a scenario combined into the grid
        (:attr:`ThreatMap.merged_threats`); empty when there are none.
        (A reshape cost is no harm: it lowers ``objective`` and ``pts_value``, not these.)
    shapes : tuple of int
        The shape of each pose: 0 = ``formation``, ``i`` = ``library[i - 1]``; all 0
        without a library.  ``poses[n][0]`` is a rotation index of that shape.
    library : tuple of Formation
        The other shapes the team could change into (``reshape``), empty for a fixed formation.
    """

    objective: float
    log_objective: float
    pts_value: float
    log_pts_value: float
    poses: tuple[tuple[int, int, int], ...]
    cells: tuple[tuple[tuple[int, int], ...], ...]
    team_survival: float
    log_team_survival: float
    robot_survival: tuple[float, ...]
    formation: Formation
    settings: PlanSettings = field(compare=False)
    stats: dict = field(compare=False, default_factory=dict)
    step_log_survival: np.ndarray = field(compare=False, repr=False, default_factory=lambda: np.zeros((0, 0)))
    threat_map: ThreatMap | None = field(compare=False, repr=False, default=None)
    threats: tuple = field(compare=False, default=())
    shapes: tuple[int, ...] = ()
    library: tuple[Formation, ...] = ()
    #: over a map stack, the index of the map in force at each step (``()`` on a 2-D map): what
    #: animations and evaluators read at step ``n`` (see :func:`sraf.model.timeline.map_steps`)
    map_steps: tuple[int, ...] = field(compare=False, default=())
    #: the harm the plan was made under (its first map's, over a stack), built once by the pipeline and
    #: kept with its visibility cache: what :func:`sraf.model.harm.harm_of_plan` hands the evaluators and
    #: pictures of this plan on its own map; not part of :meth:`to_dict`
    harm: object = field(compare=False, repr=False, default=None)
    map_info: dict = field(compare=False, default_factory=dict)

    @property
    def wait(self) -> bool:
        """Waits were allowed (as resolved: on for a stack unless turned off, off for a 2-D map unless asked)."""
        return bool(self.map_info.get("wait", self.settings.wait))

    @property
    def reshape_steps(self) -> tuple[int, ...]:
        """The steps ``n`` whose move (from pose ``n - 1`` to pose ``n``) changed the shape."""
        return tuple(n for n in range(1, len(self.shapes)) if self.shapes[n] != self.shapes[n - 1])

    def shape_layers(self, n: int) -> tuple[tuple[int, int], ...]:
        """The offsets of the team at pose ``n`` (its shape's layer ``poses[n][0]``)."""
        shape = self.shapes[n] if self.shapes else 0
        return (self.formation, *self.library)[shape].layers[self.poses[n][0]]

    @property
    def steps(self) -> int:
        """Number of moves."""
        return len(self.poses) - 1

    @property
    def layers(self) -> dict[int, tuple[tuple[int, int], ...]]:
        """Kept rotation layers ``{j: offsets}``."""
        return self.formation.layers

    @property
    def expected_survivors(self) -> float:
        """Expected number of robots that come through."""
        return float(sum(self.robot_survival))

    @cached_property
    def losses(self) -> dict | None:
        """Where survival was lost: ``-ln`` survival split into sources (docs/model.md §6.3).

        ``{"sources", "by_robot", "by_step", "total"}``: the sources are ``"background"``,
        ``"threat 0"``, ``"threat 1"``, ... (the index in :attr:`threats`), over a stack of patrols
        ``"patrol 0"``, ... (the index in the stack's patrols), and ``"reshape"``;
        ``by_robot`` (robots x S) robot ``i``'s ``-ln`` survival from each source, a row summing to
        ``-ln robot_survival[i]``; ``by_step`` (a row per row of :attr:`step_log_survival`) the
        team's, for ``tspr`` summing to ``-ln team_survival`` plus the reshape costs, for ``tsvi``
        each step's weakest robot's (summing to ``-log_pts_value``); ``total`` the column sums of
        ``by_step``.  Computed from the poses by the path evaluator, source by source
        (:func:`sraf.model.survival.path_losses`); ``None`` for a result without its map.
        """
        if self.threat_map is None or not self.cells:
            return None
        from .model.survival import path_losses, source_step_log_survival

        s = self.settings
        # existence="per_threat" (docs/model.md §6.3): each threat source exists once, with its p_exist
        per_threat = getattr(s, "existence", "per_cell") == "per_threat"
        parts = source_step_log_survival(self.threat_map, np.asarray(self.cells), s.model, threats=self.threats,
                                         after=s.after, shielding=s.shielding, vulnerability=s.vulnerability,
                                         given_exists=per_threat, kept=self.harm)
        off = 0 if s.move.counts_start else 1
        return path_losses(parts, self.step_log_survival, s.team, reshape_rows=[n - off for n in self.reshape_steps],
                           reshape_cost=s.reshape_cost)

    def _repr_png_(self) -> bytes | None:
        """The plan's picture: what Jupyter shows for a PlanResult (drawn by :mod:`sraf.plot`, see :mod:`sraf.notebook`)."""
        return render("plan", "png", self)

    def _repr_html_(self) -> str | None:
        """The plan's browser viewer, inline."""
        return render("plan", "html", self)

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of the CLI's ``--json`` output."""
        return {
            "objective": self.objective,
            "log_objective": json_float(self.log_objective),
            "pts_value": self.pts_value,
            "log_pts_value": json_float(self.log_pts_value),
            "team_survival": self.team_survival,
            "log_team_survival": json_float(self.log_team_survival),
            "robot_survival": list(self.robot_survival),
            "expected_survivors": self.expected_survivors,
            "steps": self.steps,
            "poses": [list(p) for p in self.poses],
            "cells": [[list(c) for c in step] for step in self.cells],
            "formation": self.formation.to_dict(),
            "layers": {str(j): [list(o) for o in offs] for j, offs in self.formation.layers.items()},
            "settings": self.settings.to_dict() | self.map_info,
            "step_log_survival": [[json_float(float(v)) for v in row] for row in self.step_log_survival],
            "threats": [t.to_dict() for t in self.threats],
            "stats": dict(self.stats),
        } | self._library_dict() | ({"map_steps": list(self.map_steps)} if self.map_steps else {}) \
            | self._losses_dict() | self._world_dict()

    def _losses_dict(self) -> dict:
        # only for a result that has them (planned on its map)
        lo = self.losses
        if lo is None:
            return {}
        def rows(a):
            return [[json_float(float(x)) for x in row] for row in a]
        return {"losses": {"sources": list(lo["sources"]), "by_robot": rows(lo["by_robot"]),
                           "by_step": rows(lo["by_step"]), "total": [json_float(float(x)) for x in lo["total"]]}}

    # ------------------------------------------------------------------------- the world (docs/model.md §6.1)
    def _world_map(self) -> ThreatMap:
        m = getattr(self.threat_map, "first", self.threat_map)
        if m is None:
            raise MapError("this plan keeps no map, so it has no world coordinates")
        return m

    @property
    def world_cells(self) -> list:
        """Each robot's cell centre per step in the map's CRS: ``world_cells[n][i] = (x, y)`` (as ``cells``)."""
        return self._world_map().world_cells(self.cells)

    def _world_dict(self) -> dict:
        # only on a georeferenced map (a CRS, or a raster's transform): other maps keep their --json bytes
        m = getattr(self.threat_map, "first", self.threat_map)
        if m is None or not m.georeferenced:
            return {}
        return {"world_cells": [[list(p) for p in step] for step in self.world_cells], "crs": m.crs}

    def to_geojson(self) -> dict:
        """The plan as an RFC 7946 FeatureCollection in lon/lat (docs/model.md §6.1); needs a map with a CRS.

        One LineString per robot (properties ``robot``, and per vertex ``step`` and ``survival``: that
        robot's survival so far), each threat a Point (its parameters, its range also in metres when
        the map's cells are square), and in the collection's ``sraf`` member the objective, team
        survival and settings.
        """
        m = self._world_map()
        if m.crs is None:
            raise MapError(f"{m.name}: GeoJSON is in lon/lat and the map has no CRS; plan on a georeferenced raster")
        cells = np.asarray(self.cells, dtype=np.float64)  # (steps, robots, 2)
        lon, lat = m.lonlat(*m.cell_centres(cells[..., 0], cells[..., 1]))
        so_far = np.exp(np.cumsum(self.step_log_survival, axis=0)) if self.step_log_survival.size else None
        steps = len(self.cells)
        features = []
        for i in range(cells.shape[1]):
            # the continuous model's ln s is per move: survival at vertex n is after the n moves so far
            surv = [1.0] * steps if so_far is None else (
                list(so_far[:, i]) if len(so_far) == steps else [1.0] + list(so_far[:, i]))
            features.append({"type": "Feature", "properties": {"robot": i, "step": list(range(steps)),
                                                              "survival": [float(v) for v in surv]},
                             "geometry": {"type": "LineString",
                                          "coordinates": [[float(lon[n, i]), float(lat[n, i])] for n in range(steps)]}})
        for k, t in enumerate(self.threats):
            x, y = m.transform.corner(t.position[0] + 0.5, t.position[1] + 0.5)
            tl, tb = m.lonlat(x, y)
            props = {"threat": k} | {key: v for key, v in t.to_dict().items() if key != "position"}
            props["position"] = list(t.position)
            w, h = m.cell_size
            if abs(w - h) <= 1e-9 * max(w, h) and not m.lonlat_crs:
                props["range_m"] = float(t.range * w * m.metres_per_unit("range_m"))
            features.append({"type": "Feature", "properties": props,
                             "geometry": {"type": "Point", "coordinates": [float(tl), float(tb)]}})
        return {"type": "FeatureCollection", "features": features,
                "sraf": {"objective": self.objective, "log_objective": json_float(self.log_objective),
                         "team_survival": self.team_survival, "robot_survival": list(self.robot_survival),
                         "steps": self.steps, "crs": m.crs, "settings": self.settings.to_dict() | self.map_info}}

    def _library_dict(self) -> dict:
        # only with a library of shapes: a fixed formation's --json keeps its bytes
        if not self.library:
            return {}
        return {"shapes": list(self.shapes),
                "reshape": [f.to_dict() | {"layers": {str(j): [list(o) for o in offs] for j, offs in f.layers.items()}}
                            for f in self.library]}


@dataclass(frozen=True)
class FrontPoint:
    """One point of the front: the best plan arriving within ``steps`` steps."""

    steps: int
    objective: float
    log_objective: float
    plan: PlanResult

    def to_dict(self) -> dict:
        """``{"steps", "objective", "log_objective", "poses", "cells", "step_log_survival"}`` (``sraf front --json``).

        ``step_log_survival`` (each robot's ``ln`` survivability per step, as in a plan's JSON) is
        what the viewer shows as survival so far.
        """
        return {"steps": self.steps, "objective": self.objective, "log_objective": json_float(self.log_objective),
                "poses": [list(p) for p in self.plan.poses],
                "cells": [[list(c) for c in step] for step in self.plan.cells],
                "step_log_survival": [[json_float(float(v)) for v in row] for row in self.plan.step_log_survival]}


@dataclass(frozen=True)
class Front:
    """The Pareto front of arrival step (fewer is better) against the ``pts`` objective (higher is better).

    ``points`` are in increasing steps and strictly increasing objective; the last one is
    the best plan within the horizon.
    """

    points: tuple[FrontPoint, ...]
    horizon: int
    #: the settings of the front's plans (typed), and the map they were made on (as :attr:`PlanResult.map_info`)
    settings: PlanSettings
    stats: dict
    map_info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.points)

    def __iter__(self):
        return iter(self.points)

    def __getitem__(self, i) -> FrontPoint:
        return self.points[i]

    @property
    def best(self) -> FrontPoint:
        """The safest point (the last)."""
        return self.points[-1]

    def _repr_png_(self) -> bytes | None:
        """The front's figure: what Jupyter shows for a Front (drawn by :mod:`sraf.plot`, see :mod:`sraf.notebook`)."""
        return render("front", "png", self)

    def _repr_html_(self) -> str | None:
        """The front in the browser viewer, inline: its chart, each point opening its plan."""
        return render("front", "html", self)

    def to_dict(self) -> dict:
        """``{"points": [...], "horizon", "settings", "stats"}`` (``sraf front --json``)."""
        return {"points": [p.to_dict() for p in self.points], "horizon": self.horizon,
                "settings": self.settings.to_dict() | self.map_info, "stats": dict(self.stats)}


@dataclass(frozen=True)
class Row:
    """One candidate of a comparison: its settings and how it did (``error`` when it has no plan)."""

    formation: str
    robots: int
    rotation_step: int
    team: str
    path: str
    model: str
    objective: float
    log_objective: float
    team_survival: float
    log_team_survival: float
    expected_survivors: float
    steps: int | None
    layers: int | None
    error: str | None

    def to_dict(self) -> dict:
        """Plain data, JSON-ready (``-inf`` logs as the string ``"-inf"``, ``None`` where there is no plan)."""
        d = asdict(self)
        for k in ("log_objective", "log_team_survival"):
            d[k] = None if self.error else json_float(d[k])
        return d


@dataclass(frozen=True)
class Comparison:
    """Every candidate, best first: ``rows[i]`` and ``results[i]`` (``None`` where it has no plan)."""

    sort: str
    rows: tuple[Row, ...]
    results: tuple[PlanResult | None, ...]

    @property
    def best(self) -> PlanResult:
        """The best plan (raises :class:`NoPathError` when no candidate has one)."""
        if self.results[0] is None:
            raise NoPathError("no candidate has a path: " + "; ".join(
                f"{r.formation} rot {r.rotation_step}: {r.error}" for r in self.rows[:3]))
        return self.results[0]

    def _repr_png_(self):
        """The best plan's picture (Jupyter; drawn by :mod:`sraf.plot`, see :mod:`sraf.notebook`)."""
        return render("ranked", "png", self)

    def _repr_html_(self):
        """The table and the best plan's viewer (Jupyter)."""
        return render("ranked", "html", self)


@dataclass(frozen=True)
class Choice:
    """Formation choice: the best plan and the table of every candidate, best first."""

    best: PlanResult
    table: tuple[Row, ...]

    def _repr_png_(self):
        """The best plan's picture (Jupyter; drawn by :mod:`sraf.plot`, see :mod:`sraf.notebook`)."""
        return render("ranked", "png", self)

    def _repr_html_(self):
        """The table and the best plan's viewer (Jupyter)."""
        return render("ranked", "html", self)
