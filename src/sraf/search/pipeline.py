"""One planning pipeline for every planner: what a plan sets up once, whichever search engine runs it.

A :class:`Pipeline` is built once from a map (or a map stack) and its
:class:`~sraf.settings.PlanSettings`.  It owns what the 2-D planner
(:mod:`sraf.search.planner`) and the time-expanded planner (:mod:`sraf.search.timed`) share:

- the ends: the start and goal resolved on the map, the start poses and the goal mask of the
  lattice, and the messages when a start does not fit or no path exists;
- the criteria and the move model, looked up once (:mod:`sraf.model.criteria`,
  :func:`~sraf.model.moves.move_model`);
- each map's :class:`~sraf.model.harm.Harm`, built once and kept with its visibility cache
  (the weights, the waits and the re-evaluation of the path read the same one);
- the tie rule (:mod:`sraf.search.tierule`, the one definition of "equally safe") and ``pmm``'s
  two passes (:meth:`Pipeline.two_pass`: the bottleneck, then the ``pts`` tie-break among the
  paths that keep to it);
- the statistics of a plan (:meth:`Pipeline.phase`, :meth:`Pipeline.stats`, :meth:`Pipeline.close`):
  the lattice's sizes, the poses settled, the weights' type and each phase's seconds, numba's
  compiling counted apart;
- Ctrl-C: the engines run their compiled searches through :func:`sraf.interrupt.interruptible` (a
  worker thread, stopped by a flag) and their long set-up through :func:`sraf.interrupt.in_worker`.

The engines — :func:`sraf.search.planner.run_plan`'s label-setting search over the implicit pose
lattice and :func:`sraf.search.timed.run_timed`'s search over (time state, pose) — are siblings
behind it; :func:`sraf.front`, :func:`sraf.compare` / :func:`sraf.choose` and the sweeps plan
through them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from ..errors import SettingsError
from ..model.criteria import path_criterion, team_criterion
from ..model.harm import Harm
from ..model.lattice import Lattice, build_lattice
from ..model.maps import ThreatMap
from ..model.moves import move_model
from ..model.timeline import MapStack
from ..settings import PlanSettings, parse_end, parse_start
from . import compiling, tierule

__all__ = ["Pipeline", "edge_mask", "start_nodes", "goal_mask", "no_path_reason"]

# ----------------------------------------------------------------------------- the ends


def edge_mask(lat: Lattice, l: int, side: str) -> np.ndarray:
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


def _sizes(lat: Lattice) -> str:
    """E.g. ``5 rows x 1 col; the map is 4x20``: layer 0's footprint and the map, why a side may have no place for it."""
    rows, cols = (int(n) + 1 for n in np.ptp(lat.offsets[0], axis=0))
    return f"{rows} row{'s' * (rows != 1)} x {cols} col{'s' * (cols != 1)}; the map is {lat.shape[0]}x{lat.shape[1]}"


def start_nodes(lat: Lattice, tmap: ThreatMap, spec) -> np.ndarray:
    """The flat start poses of ``spec`` (a side: every valid layer-0 pose with a robot on it; a cell: that pose).

    A pose ``(j, r, c)`` or ``(j, r, c, shape)`` (:func:`~sraf.settings.parse_start`): exactly that pose.
    """
    h, w = lat.shape
    if not isinstance(spec, str) and len(spec) in (3, 4):
        j, r, c = spec[:3]
        s = spec[3] if len(spec) == 4 else 0
        layers = [l for l in range(lat.n_layers) if lat.rotation[l] == j and lat.shape_of[l] == s]
        if not layers:
            kept = sorted({lat.rotation[l] for l in range(lat.n_layers) if lat.shape_of[l] == s})
            what = f"shape {s} has no layer {j}" if kept else f"there is no shape {s}"
            raise SettingsError(f"start pose {list(spec)}: {what}" + (f" (its layers: {kept})" if kept else ""))
        l = layers[0]
        if not lat.valid[l, r, c]:
            raise SettingsError(f"start pose {list(spec)} is invalid: {_why_not_fit(lat, tmap, l, r, c)}")
        return np.array([l * h * w + r * w + c], dtype=np.int64)
    if isinstance(spec, str):
        mask = edge_mask(lat, 0, spec)
        if not mask.any():
            raise SettingsError(f"start side {spec!r}: the formation (layer 0) fits nowhere along that edge: "
                                f"it is {_sizes(lat)}")
        return np.flatnonzero(mask).astype(np.int64)
    r, c = spec
    if not lat.valid[0, r, c]:
        raise SettingsError(f"start ({r}, {c}) is invalid: {_why_not_fit(lat, tmap, 0, r, c)}")
    return np.array([r * w + c], dtype=np.int64)


def goal_mask(lat: Lattice, tmap: ThreatMap, spec) -> np.ndarray:
    """The goal poses of ``spec`` over every layer, flat (a side: any robot on it; a cell: robot 0 there)."""
    goal = np.zeros((lat.n_layers,) + lat.shape, dtype=bool)
    if isinstance(spec, str):
        for l in range(lat.n_layers):
            goal[l] = edge_mask(lat, l, spec)
        if not goal.any():
            raise SettingsError(f"goal side {spec!r}: the formation fits nowhere along that edge: "
                                f"its layer 0 is {_sizes(lat)}")
    else:
        r, c = spec
        goal[:, r, c] = lat.valid[:, r, c]
        if not goal.any():
            raise SettingsError(f"goal ({r}, {c}) is invalid in every layer: {_why_not_fit(lat, tmap, 0, r, c)}")
    return goal.ravel()


def no_path_reason(start, goal) -> str:
    """The message when no legal path joins ``start`` and ``goal``."""
    s = f"side {start!r}" if isinstance(start, str) else f"{'pose' if len(start) > 2 else 'cell'} {tuple(start)}"
    g = f"side {goal!r}" if isinstance(goal, str) else f"cell {tuple(goal)}"
    return f"no path: the goal ({g}) is unreachable from the start ({s}); obstacles or the map's edges cut it off"


# ----------------------------------------------------------------------------- the pipeline


class Pipeline:
    """What one plan sets up once, for whichever engine searches it (see the module docstring).

    ``tmap`` is a :class:`~sraf.model.maps.ThreatMap` or a :class:`~sraf.model.timeline.MapStack`.
    The lattice, the ends and each map's harm are built on first use and kept.  ``started``: when
    the plan started (:func:`time.perf_counter`; default now), what its seconds count from.
    """

    def __init__(self, tmap: ThreatMap | MapStack, settings: PlanSettings, started: float | None = None):
        self.started = time.perf_counter() if started is None else started
        self._mark = self.started  # the end of the last phase timed
        self._seconds: dict[str, float] = {}
        self.compile_seconds = 0.0
        self.tmap, self.settings = tmap, settings
        self.stack = tmap if isinstance(tmap, MapStack) else None
        self.first = tmap.first if self.stack is not None else tmap
        self.start = parse_start("start", settings.start, self.first.shape, tmap=self.first)
        self.goal = parse_end("goal", settings.goal, self.first.shape, tmap=self.first)
        self.team = team_criterion(settings.team)
        self.path = path_criterion(settings.path)
        self.move = move_model(settings.model)
        self._harms: dict[int, Harm] = {}
        self._lattice: Lattice | None = None
        self._ends: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def maps(self) -> tuple[ThreatMap, ...]:
        return self.stack.maps if self.stack is not None else (self.tmap,)

    def harm(self, m: int = 0) -> Harm:
        """Map ``m``'s harm under the plan's harm model (shielding, vulnerability), built once."""
        if m not in self._harms:
            self._harms[m] = Harm.of(self.maps[m], self.settings)
        return self._harms[m]

    @property
    def ties(self) -> bool:
        """Equally safe paths are ranked by the robots' travel (docs/model.md §1): on every map.

        Ties are not only where moves cost exactly 0: the same harms entered in another order, or
        by the robots in another order, tie too (:mod:`sraf.search.tierule`), on any map.
        """
        return True

    @property
    def lattice(self) -> Lattice:
        """The implicit pose lattice of the formation (and its library) on the map, built once."""
        if self._lattice is None:
            s = self.settings
            self._lattice = build_lattice(self.first, s.formation, s.connectivity, s.reshape, s.reshape_reach,
                                          s.reshape_cost)
        return self._lattice

    def ends(self) -> tuple[np.ndarray, np.ndarray]:
        """``(start poses, goal mask)`` on the lattice (raises SettingsError when an end does not fit)."""
        if self._ends is None:
            self._ends = (start_nodes(self.lattice, self.first, self.start),
                          goal_mask(self.lattice, self.first, self.goal))
        return self._ends

    def no_path(self) -> str:
        """The message when no legal path joins the ends."""
        return no_path_reason(self.start, self.goal)

    def two_pass(self, run: Callable, dtype) -> tuple[int, int]:
        """Drive a search ``run(bottleneck, threshold) -> (node, label, settled)`` under the path criterion.

        ``pts``: one search.  ``pmm``: a bottleneck search, then a ``pts`` search restricted to
        the moves that keep to the bottleneck within the tie rule's slack (the tie-break).
        Returns ``(goal node or a negative code, poses settled)``.
        """
        if not self.path.bottleneck:
            node, _, settled = run(False, np.inf)
            return node, settled
        node, bottleneck, settled = run(True, np.inf)
        if node >= 0:
            node, _, more = run(False, tierule.threshold(bottleneck, dtype))
            settled += more
        return node, settled

    # ------------------------------------------------------------------------- statistics

    @contextmanager
    def phase(self, name: str | None = None) -> Iterator[None]:
        """Time a phase of the plan: its seconds run from the end of the last phase (or the start).

        numba's compiling inside it (:func:`sraf.search.compiling.watch`) is not planning time: it
        is counted apart (``seconds_compile``).  ``name``: the phase's ``seconds_{name}`` in
        :meth:`stats`; ``None``: only its compiling is counted.
        """
        with compiling.watch() as compile_time:
            yield
        self.compile_seconds += compile_time.seconds
        now = time.perf_counter()
        if name is not None:
            self._seconds[name] = now - self._mark - compile_time.seconds
        self._mark = now

    def stats(self, settled: int, dtype, **counts) -> dict:
        """The statistics of the plan so far: the lattice's sizes, ``counts``, the poses settled, the weights' type
        and the seconds of each phase timed (:meth:`close` adds the totals)."""
        lat = self.lattice
        out = {"poses": int(lat.n_poses), "valid_poses": int(lat.valid.sum()),
               "moves_per_pose": len(lat.moves) // lat.n_layers, **counts, "settled": int(settled),
               "weights_dtype": np.dtype(dtype).name}
        out.update({f"seconds_{k}": round(v, 6) for k, v in self._seconds.items()})
        return out

    def close(self, stats: dict) -> dict:
        """``stats`` with the plan's ``seconds_total`` (since it started, compiling apart) and ``seconds_compile``."""
        stats["seconds_total"] = round(time.perf_counter() - self.started - self.compile_seconds, 6)
        stats["seconds_compile"] = round(self.compile_seconds, 6)
        return stats
