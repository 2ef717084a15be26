"""What every picture of a plan shares: robot colours, step marks, threats, the map at a step.

Free of matplotlib, so the browser viewer (:mod:`sraf.plot.viewer`) and the
figures (:mod:`sraf.plot.plans`) read a plan the same way.  Inputs are read
defensively (duck-typed): a :class:`~sraf.search.planner.PlanResult`, or the
dict of its ``--json`` output, and whatever later models add to them
(``shapes`` per step, ``threats``, a stack of maps) is used when present and
ignored when not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.sight import visible
from ..model.timeline import map_index  # noqa: F401 (the one rule of docs/model.md §5.2, re-exported for pictures)
from ..settings import PlanSettings

__all__ = ["ROBOT_COLORS", "robot_color", "robot_dashes", "Mark", "step_marks", "label_interval", "label_steps",
           "ThreatMark", "read_threats", "ThreatTrack", "plan_threats", "sight_bits", "sight_blocked", "harm_stack",
           "map_index", "path_offsets", "sight_offsets"]

#: Okabe & Ito's colour-blind-safe palette (2008), ordered for contrast on the light-blue-to-black harm map
#: first: vermillion, bluish green, reddish purple, orange, yellow, blue, sky blue, grey.
ROBOT_COLORS = ("#D55E00", "#009E73", "#CC79A7", "#E69F00", "#F0E442", "#0072B2", "#56B4E9", "#999999")


def robot_color(i: int) -> str:
    """Robot ``i``'s colour (the palette repeats beyond eight robots, with another dash pattern)."""
    return ROBOT_COLORS[i % len(ROBOT_COLORS)]


def robot_dashes(i: int) -> str:
    """Robot ``i``'s line style: solid for the first eight, then dashed, then dotted (colours repeat)."""
    return ("-", "--", ":")[min(2, i // len(ROBOT_COLORS))]


@dataclass(frozen=True)
class Mark:
    """A step worth marking: ``kind`` is ``rotation``, ``wait`` or ``reshape``; ``robot`` is where it is drawn.

    For a rotation ``robot`` is the pivot (the robot that keeps its cell); for a
    wait or a reshape it is robot 0.  ``step`` is the pose the move arrives at.
    """

    step: int
    kind: str
    robot: int
    cell: tuple[int, int]


def _get(obj, name, default=None):
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


def step_marks(result) -> list[Mark]:
    """The rotation, reshape and wait steps of a plan (a PlanResult or its ``--json`` dict), in step order.

    A wait is a pose repeated (docs/model.md §5.2); a reshape is a change of
    ``shapes`` (5.4; read when the plan has it); a rotation is a change of layer
    within one shape, pivoting about the robot that keeps its cell.
    """
    poses = np.asarray(_get(result, "poses", ()), dtype=np.int64).reshape(-1, 3)
    cells = np.asarray(_get(result, "cells", ()), dtype=np.int64)
    shapes = _get(result, "shapes", None)
    shapes = (np.asarray(shapes) if shapes is not None and len(shapes) == len(poses)
              else np.zeros(len(poses), dtype=np.int64))
    if len(poses) < 2:
        return []
    # one comparison per step, as arrays: a reshape first, then a wait, then a change of layer
    reshape = shapes[1:] != shapes[:-1]
    wait = ~reshape & (poses[1:] == poses[:-1]).all(axis=1)
    turn = ~reshape & ~wait & (poses[1:, 0] != poses[:-1, 0])
    kept = (cells[1:] == cells[:-1]).all(axis=2)  # (steps, robots): who keeps its cell
    pivot = np.where(kept.any(axis=1), kept.argmax(axis=1), 0)
    out = []
    for t in np.flatnonzero(reshape | wait | turn) + 1:
        kind = "reshape" if reshape[t - 1] else "wait" if wait[t - 1] else "rotation"
        robot = int(pivot[t - 1]) if kind == "rotation" else 0
        out.append(Mark(int(t), kind, robot, (int(cells[t, robot, 0]), int(cells[t, robot, 1]))))
    return out


def label_interval(steps: int, most: int = 10) -> int:
    """A round interval (1, 2, 5, 10, 20, 50, ...) giving at most ``most`` step labels along a path of ``steps`` moves."""
    if steps <= most:
        return 1
    raw = steps / most
    base = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 5, 10):
        if m * base >= raw:
            return int(m * base)
    return int(10 * base)  # pragma: no cover - the loop always returns


def label_steps(cells, most: int = 10) -> list[int]:
    """Steps labelled along robot 0's path: every :func:`label_interval` steps, one label per cell."""
    cells = np.asarray(cells)
    n = len(cells)
    if n == 0:
        return []
    every = label_interval(n - 1, most)
    seen, out = set(), []
    for t in range(0, n, every):
        cell = (int(cells[t, 0, 0]), int(cells[t, 0, 1]))
        if cell not in seen:  # a robot waiting on a cell would stack labels on top of each other
            seen.add(cell)
            out.append(t)
    return out


@dataclass(frozen=True)
class ThreatMark:
    """A threat as drawn: centre ``(row, col)``, range in cells, and whether it needs a line of sight."""

    row: float
    col: float
    range: float
    line_of_sight: bool = False
    label: str = ""


def read_threats(*sources) -> list[ThreatMark]:
    """Threats from the first source that has any: a list of Threat values or dicts, or an object with ``threats``.

    A threat has ``position`` ``(row, col)`` (or ``row``/``col``), ``range`` and
    optionally ``line_of_sight`` (docs/model.md §5.1); ones that cannot be read are
    skipped (a picture never fails on a decoration).
    """
    for src in sources:
        if src is None:
            continue
        items = src if isinstance(src, list | tuple) else (
            tuple(_get(src, "threats", None) or ()) + tuple(_get(src, "merged_threats", None) or ()))
        if not items:
            continue
        out = []
        for t in items:
            pos = _get(t, "position", None)
            try:
                r, c = (float(pos[0]), float(pos[1])) if pos is not None else (float(_get(t, "row")), float(_get(t, "col")))
                rng = float(_get(t, "range", 0.0))
            except (TypeError, ValueError, IndexError):
                continue
            if math.isfinite(r) and math.isfinite(c) and math.isfinite(rng):
                out.append(ThreatMark(r, c, max(rng, 0.0), bool(_get(t, "line_of_sight", False)),
                                      str(_get(t, "profile", "") or "")))
        if out:
            return out
    return []


def sight_blocked(obstacles, source, targets) -> np.ndarray:
    """For each target cell centre, whether an obstacle blocks the line of sight from ``source`` to it.

    The planner's own exact test (:func:`sraf.model.sight.visible`, docs/model.md §5.1): a
    segment is blocked by an obstacle cell whose open interior it crosses; touching an
    edge or a corner does not block, and cells whose closed square holds the source never do.
    """
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    if obstacles is None or not np.asarray(obstacles).any() or not len(targets):
        return np.zeros(len(targets), dtype=bool)
    obstacles = np.ascontiguousarray(obstacles, dtype=np.bool_)
    pr, pc = float(source[0]), float(source[1])
    return np.array([not visible(pr, pc, float(r), float(c), obstacles) for r, c in targets], dtype=bool)


def harm_stack(tmap) -> tuple[np.ndarray, np.ndarray | None]:
    """The harm as a stack ``(T, H, W)`` (one map: ``T = 1``) and the obstacle mask, from a map or an array."""
    harm = np.asarray(_get(tmap, "harm", tmap), dtype=np.float64)
    if harm.ndim == 2:
        harm = harm[None]
    obstacles = _get(tmap, "obstacles", None)
    return harm, (None if obstacles is None else np.asarray(obstacles, dtype=bool))




@dataclass(frozen=True)
class ThreatTrack:
    """A threat as drawn along a plan: where it stands at each pose (one place unless it patrols), its range."""

    positions: tuple[tuple[float, float], ...]
    range: float
    line_of_sight: bool = False
    label: str = ""

    @property
    def moves(self) -> bool:
        """Whether it stands in more than one place along the plan (a patrol)."""
        return len(set(self.positions)) > 1

    def at(self, step: int) -> ThreatMark:
        """The threat at pose ``step`` (clamped to the plan)."""
        r, c = self.positions[max(0, min(len(self.positions) - 1, int(step)))]
        return ThreatMark(r, c, self.range, self.line_of_sight, self.label)


def _stack_threats(tmap, n_poses: int, after: str) -> list[ThreatTrack] | None:
    """A stack's threats at each pose: each map's threat sources, and its patrols where they stand then.

    A patrol's threat combined into the harm grid (no line of sight) is not a source of its map, but it
    is drawn all the same, where it walks.  ``None`` when the stack has no threats, or when its maps do not
    hold the same number of them (no threat can then be followed from step to step).
    """
    maps, patrols = _get(tmap, "maps", None), tuple(_get(tmap, "patrols", ()) or ())
    if not maps:
        return None
    from dataclasses import replace  # noqa: PLC0415 (only a stack needs it)

    per_pose = []
    for t in range(n_poses):
        idx = map_index(t, len(maps), after)
        sources = list(_get(maps[idx], "threats", ()) or ())
        baked = []
        for p in patrols:
            moved = replace(p.threat, position=p.position(idx))
            if moved in sources:
                sources.remove(moved)
            baked.append(moved)
        marks = read_threats(sources) + read_threats(baked)
        per_pose.append(marks)
    if not per_pose or not per_pose[0] or len({len(m) for m in per_pose}) != 1:
        return None
    return [ThreatTrack(tuple((m[j].row, m[j].col) for m in per_pose), per_pose[0][j].range,
                        per_pose[0][j].line_of_sight, per_pose[0][j].label) for j in range(len(per_pose[0]))]


def plan_threats(threats, tmap, result) -> list[ThreatTrack]:
    """The threats a picture of ``result`` on ``tmap`` draws, at each of its poses: the one rule of every picture.

    The first that has any: ``threats`` as given (Threat values or dicts); a stack of maps' threats,
    step by step (its patrols walking, docs/model.md §5.2); the plan's own ``threats`` (a PlanResult or its
    ``--json`` dict); the map's ``threats``.  The PNG figures, the animations and the browser viewer
    all read them here, so they draw the same threats for the same plan.
    """
    n = max(1, len(_get(result, "poses", ()) or ()))
    s = _get(result, "settings", None)  # a PlanResult's PlanSettings, or a --json dict's settings
    after = getattr(s, "after", None) or (s.get("after") if isinstance(s, dict) else None) or PlanSettings.after
    fixed = read_threats(threats)
    if not fixed:
        tracks = _stack_threats(tmap, n, after)
        if tracks:
            return tracks
        fixed = read_threats(result, None if _get(tmap, "maps", None) else tmap)
    return [ThreatTrack(((t.row, t.col),) * n, t.range, t.line_of_sight, t.label) for t in fixed]


def sight_bits(tracks, obstacles, cells) -> list[str]:
    """Per pose, for each line-of-sight threat and robot in order, ``"1"`` when an obstacle blocks the sight."""
    cells = np.asarray(cells, dtype=float)
    los = [t for t in tracks if t.line_of_sight]
    if not los or not len(cells):
        return []
    out = []
    for step, at in enumerate(cells):
        out.append("".join("1" if b else "0" for t in los
                           for b in sight_blocked(obstacles, t.positions[min(step, len(t.positions) - 1)], at)))
    return out


def path_offsets(k: int) -> np.ndarray:
    """How far (in cells, ``(d_row, d_col)``) robot ``i``'s path is drawn from its cells' centres.

    Robots that file through the same cells (a column walking along itself) would draw one line over
    another; each robot's line is shifted by its own amount along a direction that is parallel to no
    grid move (rows, columns, diagonals, knight's moves), so no two lines coincide.  At most
    ``0.36`` cells either side: a line stays inside its cells.
    """
    if k <= 1:
        return np.zeros((max(k, 0), 2))
    gap = min(0.18, 0.72 / (k - 1))
    rank = (np.arange(k) - (k - 1) / 2) * gap
    unit = np.array([0.38, 0.925])  # (row, col): about 22 degrees from the rows
    return rank[:, None] * unit[None, :]


def sight_offsets(source, targets, spacing: float = 0.35) -> np.ndarray:
    """Sideways shifts (cells, ``(d_row, d_col)``) that draw lines of sight from one threat as parallel lines.

    Lines from one point to robots in a row would merge into one bundle; each is shifted across the
    bundle's mean direction by its own rank, ``spacing`` cells apart, at both ends.
    """
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    if len(targets) <= 1:
        return np.zeros((len(targets), 2))
    d = targets.mean(axis=0) - np.asarray(source, dtype=float)
    norm = float(np.hypot(*d))
    if norm == 0.0:
        return np.zeros((len(targets), 2))
    across = np.array([-d[1], d[0]]) / norm
    # rank the robots across the bundle, so that shifted lines do not cross each other
    order = np.argsort(np.argsort(targets @ across, kind="stable"), kind="stable")
    rank = order - (len(targets) - 1) / 2
    return rank[:, None] * spacing * across[None, :]
