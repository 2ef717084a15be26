"""Exposure of a plan or a driven trajectory: the paper's sampled metric and its exact limit.

The paper (section IV-E) judges a plan by sampling: at every time sample several
points on each robot's body are read, each contributing ``-ln s`` of the cell
it lies in, and the sum is divided by the number of samples (lower is better).
This module pins that metric down:

**Motion (constant speed, docs/model.md section 2).** Every robot drives at one cell
per time unit from the centre of its cell at step ``t`` to the centre of its
cell at step ``t + 1``.  The team keeps together: step ``t`` lasts as long as
its longest move (``T_t = max_i |b_i - a_i|``: 1 for an orthogonal step, sqrt(2)
for a diagonal one), and a robot whose move is shorter arrives early and waits
on its next cell for the rest of the step (a rotation's pivot, which keeps its
cell, stands on it for the whole step).  This is what IR-SIM's lockstep replay
drives (:mod:`sraf.evaluate.replay`).  A step in which no robot moves lasts one
time unit; a plan with no move is the team standing on its start cells for one
time unit.

**Time samples.** ``n_time`` samples per time unit: a robot whose trajectory
lasts ``D`` gets ``ceil(n_time * D)`` samples at the midpoints of that many
equal slices of ``[t_first, t_last]`` (one sample if ``D = 0``).  A plan is first
turned into such trajectories (:func:`trajectories_from_cells`), so a plan and
its trajectories give the same metric.

**Body points.** ``n_points = m * m`` points on the robot's unit-square body:
the centres of a regular ``m x m`` grid of sub-squares, i.e. offsets
``(i + 1/2) / m - 1/2`` for ``i = 0 .. m-1`` along each axis.  A point at
``(row, col)`` lies in cell ``(floor(row + 1/2), floor(col + 1/2))``.

**Metric.** ``metric = total / samples`` where ``total`` is the sum of
``-ln s`` over every reading and ``samples`` counts the *readings*:
``time samples x robots x n_points``.  So the metric is the mean ``-ln s``
under a point of a robot's body at a uniformly random time of the traverse.
As ``n_time`` and ``n_points`` grow it converges to :attr:`ExactExposure.metric`,
the time-average ``time_integral / (k D)`` of the exact area-weighted exposure
``time_integral = sum_i int_0^D sum_cells overlap_i(t) (-ln s) dt``.

Dividing by the number of samples is the paper's choice, and it rewards longer
paths (the same exposure spread over more time scores lower).
:attr:`SampledExposure.time_integral` is the undivided quantity, the total
exposure, which converges to :attr:`ExactExposure.time_integral`.  At constant
speed a moving robot's time integral *is* the continuous model's distance
integral; the two differ only by waiting: ``time_integral = path_integral +``
the exposure of robots waiting (pivots, shorter moves).  A rigid formation
that only translates never waits, and then ``time_integral = path_integral =
-ln`` (team survival under the continuous model).

Survivability 0 gives ``-ln 0 = inf`` readings, so metrics can be ``inf``, never NaN.

**Threat sources, vulnerability, shielding** (docs/model.md section 5.1,
:mod:`sraf.model.harm`).  Each robot reads its own field: the background and
the threat sources it meets, with its vulnerability.  With shielding, a reading
of robot ``i`` counts the shields of its teammates where they are at that
instant (the cell under each one's centre): the pose's harm, as the planner
counts it at the poses themselves.  The exact exposure is the continuous model's
sweep, which has no shielding.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import SettingsError
from ..model.harm import Harm, harm_of_plan
from ..model.maps import ThreatMap, as_threat_map  # noqa: F401 (as_threat_map: the doctests use it)
from ..model.survival import step_log_survival as path_step_log_survival
from ..model.timeline import MapStack, map_steps
from ..settings import settings_of

__all__ = [
    "SampledExposure",
    "ExactExposure",
    "sampled_exposure",
    "exact_exposure",
    "trajectories_from_cells",
    "body_offsets",
    "plan_cells",
    "step_durations",
    "check_sampling",
    "DEFAULT_N_TIME",
    "DEFAULT_N_POINTS",
    "MAX_READINGS",
]

#: default time samples per time unit (an orthogonal plan step)
DEFAULT_N_TIME = 10
#: default points per robot body (a 3 x 3 grid)
DEFAULT_N_POINTS = 9
#: most readings of one robot held at once (three int64/float64 arrays of this many: 2.4 GB)
MAX_READINGS = 100_000_000


@dataclass(frozen=True)
class SampledExposure:
    """The paper's sampled-exposure metric of a plan or trajectory set (lower is better).

    Attributes
    ----------
    metric : float
        ``total / samples``; ``inf`` if some reading lies on a cell of survivability 0.
    total : float
        Sum of ``-ln s`` over every reading.
    samples : int
        Number of readings: time samples x robots x ``n_points``.
    robot_metric : tuple of float
        Each robot's own ``total / samples``.
    n_time, n_points : int
        Time samples per time unit and points per body.
    duration : float
        Time covered (at unit speed; at least 1 for a plan, see the module docs).
    time_integral : float
        The total exposure: each robot's mean reading times its duration, summed
        over robots; the sampled estimate of :attr:`ExactExposure.time_integral`
        (not divided by the number of samples, so it does not reward long paths).
    outside : int
        Readings that fell off the map (only possible for trajectories); they
        read the nearest edge cell.
    """

    metric: float
    total: float
    samples: int
    robot_metric: tuple[float, ...]
    n_time: int
    n_points: int
    duration: float
    outside: int = 0
    time_integral: float = 0.0

    def to_dict(self) -> dict:
        """Plain dict of the fields (floats may be ``inf``)."""
        d = asdict(self)
        d["robot_metric"] = list(self.robot_metric)
        return d


@dataclass(frozen=True)
class ExactExposure:
    """Exact exposure of a grid plan, the limits the sampled metric converges to.

    Attributes
    ----------
    metric : float
        ``time_integral / (robots * duration)``: the limit of
        :attr:`SampledExposure.metric` as ``n_time, n_points -> inf``.
    time_integral : float
        ``sum_i int_0^D sum_cells overlap_i(t) * (-ln s_cell) dt`` at constant speed
        (a robot that waits is exposed to the cell it waits on); the total exposure.
    path_integral : float
        ``sum_i sum_moves -ln S_i``, the continuous model's exposure over distance
        (``= -ln`` team survival of the continuous model; 0 for a plan with no move).
    robot_metric, robot_time_integral, robot_path_integral : tuple of float
        The same per robot.
    robots : int
    duration : float
        ``D``, the sum of the steps' durations (each its longest move; 1 for a
        plan with no move).
    """

    metric: float
    time_integral: float
    path_integral: float
    robot_metric: tuple[float, ...]
    robot_time_integral: tuple[float, ...]
    robot_path_integral: tuple[float, ...]
    robots: int
    duration: float

    def to_dict(self) -> dict:
        """Plain dict of the fields (floats may be ``inf``)."""
        d = asdict(self)
        for k in ("robot_metric", "robot_time_integral", "robot_path_integral"):
            d[k] = list(d[k])
        return d


# ---------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------


def plan_cells(result_or_cells, tmap: ThreatMap | None = None) -> np.ndarray:
    """Cells per step per robot as an int array of shape ``(T + 1, k, 2)``, checked to lie on ``tmap``.

    Accepts a :class:`sraf.PlanResult` (its ``cells``) or the cells themselves.
    With a map, a cell off it is a :class:`sraf.SettingsError` naming the robot,
    the step and the cell (every evaluator reads the map at the plan's cells).

    Examples
    --------
    >>> plan_cells([[(1, 0)], [(0, 0)]]).shape
    (2, 1, 2)
    >>> plan_cells([[(0, 0)], [(0, 3)]], as_threat_map([[0.1, 0.2]]))
    Traceback (most recent call last):
    ...
    sraf.errors.SettingsError: the plan leaves the 1x2 map: robot 0 at step 1 is on cell (0, 3), off the map
    """
    cells = getattr(result_or_cells, "cells", result_or_cells)
    try:
        arr = np.asarray(cells, dtype=np.float64)
    except (TypeError, ValueError):
        raise SettingsError("cells must be a sequence of steps, each a sequence of (row, col) per robot") from None
    if arr.ndim != 3 or arr.shape[-1] != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise SettingsError(
            f"cells must have shape (steps + 1, robots, 2), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
        raise SettingsError("cells must be integer (row, col) pairs")
    arr = arr.astype(np.int64)
    if tmap is not None:
        h, w = tmap.shape
        bad = (arr[..., 0] < 0) | (arr[..., 0] >= h) | (arr[..., 1] < 0) | (arr[..., 1] >= w)
        if bad.any():
            t, i = np.argwhere(bad)[0]
            cell = tuple(int(v) for v in arr[t, i])
            raise SettingsError(f"the plan leaves the {h}x{w} map: robot {i} at step {t} is on cell {cell}, off the map")
    return arr


def step_durations(result_or_cells) -> np.ndarray:
    """How long each step of a grid plan lasts at unit speed: its longest move (1 if no robot moves).

    Examples
    --------
    >>> step_durations([[(2, 0)], [(1, 1)], [(0, 1)]]).round(4).tolist()
    [1.4142, 1.0]
    """
    cells = plan_cells(result_or_cells)
    return _durations(_move_lengths(cells))


def _move_lengths(cells: np.ndarray) -> np.ndarray:
    d = cells[1:] - cells[:-1]
    return np.hypot(d[..., 0], d[..., 1])


def _durations(length: np.ndarray) -> np.ndarray:
    longest = length.max(axis=1) if length.size else np.zeros(0)
    return np.where(longest > 0.0, longest, 1.0)


def trajectories_from_cells(result_or_cells) -> list[np.ndarray]:
    """Each robot's trajectory ``(t, x, y)`` in cell coordinates for a grid plan, driven at constant speed.

    ``x`` = column, ``y`` = row (cell ``(r, c)`` is centred at ``x = c, y = r``);
    ``t`` runs at one cell per time unit: step ``t`` lasts its longest move, and
    a robot whose move is shorter reaches its next cell early and waits there
    (an extra row), so linear interpolation between rows is the motion of the
    module docs.

    Examples
    --------
    >>> trajectories_from_cells([[(2, 0)], [(1, 1)]])[0].round(4).tolist()
    [[0.0, 0.0, 2.0], [1.4142, 1.0, 1.0]]
    >>> pivot, mover = trajectories_from_cells([[(0, 0), (0, 1)], [(0, 0), (0, 3)]])
    >>> pivot.tolist(), mover.tolist()
    ([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]], [[0.0, 1.0, 0.0], [2.0, 3.0, 0.0]])
    """
    cells = plan_cells(result_or_cells)
    length = _move_lengths(cells)
    durations = _durations(length)
    ends = np.concatenate([[0.0], np.cumsum(durations)])
    trajs = []
    for i in range(cells.shape[1]):
        rows = [(0.0, cells[0, i, 1], cells[0, i, 0])]
        for t in range(cells.shape[0] - 1):
            r, c = cells[t + 1, i]
            if 0.0 < length[t, i] < durations[t]:
                rows.append((ends[t] + length[t, i], c, r))  # arrived early: waits on its next cell
            rows.append((ends[t + 1], c, r))
        trajs.append(np.array(rows, dtype=np.float64))
    return trajs


def _as_trajectories(obj) -> tuple[list[np.ndarray], bool]:
    """(trajectories, came_from_grid_plan)."""
    if hasattr(obj, "cells"):
        return trajectories_from_cells(obj), True
    try:
        arr = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None  # ragged: trajectories of different lengths
    if arr is not None and arr.ndim == 3 and arr.shape[-1] == 2:
        return trajectories_from_cells(arr), True
    trajs = []
    for i, tr in enumerate(obj):
        a = np.asarray(tr, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
            raise SettingsError(f"trajectory of robot {i} must be rows (t, x, y), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SettingsError(f"trajectory of robot {i} has non-finite values")
        if np.any(np.diff(a[:, 0]) < 0):
            raise SettingsError(f"trajectory of robot {i}: times must be non-decreasing")
        trajs.append(a)
    if not trajs:
        raise SettingsError("no trajectories given")
    return trajs, False


def body_offsets(n_points: int) -> np.ndarray:
    """The ``n_points = m*m`` sample points of a unit-square body, as ``(drow, dcol)`` offsets.

    Examples
    --------
    >>> body_offsets(4).tolist()
    [[-0.25, -0.25], [-0.25, 0.25], [0.25, -0.25], [0.25, 0.25]]
    """
    m = math.isqrt(int(n_points)) if int(n_points) > 0 else 0
    if m < 1 or m * m != n_points:
        raise SettingsError(f"n_points must be a perfect square (1, 4, 9, 16, ...), got {n_points!r}")
    g = (np.arange(m) + 0.5) / m - 0.5
    dr, dc = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([dr.ravel(), dc.ravel()])


def _check_n_time(n_time) -> int:
    if int(n_time) != n_time or n_time < 1:
        raise SettingsError(f"n_time must be a positive integer, got {n_time!r}")
    return int(n_time)


def check_sampling(n_time, n_points) -> tuple[int, int]:
    """``(n_time, n_points)`` checked as the metric needs them (a :class:`sraf.SettingsError` if not).

    Examples
    --------
    >>> check_sampling(10, 9)
    (10, 9)
    """
    n_time = _check_n_time(n_time)
    body_offsets(n_points)
    return n_time, int(n_points)


# ---------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------


def sampled_exposure(result_or_cells, tmap, *, n_time: int = DEFAULT_N_TIME,
                     n_points: int = DEFAULT_N_POINTS, shielding: float | None = None,
                     vulnerability=None, step_ends=None, after: str | None = None) -> SampledExposure:
    """The paper's sampled-exposure metric of a plan or of driven trajectories (lower is better).

    Parameters
    ----------
    result_or_cells : PlanResult, cells, or list of trajectories
        A plan (its ``cells``), cells of shape ``(T + 1, k, 2)``, or one array of
        rows ``(t, x, y)`` per robot in cell coordinates (``x`` = column, ``y`` =
        row, cell ``(r, c)`` centred at ``(x, y) = (c, r)``), e.g. recorded by
        :func:`sraf.evaluate.replay.replay`.
    tmap : ThreatMap or array_like
        The harm map read at every sample point.
    n_time : int
        Time samples per time unit (the time an orthogonal step takes at unit speed).
    n_points : int
        Points per robot body, a perfect square (``m x m`` grid of sub-square centres).
    shielding, vulnerability : optional
        As :func:`sraf.plan`; default the plan's own (none for cells and trajectories).
        A plan's threat sources are read when ``tmap`` has none.
    step_ends, after
        Over a :class:`~sraf.model.timeline.MapStack` (``tmap``), a sample reads the map of the
        plan step it falls in: ``step_ends`` are the times each step ends (default: as a grid plan
        is driven, see :func:`trajectories_from_cells`; needed for trajectories) and ``after`` what
        follows the last map (default: the plan's own, else ``"hold"``).

    Returns
    -------
    SampledExposure

    Examples
    --------
    >>> import math, numpy as np
    >>> harm = np.array([[0.5], [0.0]])
    >>> e = sampled_exposure([[(1, 0)], [(0, 0)]], harm, n_time=2, n_points=1)
    >>> e.samples, round(e.metric / math.log(2), 6)      # samples at t = 1/4 (row 0.75) and 3/4 (row 0.25)
    (2, 0.5)
    >>> # a diagonal step lasts sqrt(2): harm on the start cell only, then an orthogonal step
    >>> harm = np.array([[0.0, 0.0], [0.0, 0.0], [0.5, 0.0]])
    >>> e = sampled_exposure([[(2, 0)], [(1, 1)], [(0, 1)]], harm)   # its exact limit: 0.1953
    >>> round(e.metric / math.log(2), 4), round(e.duration, 4), e.samples   # 25 time samples x 9 points
    (0.1911, 2.4142, 225)
    """
    stack = tmap if isinstance(tmap, MapStack) else None
    hm = harm_of_plan(result_or_cells, tmap if stack is None else stack.first, shielding=shielding,
                      vulnerability=vulnerability)
    tmap = hm.tmap
    if stack is not None and hm.shielded:
        raise SettingsError("sampled exposure with shielding over a map stack is not supported yet")
    n_time = _check_n_time(n_time)
    offs = body_offsets(n_points)
    trajs, grid = _as_trajectories(result_or_cells)
    if grid:
        plan_cells(result_or_cells, tmap)
    k = len(trajs)
    # each robot's own -ln s (the map's own in the paper's model)
    fields = _neg(hm.fields(k)) if not hm.uniform else _neg(tmap.log_survivability())[None]
    robot_field = hm.robot_fields(k) if not hm.uniform else (0,) * k
    if stack is not None:
        if not grid and step_ends is None:
            raise SettingsError("sampled exposure of trajectories over a map stack needs step_ends: each sample "
                                "reads the map of its plan step")
        # a sample at time t reads the map of the step it falls in (steps last as trajectories_from_cells drives them)
        ends = np.cumsum(step_durations(result_or_cells)) if step_ends is None else np.asarray(step_ends, float)
        if after is None:
            after = settings_of(result_or_cells).after
        step_map = map_steps(len(ends) + 1, stack.steps, after)
        # (maps, fields, H, W): each step's map, each robot's own field on it
        nls_steps = np.stack([_neg(Harm.of(m, vulnerability=hm.vulnerability,
                                           target_height=hm.target_height).fields(k)) if not hm.uniform
                              else _neg(m.log_survivability())[None] for m in stack.maps])
    h, w = tmap.shape
    totals, counts, durations, outside = [], [], [], 0
    for i, tr in enumerate(trajs):
        nls = fields[robot_field[i]]
        t0, t1 = float(tr[0, 0]), float(tr[-1, 0])
        dur = t1 - t0
        if dur > 0:
            # ceil with a tolerance so that an integer duration gives exactly n_time per time unit
            n = max(1, math.ceil(n_time * dur - 1e-9))
            if n * len(offs) > MAX_READINGS:
                raise SettingsError(
                    f"n_time {n_time} x n_points {len(offs)} over a duration of {dur:.4g} is {n * len(offs):.3g} "
                    f"readings per robot, more than {MAX_READINGS:.0e} (about 2.4 GB); lower n_time or n_points")
            ts = t0 + (np.arange(n) + 0.5) * (dur / n)
            x = np.interp(ts, tr[:, 0], tr[:, 1])
            y = np.interp(ts, tr[:, 0], tr[:, 2])
        else:
            n = 1
            x, y = tr[-1:, 1], tr[-1:, 2]
        # a plan with no move is the team standing on its start cells for one time unit
        durations.append(max(dur, 1.0) if grid else dur)
        rows = np.floor(y[:, None] + offs[None, :, 0] + 0.5).astype(np.int64)
        cols = np.floor(x[:, None] + offs[None, :, 1] + 0.5).astype(np.int64)
        off = (rows < 0) | (rows >= h) | (cols < 0) | (cols >= w)
        outside += int(off.sum())
        if stack is None:
            vals = nls[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)]
            if hm.shielded:
                times = ts if dur > 0 else tr[-1:, 0]
                vals = _shielded_readings(hm, trajs, i, times, np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1))
        else:
            at = step_map[np.searchsorted(ends, ts, side="right")] if dur > 0 else step_map[:1]
            vals = nls_steps[at[:, None], robot_field[i], np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)]
        totals.append(float(vals.sum()))
        counts.append(int(vals.size))
    total = float(sum(totals))
    samples = int(sum(counts))
    robot_metric = tuple(tt / c for tt, c in zip(totals, counts))
    return SampledExposure(
        metric=total / samples,
        total=total,
        samples=samples,
        robot_metric=robot_metric,
        n_time=n_time,
        n_points=int(n_points),
        duration=max(durations),
        outside=outside,
        time_integral=float(sum(m * d if d > 0 else 0.0 for m, d in zip(robot_metric, durations))),
    )


def exact_exposure(result_or_cells, tmap) -> ExactExposure:
    """The exact exposure of a grid plan: the sampled metric's limit and the continuous model's integral.

    Each move's swept-square integral is the continuous move model's
    (:mod:`sraf.model.moves`, exact stencils), ``sum(coef * -ln s)``: it is the
    move's path integral and, at unit speed, its time integral too.  A robot
    whose move ``L`` is shorter than the step's duration ``T`` then waits,
    adding ``(T - L) * -ln s`` of its next cell to its time integral only (a
    pivot: ``T * -ln s`` of its own cell).

    Parameters
    ----------
    result_or_cells : PlanResult or cells of shape ``(T + 1, k, 2)``
    tmap : ThreatMap or array_like

    Returns
    -------
    ExactExposure

    Examples
    --------
    >>> import math, numpy as np
    >>> harm = np.array([[0.5], [0.0]])
    >>> e = exact_exposure([[(1, 0)], [(0, 0)]], harm)
    >>> round(e.metric / math.log(2), 6), round(e.path_integral / math.log(2), 6)
    (0.5, 0.5)
    >>> # harm on the start cell only, a diagonal then an orthogonal step: sqrt(2)/3 ln 2 over 1 + sqrt(2)
    >>> harm = np.array([[0.0, 0.0], [0.0, 0.0], [0.5, 0.0]])
    >>> round(exact_exposure([[(2, 0)], [(1, 1)], [(0, 1)]], harm).metric / math.log(2), 4)
    0.1953
    """
    if not hasattr(result_or_cells, "cells"):
        arr = None
        try:
            arr = np.asarray(result_or_cells, dtype=np.float64)
        except (TypeError, ValueError):
            pass
        if arr is None or arr.ndim != 3 or arr.shape[-1] != 2:
            raise SettingsError("exact_exposure needs a grid plan (a PlanResult or cells); "
                                "for driven trajectories use sampled_exposure")
    stack = tmap if isinstance(tmap, MapStack) else None
    hm = harm_of_plan(result_or_cells, tmap if stack is None else stack.first)
    if hm.shielding > 0:
        raise SettingsError("exact_exposure is the continuous model's sweep, which has no shielding; "
                            "use sampled_exposure")
    tmap = hm.tmap
    cells = plan_cells(result_or_cells, tmap)
    steps, k = cells.shape[0] - 1, cells.shape[1]
    if stack is not None and steps > 0:
        # over a stack each step is read on its own map: a move's sweep on the map at its departure, a
        # wait (a step of length 0 and duration 1) is a robot standing on its cell under that map
        from ..model.survival import stack_step_log_survival

        after = settings_of(result_or_cells).after
        mp = map_steps(steps, stack.steps, after)
        path_steps = _neg(stack_step_log_survival(stack, after, cells, "continuous", vulnerability=hm.vulnerability,
                                                  target_height=hm.target_height))
        path_steps[(cells[1:] == cells[:-1]).all(axis=(1, 2))] = 0.0
        there = np.empty((steps, k))
        for j in np.unique(mp).tolist():
            at = np.flatnonzero(mp == j)
            there[at] = _neg(path_step_log_survival(
                Harm.of(stack.maps[j], vulnerability=hm.vulnerability, target_height=hm.target_height), cells[at + 1],
                "discrete"))
        length = _move_lengths(cells)
        durations = _durations(length)
        wait = durations[:, None] - length
        time_steps = path_steps + np.where(wait > 0.0, wait * np.where(wait > 0.0, there, 0.0), 0.0)
        duration = float(np.cumsum(durations)[-1])
    elif steps == 0:
        time_steps = _neg(path_step_log_survival(hm, cells, "discrete"))
        path_steps = np.zeros((1, k))
        duration = 1.0
    else:
        # the continuous model's rows are exactly each robot's swept-square ln S per move
        path_steps = _neg(path_step_log_survival(hm, cells, "continuous"))
        length = _move_lengths(cells)
        durations = _durations(length)
        # at unit speed a move's time integral is its distance integral; then the robot waits on its next cell
        wait = durations[:, None] - length
        there = _neg(path_step_log_survival(hm, cells[1:], "discrete"))
        time_steps = path_steps + np.where(wait > 0.0, wait * np.where(wait > 0.0, there, 0.0), 0.0)
        duration = float(np.cumsum(durations)[-1])
    # steps are added in order, robot by robot: the totals do not depend on numpy's pairwise summation
    time_i = [float(x) for x in np.cumsum(time_steps, axis=0)[-1]]
    path_i = [float(x) for x in np.cumsum(path_steps, axis=0)[-1]]
    return ExactExposure(
        metric=float(sum(time_i)) / (k * duration),
        time_integral=float(sum(time_i)),
        path_integral=float(sum(path_i)),
        robot_metric=tuple(x / duration for x in time_i),
        robot_time_integral=tuple(time_i),
        robot_path_integral=tuple(path_i),
        robots=k,
        duration=duration,
    )


def _shielded_readings(hm, trajs, i, times, rows, cols) -> np.ndarray:
    """Robot ``i``'s ``-ln s`` at each reading (time x body point), its teammates where they are at that time."""
    h, w = hm.tmap.shape
    n, m = rows.shape
    poses = np.empty((n, m, len(trajs), 2), dtype=np.int64)
    for j, tr in enumerate(trajs):  # each teammate's centre cell at the reading's time (its end after arrival)
        y = np.interp(times, tr[:, 0], tr[:, 2])
        x = np.interp(times, tr[:, 0], tr[:, 1])
        poses[:, :, j, 0] = np.clip(np.floor(y + 0.5), 0, h - 1).astype(np.int64)[:, None]
        poses[:, :, j, 1] = np.clip(np.floor(x + 0.5), 0, w - 1).astype(np.int64)[:, None]
    poses[:, :, i, 0], poses[:, :, i, 1] = rows, cols
    return _neg(hm.pose_log_survival(poses.reshape(n * m, len(trajs), 2))[:, i]).reshape(n, m)


def _neg(log_s: np.ndarray) -> np.ndarray:
    # -ln s >= 0 everywhere; +inf (not NaN) where s = 0; 0.0 - x avoids -0.0
    return 0.0 - log_s
