"""``sraf.plan``: the optimal path (and formation) for a team crossing a threat map."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import NoPathError, SettingsError, SrafError
from ..model.formation import BUILTINS, Formation, make_formation
from ..model.lattice import Lattice, build_lattice
from ..model.maps import ThreatMap, as_threat_map
from ..model.moves import MODELS, TEAM_CRITERIA, continuous_weights, discrete_weights, path_log_survival
from ._kernel import search_edges, search_nodes

__all__ = ["PlanResult", "Choice", "plan", "choose", "evaluate_poses", "SIDES", "PATH_CRITERIA"]

SIDES = ("bottom", "top", "left", "right")
PATH_CRITERIA = ("pts", "pmm")
#: Above this many weight entries, weights are stored as float32 (sums stay float64
#: and the reported objective is always re-evaluated in float64 from the poses).
FLOAT32_ABOVE = 32_000_000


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
        The settings used (criteria, model, start, goal, ...).
    stats : dict
        Search statistics: poses in the lattice, poses settled, seconds.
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

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of the CLI's ``--json`` output."""
        def num(x: float):
            return x if math.isfinite(x) else None if math.isnan(x) else ("-inf" if x < 0 else "inf")

        return {
            "objective": self.objective,
            "log_objective": num(self.log_objective),
            "pts_value": self.pts_value,
            "log_pts_value": num(self.log_pts_value),
            "team_survival": self.team_survival,
            "log_team_survival": num(self.log_team_survival),
            "robot_survival": list(self.robot_survival),
            "expected_survivors": self.expected_survivors,
            "steps": self.steps,
            "poses": [list(p) for p in self.poses],
            "cells": [[list(c) for c in step] for step in self.cells],
            "formation": self.formation.to_dict(),
            "layers": {str(j): [list(o) for o in offs] for j, offs in self.formation.layers.items()},
            "settings": dict(self.settings),
            "stats": dict(self.stats),
        }


def _check_choice(name: str, value, options) -> str:
    if not isinstance(value, str) or value.lower() not in options:
        raise SettingsError(f"{name} {value!r} is unknown; choose one of {', '.join(options)}")
    return value.lower()


def _parse_cell(name: str, spec, shape) -> tuple[int, int] | str:
    if isinstance(spec, str):
        s = spec.strip().lower()
        if s in SIDES:
            return s
        try:
            r, c = (int(v) for v in s.split(","))
        except ValueError:
            raise SettingsError(
                f"{name} {spec!r} is neither a cell 'R,C' nor a side ({', '.join(SIDES)})"
            ) from None
    else:
        try:
            r, c = spec
            if int(r) != r or int(c) != c:
                raise ValueError
            r, c = int(r), int(c)
        except (TypeError, ValueError):
            raise SettingsError(f"{name} {spec!r} is neither a cell (row, col) nor a side ({', '.join(SIDES)})") from None
    h, w = shape
    if not (0 <= r < h and 0 <= c < w):
        raise SettingsError(f"{name} cell ({r}, {c}) is off the {h}x{w} map")
    return (r, c)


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


def _values(rows: np.ndarray, team: str, path: str) -> tuple[float, float, np.ndarray]:
    """(log objective, log pts value, per-step log TSC) from per-step per-robot logs."""
    if rows.shape[0] == 0:
        return 0.0, 0.0, np.zeros(0)
    step = rows.sum(axis=1) if team == "tspr" else rows.min(axis=1)
    log_pts = float(step.sum())
    log_obj = log_pts if path == "pts" else float(step.min())
    return log_obj, log_pts, step


def evaluate_poses(lat: Lattice, tmap: ThreatMap, poses, *, team: str, path: str, model: str) -> dict:
    """Re-evaluate a path of internal poses ``(l, r, c)`` from the map alone.

    Returns the log objective, log pts value, log team survival and log robot
    survivals.  Raises ``ValueError`` if the path makes an illegal move.
    """
    rows = path_log_survival(lat, tmap, model, list(poses))
    log_obj, log_pts, _ = _values(rows, team, path)
    return {
        "log_objective": log_obj,
        "log_pts_value": log_pts,
        "log_team_survival": float(rows.sum()) if rows.size else 0.0,
        "log_robot_survival": rows.sum(axis=0) if rows.size else np.zeros(lat.offsets.shape[1]),
    }


def plan(
    harm,
    formation="column",
    *,
    robots: int | None = None,
    start="bottom",
    goal="top",
    team: str = "tspr",
    path: str = "pts",
    model: str = "discrete",
    rotation_step: int = 0,
    connectivity: int = 8,
    spacing: int = 1,
    sensing_range: float | None = None,
    obstacles=None,
) -> PlanResult:
    """Plan the path of maximal survivability for a formation across a threat map.

    Parameters
    ----------
    harm : array_like (H, W) or ThreatMap
        Harm probabilities in ``[0, 1]``; row 0 is the top ("forward").
    formation : str or list of (int, int)
        ``column``, ``line``, ``wedge``, ``diamond``, ``"r,c;r,c;..."`` or offsets.
    robots : int
        Team size for a built-in formation.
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
        0 for a rigid formation, or a divisor of 360 (90, 45, ...).
    connectivity : {4, 8}
        Translation moves.
    spacing, sensing_range : int, float
        Formation spacing and the control graph's sensing range (default: spacing).
    obstacles : array_like of bool, optional
        Cells no robot may occupy or sweep across.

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
    """
    t0 = time.perf_counter()
    tmap = as_threat_map(harm, obstacles)
    team = _check_choice("team criterion", team, TEAM_CRITERIA)
    path = _check_choice("path criterion", path, PATH_CRITERIA)
    model = _check_choice("model", model, MODELS)
    if connectivity not in (4, 8):
        raise SettingsError(f"connectivity must be 4 or 8, got {connectivity!r}")
    form = make_formation(formation, robots=robots, spacing=spacing, sensing_range=sensing_range,
                          rotation_step=rotation_step)
    start_spec = _parse_cell("start", start, tmap.shape)
    goal_spec = _parse_cell("goal", goal, tmap.shape)
    lat = build_lattice(tmap, form, connectivity)
    src = _start_nodes(lat, tmap, start_spec)
    goal_mask = _goal_mask(lat, tmap, goal_spec)

    mv = [np.array(v, dtype=np.int64) for v in zip(*[(m.dst, m.dr, m.dc) for m in lat.moves])]
    travel = np.array([sum(math.dist(a, b) for a, b in m.segments) for m in lat.moves])
    pred = np.empty(lat.n_poses, dtype=np.int64 if lat.n_poses >= 2**31 else np.int32)
    # a move (or pose) is free only if every cell it touches is harmless: without a harmless
    # cell there are no ties to break and the search runs the plain heap
    ties = bool((tmap.harm == 0).any())

    def walked():  # each search fills its own distances travelled
        return np.zeros(lat.n_poses) if ties else None

    h, w = lat.shape
    if model == "discrete":
        dtype = np.float64
        node_cost, legal = discrete_weights(lat, tmap, team)
        goal_bit = legal.dtype.type(1) << legal.dtype.type(lat.moves_per_layer)
        legal[goal_mask] |= goal_bit
        t_weights = time.perf_counter()

        def run(bottleneck, threshold):
            flags = legal.copy() if path == "pmm" else legal  # the search marks nodes in place
            return search_nodes(node_cost, flags, *mv, lat.layer_start, h, w, src, node_cost[src], bottleneck,
                                threshold, pred, travel, walked())
    else:
        dtype = np.float32 if len(lat.moves) * h * w > FLOAT32_ABOVE else np.float64
        cost = continuous_weights(lat, tmap, team, dtype=dtype)
        t_weights = time.perf_counter()

        def run(bottleneck, threshold):
            return search_edges(cost, *mv, lat.layer_start, src, np.zeros(len(src)), goal_mask, bottleneck,
                                threshold, pred, travel, walked())

    if path == "pts":
        node, _, settled = run(False, np.inf)
    else:  # pmm: the best bottleneck, then the best pts among paths that keep to it
        node, bottleneck, settled = run(True, np.inf)
        if node >= 0:
            # Equal weights can differ in the last bits when the same cells are summed in
            # another robot order (a column turned 180 degrees covers the same cells), so
            # "keeps to the bottleneck" allows a few ulps of the weights' dtype.
            slack = 64 * np.finfo(dtype).eps * max(1.0, bottleneck) if np.isfinite(bottleneck) else 0.0
            node, _, settled2 = run(False, bottleneck + slack)
            settled += settled2
    if node < 0:
        raise NoPathError(_no_path_reason(start_spec, goal_spec))
    poses_internal = _trace(pred, node, lat)
    t_search = time.perf_counter()

    ev = evaluate_poses(lat, tmap, poses_internal, team=team, path=path, model=model)
    poses = tuple((lat.rotation[l], r, c) for l, r, c in poses_internal)
    cells = tuple(
        tuple((r + int(dr), c + int(dc)) for dr, dc in lat.offsets[l]) for l, r, c in poses_internal
    )
    log_robot = tuple(float(x) for x in ev["log_robot_survival"])
    settings = {
        "team": team, "path": path, "model": model, "rotation_step": form.rotation_step,
        "connectivity": connectivity, "start": start_spec if isinstance(start_spec, str) else list(start_spec),
        "goal": goal_spec if isinstance(goal_spec, str) else list(goal_spec), "formation": form.name,
        "robots": form.robots, "spacing": form.spacing, "sensing_range": form.sensing_range,
        "map": tmap.name, "map_shape": list(tmap.shape),
    }
    stats = {
        "poses": int(lat.n_poses), "valid_poses": int(lat.valid.sum()), "moves_per_pose": len(lat.moves) // lat.n_layers,
        "settled": int(settled), "weights_dtype": np.dtype(dtype).name,
        "seconds_weights": round(t_weights - t0, 6), "seconds_search": round(t_search - t_weights, 6),
        "seconds_total": round(time.perf_counter() - t0, 6),
    }
    return PlanResult(
        objective=math.exp(ev["log_objective"]),
        log_objective=ev["log_objective"],
        pts_value=math.exp(ev["log_pts_value"]),
        log_pts_value=ev["log_pts_value"],
        poses=poses,
        cells=cells,
        team_survival=math.exp(ev["log_team_survival"]),
        log_team_survival=ev["log_team_survival"],
        robot_survival=tuple(math.exp(x) for x in log_robot),
        formation=form,
        settings=settings,
        stats=stats,
    )


def _trace(pred: np.ndarray, node: int, lat: Lattice) -> list[tuple[int, int, int]]:
    h, w = lat.shape
    out = []
    while node >= 0:
        l, rem = divmod(int(node), h * w)
        out.append((l, *divmod(rem, w)))
        node = int(pred[node])
    return out[::-1]


def _no_path_reason(start, goal) -> str:
    s = f"side {start!r}" if isinstance(start, str) else f"cell {tuple(start)}"
    g = f"side {goal!r}" if isinstance(goal, str) else f"cell {tuple(goal)}"
    return f"no path: the goal ({g}) is unreachable from the start ({s}); obstacles or the map's edges cut it off"


@dataclass(frozen=True)
class Choice:
    """Formation choice: the best plan and the table of every candidate, best first."""

    best: PlanResult
    table: tuple[dict, ...]


def choose(harm, formations=None, *, robots: int = 3, rotation_steps=None, **kwargs) -> Choice:
    """Solve the SRAF problem: plan for each candidate formation and return the best.

    Parameters
    ----------
    formations : list, optional
        Candidates (names or offset lists); default all built-ins for ``robots``
        robots (``diamond`` only when ``robots == 4``).
    rotation_steps : list of int, optional
        Rotation steps to try for each candidate (default: ``kwargs``'
        ``rotation_step`` or 0).
    **kwargs
        Passed to :func:`plan`.

    Examples
    --------
    >>> import numpy as np
    >>> ch = choose(np.full((6, 6), 0.1), robots=3)
    >>> [row["formation"] for row in ch.table][:1], ch.best.formation.name
    (['column'], 'column')
    """
    if formations is None:
        formations = [b for b in BUILTINS if b != "diamond" or robots == 4]
    if rotation_steps is None:
        rotation_steps = [kwargs.pop("rotation_step", 0)]
    else:
        kwargs.pop("rotation_step", None)
    entries = []  # (sort key, table row, result or None)
    for f in formations:
        for step in rotation_steps:
            row = {"formation": f if isinstance(f, str) else "custom", "rotation_step": step}
            try:
                res = plan(harm, f, robots=robots if isinstance(f, str) else None, rotation_step=step, **kwargs)
            except SrafError as exc:
                row.update(objective=0.0, log_objective=None, team_survival=0.0, expected_survivors=0.0,
                           steps=None, error=str(exc))
                entries.append(((False, -math.inf, -math.inf), row, None))
            else:
                row.update(objective=res.objective, log_objective=res.log_objective,
                           team_survival=res.team_survival, expected_survivors=res.expected_survivors,
                           steps=res.steps, error=None)
                # best first: higher objective, then higher pts value (the pmm tie-break)
                entries.append(((True, res.log_objective, res.log_pts_value), row, res))
    entries.sort(key=lambda e: e[0], reverse=True)
    if entries[0][2] is None:
        raise NoPathError("no candidate formation has a path: " + "; ".join(e[1]["error"] for e in entries))
    return Choice(entries[0][2], tuple(e[1] for e in entries))
