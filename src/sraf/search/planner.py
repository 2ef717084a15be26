"""``sraf.plan``: the optimal path (and formation) for a team crossing a threat map."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .. import budget
from ..errors import NoPathError, SettingsError
from ..model.formation import DEFAULT_FORMATION, Formation
from ..model.harm import Harm
from ..model.lattice import Lattice, build_lattice
from ..model.maps import Threat, ThreatMap, as_threat_map
from ..model.moves import EdgeWeights, NodeWeights, StencilWeights, move_model, team_log_value
from ..model.timeline import MapStack, as_map_stack, is_stack
from ..numbers import json_float
from ..settings import PlanSettings, parse_end
from . import compiling, tierule
from ._kernel import search_edges, search_nodes, search_nodes_costed, tie_arrays, trace_nodes
from ._stencilkernel import search_stencil

__all__ = ["PlanResult", "plan", "plan_harm", "run_plan", "evaluate_poses"]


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
    settings : dict
        The settings used (criteria, model, start, goal, ...): :meth:`PlanSettings.to_dict`
        plus the map's name and shape.
    stats : dict
        Search statistics: poses in the lattice, poses settled, seconds.
    step_log_survival : ndarray (steps, robots)
        Each robot's ``ln`` survivability at each step under the plan's move model: the
        poses visited (discrete, start included) or the moves made (continuous).  Read-only.
    threat_map : ThreatMap or None
        The map planned on (what Jupyter draws the plan on); not part of :meth:`to_dict`.
    threats : tuple of Threat
        The map's threat sources (positions, ranges, line of sight), kept apart from its
        harm grid; empty when there are none.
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
    settings: dict = field(compare=False)
    stats: dict = field(compare=False, default_factory=dict)
    step_log_survival: np.ndarray = field(compare=False, repr=False, default_factory=lambda: np.zeros((0, 0)))
    threat_map: ThreatMap | None = field(compare=False, repr=False, default=None)
    threats: tuple = field(compare=False, default=())
    shapes: tuple[int, ...] = ()
    library: tuple[Formation, ...] = ()
    #: over a map stack, the index of the map in force at each step (``()`` on a 2-D map): what
    #: animations and evaluators read at step ``n`` (see :func:`sraf.model.timeline.map_steps`)
    map_steps: tuple[int, ...] = field(compare=False, default=())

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

    def _repr_png_(self) -> bytes | None:
        """The plan's picture: what Jupyter shows for a PlanResult (plotting is imported only here)."""
        if self.threat_map is None:
            return None
        from ..plot.plans import plan_png
        return plan_png(self, self.threat_map)

    def _repr_html_(self) -> str | None:
        """The plan's browser viewer, inline (in an iframe, so that its page keeps its own ids and styles)."""
        if self.threat_map is None:
            return None
        from ..plot.viewer import inline_html, plan_html
        return inline_html(plan_html(self, self.threat_map))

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
            "settings": dict(self.settings),
            "step_log_survival": [[json_float(float(v)) for v in row] for row in self.step_log_survival],
            "threats": [t.to_dict() for t in self.threats],
            "stats": dict(self.stats),
        } | self._library_dict() | ({"map_steps": list(self.map_steps)} if self.map_steps else {})

    def _library_dict(self) -> dict:
        # only with a library of shapes: a fixed formation's --json keeps its bytes
        if not self.library:
            return {}
        return {"shapes": list(self.shapes),
                "reshape": [f.to_dict() | {"layers": {str(j): [list(o) for o in offs] for j, offs in f.layers.items()}}
                            for f in self.library]}


def _edge_mask(lat: Lattice, l: int, side: str) -> np.ndarray:
    """Anchors of layer ``l`` with at least one robot on the map edge ``side``."""
    h, w = lat.shape
    dr, dc = lat.offsets[l, :, 0], lat.offsets[l, :, 1]
    # robot i is on the edge when the anchor's row (or column) is the edge's minus its offset
    lines = {"bottom": h - 1 - dr, "top": -dr, "left": -dc, "right": w - 1 - dc}[side]
    size = h if side in ("bottom", "top") else w
    lines = lines[(lines >= 0) & (lines < size)]
    out = np.zeros(lat.shape, dtype=bool)
    if side in ("bottom", "top"):
        out[lines, :] = True
    else:
        out[:, lines] = True
    return out & lat.valid[l]


def _why_not_fit(lat: Lattice, tmap: ThreatMap, l: int, r: int, c: int) -> str:
    h, w = lat.shape
    for i, (dr, dc) in enumerate(lat.offsets[l]):
        rr, cc = r + int(dr), c + int(dc)
        if not (0 <= rr < h and 0 <= cc < w):
            return f"robot {i} would be at ({rr}, {cc}), off the {h}x{w} map"
        if not tmap.free[rr, cc]:
            return f"robot {i} would be on the obstacle at ({rr}, {cc})"
    return "the pose is invalid"


def _start_nodes(lat: Lattice, tmap: ThreatMap, spec) -> np.ndarray:
    h, w = lat.shape
    if isinstance(spec, str):
        mask = _edge_mask(lat, 0, spec)
        if not mask.any():
            raise SettingsError(f"start side {spec!r}: the formation (layer 0) fits nowhere along that edge")
        return np.flatnonzero(mask).astype(np.int64)
    r, c = spec
    if not lat.valid[0, r, c]:
        raise SettingsError(f"start ({r}, {c}) is invalid: {_why_not_fit(lat, tmap, 0, r, c)}")
    return np.array([r * w + c], dtype=np.int64)


def _goal_mask(lat: Lattice, tmap: ThreatMap, spec) -> np.ndarray:
    goal = np.zeros((lat.n_layers,) + lat.shape, dtype=bool)
    if isinstance(spec, str):
        for l in range(lat.n_layers):
            goal[l] = _edge_mask(lat, l, spec)
        if not goal.any():
            raise SettingsError(f"goal side {spec!r}: the formation fits nowhere along that edge")
    else:
        r, c = spec
        goal[:, r, c] = lat.valid[:, r, c]
        if not goal.any():
            raise SettingsError(f"goal ({r}, {c}) is invalid in every layer: {_why_not_fit(lat, tmap, 0, r, c)}")
    return goal.ravel()


def evaluate_poses(lat: Lattice, tmap: ThreatMap | Harm, poses, *, team: str, path: str, model: str) -> dict:
    """Re-evaluate a path of internal poses ``(l, r, c)`` from the map (or the :class:`Harm`) alone.

    Returns the log objective, log pts value, log team survival, log robot
    survivals, the per-step, per-robot logs and each robot's cell per pose.
    Raises ``ValueError`` if the path makes an illegal move.
    """
    moves = lat.path_moves(list(poses))
    cells = lat.cells(poses)
    mm = move_model(model)
    rows = mm.step_log_survival(tmap, cells)
    step = team_log_value(rows, team)
    if lat.costed_moves and moves:
        # a reshape move's team value is multiplied by e^-c (its row: the pose it enters, or the move)
        index = {id(m): k for k, m in enumerate(lat.moves)}
        step[int(mm.counts_start):] -= lat.move_cost[[index[id(m)] for m in moves]]
    return path_values(rows, step, path, cells)


def path_values(rows: np.ndarray, step: np.ndarray, path: str, cells: np.ndarray) -> dict:
    """A path's values from each robot's ``ln`` survival per step (``rows``) and the team's value per step (``step``).

    What :func:`evaluate_poses` returns (and the plans over time): the log objective under ``path``,
    the log ``pts`` value, the team's and each robot's log survival, the rows and the cells.
    """
    log_pts = float(step.sum())
    return {
        "log_objective": log_pts if path == "pts" or not len(step) else float(step.min()),
        "log_pts_value": log_pts,
        "log_team_survival": float(rows.sum()),
        "log_robot_survival": rows.sum(axis=0),
        "step_log_survival": rows,
        "cells": cells,
    }


def plan(
    harm,
    formation=DEFAULT_FORMATION,
    *,
    robots: int | None = None,
    start=PlanSettings.start,
    goal=PlanSettings.goal,
    team: str = PlanSettings.team,
    path: str = PlanSettings.path,
    model: str = PlanSettings.model,
    rotation_step: int | None = None,
    connectivity: int = PlanSettings.connectivity,
    spacing: int | None = None,
    sensing_range: float | None = None,
    obstacles=None,
    threats=None,
    shielding: float = PlanSettings.shielding,
    vulnerability=None,
    reshape=(),
    reshape_reach: int = PlanSettings.reshape_reach,
    reshape_cost: float = PlanSettings.reshape_cost,
    horizon: int | None = None,
    after: str = PlanSettings.after,
    wait: bool | None = None,
) -> PlanResult:
    """Plan the path of maximal survivability for a formation across a threat map.

    Parameters
    ----------
    harm : array_like (H, W) or ThreatMap
        Harm probabilities in ``[0, 1]``; row 0 is the top ("forward").
    formation : str, list of (int, int) or Formation
        ``column``, ``line``, ``wedge``, ``diamond``, ``"r,c;r,c;..."``, offsets, or a
        :class:`~sraf.model.formation.Formation` (planned with its own robots, spacing,
        sensing range and rotation step).
    robots : int
        Team size for a built-in formation (default 3).
    start : (r, c) or side
        Robot 0's cell in layer 0, or ``bottom``/``top``/``left``/``right``: any
        valid layer-0 pose with a robot on that edge.
    goal : (r, c) or side
        Robot 0's cell in any layer, or a side (any layer).
    team : {"tspr", "tsvi"}
        Team survivability: product over robots, or the most vulnerable robot.
    path : {"pts", "pmm"}
        Path survivability: product over the path, or its weakest step (ties
        broken by the best ``pts`` value).
    model : {"discrete", "continuous"}
        Discrete: each pose visited counts (start included).  Continuous: each
        robot's square body swept along its move (paper section IV-D).
    rotation_step : int
        0 for a rigid formation (the default for a name), or a divisor of 360 (90, 45, ...).
    connectivity : {4, 8}
        Translation moves.
    spacing, sensing_range : int, float
        Formation spacing (default 1) and the control graph's sensing range (default: spacing).
    obstacles : array_like of bool, optional
        Cells no robot may occupy or sweep across.
    threats : list of Threat, optional
        Threat sources on top of ``harm`` (then the background): each harms by its
        distance, and one with ``line_of_sight`` only where it sees past the obstacles
        (DESIGN.md section 5.1).
    shielding : float
        ``sigma`` in ``[0, 1]``: each teammate on the line from a line-of-sight threat to a
        robot multiplies that threat's harm by ``1 - sigma`` (discrete model only).
    vulnerability : list of float, optional
        One value ``>= 0`` per robot, multiplying every harm it meets (capped at 1);
        default 1 for every robot.
    reshape : list of str or offsets, optional
        A library of other shapes for as many robots (``["line", "wedge"]``, offset lists,
        Formations): the team starts in ``formation`` and may change into any kept layer of
        any of them (and back), rotating with ``rotation_step`` in each.  The optimum over
        the library is exact; ``res.shapes`` tells each pose's shape.
    reshape_reach : int
        How far (Chebyshev cells) each robot may move to its slot in a reshape move (>= 1).
    reshape_cost : float
        ``c >= 0``: each reshape move's team value is multiplied by ``e^-c``.
    horizon : int, optional
        Reach the goal by this step (DESIGN section 5.2); default: no horizon.
    after : {"hold", "cycle"}
        After a stack's last map: the last map holds, or the stack repeats.
    wait : bool, optional
        Waiting (staying at the pose for a step) allowed; default: on for a stack, off for a 2-D map.

    ``harm`` may also be a stack of maps, one per step: a ``(T, H, W)`` array, a list of maps
    or a :class:`~sraf.model.timeline.MapStack`; every move (and wait) takes one step and
    ``res.poses[n]`` is the pose at step ``n``.

    Returns
    -------
    PlanResult

    Raises
    ------
    MapError, FormationError, SettingsError
        Bad input, with a message saying what to fix.
    NoPathError
        No legal path joins the start and the goal.

    Examples
    --------
    >>> import numpy as np
    >>> harm = np.full((4, 3), 0.5)
    >>> harm[:, 1] = 0.1
    >>> res = plan(harm, "column", robots=2, start=(2, 1), goal="top")
    >>> [p[1:] for p in res.poses]
    [(2, 1), (1, 1), (0, 1)]
    >>> round(res.objective, 6) == round(0.9 ** 6, 6)
    True

    A sniper with line of sight ahead of a column: with full shielding only the front robot is in its sight.

    >>> from sraf.model.maps import Threat
    >>> sniper = Threat((-2, 1), 20.0, "step", p_harm=0.5, line_of_sight=True)
    >>> res = plan(np.zeros((6, 3)), "column", robots=3, start=(3, 1), goal=(0, 1), threats=[sniper], shielding=1.0)
    >>> res.robot_survival
    (0.0625, 1.0, 1.0)
    """
    tmap, settings = plan_harm(harm, formation, obstacles=obstacles, threats=threats, robots=robots, start=start,
                               goal=goal, team=team, path=path, model=model, rotation_step=rotation_step,
                               connectivity=connectivity, spacing=spacing, sensing_range=sensing_range,
                               shielding=shielding, vulnerability=vulnerability, reshape=reshape,
                               reshape_reach=reshape_reach, reshape_cost=reshape_cost, horizon=horizon, after=after,
                               wait=wait)
    return run_plan(tmap, settings)


def plan_harm(harm, formation, *, obstacles=None, threats=None, robots=None, spacing=None, sensing_range=None,
              rotation_step=None, start=PlanSettings.start, goal=PlanSettings.goal, **settings):
    """``(map or map stack, PlanSettings)`` from :func:`plan`'s arguments (shared with :func:`sraf.front`)."""
    if is_stack(harm):
        tmap = as_map_stack(harm, obstacles)
        if threats:
            tmap = MapStack(tuple(with_threats(m, threats) for m in tmap.maps), name=tmap.name)
    else:
        tmap = with_threats(as_threat_map(harm, obstacles), threats)
    start, goal = parse_end("start", start, tmap.shape), parse_end("goal", goal, tmap.shape)
    return tmap, PlanSettings.build(formation, robots=robots, spacing=spacing, sensing_range=sensing_range,
                                    rotation_step=rotation_step, start=start, goal=goal, **settings)


def with_threats(tmap: ThreatMap, threats) -> ThreatMap:
    """``tmap`` with the threat sources ``threats`` (a list of :class:`~sraf.model.maps.Threat`) added."""
    if not threats:
        return tmap
    threats = tuple(threats)
    for t in threats:
        if not isinstance(t, Threat):
            raise SettingsError(f"threats must be Threat values, got {t!r}")
    return tmap.with_threats(threats)


def run_plan(tmap: ThreatMap, settings: PlanSettings) -> PlanResult:
    """The optimal plan on ``tmap`` under ``settings`` (what :func:`plan` does once its arguments are parsed).

    ``tmap`` may be a :class:`~sraf.model.timeline.MapStack`: a stack, or settings with a horizon
    or waits, plan over time (:func:`sraf.search.timed.run_timed`); a 2-D map without them is
    planned here exactly as it always was.
    """
    if isinstance(tmap, MapStack) or settings.timed:
        from .timed import run_timed  # it builds on this module

        return run_timed(tmap, settings)
    t0 = time.perf_counter()
    start = parse_end("start", settings.start, tmap.shape)
    goal = parse_end("goal", settings.goal, tmap.shape)
    # equally safe paths (sraf.search.tierule) happen on every map: the least-travel tie-break always runs
    ties = True
    # what cannot fit is refused before any of it is allocated
    budget.check(tmap.shape, settings, ties=ties, threats=tmap.threats)
    harm = Harm.of(tmap, settings)
    try:
        # the first plan of a kind compiles its kernels: seconds that are not planning time
        with compiling.watch() as compile_weights:
            lat = build_lattice(tmap, settings.formation, settings.connectivity, settings.reshape,
                                settings.reshape_reach, settings.reshape_cost)
            src = _start_nodes(lat, tmap, start)
            goal_mask = _goal_mask(lat, tmap, goal)
            weights = move_model(settings.model).weights(lat, harm, settings.team)
        t_weights = time.perf_counter()
        with compiling.watch() as compile_search:
            node, pred, settled = _search(lat, weights, src, goal_mask, settings.path, ties)
    except MemoryError:
        # the estimate was short, or other processes took the memory meanwhile
        raise budget.out_of_memory(tmap.shape, settings) from None
    if node < 0:
        raise NoPathError(_no_path_reason(start, goal))
    poses_internal = _trace(pred, node, lat)
    t_search = time.perf_counter()

    ev = evaluate_poses(lat, harm, poses_internal, team=settings.team, path=settings.path, model=settings.model)
    stats = {
        "poses": int(lat.n_poses), "valid_poses": int(lat.valid.sum()), "moves_per_pose": len(lat.moves) // lat.n_layers,
        "settled": int(settled), "weights_dtype": np.dtype(weights.dtype).name,
        "seconds_weights": round(t_weights - t0 - compile_weights.seconds, 6),
        "seconds_search": round(t_search - t_weights - compile_search.seconds, 6),
        "seconds_total": round(time.perf_counter() - t0 - compile_weights.seconds - compile_search.seconds, 6),
        "seconds_compile": round(compile_weights.seconds + compile_search.seconds, 6),
    }
    return result_from(ev, lat, poses_internal, settings, stats,
                       settings=settings.to_dict() | {"map": tmap.name, "map_shape": list(tmap.shape)},
                       threat_map=tmap, threats=tmap.threats)


def result_from(ev: dict, lat: Lattice, poses_internal, plan_settings: PlanSettings, stats: dict, **more) -> PlanResult:
    """The :class:`PlanResult` of a path re-evaluated from its poses (``ev``: :func:`path_values`' dict).

    ``more`` are the fields that depend on the map (its settings entry, the map itself, its threats,
    over a stack the map of each step).
    """
    rows = ev["step_log_survival"]
    rows.setflags(write=False)
    return PlanResult(
        objective=math.exp(ev["log_objective"]),
        log_objective=ev["log_objective"],
        pts_value=math.exp(ev["log_pts_value"]),
        log_pts_value=ev["log_pts_value"],
        poses=tuple((lat.rotation[l], r, c) for l, r, c in poses_internal),
        cells=tuple(tuple(map(tuple, step)) for step in np.asarray(ev["cells"]).tolist()),
        team_survival=math.exp(ev["log_team_survival"]),
        log_team_survival=ev["log_team_survival"],
        robot_survival=tuple(math.exp(float(x)) for x in ev["log_robot_survival"]),
        formation=plan_settings.formation,
        stats=stats,
        step_log_survival=rows,
        shapes=tuple(lat.shape_of[l] for l, _, _ in poses_internal),
        library=plan_settings.reshape,
        **more,
    )


def _search(lat: Lattice, weights, src: np.ndarray, goal_mask: np.ndarray, path: str, ties: bool):
    """Run the kernel that fits the weights: ``(goal node or -1, predecessors, poses settled)``.

    ``pts`` is one search; ``pmm`` is a bottleneck search, then a ``pts`` search restricted
    to moves that keep to the bottleneck (the tie-break).  With ``ties`` (always, today),
    equally safe paths (:mod:`sraf.search.tierule`) are ranked by the robots' travel.
    """
    h, w = lat.shape
    dst, dr, dc = lat.move_arrays()
    pred = np.empty(lat.n_poses, dtype=budget.index_dtype(lat.n_poses))

    if isinstance(weights, NodeWeights):
        node_cost, legal = weights.node_cost, weights.legal
        goal_bit = legal.dtype.type(1) << legal.dtype.type(lat.moves_per_layer)
        legal[goal_mask] |= goal_bit

        def run(bottleneck, threshold):
            if weights.move_cost is not None:  # a library's costed reshape moves: labels kept, flags only read
                return _interruptible(search_nodes_costed, lat.n_poses, node_cost, legal, weights.move_cost, dst, dr,
                                      dc, lat.layer_start, h, w, src, node_cost[src], bottleneck, threshold, pred,
                                      lat.travel, _walked(lat, ties))
            flags = legal.copy() if path == "pmm" else legal  # the search marks nodes in place
            return _interruptible(search_nodes, lat.n_poses, node_cost, flags, dst, dr, dc, lat.layer_start, h, w, src,
                                  node_cost[src], bottleneck, threshold, pred, lat.travel,
                                  tie_arrays(lat.n_poses, pred.dtype) if ties else None)
    elif isinstance(weights, EdgeWeights):
        def run(bottleneck, threshold):
            return _interruptible(search_edges, lat.n_poses, weights.cost, dst, dr, dc, lat.layer_start, src, src_cost,
                                  goal_mask, bottleneck, threshold, pred, lat.travel, _walked(lat, ties))
        src_cost = np.zeros(len(src)) if weights.start_cost is None else weights.start_cost[src].astype(np.float64)
    elif isinstance(weights, StencilWeights):
        def run(bottleneck, threshold):
            return _interruptible(search_stencil, lat.n_poses, weights.base, weights.terms, weights.use_min,
                                  weights.dtype == np.float32, weights.move_cost, lat.pad, lat.valid_padded,
                                  lat.free_padded, lat.has_obstacles, lat.tables, lat.layer_start, src,
                                  np.zeros(len(src)), goal_mask, bottleneck, threshold, pred, lat.travel,
                                  _walked(lat, ties))
    else:
        raise TypeError(f"no search kernel for weights of type {type(weights).__name__}")

    if path == "pts":
        node, _, settled = run(False, np.inf)
        return node, pred, settled
    node, bottleneck, settled = run(True, np.inf)
    if node >= 0:
        # Equal weights can differ in the last bits when the same cells are summed in
        # another robot order (a column turned 180 degrees covers the same cells), so
        # "keeps to the bottleneck" is the tie rule's (in the weights' dtype).
        node, _, more = run(False, tierule.threshold(bottleneck, weights.dtype))
        settled += more
    return node, pred, settled


#: searches on fewer nodes than this run in the caller's thread (they end within milliseconds)
THREAD_ABOVE = 1 << 20


def _interruptible(kernel, n_nodes: int, *args):
    """Run a search kernel so that Ctrl-C stops it within a fraction of a second.

    Compiled code never sees signals, so a large search runs in a worker thread (the kernels
    release the GIL) while this thread waits; on KeyboardInterrupt it raises the kernel's stop
    flag, waits for it to return (it checks every few milliseconds) and re-raises.
    """
    stop = np.zeros(1, dtype=np.uint8)
    if n_nodes < THREAD_ABOVE:
        return kernel(*args, stop)
    box: dict = {}
    done = threading.Event()  # not Thread.join: a join interrupted by Ctrl-C may not wait again

    def work():
        try:
            box["out"] = kernel(*args, stop)
        except BaseException as exc:  # handed to the caller's thread below
            box["exc"] = exc
        finally:
            done.set()

    threading.Thread(target=work, name="sraf-search", daemon=True).start()
    try:
        while not done.wait(0.05):
            pass
    except KeyboardInterrupt:
        stop[0] = 1
        done.wait()
        raise
    if "exc" in box:
        raise box["exc"]
    return box["out"]


def _walked(lat: Lattice, ties: bool):
    """Each search's own travelled distances (only when there are ties to break)."""
    return np.zeros(lat.n_poses) if ties else None


def _trace(pred: np.ndarray, node: int, lat: Lattice) -> list[tuple[int, int, int]]:
    """The internal poses ``(l, r, c)`` of the path ending at ``node``, from its source."""
    h, w = lat.shape
    nodes = trace_nodes(pred, node)
    l, rem = np.divmod(nodes, h * w)
    r, c = np.divmod(rem, w)
    return list(zip(l.tolist(), r.tolist(), c.tolist()))


def _no_path_reason(start, goal) -> str:
    s = f"side {start!r}" if isinstance(start, str) else f"cell {tuple(start)}"
    g = f"side {goal!r}" if isinstance(goal, str) else f"cell {tuple(goal)}"
    return f"no path: the goal ({g}) is unreachable from the start ({s}); obstacles or the map's edges cut it off"
