"""Plans over time: map stacks, waiting, a horizon (docs/model.md section 5.2), and the survival / arrival-time front (5.3).

:func:`run_timed` is what :func:`sraf.run_plan` runs for a :class:`~sraf.model.timeline.MapStack`
or for settings with a horizon or waits.  The search runs over the time-expanded lattice
(nodes = time state x pose, never listed): :func:`~sraf.search._timekernel.search_time` without a
horizon (the unbounded optimum over the finite states ``(min(n, T - 1), pose)`` or
``(n mod T, pose)``), :func:`~sraf.search._timekernel.sweep_time` with one (a pass by step,
which also yields every point of :func:`front`).  Every returned path is re-evaluated from its
poses and the maps of its steps (:func:`evaluate_timed`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .. import budget
from ..errors import NoPathError, SettingsError
from ..interrupt import in_worker, interruptible
from ..model.criteria import path_criterion
from ..model.formation import DEFAULT_FORMATION
from ..model.lattice import Lattice
from ..model.moves import move_model, team_log_value
from ..model.survival import path_values, stack_step_log_survival
from ..model.timeline import MapStack, as_map_stack, map_steps
from ..results import Front, FrontPoint, PlanResult
from ..settings import PlanSettings
from . import tierule
from ._timekernel import SOURCE, WAIT, search_time, steps_to_goal, sweep_time
from .pipeline import Pipeline, no_path_reason
from .planner import result_from

__all__ = ["run_timed", "evaluate_timed", "stack_step_log_survival", "front", "run_front", "Front",
           "FrontPoint", "TimeWeights"]

#: a front point must beat the previous one by more than this many ulps of its -ln value: the same
#: cells summed in another order differ in the last bits, which is no improvement (the tie rule's)
FRONT_ULPS = tierule.ULPS


@dataclass(frozen=True, eq=False)
class TimeWeights:
    """A stack's weights for the time-expanded kernels (see :mod:`sraf.search._timekernel`).

    ``node_cost[m, v]``: the discrete cost of occupying pose ``v`` under map ``m`` (a move's or a
    wait's weight), or the continuous cost of waiting there; ``edge_cost[m, v * P + q]``: the
    continuous weight of the ``q``-th move of ``v``'s layer leaving under map ``m`` (a (1, 1)
    dummy for the discrete model); ``flags[v]``: bit ``q`` set when that move is legal (static:
    obstacles do not move).
    """

    node_cost: np.ndarray
    edge_cost: np.ndarray
    edges: bool
    flags: np.ndarray
    #: each move type's own cost added to the pose it enters (node weights with a library's reshape
    #: cost; edge weights carry theirs): zeros without
    move_cost: np.ndarray

    @property
    def dtype(self) -> np.dtype:
        return self.edge_cost.dtype if self.edges else self.node_cost.dtype


def _flag_dtype(moves_per_layer: int) -> np.dtype:
    # as the discrete model's flags: a bit per move of a layer, two to spare
    if moves_per_layer + 2 > 64:
        raise SettingsError(f"the formation has {moves_per_layer} moves per layer; plans over time support at most 62")
    return np.dtype(np.uint32 if moves_per_layer + 2 <= 32 else np.uint64)


def time_weights(lat: Lattice, stack: MapStack, settings: PlanSettings, pipe: Pipeline | None = None) -> TimeWeights:
    """The weights of every map of ``stack`` for the time-expanded search (each map's harm from ``pipe``, built once)."""
    pipe = Pipeline(stack, settings) if pipe is None else pipe
    mm = pipe.move
    per = [mm.weights(lat, pipe.harm(i), settings.team, stored=True) for i in range(stack.steps)]

    def waits():  # each map's weights of waiting, read by edge weights only
        return np.stack([mm.wait_weights(lat, pipe.harm(i), settings.team) for i in range(stack.steps)])

    node, edge, edges, flags, move_cost = per[0].time_stack(per, waits, _flag_dtype(lat.moves_per_layer))
    move_cost = np.zeros(len(lat.moves)) if move_cost is None else np.asarray(move_cost, dtype=np.float64)
    return TimeWeights(node, edge, edges, flags, move_cost)


def check_time_budget(shape: tuple[int, int], n_maps: int, settings: PlanSettings, time_states: int,
                      sweep: bool) -> None:
    """Refuse, before anything is allocated, a plan over ``n_maps`` maps whose time dimension cannot fit in memory.

    ``time_states`` are the search's time states (the horizon + 1 with one, else the maps);
    ``sweep``: with a horizon (the pass by step).  Sweeps call it for each of their runs up front.
    """
    est = budget.estimate(shape, settings, stored=True)  # the time-expanded search reads stored weights
    t = int(n_maps)
    poses = est.poses
    time_states = budget.binding_states(time_states, t, poses) if sweep else time_states
    weights = (est.parts["weights"] + poses * move_model(settings.model).time_bytes_per_pose) * t
    # the search over the stack's time states: labels, travel, steps, state and predecessor per node, the heap
    idx = budget.index_dtype(t * poses).itemsize
    search = t * poses * (8 + 8 + 8 + 1 + idx) + t * poses // 4 * (24 + idx)
    if sweep:  # then, if the horizon binds, a move code per pose and step, and two steps of labels
        search = max(search, time_states * poses * 2 + poses * 2 * (8 + 8 + 1))
    need = est.parts["lattice"] + est.parts["move table"] + weights + search
    h, w = shape
    budget.check_memory(
        "the plan over time", f"({est.layers} layers x {h} x {w} poses x {time_states} time states, {t} maps) needs",
        need, "use a shorter horizon, fewer maps, a smaller map or fewer rotation layers")


def _time_states(t: int, after: str) -> tuple[np.ndarray, np.ndarray]:
    """``(nxt, mp)`` of the finite time states without a horizon: ``min(n, T - 1)`` (hold) or ``n mod T`` (cycle)."""
    tau = np.arange(t, dtype=np.int64)
    nxt = np.minimum(tau + 1, t - 1) if after == "hold" else (tau + 1) % t
    return nxt, tau


def _wait_on(stack_given: bool, settings: PlanSettings) -> bool:
    return stack_given if settings.wait is None else settings.wait


class _Problem:
    """A time-expanded problem, set up once on the :class:`~sraf.search.pipeline.Pipeline`: lattice, ends, weights."""

    def __init__(self, stack: MapStack, settings: PlanSettings, wait: bool, time_states: int, sweep: bool,
                 pipe: Pipeline | None = None):
        self.stack, self.settings, self.wait = stack, settings, wait
        self.pipe = pipe = Pipeline(stack, settings) if pipe is None else pipe
        self.start, self.goal = pipe.start, pipe.goal
        # the unbounded search's states: a pass by step, if one runs, is checked by _Sweep at its own horizon
        check_time_budget(stack.shape, stack.steps, settings, stack.steps, False)
        self.lat = pipe.lattice
        self.src, self.goal_mask = pipe.ends()
        self.tw = in_worker(time_weights, self.lat, stack, settings, pipe, work=stack.steps * self.lat.n_poses)  # Ctrl-C
        # as the 2-D planner: equally safe paths (sraf.search.tierule) to rank by travel
        self.ties = pipe.ties
        self.src_cost = self.tw.node_cost[0, self.src].copy() if pipe.move.counts_start else np.zeros(len(self.src))

    def togo(self) -> np.ndarray:
        """The fewest moves from each pose to the goal (-1: none), computed once."""
        if not hasattr(self, "_togo"):
            lat = self.lat
            dst, dr, dc = lat.move_arrays()
            self._togo = steps_to_goal(self.tw.flags, self.goal_mask, dst, dr, dc, lat.layer_start, *lat.shape)
        return self._togo

    def kernel_args(self):
        lat, tw = self.lat, self.tw
        dst, dr, dc = lat.move_arrays()
        h, w = lat.shape
        return (tw.node_cost, tw.edge_cost, tw.edges, tw.flags, self.goal_mask, dst, dr, dc, lat.layer_start, h, w)

    def slack(self, bottleneck: float) -> float:
        # the one tie rule of every search (sraf.search.tierule)
        return tierule.slack(bottleneck, self.tw.dtype)

    def no_path(self, horizon: int | None) -> NoPathError:
        reach = self.togo()[self.src]
        fewest = int(reach[reach >= 0].min()) if (reach >= 0).any() else -1
        if fewest < 0 or horizon is None:
            return NoPathError(no_path_reason(self.start, self.goal))
        return NoPathError(f"no path within {horizon} steps: the shortest possible path from the start to the goal "
                           f"takes {fewest} steps; give a horizon of at least {fewest}")


def _search_unbounded(pb: _Problem):
    """The optimum without a horizon: the first goal settled over the finite time states."""
    s = pb.settings
    nxt, mp = _time_states(pb.stack.steps, s.after)
    n_nodes = len(nxt) * pb.lat.n_poses
    pred = np.empty(n_nodes, dtype=budget.index_dtype(n_nodes))
    args = pb.kernel_args()

    def run(bottleneck, threshold):
        return interruptible(search_time, n_nodes, *args, nxt, mp, pb.wait, pb.src, pb.src_cost, bottleneck,
                              threshold, pred, pb.lat.travel, pb.tw.move_cost, pb.ties)

    node, settled = pb.pipe.two_pass(run, pb.tw.dtype)  # pts, or pmm's bottleneck then its tie-break
    if node == -2:
        raise KeyboardInterrupt
    if node < 0:
        return None, settled
    npz = pb.lat.n_poses
    out = []
    while node >= 0:
        out.append(int(node) % npz)
        node = int(pred[node])
    return out[::-1], settled


class _Sweep:
    """One pass by step up to ``horizon``: the best arrival at every step, and the moves to trace any of them."""

    def __init__(self, pb: _Problem, horizon: int, bottleneck: bool, threshold: float):
        check_time_budget(pb.stack.shape, pb.stack.steps, pb.settings, horizon + 1, True)
        npz = pb.lat.n_poses
        self.mp = map_steps(horizon + 1, pb.stack.steps, pb.settings.after)
        self.choice = np.empty((horizon + 1, npz), dtype=np.int16)
        self.best_cost = np.full(horizon + 1, np.inf)
        self.best_walk = np.full(horizon + 1, np.inf)
        self.best_node = np.full(horizon + 1, -1, dtype=np.int64)
        self.pb = pb
        labelled, stopped = interruptible(
            sweep_time, (horizon + 1) * npz, *pb.kernel_args(), self.mp, pb.wait, pb.src, pb.src_cost, bottleneck,
            threshold, self.choice, pb.lat.travel, pb.tw.move_cost, self.best_cost, self.best_walk, self.best_node,
            pb.togo())
        if stopped:
            raise KeyboardInterrupt
        self.labelled = int(labelled)

    def best(self) -> int:
        """The step of the best arrival (least label, then least travel, then earliest), -1 if none."""
        ok = np.flatnonzero(self.best_node >= 0)
        if not len(ok):
            return -1
        # the arrivals tied with the least label (the tie rule): least travel, then earliest
        least = float(self.best_cost[ok].min())
        ok = ok[self.best_cost[ok] <= tierule.threshold(least)]
        order = np.lexsort((ok, self.best_walk[ok]))
        return int(ok[order[0]])

    def trace(self, n: int) -> list[int]:
        """The poses (flat) of the best path arriving at step ``n``."""
        lat = self.pb.lat
        h, w = lat.shape
        dst, dr, dc = lat.move_arrays()
        src_layer = np.searchsorted(lat.layer_start, np.arange(len(dst)), side="right") - 1
        v = int(self.best_node[n])
        out = [v]
        while n > 0:
            k = int(self.choice[n, v])
            if k != WAIT:
                if k < 0:
                    raise AssertionError(f"broken trace at step {n}")
                v -= (int(dst[k]) - int(src_layer[k])) * h * w + int(dr[k]) * w + int(dc[k])
            out.append(v)
            n -= 1
        if int(self.choice[0, v]) != SOURCE:
            raise AssertionError("the trace does not end at a start pose")
        return out[::-1]


def _unflat(lat: Lattice, v: int) -> tuple[int, int, int]:
    h, w = lat.shape
    l, rem = divmod(int(v), h * w)
    return (l, *divmod(rem, w))


def evaluate_timed(lat: Lattice, stack: MapStack, poses, *, team: str, path: str, model: str, after: str,
                   wait: bool, shielding: float = 0.0, vulnerability=None, harms=None) -> dict:
    """Re-evaluate a path of internal poses over a stack (as :func:`sraf.search.planner.evaluate_poses`).

    Raises ``ValueError`` if the path makes an illegal move, or waits when waits are off.
    """
    poses = [tuple(int(x) for x in p) for p in poses]
    for a, b in zip(poses[:-1], poses[1:]):
        if a == b:
            if not wait:
                raise ValueError(f"the path waits at pose {a} but waits are off")
            lat.path_moves([a])
        else:
            lat.path_moves([a, b])
    if len(poses) == 1:
        lat.path_moves(poses)
    cells = lat.cells(poses)
    rows = stack_step_log_survival(stack, after, cells, model, shielding=shielding, vulnerability=vulnerability,
                                   harms=harms)
    step = team_log_value(rows, team)
    costs = getattr(lat, "move_cost", None)
    if costs is not None and np.any(costs):
        # a move's own cost (a library's reshape cost) multiplies its team value, as in evaluate_poses:
        # the row of the pose it enters (discrete) or of the move (continuous); a wait has none
        index = {(m.src, m.dst, m.dr, m.dc): k for k, m in enumerate(lat.moves)}
        off = int(move_model(model).counts_start)
        for n, (a, b) in enumerate(zip(poses[:-1], poses[1:])):
            if a != b:
                step[n + off] -= costs[index[(a[0], b[0], b[1] - a[1], b[2] - a[2])]]
    return path_values(rows, step, path, cells)


def _result(pb: _Problem, poses_internal, stats: dict, horizon: int | None) -> PlanResult:
    s, lat, stack = pb.settings, pb.lat, pb.stack
    ev = evaluate_timed(lat, stack, poses_internal, team=s.team, path=s.path, model=s.model, after=s.after,
                        wait=pb.wait, shielding=s.shielding, vulnerability=s.vulnerability, harms=pb.pipe.harm)
    return result_from(
        ev, lat, poses_internal, s, stats,
        map_info={"map": stack.name, "map_shape": list(stack.shape), "maps": stack.steps, "wait": pb.wait},
        map_steps=tuple(int(x) for x in map_steps(len(poses_internal), stack.steps, s.after)),
        threat_map=stack,
        harm=pb.pipe.harm(0),
        # sources that stand still are drawn where they stand; patrolling ones move with the map of each step
        threats=(stack.first.threats if all(m.threats == stack.first.threats for m in stack.maps) else ())
        + stack.first.merged_threats,
    )


def run_timed(harm, settings: PlanSettings) -> PlanResult:
    """The optimal plan over a map stack (or a 2-D map with a horizon or waits), under ``settings``.

    Waits default to on for a stack and off for a 2-D map; without a horizon this is the
    unbounded optimum, with ``settings.horizon = N`` the best path reaching the goal by step ``N``.
    Raises :class:`~sraf.errors.NoPathError` (for a horizon too short: naming the fewest steps possible).
    """
    stack = as_map_stack(harm)
    pipe = Pipeline(stack, settings)
    wait = _wait_on(isinstance(harm, MapStack), settings)
    horizon = settings.horizon
    sweep = horizon is not None
    states = horizon + 1 if sweep else stack.steps
    try:
        with pipe.phase("weights"):
            pb = _Problem(stack, settings, wait, states, sweep, pipe)
        with pipe.phase("search"):
            poses, settled = None, 0
            if sweep:
                # the unbounded optimum over the few time states of the stack is cheap; arriving within
                # the horizon, it is also the best path within it (the same order: label, travel, steps)
                poses, settled = _search_unbounded(pb)
                if poses is None or len(poses) - 1 <= horizon:
                    sweep = False  # no path at all, or the best one arrives in time
                else:
                    poses = None
            if sweep:
                if path_criterion(settings.path).bottleneck:
                    first = _Sweep(pb, horizon, True, np.inf)
                    n = first.best()
                    threshold = first.best_cost[n] + pb.slack(first.best_cost[n]) if n >= 0 else np.inf
                    del first
                    sw = _Sweep(pb, horizon, False, threshold) if n >= 0 else None
                else:
                    sw = _Sweep(pb, horizon, False, np.inf)
                n = sw.best() if sw is not None else -1
                poses = sw.trace(n) if n >= 0 else None
                settled += sw.labelled if sw is not None else 0
            elif horizon is None:
                poses, settled = _search_unbounded(pb)
            if poses is None:
                raise pb.no_path(horizon)
    except MemoryError:
        raise budget.out_of_memory(stack.shape, settings) from None
    internal = [_unflat(pb.lat, v) for v in poses]
    stats = pipe.stats(settled, pb.tw.dtype, time_states=int(states))
    res = _result(pb, internal, stats, horizon)
    pipe.close(stats)  # the result holds this dict: its totals are the whole plan's
    return res


# ----------------------------------------------------------------------------- the front


def _front_steps(best_cost: np.ndarray, best_node: np.ndarray) -> list[int]:
    """The steps where the best arrival strictly improves on every earlier one (beyond :data:`FRONT_ULPS`)."""
    out: list[int] = []
    best = math.inf
    for n in np.flatnonzero(best_node >= 0).tolist():
        c = float(best_cost[n])
        if not out or tierule.improves(c, best):
            out.append(n)
            best = c
    return out


def run_front(harm, settings: PlanSettings) -> Front:
    """The survival / arrival-time front under ``settings`` (what :func:`front` does once its arguments are parsed).

    With ``settings.horizon`` None, the horizon is the step count of the unbounded optimum
    (no path arriving later can be safer).
    """
    if path_criterion(settings.path).bottleneck:
        raise SettingsError(f"path criterion {settings.path!r}: fronts are defined for pts only "
                            "(a pmm front is not supported yet); use path='pts'")
    started = time.perf_counter()
    stack = as_map_stack(harm)
    wait = _wait_on(isinstance(harm, MapStack), settings)
    horizon = settings.horizon
    if horizon is None:
        from .planner import run_plan  # the unbounded optimum: today's planner on a 2-D map without waits

        base = run_plan(harm, settings)
        horizon = base.steps
        settings = settings.replace(horizon=horizon)
    pipe = Pipeline(stack, settings, started)  # its seconds count the unbounded plan above
    with pipe.phase():
        pb = _Problem(stack, settings, wait, horizon + 1, True, pipe)
        # the unbounded optimum is the front's last point when it arrives in time: no later arrival is
        # safer, so the pass by step can stop at its step (and, knowing the end, labels fewer poses)
        poses, _ = _search_unbounded(pb)
        if poses is None:
            raise pb.no_path(None)
        sw = _Sweep(pb, min(horizon, len(poses) - 1), False, np.inf)
    steps = _front_steps(sw.best_cost, sw.best_node)
    if not steps:
        raise pb.no_path(horizon)
    # each point's plan carries these counts; the front's own stats, its seconds too
    stats = {"poses": int(pb.lat.n_poses), "time_states": horizon + 1, "settled": sw.labelled}
    points = []
    for n in steps:
        internal = [_unflat(pb.lat, v) for v in sw.trace(n)]
        res = _result(pb, internal, dict(stats), n)
        points.append(FrontPoint(n, res.objective, res.log_objective, res))
    pipe.close(stats)
    return Front(tuple(points), horizon, points[-1].plan.settings, stats, points[-1].plan.map_info)


def front(harm, formation=DEFAULT_FORMATION, *, horizon: int | None = None, robots: int | None = None,
          start=PlanSettings.start, goal=PlanSettings.goal, team: str = PlanSettings.team, path: str = "pts",
          model: str = PlanSettings.model, rotation_step: int | None = None,
          connectivity: int = PlanSettings.connectivity, spacing: int | None = None,
          sensing_range: float | None = None, obstacles=None, after: str = PlanSettings.after,
          wait: bool | None = None, threats=None, shielding: float = PlanSettings.shielding, vulnerability=None,
          reshape=(), reshape_reach: int = PlanSettings.reshape_reach,
          reshape_cost: float = PlanSettings.reshape_cost, elevation=None, **settings) -> Front:
    """The Pareto front of arrival step against survivability: how safe the team can be if it must arrive within n steps.

    For each ``n <= horizon``, the best ``pts`` objective of a path reaching the goal in at
    most ``n`` steps, keeping the ``n`` where it strictly improves (docs/model.md section 5.3).  On a
    2-D map (waits off unless asked) each point is the safest path with at most ``n`` moves and
    the last point is :func:`sraf.plan`'s optimum.  One pass over the time-expanded lattice
    gives every point.

    Parameters
    ----------
    harm : array_like (H, W) or (T, H, W), list of maps, ThreatMap or MapStack
    horizon : int, optional
        The largest arrival step; default: the steps of the unbounded optimum.
    Other parameters are those of :func:`sraf.plan` (threat sources, shielding and
    vulnerability, a library of shapes, the terrain's elevation, and any other planner setting by its name).

    Returns
    -------
    Front

    Examples
    --------
    >>> import numpy as np
    >>> harm = np.zeros((3, 3))
    >>> harm[1, 1] = 0.5
    >>> f = front(harm, "column", robots=1, start=(2, 1), goal=(0, 1), connectivity=4, horizon=6)
    >>> [(p.steps, p.objective) for p in f]
    [(2, 0.5), (4, 1.0)]
    """
    from .planner import plan_harm

    tmap, plan_settings = plan_harm(harm, formation, obstacles=obstacles, threats=threats, robots=robots, start=start,
                                    goal=goal, team=team, path=path, model=model, rotation_step=rotation_step,
                                    connectivity=connectivity, spacing=spacing, sensing_range=sensing_range,
                                    horizon=horizon, after=after, wait=wait, shielding=shielding,
                                    vulnerability=vulnerability, reshape=reshape, reshape_reach=reshape_reach,
                                    reshape_cost=reshape_cost, elevation=elevation, **settings)
    return run_front(tmap, plan_settings)
