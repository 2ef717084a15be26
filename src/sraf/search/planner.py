"""``sraf.plan``: the optimal path (and formation) for a team crossing a threat map."""

from __future__ import annotations

import math

import numpy as np

from .. import budget
from ..errors import NoPathError, SettingsError
from ..interrupt import in_worker, interruptible
from ..model.formation import DEFAULT_FORMATION
from ..model.harm import Harm
from ..model.lattice import Lattice
from ..model.maps import Threat, ThreatMap, as_threat_map
from ..model.moves import SearchKernels, Weights, move_model, team_log_value
from ..model.survival import path_values, step_log_survival
from ..model.timeline import MapStack, as_map_stack, is_stack
from ..results import PlanResult
from ..settings import PlanSettings, parse_end, parse_start
from ._kernel import search_edges, search_nodes, search_nodes_costed, tie_arrays, trace_nodes
from ._stencilkernel import search_stencil
from .pareto import needs_pareto, run_pareto
from .pipeline import Pipeline

__all__ = ["PlanResult", "plan", "plan_harm", "plan_map", "run_plan", "evaluate_poses"]


def evaluate_poses(lat: Lattice, tmap: ThreatMap | Harm, poses, *, team: str, path: str, model: str) -> dict:
    """Re-evaluate a path of internal poses ``(l, r, c)`` from the map (or the :class:`Harm`) alone.

    Returns the log objective, log pts value, log team survival, log robot
    survivals, the per-step, per-robot logs and each robot's cell per pose.
    Raises ``ValueError`` if the path makes an illegal move.
    """
    moves = lat.path_moves(list(poses))
    cells = lat.cells(poses)
    mm = move_model(model)
    rows = step_log_survival(tmap, cells, model)
    step = team_log_value(rows, team)
    if lat.costed_moves and moves:
        # a reshape move's team value is multiplied by e^-c (its row: the pose it enters, or the move)
        index = {id(m): k for k, m in enumerate(lat.moves)}
        step[int(mm.counts_start):] -= lat.move_cost[[index[id(m)] for m in moves]]
    return path_values(rows, step, path, cells)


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
    elevation=None,
    **settings,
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
    start : (r, c), side or pose
        Robot 0's cell in layer 0, or ``bottom``/``top``/``left``/``right``: any
        valid layer-0 pose with a robot on that edge; or a pose ``(j, r, c)`` as in
        ``res.poses`` (``(j, r, c, shape)`` with a library of shapes): exactly that pose.
    goal : (r, c) or side
        Robot 0's cell in any layer, or a side (any layer).
    team : {"tspr", "tsvi", "k_of_n"}
        Team survivability: product over robots, the most vulnerable robot, or at least ``k`` of
        the robots (``k_of_n``, with ``k``: an exact search over Pareto sets, :mod:`sraf.search.pareto`).
    path : {"pts", "pmm"}
        Path survivability: product over the path, or its weakest step (ties
        broken by the best ``pts`` value).
    model : {"discrete", "continuous"}
        Discrete: each pose visited counts (start included).  Continuous: each
        robot's square body swept along its move (paper section IV-D).
    rotation_step : int
        0 for a rigid formation (the default for a name), or a divisor of 360 (90, 45, ...).
    connectivity : {4, 8, 16}
        Translation moves: 4 (no diagonals), 8, or 16 (and the knight moves).
    spacing, sensing_range : int, float
        Formation spacing (default 1) and the control graph's sensing range (default: spacing).
    obstacles : array_like of bool, optional
        Cells no robot may occupy or sweep across.
    threats : list of Threat, optional
        Threat sources on top of ``harm`` (then the background): each harms by its
        distance, and one with ``line_of_sight`` only where it sees past the obstacles
        (docs/model.md section 5.1).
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
        Reach the goal by this step (docs/model.md section 5.2); default: no horizon.
    after : {"hold", "cycle"}
        After a stack's last map: the last map holds, or the stack repeats.
    wait : bool, optional
        Waiting (staying at the pose for a step) allowed; default: on for a stack, off for a 2-D map.
    **settings
        Any other planner setting, by its name (a field of :class:`~sraf.settings.PlanSettings`:
        :func:`sraf.settings.setting_specs` lists them); an unknown name is a TypeError.
    elevation : array_like (H, W), optional
        The ground in metres: line-of-sight threats see over it (docs/model.md section 6.2),
        the terrain as columns of constant height per cell; obstacles are infinitely high.
        Default: the map's own (``ThreatMap.elevation``), or none (section 5.1's line of sight).
    target_height : float
        Metres above its cell's ground at which a threat looks at a robot (default 0.5).
    k : int, optional
        With ``team="k_of_n"``: at least ``k`` of the ``n`` robots must survive (docs/model.md section 6.3).
    existence : {"per_cell", "per_threat"}
        ``per_threat``: each threat source exists once for the whole mission, with its ``p_exist``.
    tolerance : float
        ``eps >= 0`` for ``k_of_n`` / ``per_threat``: the plan's log objective is within ``eps`` of the optimum's.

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
    tmap, plan_settings = plan_harm(harm, formation, obstacles=obstacles, threats=threats, robots=robots, start=start,
                                    goal=goal, team=team, path=path, model=model, rotation_step=rotation_step,
                                    connectivity=connectivity, spacing=spacing, sensing_range=sensing_range,
                                    shielding=shielding, vulnerability=vulnerability, reshape=reshape,
                                    reshape_reach=reshape_reach, reshape_cost=reshape_cost, horizon=horizon,
                                    after=after, wait=wait, elevation=elevation, **settings)
    return run_plan(tmap, plan_settings)


def plan_harm(harm, formation, *, obstacles=None, threats=None, robots=None, spacing=None, sensing_range=None,
              rotation_step=None, start=PlanSettings.start, goal=PlanSettings.goal, elevation=None, **settings):
    """``(map or map stack, PlanSettings)`` from :func:`plan`'s arguments (shared with :func:`sraf.front`)."""
    tmap = plan_map(harm, obstacles, threats, elevation)
    start, goal = parse_start("start", start, tmap.shape), parse_end("goal", goal, tmap.shape)
    return tmap, PlanSettings.build(formation, robots=robots, spacing=spacing, sensing_range=sensing_range,
                                    rotation_step=rotation_step, start=start, goal=goal, **settings)


def plan_map(harm, obstacles=None, threats=None, elevation=None) -> ThreatMap | MapStack:
    """The map (or map stack) a plan reads from ``harm`` as :func:`plan` takes it, its obstacles, threat sources
    and elevation (on every map of a stack)."""
    if is_stack(harm):
        tmap = as_map_stack(harm, obstacles)
        if threats or elevation is not None:
            tmap = MapStack(tuple(with_threats(m, threats, elevation) for m in tmap.maps), name=tmap.name,
                            patrols=tmap.patrols)
        return tmap
    return with_threats(as_threat_map(harm, obstacles), threats, elevation)


def with_threats(tmap: ThreatMap, threats, elevation=None) -> ThreatMap:
    """``tmap`` with the threat sources ``threats`` (a list of :class:`~sraf.model.maps.Threat`) added, and its
    ``elevation`` (when given)."""
    if elevation is not None:
        tmap = tmap.with_elevation(elevation)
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
    if needs_pareto(settings):  # k_of_n, per_threat: objectives that do not decompose (docs/model.md section 6.3)
        if isinstance(tmap, MapStack) or settings.timed:
            raise SettingsError(f"team {settings.team} with existence {settings.existence} plans on a 2-D map "
                                "without a horizon or waits (map stacks and time are not supported with it yet)")
        return run_pareto(Pipeline(tmap, settings), tmap, settings)
    if isinstance(tmap, MapStack) or settings.timed:
        from .timed import run_timed  # it builds on this module

        return run_timed(tmap, settings)
    pipe = Pipeline(tmap, settings)
    ties = pipe.ties
    # what cannot fit is refused before any of it is allocated
    budget.check(tmap.shape, settings, ties=ties, threats=tmap.threats)
    harm = pipe.harm()
    try:
        # the first plan of a kind compiles its kernels: seconds that are not planning time (the phases')
        with pipe.phase("weights"):
            def setup():  # seconds of compiled loops on a large map: in a worker, so that Ctrl-C is prompt
                lat = pipe.lattice
                src, goal_mask = pipe.ends()
                return lat, src, goal_mask, pipe.move.weights(lat, harm, settings.team)
            lat, src, goal_mask, weights = in_worker(setup, work=len(settings.formation.order) * tmap.harm.size)
        with pipe.phase("search"):
            node, pred, settled = _search(pipe, weights, src, goal_mask, ties)
            if node < 0:
                raise NoPathError(pipe.no_path())
            poses_internal = _trace(pred, node, lat)
    except MemoryError:
        # the estimate was short, or other processes took the memory meanwhile
        raise budget.out_of_memory(tmap.shape, settings) from None

    ev = evaluate_poses(lat, harm, poses_internal, team=settings.team, path=settings.path, model=settings.model)
    stats = pipe.stats(settled, weights.dtype)
    res = result_from(ev, lat, poses_internal, settings, stats,
                      map_info={"map": tmap.name, "map_shape": list(tmap.shape)},
                      threat_map=tmap, threats=tmap.threats + tmap.merged_threats, harm=harm)
    pipe.close(stats)  # the result holds this dict: its totals are the whole plan's
    return res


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
        settings=plan_settings,
        stats=stats,
        step_log_survival=rows,
        shapes=tuple(lat.shape_of[l] for l, _, _ in poses_internal),
        library=plan_settings.reshape,
        **more,
    )


#: the compiled searches the kinds of weights run on (:meth:`sraf.model.moves.Weights.search`)
KERNELS = SearchKernels(nodes=search_nodes, nodes_costed=search_nodes_costed, edges=search_edges,
                        stencil=search_stencil, tie_arrays=tie_arrays)


def _search(pipe: Pipeline, weights: Weights, src: np.ndarray, goal_mask: np.ndarray, ties: bool):
    """Run the kernel of the weights' kind: ``(goal node or -1, predecessors, poses settled)``.

    ``pts`` is one search; ``pmm`` is a bottleneck search, then a ``pts`` search restricted
    to moves that keep to the bottleneck (the tie-break).  With ``ties`` (always, today),
    equally safe paths (:mod:`sraf.search.tierule`) are ranked by the robots' travel.
    """
    lat = pipe.lattice
    pred = np.empty(lat.n_poses, dtype=budget.index_dtype(lat.n_poses))
    one_pass = weights.search(KERNELS, lat, src, goal_mask, pred, ties, pipe.path.bottleneck)

    def run(bottleneck, threshold):
        kernel, args = one_pass(bottleneck, threshold)
        return interruptible(kernel, lat.n_poses, *args)

    node, settled = pipe.two_pass(run, weights.dtype)
    return node, pred, settled


def _trace(pred: np.ndarray, node: int, lat: Lattice) -> list[tuple[int, int, int]]:
    """The internal poses ``(l, r, c)`` of the path ending at ``node``, from its source."""
    h, w = lat.shape
    nodes = trace_nodes(pred, node)
    l, rem = np.divmod(nodes, h * w)
    r, c = np.divmod(rem, w)
    return list(zip(l.tolist(), r.tolist(), c.tolist()))
