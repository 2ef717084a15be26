"""The pose lattice: valid poses and the moves between them, kept implicit.

A pose ``(j, r, c)`` puts robot 0 at ``(r, c)`` and robot ``i`` at
``(r, c) + offset_i`` of rotation layer ``j``.  Poses are never listed: the
lattice is ``L`` layers of ``H x W`` anchor positions with a validity mask, and
a short table of *move types* (translation or pivot rotation), each the same
at every anchor position.  Internally layers are numbered ``0..L-1`` in the
order of their rotation indices; ``Lattice.rotation[l]`` maps back.

With a library of shapes (docs/model.md section 5.4) the lattice is the union of every
shape's kept layers, shape 0 (the formation) first: ``Lattice.shape_of[l]`` is the
shape of layer ``l`` and ``Lattice.rotation[l]`` its rotation index within that
shape; *reshape moves* join layers of different shapes, move types like rotations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import NamedTuple

import numpy as np
from numba import njit

from ..errors import SettingsError
from .formation import Formation, Offsets
from .geometry import sweep_cells
from .maps import ThreatMap

__all__ = ["Move", "MoveTable", "LatticeSize", "Lattice", "build_lattice", "lattice_size", "move_table", "legal_into",
           "legal_span", "shifted", "pad_grid", "library_layers"]

_STEPS8 = ((-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1), (1, -1), (-1, -1))
#: the eight knight moves of connectivity 16 (docs/model.md section 5.5), after the eight unit steps
_KNIGHTS = ((-2, 1), (-1, 2), (1, 2), (2, 1), (2, -1), (1, -2), (-1, -2), (-2, -1))


@dataclass(frozen=True)
class Move:
    """One move type from layer ``src`` to layer ``dst`` shifting the anchor by ``(dr, dc)``.

    ``segments[i] = (a, b)`` are robot ``i``'s start and end cells relative to the
    *source* anchor.  ``pivot`` is the robot that keeps its cell in a rotation
    (``None`` for translations and reshape moves).  ``reshape``: the move changes
    the shape (its layers belong to different shapes of a library).
    """

    src: int
    dst: int
    dr: int
    dc: int
    pivot: int | None
    segments: tuple[tuple[tuple[int, int], tuple[int, int]], ...]
    reshape: bool = False


class MoveTable(NamedTuple):
    """The move types of a formation's kept layers (what :func:`move_table` returns)."""

    moves: tuple[Move, ...]  # sorted by source layer
    layer_start: np.ndarray  # (L + 1,) index of each layer's first move
    pad: int  # how far any move's cells reach from the anchor
    tables: tuple  # (src, dst, dr, dc, sweep_start, sweep_cells) arrays, for compiled code
    travel: np.ndarray  # (M,) the distance the robots travel in each move, summed over robots


def shifted(padded: np.ndarray, pad: int, dr: int, dc: int, shape: tuple[int, int]) -> np.ndarray:
    """View of ``padded`` such that ``out[r, c] = original[r + dr, c + dc]``."""
    h, w = shape
    return padded[..., pad + dr : pad + dr + h, pad + dc : pad + dc + w]


@dataclass(frozen=True, eq=False)
class Lattice:
    """Valid poses and move types of a formation on a map."""

    shape: tuple[int, int]
    rotation: tuple[int, ...]
    offsets: np.ndarray  # (L, k, 2) int
    valid_padded: np.ndarray  # (L, H + 2 pad, W + 2 pad) bool, False outside the map
    free_padded: np.ndarray  # (H + 2 pad, W + 2 pad) bool, False outside the map
    has_obstacles: bool
    moves: tuple[Move, ...]  # sorted by src
    layer_start: np.ndarray  # (L + 1,) index of each layer's first move
    pad: int  # how far any stencil reaches from the anchor
    tables: tuple  # the moves as arrays, for compiled code (see move_table)
    travel: np.ndarray  # (M,) robots' total travel in each move
    #: the shape of each layer (0 = the formation, i = the library's i-th shape); all 0 without a library
    shape_of: tuple[int, ...] = ()
    #: (M,) what each move adds to its -ln team value (the reshape cost on reshape moves); None without a library
    move_cost: np.ndarray | None = None

    @property
    def has_reshape(self) -> bool:
        """The lattice holds several shapes (a library; it may still have no reshape move)."""
        return self.move_cost is not None

    @property
    def costed_moves(self) -> int:
        """How many move types add a cost of their own to the ``-ln`` team value (reshape moves, ``c > 0``)."""
        return 0 if self.move_cost is None else int(np.count_nonzero(self.move_cost))

    def move_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(dst, dr, dc)`` of every move, as the search kernel reads them."""
        return self.tables[1], self.tables[2], self.tables[3]

    def path_moves(self, poses) -> list[Move]:
        """The move making each step of a path of internal poses ``(l, r, c)``.

        Raises ``ValueError`` if a pose is invalid, no move joins two poses, or a
        robot sweeps across an obstacle.
        """
        by_key = self._move_index
        p = self.pad
        valid = self.valid
        for l, r, c in poses:
            if not valid[l, r, c]:
                raise ValueError(f"pose {(self.rotation[l], r, c)} is not valid")
        sweep_start, swept = self.tables[4], self.tables[5]
        out = []
        for (l0, r0, c0), (l1, r1, c1) in zip(poses[:-1], poses[1:]):
            k = by_key.get((l0, l1, r1 - r0, c1 - c0))
            if k is None:
                raise ValueError(f"no move joins pose {(self.rotation[l0], r0, c0)} to {(self.rotation[l1], r1, c1)}")
            # the robots' own cells are free (both poses are valid): only the cells swept between them are read,
            # as legal_span reads them, and none can be an obstacle on a map without one
            if self.has_obstacles:
                for rr, cc in swept[sweep_start[k]:sweep_start[k + 1]].tolist():
                    if not self.free_padded[p + r0 + rr, p + c0 + cc]:
                        raise ValueError(f"move from {(self.rotation[l0], r0, c0)} sweeps across obstacle "
                                         f"{(r0 + rr, c0 + cc)}")
            out.append(self.moves[k])
        return out

    @cached_property
    def _move_index(self) -> dict[tuple[int, int, int, int], int]:
        """Each move's index by ``(src, dst, dr, dc)`` (a frozen dataclass may still cache in its ``__dict__``)."""
        return {(m.src, m.dst, m.dr, m.dc): k for k, m in enumerate(self.moves)}

    def cells(self, poses) -> np.ndarray:
        """Each robot's cell at each pose, ``(poses, robots, 2)``, for internal poses ``(l, r, c)``."""
        p = np.asarray(poses, dtype=np.int64).reshape(-1, 3)
        return p[:, None, 1:] + self.offsets[p[:, 0]]

    @property
    def n_layers(self) -> int:
        return len(self.rotation)

    @property
    def n_poses(self) -> int:
        """Number of anchor positions times layers (valid or not)."""
        return self.n_layers * self.shape[0] * self.shape[1]

    @property
    def moves_per_layer(self) -> int:
        """The largest number of move types of any layer."""
        return int(np.diff(self.layer_start).max())

    @property
    def valid(self) -> np.ndarray:
        """``(L, H, W)`` mask of valid poses (every robot on a free cell of the map)."""
        p = self.pad
        return self.valid_padded[:, p:-p, p:-p]

    def legal(self, k: int) -> np.ndarray:
        """Mask over source anchors where move ``k`` is legal (see :func:`legal_into`)."""
        out = np.empty(self.shape, dtype=np.bool_)
        legal_into(out, self.valid_padded, self.free_padded, self.pad, self.has_obstacles, self.tables, k)
        return out


@njit(cache=True, nogil=True, error_model="numpy")
def legal_into(out, valid_padded, free_padded, pad, sweeps, tables, k):
    """Fill ``out[r, c]``: move ``k`` from anchor ``(r, c)`` is legal (row by row, :func:`legal_span`).

    Compiled loops call it (or :func:`legal_span`) once per move or row, not per cell: a call
    per cell with array arguments would cost reference counting per cell.
    """
    for r in range(out.shape[0]):
        legal_span(out[r], valid_padded, free_padded, pad, sweeps, tables, k, r, 0)


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def legal_span(out, valid_padded, free_padded, pad, sweeps, tables, k, r, c0):
    """Fill ``out[j]``: move ``k`` from anchor ``(r, c0 + j)`` is legal.

    Legal: the source and target poses are valid and, with obstacles (``sweeps``), no
    robot's body sweeps across one.  Both ends of every segment are on the map, so the
    sweep (inside their bounding box) is too.  The one implementation of the rule, for
    every caller.
    """
    src, dst, dr, dc, sweep_start, swept = tables
    s, d, a, b = src[k], dst[k], dr[k], dc[k]
    n = out.shape[0]
    rp, cp = r + pad, c0 + pad
    # slices from 0 rather than indices of unknown sign, so that the loops vectorise
    here, there = valid_padded[s, rp, cp:cp + n], valid_padded[d, rp + a, cp + b:cp + b + n]
    for j in range(n):
        out[j] = here[j] & there[j]
    if sweeps:
        for i in range(sweep_start[k], sweep_start[k + 1]):
            free = free_padded[rp + swept[i, 0], cp + swept[i, 1]:cp + swept[i, 1] + n]
            for j in range(n):
                out[j] &= free[j]


def pad_grid(a: np.ndarray, pad: int, value) -> np.ndarray:
    """``a`` with ``pad`` cells of ``value`` around its last two axes (what :func:`shifted` reads)."""
    out = np.full(a.shape[:-2] + (a.shape[-2] + 2 * pad, a.shape[-1] + 2 * pad), value, dtype=a.dtype)
    out[..., pad : pad + a.shape[-2], pad : pad + a.shape[-1]] = a
    return out


def _steps(connectivity: int) -> tuple[tuple[int, int], ...]:
    return _STEPS8[:4] if connectivity == 4 else _STEPS8 if connectivity == 8 else _STEPS8 + _KNIGHTS


def _rotations(layers: tuple[Offsets, ...], l: int):
    """``(neighbour layer, pivot, dr, dc)`` of each distinct rotation move out of layer ``l``.

    To the next kept layer either way round, through each pivot robot in turn; two pivots
    giving the same anchor shift give the same move (every robot's segment follows from the
    shift), so only the first is kept.
    """
    n = len(layers)
    here = layers[l]
    for nb in dict.fromkeys(((l + 1) % n, (l - 1) % n)):
        if nb == l:
            continue
        shifts: dict[tuple[int, int], int] = {}
        for i, (a, b) in enumerate(zip(here, layers[nb])):
            shifts.setdefault((a[0] - b[0], a[1] - b[1]), i)
        for (dr, dc), i in shifts.items():
            yield nb, i, dr, dc


def _reshape_shifts(here: Offsets, there: Offsets, reach: int):
    """Anchor shifts ``(dr, dc)`` of every reshape move from layer ``here`` to layer ``there``.

    Robot ``i`` goes from ``off_i`` to ``shift + off'_i``: every robot moves at most ``reach``
    cells (Chebyshev) when ``off_i - off'_i - reach <= shift <= off_i - off'_i + reach`` on
    both axes for all ``i``, a rectangle of shifts (empty when the shapes differ too much).
    """
    d = np.asarray(here, dtype=np.int64).reshape(-1, 2) - np.asarray(there, dtype=np.int64).reshape(-1, 2)
    lo, hi = d.max(axis=0) - reach, d.min(axis=0) + reach
    for dr in range(int(lo[0]), int(hi[0]) + 1):
        for dc in range(int(lo[1]), int(hi[1]) + 1):
            yield dr, dc


#: the most cells a library's move table may list for its reshape moves: each reshape move lists,
#: per robot, its segment and the cells it sweeps (up to ``reach`` of them), in Python: about 14 us a
#: cell (measured: reach 10 on three 3-robot shapes at 90 degrees is 35544 moves, 1.2e6 cells, 16 s), so
#: this is about five seconds; a reach of 100 asks for 10**9
MAX_RESHAPE_CELLS = 400_000


def _reshape_count(layers: tuple[Offsets, ...], shapes: tuple[int, ...], reach: int) -> int:
    """How many reshape moves :func:`move_table` lists, counted without listing them (a rectangle per pair of layers)."""
    arrays = [np.asarray(o, dtype=np.int64).reshape(-1, 2) for o in layers]
    total = 0
    for l in range(len(layers)):
        for m in range(len(layers)):
            if shapes[m] != shapes[l] and layers[m] != layers[l]:  # as _layer_moves and _reshape_shifts
                d = arrays[l] - arrays[m]
                a, b = (d.min(axis=0) - d.max(axis=0) + 2 * reach + 1).tolist()
                total += max(0, a) * max(0, b)
    return total


def _reshape_cells(layers, shapes, reach: int) -> int:
    return _reshape_count(layers, shapes, reach) * len(layers[0]) * (reach + 1)


def check_reshape_reach(layers: tuple[Offsets, ...], shapes: tuple[int, ...] | None, reach: int) -> None:
    """Refuse, before any is listed, a reshape ``reach`` whose moves would list more than :data:`MAX_RESHAPE_CELLS` cells."""
    if shapes is None or _reshape_cells(layers, shapes, reach) <= MAX_RESHAPE_CELLS:
        return
    lo, hi = 0, reach  # the largest reach that fits (0: none does); the count grows with the reach
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if _reshape_cells(layers, shapes, mid) <= MAX_RESHAPE_CELLS else (lo, mid - 1)
    tip = f"use a reshape reach of at most {lo}" if lo >= 1 else "use fewer shapes, rotation layers or robots"
    n = _reshape_count(layers, shapes, reach)
    raise SettingsError(f"reshape reach {reach}: the library's move table would list {n:.3g} reshape moves of "
                        f"{len(layers[0])} robots, each robot sweeping up to {reach} cells "
                        f"({_reshape_cells(layers, shapes, reach):.3g} cells); at most {MAX_RESHAPE_CELLS} are "
                        f"listed: {tip}")


def _layer_moves(layers: tuple[Offsets, ...], l: int, shapes: tuple[int, ...] | None, reach: int):
    """``(target layer, pivot, dr, dc, reshape)`` of each move out of layer ``l`` besides translations.

    Rotations go to the next kept layer of the same shape either way round; with ``shapes``
    (the shape of each layer), reshape moves go to every layer of every other shape.
    """
    if shapes is None:
        for nb, i, dr, dc in _rotations(layers, l):
            yield nb, i, dr, dc, False
        return
    members = [m for m in range(len(layers)) if shapes[m] == shapes[l]]
    for nb, i, dr, dc in _rotations(tuple(layers[m] for m in members), members.index(l)):
        yield members[nb], i, dr, dc, False
    for m in range(len(layers)):
        # a layer with the very offsets of this one is no other shape (a shape listed twice, or two shapes that
        # coincide when rotated): changing into it would only be a translation under another name
        if shapes[m] != shapes[l] and layers[m] != layers[l]:
            for dr, dc in _reshape_shifts(layers[l], layers[m], reach):
                yield m, None, dr, dc, True


def library_layers(formation: Formation, reshape=()) -> tuple[tuple[Offsets, ...], tuple[int, ...], tuple[int, ...]]:
    """The union lattice's layers: ``(offsets, shape, rotation index)`` of each, shape 0 (``formation``) first.

    >>> from sraf.model.formation import make_formation
    >>> offs, shapes, rot = library_layers(make_formation("column"), (make_formation("line"),))
    >>> shapes, rot, offs[1]
    ((0, 1), (0, 0), ((0, 0), (0, -1), (0, 1)))
    """
    offs, shapes, rot = [], [], []
    for s, f in enumerate((formation, *reshape)):
        for j in f.order:
            offs.append(f.layers[j])
            shapes.append(s)
            rot.append(j)
    return tuple(offs), tuple(shapes), tuple(rot)


class LatticeSize(NamedTuple):
    """What a formation's lattice will hold, known before it is built (see :func:`lattice_size`)."""

    layers: int
    robots: int
    moves_per_layer: int  # the most move types of any layer
    moves: int  # move types over all layers
    pad: int  # how far any move's cells reach from the anchor (as MoveTable.pad)
    displacements: int  # distinct robot displacements of the moves (an upper bound for huge teams)
    reshape_moves: int = 0  # reshape moves over all layers (0 without a library of shapes)
    costed_moves: int = 0  # moves with a cost of their own (the reshape moves when reshape_cost > 0)


@lru_cache(maxsize=64)
def lattice_size(layers: tuple[Offsets, ...], connectivity: int, shapes: tuple[int, ...] | None = None,
                 reach: int = 1, reshape_cost: float = 0.0) -> LatticeSize:
    """The counts of :func:`move_table` without building it: linear in layers x robots.

    A rotating team of ``k`` robots has about ``2 k`` rotations per layer, each listing ``k``
    segments, so the table itself grows as ``k`` squared: this is what says so first.
    ``shapes`` and ``reach`` as in :func:`move_table`; ``reshape_cost`` as in :func:`build_lattice`.

    >>> lattice_size(((((0, 0), (1, 0), (2, 0))),), 8)
    LatticeSize(layers=1, robots=3, moves_per_layer=8, moves=8, pad=3, displacements=8, reshape_moves=0, costed_moves=0)
    """
    check_reshape_reach(layers, shapes, reach)
    steps = _steps(connectivity)
    step_reach = max(max(abs(a), abs(b)) for a, b in steps)
    counts, pad, disp, exact, n_reshape = [], 1, set(steps), True, 0
    arrays = [np.asarray(o, dtype=np.int64).reshape(-1, 2) for o in layers]
    for l, here in enumerate(layers):
        rot = [(nb, i, dr, dc) for nb, i, dr, dc, _ in _layer_moves(layers, l, shapes, reach)]
        n_reshape += sum(1 for nb, *_ in rot if shapes is not None and shapes[nb] != shapes[l])
        counts.append(len(steps) + len(rot))
        pad = max(pad, int(np.abs(arrays[l]).max()) + step_reach)  # a translated robot reaches a step further
        for nb in {nb for nb, *_ in rot}:  # moved robots end at shift + their offset in the other layer
            shift = np.array([(dr, dc) for n, _, dr, dc in rot if n == nb], dtype=np.int64)
            there = arrays[nb]
            far = np.maximum(np.abs(shift.max(axis=0) + there.max(axis=0)), np.abs(shift.min(axis=0) + there.min(axis=0)))
            pad = max(pad, int(np.abs(shift).max()), int(far.max()))
        if exact and len(rot) * len(here) <= 1_000_000:
            for nb, _, dr, dc in rot:
                disp.update((dr + b[0] - a[0], dc + b[1] - a[1]) for a, b in zip(here, layers[nb]))
        else:
            exact = False
    n_moves = sum(counts)
    k = len(layers[0])
    if not exact:  # bounded by the segments listed and by the square the moves reach
        disp = range(min(n_moves * k, (4 * pad + 1) ** 2))
    return LatticeSize(len(layers), k, max(counts), n_moves, pad, len(disp), n_reshape,
                       n_reshape if reshape_cost > 0 else 0)


@lru_cache(maxsize=64)
def move_table(layers: tuple[Offsets, ...], connectivity: int, shapes: tuple[int, ...] | None = None,
               reach: int = 1) -> MoveTable:
    """Move types of a formation's kept layers (in cyclic order), as a :class:`MoveTable`.

    Translations: the 8 (or 4) unit steps inside a layer, and with connectivity 16 the eight
    knight moves.  Rotations: to the next kept layer either way round, through each pivot
    robot in turn (duplicates dropped).  With ``shapes`` (the shape of each layer, for a
    library of shapes), rotations stay within a shape, and reshape moves go from each layer
    to every layer of every other shape (unless its offsets are this layer's own: that is no
    change of shape), for every anchor shift where each robot (keeping its index) moves at
    most ``reach`` cells (Chebyshev) to its slot: moves listed after the layer's
    translations and rotations.
    ``pad`` is how far any move's cells reach from the anchor.  ``tables`` holds the moves
    as arrays for compiled code: ``(src, dst, dr, dc, sweep_start, sweep_cells)``, where
    ``sweep_cells[sweep_start[k]:sweep_start[k + 1]]`` are the cells (relative to the source
    anchor) that move ``k``'s robots sweep besides those of the two poses.  Cached: it
    depends on the formation only, not on the map.
    """
    check_reshape_reach(layers, shapes, reach)
    n = len(layers)
    moves: list[Move] = []
    for l, here in enumerate(layers):
        for dr, dc in _steps(connectivity):
            segs = tuple(((r, c), (r + dr, c + dc)) for r, c in here)
            moves.append(Move(l, l, dr, dc, None, segs))
        for nb, i, dr, dc, reshape in _layer_moves(layers, l, shapes, reach):
            segs = tuple((a, (dr + b[0], dc + b[1])) for a, b in zip(here, layers[nb]))
            moves.append(Move(l, nb, dr, dc, i, segs, reshape))
    pad = 1
    for m in moves:
        pad = max(pad, abs(m.dr), abs(m.dc), *(abs(v) for a, b in m.segments for v in (*a, *b)))
    starts = np.searchsorted([m.src for m in moves], np.arange(n + 1)).astype(np.int64)
    sweeps = []
    for m in moves:
        ends = {a for a, _ in m.segments} | {b for _, b in m.segments}
        sweeps.append(sorted({cell for a, b in m.segments if a != b for cell in sweep_cells(a, b)} - ends))
    sweep_start = np.cumsum([0] + [len(x) for x in sweeps]).astype(np.int64)
    cells = np.array([cell for x in sweeps for cell in x], dtype=np.int64).reshape(-1, 2)
    tables = tuple(np.array(v, dtype=np.int64) for v in zip(*[(m.src, m.dst, m.dr, m.dc) for m in moves]))
    tables += (sweep_start, cells)
    travel = np.array([sum(math.dist(a, b) for a, b in m.segments) for m in moves])
    for a in (starts, travel, *tables):
        a.setflags(write=False)
    return MoveTable(tuple(moves), starts, pad, tables, travel)


def build_lattice(tmap: ThreatMap, formation: Formation, connectivity: int = 8, reshape=(), reshape_reach: int = 1,
                  reshape_cost: float = 0.0) -> Lattice:
    """Valid poses and move types for ``formation`` on ``tmap`` (see :func:`move_table`).

    ``reshape``: the library's other shapes (:class:`Formation` values of as many robots),
    whose layers follow the formation's; each reshape move's ``-ln`` value gains
    ``reshape_cost`` (``Lattice.move_cost``).
    """
    if reshape:
        layers, shapes, rot = library_layers(formation, reshape)
    else:
        rot, shapes = formation.order, None
        layers = tuple(formation.layers[j] for j in rot)
    moves, starts, pad, tables, travel = move_table(layers, connectivity, shapes, reshape_reach)
    offs = np.array(layers, dtype=np.int64)
    free = tmap.free
    fp = pad_grid(free, pad, False)
    valid = np.zeros((len(rot),) + fp.shape, dtype=bool)
    for l in range(len(rot)):
        inner = valid[l, pad:-pad, pad:-pad]
        inner[...] = True
        for dr, dc in layers[l]:
            inner &= shifted(fp, pad, dr, dc, free.shape)
    move_cost = None
    if shapes is not None:
        move_cost = np.array([float(reshape_cost) if m.reshape else 0.0 for m in moves])
        move_cost.setflags(write=False)
    return Lattice(tmap.shape, rot, offs, valid, fp, not free.all(), moves, starts, pad, tables, travel,
                   shapes or (0,) * len(rot), move_cost)
