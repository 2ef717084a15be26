"""Move models: how a move's survivability comes from ``ln s``, for the search and for a path.

A *move model* turns the map's ``ln s`` into what the search needs (the
weights of the lattice's moves) and re-evaluates a path: each robot's
``ln`` survivability at each step.  The two models of DESIGN.md are two such
turnings in front of one search engine (like scikit-image's ``MCP`` /
``MCP_Geometric``), registered in :data:`MOVE_MODELS`:

- ``discrete``: a move is worth the team survivability of the pose it enters
  (the path also counts its start pose): node weights, :class:`NodeWeights`;
- ``continuous``: robot ``i`` sliding along its segment gets
  ``ln S_i = sum(coef * ln s)`` over the segment's stencil
  (:func:`sraf.model.geometry.segment_stencil`); a move is worth the team
  criterion over the robots' ``S_i``: edge weights, :class:`EdgeWeights`.

Each stencil is applied to every anchor position at once by shifting the
padded ``ln s`` array; the per-move assembly of the robots' values (and of
legality) is a compiled loop.  Nothing loops over cells in Python.

A new move model is a subclass of :class:`MoveModel` added to
:data:`MOVE_MODELS`; nothing else dispatches on the model's name.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from ..errors import SettingsError
from .geometry import segment_stencil
from .lattice import Lattice, LatticeSize, legal_into, pad_grid, shifted
from .maps import ThreatMap

__all__ = [
    "ILLEGAL",
    "TEAM_CRITERIA",
    "MODELS",
    "MOVE_MODELS",
    "MoveModel",
    "NodeWeights",
    "EdgeWeights",
    "WeightsSize",
    "move_model",
    "team_log_value",
    "cell_log_survival",
    "pose_log_tsc",
]

#: Weight of a move that may not be taken (weights of legal moves are >= 0).
ILLEGAL = -1.0
TEAM_CRITERIA = ("tspr", "tsvi")
#: Above this many weight entries, edge weights are stored as float32 (sums stay float64
#: and the reported objective is always re-evaluated in float64 from the poses).
FLOAT32_ABOVE = 32_000_000


@dataclass(frozen=True, eq=False)
class NodeWeights:
    """Weights of a node-weighted model: a move is worth the pose it enters.

    ``node_cost[v] = -ln TSC`` of pose ``v`` (flat over poses); bit ``q`` of
    ``legal[v]`` is set when the ``q``-th move of ``v``'s layer is legal from
    ``v``.  The integer type leaves two bits free above the moves' bits, for the
    search's goal and labelled marks (:func:`sraf.search._kernel.search_nodes`).
    """

    node_cost: np.ndarray
    legal: np.ndarray

    @property
    def dtype(self) -> np.dtype:
        return self.node_cost.dtype


@dataclass(frozen=True, eq=False)
class EdgeWeights:
    """Weights of an edge-weighted model, pose-major: ``cost[l, r, c, q] = -ln TSC`` of the move.

    ``q`` is the move's index within layer ``l`` (``lat.moves[lat.layer_start[l] + q]``);
    :data:`ILLEGAL` where the move may not be taken or the layer has fewer moves.
    """

    cost: np.ndarray

    @property
    def dtype(self) -> np.dtype:
        return self.cost.dtype


class WeightsSize(NamedTuple):
    """What a move model's weights will take, known before they are computed (:meth:`MoveModel.weights_size`)."""

    kind: type  # NodeWeights or EdgeWeights: which search runs on them
    dtype: np.dtype  # of the weights
    peak: int  # bytes while they are computed
    held: int  # bytes of the weights themselves, held during the search
    flags: np.dtype | None  # the integer type of NodeWeights.legal (None for edge weights)

    def describe(self) -> str:
        """E.g. ``"edge weights float32"``."""
        return f"{'node' if self.kind is NodeWeights else 'edge'} weights {np.dtype(self.dtype).name}"


def _flags_dtype(moves_per_layer: int) -> np.dtype:
    """The unsigned type of the discrete search's flags: a bit per move of a layer and the search's two marks."""
    if moves_per_layer + 2 > 64:
        raise SettingsError(
            f"the formation has {moves_per_layer} moves per layer (8 translations and a rotation through every "
            "robot to each neighbouring layer); the discrete model supports at most 62: use fewer robots "
            "(at most 27 when rotating), rotation step 0, or the continuous model"
        )
    # 32 bits for every formation of up to 30 moves a layer, so that one compiled search serves them
    # all: each width compiles the search anew (seconds, first run only), while 8 or 16 bits bought
    # nothing measurable (2000x2000 single robot: 0.662 s with 16-bit flags, 0.672 s with 32-bit)
    return np.dtype(np.uint32 if moves_per_layer + 2 <= 32 else np.uint64)


def _edge_dtype(n_moves: int, h: int, w: int) -> type:
    return np.float32 if n_moves * h * w > FLOAT32_ABOVE else np.float64


def team_log_value(rows: np.ndarray, team: str) -> np.ndarray:
    """Team criterion over per-robot logs, per row: sum (tspr) or min (tsvi)."""
    if rows.shape[0] == 0:
        return np.zeros(0)
    return rows.sum(axis=1) if team == "tspr" else rows.min(axis=1)


def cell_log_survival(tmap: ThreatMap, rows, cols) -> np.ndarray:
    """``ln s`` of the given cells only (a path reads a few cells, not the whole map); ``-inf`` where harm is 1."""
    h = tmap.harm[np.asarray(rows), np.asarray(cols)]
    # math.log1p, not np.log1p: the two can differ in the last bit, and a path's value must not
    # depend on how many cells were read at once
    return np.array([_ln_s(x) for x in h.ravel().tolist()]).reshape(h.shape)


def _ln_s(harm: float) -> float:
    # 0.0 (not -0.0) where harm is 0, -inf (not an error) where it is 1
    return 0.0 if harm == 0.0 else math.log1p(-harm) if harm < 1.0 else -math.inf


class MoveModel(ABC):
    """How a move's survivability comes from ``ln s``: weights for the search, and a path's per-step values."""

    #: the name users give (``model="..."``)
    name: ClassVar[str]
    #: the path's value counts its start pose (discrete) or only its moves (continuous)
    counts_start: ClassVar[bool]

    @abstractmethod
    def weights(self, lat: Lattice, tmap: ThreatMap, team: str) -> NodeWeights | EdgeWeights:
        """The weights of every move of the lattice, for the search."""

    @abstractmethod
    def weights_size(self, size: LatticeSize, shape: tuple[int, int]) -> WeightsSize:
        """What :meth:`weights` will take for a lattice of ``size`` on a map of ``shape``, before any work.

        Raises :class:`~sraf.errors.SettingsError` when the model cannot take the lattice.
        """

    @abstractmethod
    def step_log_survival(self, tmap: ThreatMap, cells: np.ndarray) -> np.ndarray:
        """Each robot's ``ln`` survivability at each step of a path.

        ``cells`` is ``(poses, robots, 2)``: each robot's cell at each pose.  Rows
        are the poses visited (``counts_start``) or the moves made.
        """

    def wait_weights(self, lat: Lattice, tmap: ThreatMap, team: str) -> np.ndarray:
        """``-ln TSC`` of waiting one step at each pose (flat over poses): each robot ``1 ln s`` of its cell.

        The same in every model (DESIGN section 5.2): the discrete model counts the pose
        again, the continuous model's robots stay a whole step on their cells.
        """
        lns = pad_grid(tmap.log_survivability(), lat.pad, 0.0)
        return np.negative(pose_log_tsc(lat, lns, team)).ravel()

    def wait_log_survival(self, tmap: ThreatMap, cells: np.ndarray) -> np.ndarray:
        """Each robot's ``ln`` survivability of a wait at ``cells`` (``(waits, robots, 2)``): ``1 ln s`` of its cell."""
        cells = np.asarray(cells, dtype=np.int64)
        return cell_log_survival(tmap, cells[..., 0], cells[..., 1])


def _combine(parts, team: str, shape) -> np.ndarray:
    """Team criterion over per-robot log survivabilities: sum (tspr) or min (tsvi)."""
    out = np.zeros(shape)
    for p in parts:
        if team == "tspr":
            out += p
        else:
            np.minimum(out, p, out=out)
    return out


def pose_log_tsc(lat: Lattice, lns_padded: np.ndarray, team: str) -> np.ndarray:
    """``ln TSC`` of every pose, shape ``(L, H, W)`` (meaningless where invalid)."""
    return np.stack(
        [
            _combine((shifted(lns_padded, lat.pad, int(dr), int(dc), lat.shape) for dr, dc in lat.offsets[l]),
                     team, lat.shape)
            for l in range(lat.n_layers)
        ]
    )


def _discrete_weights(lat: Lattice, tmap: ThreatMap, team: str) -> NodeWeights:
    """Node weights of the discrete model (see :class:`NodeWeights`)."""
    lns = pad_grid(tmap.log_survivability(), lat.pad, 0.0)
    node_cost = np.negative(pose_log_tsc(lat, lns, team))
    dtype = _flags_dtype(lat.moves_per_layer)
    bits = np.zeros((lat.n_layers,) + lat.shape, dtype=dtype)
    for k, m in enumerate(lat.moves):
        q = dtype.type(k - int(lat.layer_start[m.src]))
        bits[m.src] |= lat.legal(k).astype(dtype) << q
    return NodeWeights(node_cost.ravel(), bits.ravel())


def _continuous_weights(lat: Lattice, tmap: ThreatMap, team: str) -> EdgeWeights:
    """Edge weights of the continuous model (see :class:`EdgeWeights`).

    A pose's moves are contiguous in memory, which is what the search reads together.

    A robot's ``ln S`` for a segment ``a -> b`` is the stencil of the displacement
    ``b - a`` shifted by ``a``.  Each displacement's stencil is applied to ``ln s`` once, as
    numpy array operations over the padded map; a compiled loop then gathers, for every
    move, its robots' shifted values into the team criterion (a few hundred moves times
    robots would otherwise be as many small numpy calls, which dominate on small maps).
    """
    h, w = lat.shape
    p = lat.pad
    lns = pad_grid(tmap.log_survivability(), 2 * p, 0.0)
    disp, terms = _gather_table(lat.moves)
    base = np.zeros((len(disp), h + 2 * p, w + 2 * p))  # ln S of each displacement from every padded anchor
    for v, acc in zip(disp, base):
        for r, c, coef in segment_stencil((0, 0), v):
            acc += coef * shifted(lns, p, r, c, acc.shape)
    dtype = _edge_dtype(len(lat.moves), h, w)
    cost = np.full((lat.n_layers, h, w, lat.moves_per_layer), ILLEGAL, dtype=dtype)
    _gather(base, terms, lat.layer_start, p, team == "tsvi", lat.valid_padded, lat.free_padded, lat.has_obstacles,
            lat.tables, cost)
    return EdgeWeights(cost)


@lru_cache(maxsize=64)
def _gather_table(moves):
    """Displacements of the robots' segments, and for each move each robot's (displacement index, start)."""
    disp = sorted({(b[0] - a[0], b[1] - a[1]) for m in moves for a, b in m.segments})
    index = {v: i for i, v in enumerate(disp)}
    terms = np.array([[(index[(b[0] - a[0], b[1] - a[1])], a[0], a[1]) for a, b in m.segments] for m in moves],
                     dtype=np.int64).reshape(len(moves), len(moves[0].segments), 3)
    terms.setflags(write=False)
    return disp, terms


@njit(cache=True, nogil=True, error_model="numpy")
def _gather(base, terms, layer_start, pad, use_min, valid_padded, free_padded, sweeps, tables, cost):
    """``cost[l, r, c, q] = -(sum or min over robots i of base[v_i, r + pad + a_i])`` for the
    ``q``-th move of layer ``l`` where it is legal from ``(r, c)``, :data:`ILLEGAL` elsewhere.

    Row by row: a layer's moves are summed into a small buffer of one map row each, then
    written pose-major, so every array involved stays in cache (whole-map planes made this
    memory-bound: 2.2 s instead of about 1.3 s at 1000x1000 x 8 layers).
    """
    _, h, w, _ = cost.shape
    for l in range(layer_start.shape[0] - 1):
        k0, k1 = layer_start[l], layer_start[l + 1]
        ok = np.empty((k1 - k0, h, w), dtype=np.bool_)
        for k in range(k0, k1):
            legal_into(ok[k - k0], valid_padded, free_padded, pad, sweeps, tables, k)
        acc = np.empty((k1 - k0, w))
        for r in range(h):
            acc[:] = 0.0
            for k in range(k0, k1):
                for i in range(terms.shape[1]):
                    row = base[terms[k, i, 0], r + pad + terms[k, i, 1]]
                    ac = pad + terms[k, i, 2]
                    out = acc[k - k0]
                    if use_min:
                        for c in range(w):  # contiguous: vectorised
                            out[c] = min(out[c], row[c + ac])
                    else:
                        for c in range(w):
                            out[c] += row[c + ac]
            for c in range(w):
                for q in range(k1 - k0):
                    cost[l, r, c, q] = -acc[q, c] if ok[q, r, c] else ILLEGAL


class Discrete(MoveModel):
    """The paper's discrete model: a robot entering a cell survives it with ``s`` of that cell."""

    name = "discrete"
    counts_start = True

    def weights(self, lat, tmap, team):
        return _discrete_weights(lat, tmap, team)

    def weights_size(self, size, shape):
        flags = _flags_dtype(size.moves_per_layer)  # checked first: it is the one limit of this model
        h, w = shape
        poses = size.layers * h * w
        padded = (h + 2 * size.pad) * (w + 2 * size.pad) * 8 + 2 * h * w * 8  # ln s, padded and not
        # every pose's ln TSC is stacked, then negated into node_cost; the legal bits come after
        held = poses * (8 + flags.itemsize)
        peak = padded + max(2 * poses * 8, held + 3 * h * w * flags.itemsize)
        return WeightsSize(NodeWeights, np.dtype(np.float64), peak, held, flags)

    def step_log_survival(self, tmap, cells):
        cells = np.asarray(cells, dtype=np.int64)
        return cell_log_survival(tmap, cells[..., 0], cells[..., 1])


class Continuous(MoveModel):
    """The paper's continuous model (section IV-D): each robot's unit square swept along its segment."""

    name = "continuous"
    counts_start = False

    def weights(self, lat, tmap, team):
        return _continuous_weights(lat, tmap, team)

    def weights_size(self, size, shape):
        h, w = shape
        p = size.pad
        dtype = np.dtype(_edge_dtype(size.moves, h, w))
        lns = (h + 4 * p) * (w + 4 * p) * 8 + 2 * h * w * 8  # ln s, padded and not
        base = size.displacements * (h + 2 * p) * (w + 2 * p) * 8
        cost = size.layers * h * w * size.moves_per_layer * dtype.itemsize
        gather = size.moves_per_layer * h * w + size.moves * size.robots * 3 * 8  # one layer's legality, the terms
        return WeightsSize(EdgeWeights, dtype, lns + base + cost + gather, cost, None)

    def step_log_survival(self, tmap, cells):
        cells = np.asarray(cells, dtype=np.int64)
        n, k = cells.shape[:2]
        out = np.zeros((max(n - 1, 0), k))
        a, d = cells[:-1], cells[1:] - cells[:-1]
        # one stencil per displacement, read where the robots making it stand
        for v in {tuple(x) for x in d.reshape(-1, 2).tolist()}:
            t, i = np.nonzero((d[..., 0] == v[0]) & (d[..., 1] == v[1]))
            acc = np.zeros(len(t))
            for rr, cc, coef in segment_stencil((0, 0), v):
                ln = cell_log_survival(tmap, a[t, i, 0] + rr, a[t, i, 1] + cc)
                # coefficients are positive, so -inf * coef stays -inf (no 0 * inf NaN)
                acc += coef * ln
            out[t, i] = acc
        return out


#: The move models, by name: the only place a model's name is looked up.
MOVE_MODELS: dict[str, MoveModel] = {m.name: m for m in (Discrete(), Continuous())}
MODELS = tuple(MOVE_MODELS)


def move_model(name: str) -> MoveModel:
    """The registered move model called ``name``."""
    try:
        return MOVE_MODELS[name]
    except KeyError:
        raise SettingsError(f"model {name!r} is unknown; choose one of {', '.join(MOVE_MODELS)}") from None
