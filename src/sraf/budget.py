"""What a plan will cost, from its settings and the map's shape, before anything is allocated.

:func:`estimate` counts the poses (layers x H x W), the moves per layer, and the bytes of
every array a plan holds at its peak: the lattice's validity masks, the move model's
weights (the model itself says how it stores them: :meth:`sraf.model.moves.MoveModel.weights_size`),
the search's predecessors, distances and heap, and the move table.  :func:`check` compares
that with the memory this process may still use (:func:`sraf.memory.available_memory`) and refuses,
with a :class:`~sraf.errors.ResourceError` saying what it needs and what there is, what
cannot fit.  :func:`sraf.run_plan` checks every plan; scenario and sweep code may call
:func:`estimate` to refuse a whole sweep up front.

Work that no memory estimate bounds is counted from the settings too, and refused before it
starts: the maps of a stack (:data:`MAX_MAPS`, :func:`check_stack`, from :mod:`sraf.model.timeline`:
each is set up in Python), the threats a patrol stack places (:data:`MAX_PLACEMENTS`), the runs of a sweep
(:data:`MAX_RUNS`); a horizon counts only up to the time states that can matter
(:func:`binding_states`).

>>> from sraf.settings import PlanSettings
>>> est = estimate((5000, 5000), PlanSettings.build("column", robots=9, rotation_step=45, model="continuous"))
>>> est.poses, est.moves_per_layer, est.describe()
(200000000, 26, '8 layers x 5000 x 5000 poses, continuous, stencil weights float64')
>>> format_bytes(est.bytes), format_bytes(est.parts["search"])
('12.0 GiB', '11.8 GiB')
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import memory
from .errors import MapError, ResourceError, SrafError
from .memory import format_bytes
from .model.criteria import path_criterion
from .model.formation import Formation
from .model.lattice import LatticeSize, lattice_size, library_layers
from .model.moves import move_model
from .model.sight import threat_box
from .model.timeline import MAX_MAPS, MAX_PLACEMENTS, check_stack

__all__ = ["Estimate", "estimate", "check", "check_memory", "check_grid_fits", "out_of_memory",
           "index_dtype", "format_bytes", "MAX_MAPS", "MAX_PLACEMENTS", "MAX_RUNS", "check_stack", "binding_states"]

#: a move type in the move table: the Move, its tuple of segments and their cells, per robot
#: (measured with sys.getsizeof over a built table: 180-230 bytes a robot)
_TABLE_BYTES_PER_SEGMENT = 240


#: the most runs a sweep may expand to: each is a settings table, a key and a row in the store
#: (about 75 us and 1.1 KiB each to expand, measured: 10**5 runs are seconds, and hours to plan)
MAX_RUNS = 100_000
def binding_states(time_states: int, n_maps: int, poses: int) -> int:
    """The time states of a pass by step that can matter: ``time_states`` (a horizon + 1), at most ``n_maps x poses``.

    Exact: a pass by step runs only when the unbounded optimum arrives after the horizon, and
    that optimum is a path of the time-expanded search over the finite states ``(map state,
    pose)`` which visits each at most once, so it takes fewer than ``n_maps x poses`` steps;
    a larger horizon never binds, and the plan is the unbounded one.
    """
    return int(min(int(time_states), int(n_maps) * int(poses)))


def index_dtype(n_poses: int) -> np.dtype:
    """The integer type of pose numbers in the search (predecessors, heap): 32 bits while they fit."""
    return np.dtype(np.int64 if n_poses >= 2**31 else np.int32)


@dataclass(frozen=True)
class Estimate:
    """What one plan will take: sizes, and bytes per part at the plan's peak.

    ``parts`` maps a part to its bytes: the ``lattice`` and ``move table`` (held throughout),
    the ``weights`` while they are computed, and the ``search`` (its arrays and the weights
    it reads); the peak is the first two and the larger of the others.  ``work`` counts the
    robot-pose visits of building the lattice and the weights plus the moves the search may
    relax (a unit of work is a few nanoseconds of compiled code).
    """

    shape: tuple[int, int]
    layers: int
    robots: int
    poses: int
    moves_per_layer: int
    moves: int
    model: str
    weights: str
    parts: dict
    work: int

    @property
    def bytes(self) -> int:
        """Peak bytes of the whole plan."""
        p = self.parts
        return int(p["lattice"] + p["move table"] + max(p["weights"], p["search"]))

    def describe(self) -> str:
        """The sizes that decide the cost, e.g. ``8 layers x 5000 x 5000 poses, continuous, stencil weights float32``."""
        h, w = self.shape
        return f"{self.layers} layer{'s' if self.layers != 1 else ''} x {h} x {w} poses, {self.model}, {self.weights}"


def _threat_bytes(shape, threats, shielded: bool) -> int:
    """The threat sources' fields: each one's harm over its box, and with shielding the per-cell table of them."""
    total = 0
    for t in threats:
        r0, r1, c0, c1 = threat_box(t, shape)
        total += (r1 - r0) * (c1 - c0) * (8 + 1 + (8 + 8 + 8 if shielded else 0))  # harm, sight, table entry
    return total + (int(shape[0]) * int(shape[1]) * 8 if shielded else 0)  # the table's index per cell


def estimate(shape, settings, *, ties: bool = True, threats=(), stored: bool = False) -> Estimate:
    """The memory and work of planning with ``settings`` (a :class:`~sraf.settings.PlanSettings`) on a map of ``shape``.

    Nothing of the size of the map is allocated.  ``ties``: the map has harm-free cells, so
    the search also ranks equally safe paths by travel (unknown from the shape alone: counted
    unless told).  ``threats``: the map's threat sources (their fields are held while the
    weights are computed).  ``stored``: the weights a time-expanded search reads, never computed in
    the search (:meth:`sraf.model.moves.MoveModel.weights`).  Raises
    :class:`~sraf.errors.SettingsError` when the move model cannot take the formation at all (the
    discrete model's bit per move).
    """
    h, w = (int(x) for x in shape)
    f: Formation = settings.formation
    if settings.reshape:  # the union lattice of every shape's layers
        layers, shapes, _ = library_layers(f, settings.reshape)
        size: LatticeSize = lattice_size(layers, settings.connectivity, shapes, settings.reshape_reach,
                                         settings.reshape_cost)
    else:
        size = lattice_size(tuple(f.layers[j] for j in f.order), settings.connectivity)
    # one ln s field per distinct vulnerability (the robots that share one read the same field)
    fields = 1 if settings.vulnerability is None else len(set(settings.vulnerability))
    ws = move_model(settings.model).weights_size(size, (h, w), fields, stored=stored)
    shielded = settings.shielding > 0 and any(t.line_of_sight for t in threats)
    poses = size.layers * h * w
    p = size.pad
    idx = index_dtype(poses).itemsize
    # what the kernels of sraf.search._kernel allocate besides the predecessors: the weights' kind says
    tie = 8 if ties else 0  # each pose's travel ("walked"), and the heap entries' own
    kernel, walked = ws.search_bytes(poses, idx, ties, path_criterion(settings.path).bottleneck)
    # The heap holds the search's frontier, grown by doubling: a quarter of the poses is above what
    # large random and harm-free maps reach (it is at most one live entry per pose).
    heap = poses // 4 * (8 + idx + tie)
    parts = {
        "lattice": (size.layers + 1) * (h + 2 * p) * (w + 2 * p) + h * w,
        "move table": size.moves * size.robots * _TABLE_BYTES_PER_SEGMENT,
        "weights": ws.peak + _threat_bytes((h, w), threats, shielded),
        "search": ws.held + poses * idx + walked + kernel + heap,
    }
    work = poses * size.robots * 2 + poses * size.moves_per_layer
    return Estimate((h, w), size.layers, size.robots, poses, size.moves_per_layer, size.moves, settings.model,
                    ws.describe(), parts, int(work))


def check_memory(label: str, what: str, need: int, advice: str, error: type[SrafError] = ResourceError) -> None:
    """Refuse ``need`` bytes that exceed :func:`sraf.memory.available_memory`, before they are spent.

    The message is ``"{label}: {what} {need}, but {have} of memory is available; {advice}"``
    (``what`` ends in its verb: ``"the samples need"``).
    """
    have = memory.available_memory()
    if need > have:
        raise error(f"{label}: {what} {format_bytes(need)}, but {format_bytes(have)} of memory is available; {advice}")


def check_grid_fits(label: str, shape, error: type[SrafError] = MapError) -> None:
    """Refuse a map ``shape`` whose float64 harm grid alone exceeds :func:`sraf.memory.available_memory` (nothing allocated)."""
    rows, cols = (int(v) for v in shape)
    check_memory(label, f"the harm grid of a {rows}x{cols} map alone needs",
                 rows * cols * np.dtype(np.float64).itemsize, "use a smaller map", error)


def _advice(est: Estimate, formation: Formation) -> str:
    h, w = est.shape
    spans = [(max(r for r, _ in o) - min(r for r, _ in o) + 1, max(c for _, c in o) - min(c for _, c in o) + 1)
             for o in formation.layers.values()]
    if all(sr > h or sc > w for sr, sc in spans):
        sr, sc = min(spans)
        return (f"the formation spans {sr} x {sc} cells and fits on the {h} x {w} map in no layer: "
                "use a smaller spacing or fewer robots")
    tips = ["a smaller map"]
    if est.layers > 1:
        tips.append("fewer rotation layers")
    if est.model != "discrete":
        tips.append("the discrete model")
    return f"use {', '.join(tips[:-1])} or {tips[-1]}" if len(tips) > 1 else f"use {tips[0]}"


def _refusal(est: Estimate, formation: Formation, have: int) -> ResourceError:
    biggest = max(("weights", "search", "lattice", "move table"), key=est.parts.get)
    return ResourceError(
        f"the plan needs {format_bytes(est.bytes)} ({est.describe()}; the {biggest} alone "
        f"{format_bytes(est.parts[biggest])}) but {format_bytes(have)} of memory is available; {_advice(est, formation)}"
    )


def check(shape, settings, *, ties: bool = True, available: int | None = None, threats=()) -> Estimate:
    """:func:`estimate`, refused with a :class:`~sraf.errors.ResourceError` when it does not fit in memory.

    ``available`` (bytes) replaces :func:`sraf.memory.available_memory`.
    """
    est = estimate(shape, settings, ties=ties, threats=threats)
    have = memory.available_memory() if available is None else available
    if est.bytes > have:
        raise _refusal(est, settings.formation, have)
    return est


def out_of_memory(shape, settings) -> ResourceError:
    """The error for a MemoryError raised while planning anyway (the estimate was short, or memory went)."""
    est = estimate(shape, settings)
    return ResourceError(f"the plan ran out of memory: it needs about {format_bytes(est.bytes)} ({est.describe()}) "
                         f"and {format_bytes(memory.available_memory())} of memory is available; "
                         f"{_advice(est, settings.formation)}")
