"""Missions (docs/model.md section 6.4): a team that senses the world on its way and replans.

The team knows a *belief* of the map: at first the ``prior`` (by default the truth's obstacles,
harm 0 everywhere and no threat sources).  At the start and after every step each robot observes
every cell whose centre is within the sensing radius (Euclidean, in cells) of its own and that it
sees past the obstacles (section 5.1's rule, :func:`sraf.model.sight.visible`: the segment from
the cell's centre to the robot's runs through the open interior of no obstacle cell other than
the cell itself, so a wall's own face is seen).  An observed cell's belief harm becomes the
truth's harm grid there, and every threat source of the truth standing in an observed cell
(its position in the cell's closed square) joins the belief's threat sources.

The team plans on the belief from its current pose (any layer or shape) to the goal with the
mission's settings, at step 0 and then when the belief changed (``replan="on_change"``), every
step (``"every_step"``) or never again (``"never"``); it executes one pose per step of the
current plan until it reaches the goal.  Every plan is :func:`sraf.search.planner.run_plan` on
the belief from that pose, so it is exactly what :func:`sraf.plan` returns there.  What was
executed is scored on the truth by the one path evaluator (:mod:`sraf.model.survival`).

A replan is a fresh search, unless the rest of the current plan is provably still optimal: with
``pts`` (whose value adds up step by step, so the rest of an optimal path is optimal from where the
team is) and no time-expanded search, when no cell's believed harm went down since the plan was
last shown optimal (new threat sources and higher harms only make paths worse) and the rest of the
plan's per-robot values on the new belief are exactly those on the old one, no path can beat it:
the replan keeps it (``MissionPlan.kept``), at the cost of evaluating one path.  Its objective is
then exactly the optimum on the belief; a fresh search would return the same value, perhaps by
another path of equal value.  ``pmm`` always searches afresh.

With the continuous model, ``pts`` and no time-expanded search, a plan from a pose is
:class:`sraf.search.incremental.BackwardSearch`'s: one search from the goal, kept for the whole
mission and repaired where the belief's harm changed (exact: the same optimum as ``run_plan``,
re-evaluated by the one path evaluator; among paths within the tie rule's slack of each other
it may pick another, see that module).  ``stats["backward"]`` counts its fresh searches, repairs
and lookups and the bytes it keeps.  ``reuse=False``: every plan is a fresh ``run_plan``.

A start on a side of the map is several poses: the team's first plan, on the prior, picks the
pose it starts in; it senses there and, if that changed the belief, plans again at step 0.  The
step-0 plan (``first_plan_survival``) is the last plan made at step 0.  The belief's obstacles
are always the truth's (sensing finds threats, not walls).  A horizon counts from step 0: a
replan at step ``n`` must arrive within ``horizon - n`` more steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

from .errors import SettingsError
from .model.formation import DEFAULT_FORMATION
from .model.harm import Harm
from .model.maps import ThreatMap, as_threat_map
from .model.sight import visible
from .model.timeline import MapStack, is_stack
from .numbers import json_float
from .results import PlanResult
from .search.incremental import BackwardSearch, supported
from .search.pareto import evaluate_objective, needs_pareto
from .search.pipeline import Pipeline
from .search.planner import evaluate_poses, plan_harm, run_plan
from .settings import REPLANS, PlanSettings, parse_replan, parse_sensing_radius

__all__ = ["mission", "run_mission", "MissionResult", "MissionPlan", "Sensed", "REPLANS", "parse_sensing_radius",
           "parse_replan", "observed_cells"]

# ----------------------------------------------------------------------------- sensing


@njit(cache=True, nogil=True)
def _observe(robots, radius, obstacles, has_obstacles, seen):
    """Mark in ``seen`` every cell within ``radius`` of a robot's cell that sees it past the obstacles."""
    h, w = seen.shape
    reach = int(math.floor(min(radius, float(h + w))))
    for k in range(robots.shape[0]):
        a, b = robots[k, 0], robots[k, 1]
        for r in range(max(0, a - reach), min(h, a + reach + 1)):
            for c in range(max(0, b - reach), min(w, b + reach + 1)):
                if seen[r, c] or math.hypot(r - a, c - b) > radius:
                    continue
                # from the cell's centre to the robot's: cells containing the cell's centre (itself) never block
                if has_obstacles and not visible(float(r), float(c), float(a), float(b), obstacles):
                    continue
                seen[r, c] = True


def observed_cells(robot_cells, radius: float, obstacles, shape) -> np.ndarray:
    """``(H, W)`` mask of the cells the robots on ``robot_cells`` (``(k, 2)``) observe (see the module docstring)."""
    seen = np.zeros(shape, dtype=np.bool_)
    obs = np.zeros(shape, dtype=np.bool_) if obstacles is None else np.ascontiguousarray(obstacles, dtype=np.bool_)
    _observe(np.ascontiguousarray(robot_cells, dtype=np.int64).reshape(-1, 2), float(radius), obs,
             bool(obs.any()), seen)
    return seen


def _cells_holding(position, shape) -> list[tuple[int, int]]:
    """The map's cells whose closed square holds ``position`` (two or four on an edge or a corner; none off the map)."""
    h, w = shape
    pr, pc = position
    rows = sorted({math.floor(pr + 0.5), math.ceil(pr - 0.5)})
    cols = sorted({math.floor(pc + 0.5), math.ceil(pc - 0.5)})
    return [(r, c) for r in rows for c in cols if 0 <= r < h and 0 <= c < w]


# ----------------------------------------------------------------------------- the result


@dataclass(frozen=True)
class MissionPlan:
    """One plan of a mission: made at ``step`` from the pose the team was in, on the belief of that step."""

    step: int
    poses: tuple  # from the current pose to the goal, as PlanResult.poses
    objective: float  # on the belief
    log_objective: float
    seconds: float
    shapes: tuple = ()  # the shape of each pose (all 0 without a library)
    library: bool = False  # the team has a library of shapes (then to_dict holds the shapes)
    #: the rest of the plan before, kept: the belief's change could not make any path better than it
    kept: bool = False

    def to_dict(self) -> dict:
        out = {"step": self.step, "poses": [list(p) for p in self.poses], "objective": self.objective,
               "log_objective": json_float(self.log_objective), "seconds": self.seconds, "kept": self.kept}
        return out | ({"shapes": list(self.shapes)} if self.library else {})


@dataclass(frozen=True)
class Sensed:
    """What the team observed at one step: the cells, and the truth's threat sources that joined the belief."""

    cells: tuple[tuple[int, int], ...]
    threats: tuple[int, ...]

    def to_dict(self) -> dict:
        return {"cells": [list(c) for c in self.cells], "threats": list(self.threats)}


@dataclass(frozen=True)
class MissionResult:
    """What a mission did (docs/model.md section 6.4); ``to_dict`` is its ``--json``.

    ``poses``, ``cells`` (and ``shapes``): executed, one per step.  ``plans``: one per (re)plan.
    ``sensed``: one per step from 0.  ``team_survival`` / ``robot_survival``: of what was executed,
    under the truth; ``objective`` its value under the mission's criteria.  ``omniscient_*``: the
    plan made on the truth; ``first_plan_*``: the step-0 plan executed unrevised, under the truth.
    """

    poses: tuple
    cells: tuple
    shapes: tuple
    plans: tuple[MissionPlan, ...]
    sensed: tuple[Sensed, ...]
    team_survival: float
    log_team_survival: float
    robot_survival: tuple[float, ...]
    objective: float
    log_objective: float
    omniscient_survival: float
    omniscient_objective: float
    first_plan_survival: float
    first_plan_objective: float
    settings: PlanSettings
    sensing_radius: float
    replan: str
    stats: dict = field(default_factory=dict)
    omniscient: PlanResult | None = field(default=None, repr=False, compare=False)

    @property
    def steps(self) -> int:
        """Moves executed."""
        return len(self.poses) - 1

    @property
    def replans(self) -> int:
        """Plans made after the step-0 plan."""
        return sum(1 for p in self.plans if p.step > 0)

    def to_dict(self) -> dict:
        out = {
            "poses": [list(p) for p in self.poses],
            "cells": [[list(c) for c in step] for step in self.cells],
            "plans": [p.to_dict() for p in self.plans],
            "sensed": [s.to_dict() for s in self.sensed],
            "team_survival": self.team_survival,
            "log_team_survival": json_float(self.log_team_survival),
            "robot_survival": list(self.robot_survival),
            "objective": self.objective,
            "log_objective": json_float(self.log_objective),
            "omniscient_survival": self.omniscient_survival,
            "omniscient_objective": self.omniscient_objective,
            "first_plan_survival": self.first_plan_survival,
            "first_plan_objective": self.first_plan_objective,
            "settings": self.settings.to_dict() | {"sensing_radius": json_float(self.sensing_radius),
                                                   "replan": self.replan},
            "stats": dict(self.stats),
        }
        return out | ({"shapes": list(self.shapes)} if self.settings.reshape else {})


# ----------------------------------------------------------------------------- running one


def mission(truth, formation=DEFAULT_FORMATION, *, sensing_radius, prior=None, replan: str = "on_change",
            reuse: bool = True, obstacles=None, threats=None, robots=None, spacing=None, sensing_range=None, rotation_step=None,
            start=PlanSettings.start, goal=PlanSettings.goal, **settings) -> MissionResult:
    """Run a team through ``truth`` that it knows only as ``prior`` and what it senses (docs/model.md section 6.4).

    ``truth``, ``formation``, ``obstacles``, ``threats`` and every other setting are what
    :func:`sraf.plan` takes (a map stack is refused for now).  ``prior`` is a harm grid or a
    :class:`~sraf.model.maps.ThreatMap` of the truth's shape (its threat sources are believed
    from the start); default: harm 0 and no threat sources.  ``sensing_radius`` (cells, >= 0)
    is how far each robot observes; ``replan`` is ``"on_change"``, ``"every_step"`` or ``"never"``.
    ``reuse=False`` makes every replan a fresh search (the values are the same; a tie may pick
    another path of equal value).

    >>> import numpy as np
    >>> from sraf.model.maps import Threat
    >>> guard = Threat((3, 2), 1.5, "step", p_harm=0.9)  # hidden until a robot comes within 3 cells
    >>> m = mission(np.zeros((8, 5)), "column", robots=1, start=(7, 2), goal=(0, 2), threats=[guard],
    ...             sensing_radius=3)
    >>> m.poses[0], m.poses[-1], m.replans, [n for n, s in enumerate(m.sensed) if s.threats]
    ((0, 7, 2), (0, 0, 2), 1, [1])
    >>> m.team_survival == m.omniscient_survival == 1.0 > m.first_plan_survival
    True
    """
    if is_stack(truth):
        raise SettingsError("mission: the truth is a stack of maps; missions run on one 2-D map for now")
    tmap, plan_settings = plan_harm(truth, formation, obstacles=obstacles, threats=threats, robots=robots,
                                    spacing=spacing, sensing_range=sensing_range, rotation_step=rotation_step,
                                    start=start, goal=goal, **settings)
    return run_mission(tmap, plan_settings, prior=prior, sensing_radius=sensing_radius, replan=replan, reuse=reuse)


def _prior_map(prior, truth: ThreatMap) -> ThreatMap:
    """The belief at the start: ``prior`` checked against the truth, with the truth's obstacles."""
    if prior is None:
        return ThreatMap(np.zeros(truth.shape), truth.obstacles, truth.resolution, truth.origin, name="belief")
    if is_stack(prior) or isinstance(prior, MapStack):
        raise SettingsError("prior: a stack of maps; a mission's prior is one 2-D map")
    p = as_threat_map(prior)
    if p.shape != truth.shape:
        raise SettingsError(f"prior: its shape {p.shape[0]}x{p.shape[1]} differs from the truth's "
                            f"{truth.shape[0]}x{truth.shape[1]}")
    if p.obstacles is not None and p.obstacles.any() and not np.array_equal(p.obstacles, ~truth.free):
        r, c = np.argwhere(p.obstacles != ~truth.free)[0]
        raise SettingsError(f"prior: its obstacles differ from the truth's at ({r}, {c}); the belief keeps the "
                            "truth's obstacles (sensing finds threats, not walls): give the prior none or the same")
    return ThreatMap(p.harm, truth.obstacles, truth.resolution, truth.origin, name="belief", threats=p.threats)


class _Belief:
    """The team's belief: a harm grid and threat sources, updated by what the robots observe."""

    def __init__(self, prior: ThreatMap, truth: ThreatMap, radius: float):
        self.truth, self.radius = truth, radius
        self.harm = np.array(prior.harm, dtype=np.float64)
        self.threats = list(prior.threats)
        self.known = [t in self.threats for t in truth.threats]  # a prior may already hold a truth's source
        #: some cell's harm went down since this was last reset (a path elsewhere may have become better)
        self.lowered = False
        self._map: ThreatMap | None = prior

    def sense(self, robot_cells) -> tuple[Sensed, bool]:
        """Observe from the robots' cells: what was sensed, and whether the belief changed."""
        t = self.truth
        seen = observed_cells(robot_cells, self.radius, t.obstacles, t.shape)
        changed = bool((self.harm[seen] != t.harm[seen]).any())
        if changed:
            self.lowered |= bool((t.harm[seen] < self.harm[seen]).any())
            self.harm[seen] = t.harm[seen]
        joined = []
        for i, th in enumerate(t.threats):
            if not self.known[i] and any(seen[cell] for cell in _cells_holding(th.position, t.shape)):
                self.known[i] = True
                self.threats.append(th)
                joined.append(i)
        if changed or joined:
            self._map = None
        cells = tuple((int(r), int(c)) for r, c in np.argwhere(seen).tolist())
        return Sensed(cells, tuple(joined)), changed or bool(joined)

    @property
    def map(self) -> ThreatMap:
        if self._map is None:
            t = self.truth
            self._map = ThreatMap(self.harm.copy(), t.obstacles, t.resolution, t.origin, name="belief",
                                  threats=tuple(self.threats))
        return self._map


class _Route(NamedTuple):
    """The plan the team follows: its poses and the shape of each."""

    poses: tuple
    shapes: tuple


def run_mission(truth: ThreatMap, settings: PlanSettings, *, prior=None, sensing_radius, replan: str = "on_change",
                reuse: bool = True) -> MissionResult:
    """:func:`mission` once its arguments are parsed: ``truth`` a :class:`ThreatMap`, ``settings`` a :class:`PlanSettings`.

    ``reuse``: a replan keeps the rest of the current plan where that is provably still optimal
    (see the module docstring); ``False``: every replan is a fresh search.
    """
    if isinstance(truth, MapStack):
        raise SettingsError("mission: the truth is a stack of maps; missions run on one 2-D map for now")
    radius = parse_sensing_radius("sensing_radius", sensing_radius)
    policy = parse_replan("replan", replan)
    belief = _Belief(_prior_map(prior, truth), truth, radius)
    pipe = Pipeline(truth, settings)
    lat = pipe.lattice
    layer_of = {(lat.rotation[l], lat.shape_of[l]): l for l in range(lat.n_layers)}
    library = bool(settings.reshape)
    t_start = time.perf_counter()

    plans: list[MissionPlan] = []
    # a replan may keep the rest of the current route where the belief's change provably cannot beat it
    # (see _keeps); validated: the belief's harm the current route was last shown optimal on
    # (the rest of an optimal path is optimal from where it stands only for objectives that decompose)
    keeping = reuse and not pipe.path.bottleneck and not settings.timed and not needs_pareto(settings)
    validated: Harm | None = None
    # a plan from a pose: the backward search from the goal, repaired where the belief changed (search.incremental)
    backward = BackwardSearch(lat, settings, pipe.ends()[1]) if reuse and supported(settings, pipe) else None

    def plan_from(step: int, pose) -> _Route:
        nonlocal validated
        s = settings
        if pose is not None:
            s = s.replace(start=pose)
        if s.horizon is not None and step:
            s = s.replace(horizon=max(0, s.horizon - step))
        if not belief.map.threats and s.existence != PlanSettings.existence:
            s = s.replace(existence=PlanSettings.existence)  # no source believed yet: nothing exists once
        t0 = time.perf_counter()
        found = None if backward is None or pose is None else backward.plan(Harm.of(belief.map, settings),
                                                                            internal(pose))
        if found is not None:
            poses, shapes, log_objective = found
            plans.append(MissionPlan(step, poses, math.exp(log_objective), log_objective,
                                     round(time.perf_counter() - t0, 6), shapes, library))
        else:
            res = run_plan(belief.map, s)
            seconds = res.stats.get("seconds_total", time.perf_counter() - t0)
            # not the PlanResult itself: it holds the belief's map and harm, megabytes a plan on a large map
            plans.append(MissionPlan(step, res.poses, res.objective, res.log_objective, seconds, res.shapes, library))
            poses, shapes = res.poses, res.shapes
        if keeping:
            validated, belief.lowered = Harm.of(belief.map, settings), False
        return _Route(poses, shapes)

    def kept(step: int, route: _Route, index: int) -> _Route | None:
        """The rest of ``route`` from ``index`` when it is still optimal on the belief (then recorded as the plan)."""
        nonlocal validated
        if validated is None or belief.lowered:
            return None
        t0 = time.perf_counter()
        rest = _Route(route.poses[index:], route.shapes[index:])
        moves = [internal(tuple(p) + ((k,) if library else ())) for p, k in zip(rest.poses, rest.shapes)]
        now = validated if belief.map is validated.tmap else Harm.of(belief.map, settings)
        ev = evaluate_poses(lat, now, moves, team=settings.team, path=settings.path, model=settings.model)
        if now is not validated:
            before = evaluate_poses(lat, validated, moves, team=settings.team, path=settings.path, model=settings.model)
            if not np.array_equal(ev["step_log_survival"], before["step_log_survival"]):
                return None
        validated, belief.lowered = now, False
        plans.append(MissionPlan(step, rest.poses, math.exp(ev["log_objective"]), ev["log_objective"],
                                 round(time.perf_counter() - t0, 6), rest.shapes, library, kept=True))
        return rest

    def pose_spec(route: _Route, n: int):
        return tuple(route.poses[n]) + ((route.shapes[n],) if library else ())

    def internal(pose) -> tuple[int, int, int]:
        return layer_of[(pose[0], pose[3] if library else 0)], pose[1], pose[2]

    def robots_at(pose) -> np.ndarray:
        return lat.cells([internal(pose)])[0]

    start = pipe.start
    current: _Route | None = None
    if isinstance(start, str):  # the first plan picks the pose the team starts in
        current = plan_from(0, None)
        here = pose_spec(current, 0)
    else:
        here = tuple(start) if len(start) > 2 else (0, int(start[0]), int(start[1]))
        if library and len(here) == 3:
            here += (0,)
        pipe.ends()  # an invalid start is refused before anything is sensed
    executed = [here]
    sensed = []
    seen, changed = belief.sense(robots_at(here))
    sensed.append(seen)
    if current is None or changed:
        current = plan_from(0, here)
    first = current
    index = 0  # where the team is along the current plan
    step = 0
    while index < len(current.poses) - 1:
        index += 1
        step += 1
        here = pose_spec(current, index)
        executed.append(here)
        seen, changed = belief.sense(robots_at(here))
        sensed.append(seen)
        if index == len(current.poses) - 1:
            break  # arrived
        if policy == "every_step" or (policy == "on_change" and changed):
            current, index = kept(step, current, index) or plan_from(step, here), 0

    path = [internal(p) for p in executed]
    ev = _evaluate(pipe, lat, path)
    omniscient = run_plan(truth, settings)
    first_internal = [(layer_of[(p[0], s)], p[1], p[2]) for p, s in zip(first.poses, first.shapes)]
    ev_first = _evaluate(pipe, lat, first_internal)
    stats = {"plans": len(plans), "replans": sum(1 for p in plans if p.step > 0),
             "seconds_planning": round(sum(p.seconds for p in plans), 6),
             "seconds_total": round(time.perf_counter() - t_start, 6)}
    if backward is not None:
        stats["backward"] = dict(backward.counts) | {"bytes": backward.nbytes}
    return MissionResult(
        poses=tuple((p[0], p[1], p[2]) for p in executed),
        cells=tuple(tuple(map(tuple, step)) for step in lat.cells(path).tolist()),
        shapes=tuple(lat.shape_of[l] for l, _, _ in path),
        plans=tuple(plans), sensed=tuple(sensed),
        team_survival=math.exp(ev["log_team_survival"]), log_team_survival=ev["log_team_survival"],
        robot_survival=tuple(math.exp(float(x)) for x in ev["log_robot_survival"]),
        objective=math.exp(ev["log_objective"]), log_objective=ev["log_objective"],
        omniscient_survival=omniscient.team_survival, omniscient_objective=omniscient.objective,
        first_plan_survival=math.exp(ev_first["log_team_survival"]),
        first_plan_objective=math.exp(ev_first["log_objective"]),
        settings=settings, sensing_radius=radius, replan=policy, stats=stats, omniscient=omniscient)


def _evaluate(pipe: Pipeline, lat, internal) -> dict:
    """A path of internal poses under the truth: the planners' own re-evaluation (over time when it may wait)."""
    s = pipe.settings
    if s.timed:
        from .search.timed import evaluate_timed

        stack = MapStack((pipe.tmap,), name=pipe.tmap.name)
        return evaluate_timed(lat, stack, internal, team=s.team, path=s.path, model=s.model, after=s.after,
                              wait=bool(s.wait), shielding=s.shielding, vulnerability=s.vulnerability,
                              harms=pipe.harm)
    if needs_pareto(s):  # k_of_n, per_threat: the objective over the whole path (docs/model.md section 6.3)
        return evaluate_objective(pipe, internal)
    return evaluate_poses(lat, pipe.harm(), internal, team=s.team, path=s.path, model=s.model)
