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
  criterion over the robots' ``S_i``: edge weights, :class:`EdgeWeights`; on lattices
  too large to store them (:data:`STENCIL_ABOVE`), :class:`StencilWeights`, the
  ``ln S`` fields from which the search computes each weight when it relaxes the move.

Each stencil is applied to every anchor position at once by shifting the
padded ``ln s`` array; the per-move assembly of the robots' values (and of
legality) is a compiled loop.  Nothing loops over cells in Python.

A new move model is a subclass of :class:`MoveModel` added to
:data:`MOVE_MODELS`; nothing else dispatches on the model's name.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from ..errors import SettingsError
from .geometry import segment_stencil
from .harm import Harm, ln_s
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
    "StencilWeights",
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
#: Above this many bytes of stored edge weights, the continuous model's weights are computed by the
#: search from the displacements' ``ln S`` fields when it relaxes each move (:class:`StencilWeights`).
#: A 5-robot wedge's 8 rotation layers have 18 moves a layer and 25 displacements: the fields take
#: a third of the stored float32 weights.  Measured (fresh processes, 2 shared cores): 2000 x 2000
#: stored 42 s at 3.3 GB peak, in the search 42 s at 1.5 GB; 4000 x 4000 (min of 3) stored 95 s at
#: 12.8 GB (weights 24.6 s + search 70.5 s), in the search 104 s at 5.2 GB (7.0 s + 97.1 s; bench B7b).
STENCIL_ABOVE = 2 * 2**30


@dataclass(frozen=True, eq=False)
class NodeWeights:
    """Weights of a node-weighted model: a move is worth the pose it enters.

    ``node_cost[v] = -ln TSC`` of pose ``v`` (flat over poses); bit ``q`` of
    ``legal[v]`` is set when the ``q``-th move of ``v``'s layer is legal from
    ``v``.  The integer type leaves two bits free above the moves' bits, for the
    search's goal and labelled marks (:func:`sraf.search._kernel.search_nodes`).
    ``move_cost`` (per move type), when given, is added to the pose entered by each
    move (a library's reshape cost): the search then keeps labels
    (:func:`sraf.search._kernel.search_nodes_costed`); ``None`` otherwise.
    """

    node_cost: np.ndarray
    legal: np.ndarray
    move_cost: np.ndarray | None = None

    @property
    def dtype(self) -> np.dtype:
        return self.node_cost.dtype


@dataclass(frozen=True, eq=False)
class EdgeWeights:
    """Weights of an edge-weighted model, pose-major: ``cost[l, r, c, q] = -ln TSC`` of the move.

    ``q`` is the move's index within layer ``l`` (``lat.moves[lat.layer_start[l] + q]``);
    :data:`ILLEGAL` where the move may not be taken or the layer has fewer moves.
    ``start_cost`` (flat over poses), when given, is what a path starting at a pose counts
    for it (the discrete model's start pose); ``None``: a start counts nothing.
    """

    cost: np.ndarray
    start_cost: np.ndarray | None = None

    @property
    def dtype(self) -> np.dtype:
        return self.cost.dtype


@dataclass(frozen=True, eq=False)
class StencilWeights:
    """Edge weights of the continuous model that the search computes when it relaxes each move, not stored.

    ``base[t, R, C]`` is ``ln S`` of the ``t``-th displacement (x robot field, field-minor) from the
    padded anchor ``(R - pad, C - pad)``; robot ``i`` of move ``k`` from anchor ``(r, c)`` reads
    ``base[terms[k, i, 0], r + pad + terms[k, i, 1], c + pad + terms[k, i, 2]]``, and the move is
    worth ``-(sum or min, use_min, over robots)`` of them plus ``move_cost[k]``, rounded to
    ``dtype``: the value :class:`EdgeWeights` would store (:func:`sraf.search._stencilkernel.search_stencil`).
    """

    base: np.ndarray
    terms: np.ndarray
    use_min: bool
    weight_dtype: np.dtype
    move_cost: np.ndarray | None = None

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(self.weight_dtype)


class WeightsSize(NamedTuple):
    """What a move model's weights will take, known before they are computed (:meth:`MoveModel.weights_size`)."""

    kind: type  # NodeWeights, EdgeWeights or StencilWeights: which search runs on them
    dtype: np.dtype  # of the weights
    peak: int  # bytes while they are computed
    held: int  # bytes of the weights themselves, held during the search
    flags: np.dtype | None  # the integer type of NodeWeights.legal (None for edge weights)

    def describe(self) -> str:
        """E.g. ``"edge weights float32"`` (``stencil``: computed by the search, rounded to that dtype)."""
        kind = {NodeWeights: "node", StencilWeights: "stencil"}.get(self.kind, "edge")
        return f"{kind} weights {np.dtype(self.dtype).name}"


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
    return np.array([ln_s(x) for x in h.ravel().tolist()]).reshape(h.shape)


def _robot_cell_logs(harm: Harm, robots, rows, cols) -> np.ndarray:
    """Each robot's own ``ln s`` of cells (``robots`` broadcast with ``rows, cols``); the paper's map read as today."""
    if harm.uniform:
        return cell_log_survival(harm.tmap, rows, cols)
    return harm.cell_log_survival(robots, rows, cols)


class MoveModel(ABC):
    """How a move's survivability comes from ``ln s``: weights for the search, and a path's per-step values."""

    #: the name users give (``model="..."``)
    name: ClassVar[str]
    #: the path's value counts its start pose (discrete) or only its moves (continuous)
    counts_start: ClassVar[bool]
    #: the model can plan with shielding (harm that depends on the whole pose)
    shields: ClassVar[bool] = False

    @abstractmethod
    def weights(self, lat: Lattice, harm: Harm | ThreatMap, team: str) -> NodeWeights | EdgeWeights:
        """The weights of every move of the lattice, for the search.

        ``harm`` is what the robots meet (:class:`~sraf.model.harm.Harm`: the map with its
        threat sources, shielding and vulnerabilities); a bare ThreatMap is the paper's model.
        """

    @abstractmethod
    def weights_size(self, size: LatticeSize, shape: tuple[int, int], fields: int = 1) -> WeightsSize:
        """What :meth:`weights` will take for a lattice of ``size`` on a map of ``shape``, before any work.

        ``fields`` is how many distinct per-robot fields the harm has (one per distinct
        vulnerability).  Raises :class:`~sraf.errors.SettingsError` when the model cannot take
        the lattice.
        """

    @abstractmethod
    def step_log_survival(self, harm: Harm | ThreatMap, cells: np.ndarray) -> np.ndarray:
        """Each robot's ``ln`` survivability at each step of a path.

        ``cells`` is ``(poses, robots, 2)``: each robot's cell at each pose.  Rows
        are the poses visited (``counts_start``) or the moves made.
        """

    def check(self, harm: Harm) -> None:
        """Refuse a harm model this move model cannot plan with (:class:`~sraf.errors.SettingsError`)."""
        if harm.shielding > 0.0 and not self.shields:
            raise SettingsError(shielding_refused(harm.shielding, self.name))

    def wait_weights(self, lat: Lattice, harm: Harm | ThreatMap, team: str) -> np.ndarray:
        """``-ln TSC`` of waiting one step at each pose (flat over poses): each robot ``1 ln s`` of its cell.

        The same in every model (DESIGN section 5.2): the discrete model counts the pose
        again, the continuous model's robots stay a whole step on their cells (each robot
        its own field, its teammates' shields where they stand).
        """
        return _node_costs(lat, Harm.of(harm), team).ravel()

    def wait_log_survival(self, harm: Harm | ThreatMap, cells: np.ndarray) -> np.ndarray:
        """Each robot's ``ln`` survivability of a wait at ``cells`` (``(waits, robots, 2)``): ``1 ln s`` of its cell."""
        return MOVE_MODELS["discrete"].step_log_survival(harm, cells)


def shielding_refused(shielding: float, model: str) -> str:
    """The message refusing ``shielding`` with a move model that cannot plan with it."""
    return (f"shielding {shielding:g} with the {model} model: a swept shielding model is not designed yet; "
            "use the discrete model or shielding 0")


def _combine(parts, team: str, shape) -> np.ndarray:
    """Team criterion over per-robot log survivabilities: sum (tspr) or min (tsvi)."""
    out = np.zeros(shape)
    for p in parts:
        if team == "tspr":
            out += p
        else:
            np.minimum(out, p, out=out)
    return out


def pose_log_tsc(lat: Lattice, lns_padded: np.ndarray, team: str, robot_fields=None) -> np.ndarray:
    """``ln TSC`` of every pose, shape ``(L, H, W)`` (meaningless where invalid).

    ``lns_padded`` is one padded ``ln s`` grid, or with ``robot_fields`` a stack of them
    of which robot ``i`` reads ``lns_padded[robot_fields[i]]``.
    """
    def field(i):
        return lns_padded if robot_fields is None else lns_padded[robot_fields[i]]

    return np.stack(
        [
            _combine((shifted(field(i), lat.pad, int(dr), int(dc), lat.shape) for i, (dr, dc) in enumerate(lat.offsets[l])),
                     team, lat.shape)
            for l in range(lat.n_layers)
        ]
    )


def lat_size(lat: Lattice) -> LatticeSize:
    """The counts of a built lattice that decide how a model stores its weights (as :func:`lattice_size` gives them)."""
    n_reshape = sum(1 for m in lat.moves if m.reshape)
    return LatticeSize(lat.n_layers, lat.offsets.shape[1], lat.moves_per_layer, len(lat.moves), lat.pad, 0,
                       n_reshape, lat.costed_moves)


def _node_costs(lat: Lattice, harm: Harm, team: str) -> np.ndarray:
    """``-ln TSC`` of every pose, ``(L, H, W)`` (meaningless where invalid)."""
    k = lat.offsets.shape[1]
    if harm.shielded:  # a robot's harm depends on where its teammates stand: a compiled loop over poses
        return np.negative(np.stack([harm.layer_log_tsc(lat.offsets[l], lat.valid[l], team)
                                     for l in range(lat.n_layers)]))
    if harm.uniform:
        lns = pad_grid(harm.tmap.log_survivability(), lat.pad, 0.0)
        return np.negative(pose_log_tsc(lat, lns, team))
    lns = pad_grid(harm.fields(k), lat.pad, 0.0)
    return np.negative(pose_log_tsc(lat, lns, team, harm.robot_fields(k)))


def _discrete_weights(lat: Lattice, harm: Harm, team: str) -> NodeWeights:
    """Node weights of the discrete model (see :class:`NodeWeights`)."""
    node_cost = _node_costs(lat, harm, team)
    dtype = _flags_dtype(lat.moves_per_layer)
    bits = np.zeros((lat.n_layers,) + lat.shape, dtype=dtype)
    for k, m in enumerate(lat.moves):
        q = dtype.type(k - int(lat.layer_start[m.src]))
        bits[m.src] |= lat.legal(k).astype(dtype) << q
    return NodeWeights(node_cost.ravel(), bits.ravel())


def _node_edges(size) -> bool:
    """The discrete model needs a weight per move, not per pose entered, on a lattice of ``size``.

    A library with more moves a layer than the flags have bits is searched move by move (a
    library's costed reshape moves keep node weights, with their costs per move type).  Never
    without a library: the node search is unchanged.
    """
    return size.reshape_moves > 0 and size.moves_per_layer + 2 > 64


def _discrete_edge_weights(lat: Lattice, harm: Harm, team: str) -> EdgeWeights:
    """The discrete model as edge weights: each move is worth the pose it enters plus its own cost."""
    node_cost = _node_costs(lat, harm, team)
    h, w = lat.shape
    cost = np.full((lat.n_layers, h, w, lat.moves_per_layer), ILLEGAL, dtype=_edge_dtype(len(lat.moves), h, w))
    _gather_nodes(node_cost, lat.move_cost, lat.layer_start, lat.pad, lat.valid_padded, lat.free_padded,
                  lat.has_obstacles, lat.tables, cost)
    return EdgeWeights(cost, node_cost.ravel())


@njit(cache=True, nogil=True, error_model="numpy")
def _gather_nodes(node_cost, move_cost, layer_start, pad, valid_padded, free_padded, sweeps, tables, cost):
    """``cost[l, r, c, q] = node_cost[pose entered] + move_cost[k]`` for the ``q``-th move ``k`` of layer ``l``
    where it is legal from ``(r, c)``, :data:`ILLEGAL` elsewhere."""
    _, h, w, _ = cost.shape
    dst, dr, dc = tables[1], tables[2], tables[3]
    for l in range(layer_start.shape[0] - 1):
        k0, k1 = layer_start[l], layer_start[l + 1]
        ok = np.empty((h, w), dtype=np.bool_)
        for k in range(k0, k1):
            legal_into(ok, valid_padded, free_padded, pad, sweeps, tables, k)
            d, a, b, extra = dst[k], dr[k], dc[k], move_cost[k]
            for r in range(h):
                for c in range(w):
                    if ok[r, c]:
                        cost[l, r, c, k - k0] = node_cost[d, r + a, c + b] + extra


def _add_move_costs(lat: Lattice, cost: np.ndarray) -> None:
    """Add each costed move's own cost to its legal weights (a plane per move type, not a loop over poses)."""
    for k in np.flatnonzero(lat.move_cost):
        l = lat.moves[k].src
        plane = cost[l, :, :, k - int(lat.layer_start[l])]
        plane[plane >= 0] += lat.move_cost[k]


def _continuous_weights(lat: Lattice, harm: Harm, team: str) -> EdgeWeights:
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
    k = lat.offsets.shape[1]
    # one ln s field per distinct robot field (one, the map's, in the paper's model)
    lns = pad_grid(harm.fields(k), 2 * p, 0.0)
    disp, terms = _gather_table(lat.moves)
    n_fields = len(lns)
    if n_fields > 1:  # base is displacement-major, field-minor: robot i reads base[d * F + field_i]
        terms = terms.copy()
        terms[:, :, 0] = terms[:, :, 0] * n_fields + np.array(harm.robot_fields(k), dtype=np.int64)[None, :]
    # ln S of each displacement (x field) from every padded anchor
    base = np.zeros((len(disp) * n_fields, h + 2 * p, w + 2 * p))
    for d, v in enumerate(disp):
        for f in range(n_fields):
            acc = base[d * n_fields + f]
            for r, c, coef in segment_stencil((0, 0), v):
                acc += coef * shifted(lns[f], p, r, c, acc.shape)
    dtype = _edge_dtype(len(lat.moves), h, w)
    cost = np.full((lat.n_layers, h, w, lat.moves_per_layer), ILLEGAL, dtype=dtype)
    _gather(base, terms, lat.layer_start, p, team == "tsvi", lat.valid_padded, lat.free_padded, lat.has_obstacles,
            lat.tables, cost)
    if lat.costed_moves:
        _add_move_costs(lat, cost)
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


def _stencil_weights(lat: Lattice, harm: Harm, team: str) -> StencilWeights:
    """The continuous model's weights as :class:`StencilWeights`: its ``ln S`` fields, not a weight per pose and move.

    The fields are the ``base`` of :func:`_continuous_weights`, computed alike (the same floats).
    """
    h, w = lat.shape
    p = lat.pad
    k = lat.offsets.shape[1]
    lns = pad_grid(harm.fields(k), 2 * p, 0.0)
    disp, terms = _gather_table(lat.moves)
    n_fields = len(lns)
    if n_fields > 1:  # displacement-major, field-minor: robot i reads base[d * F + field_i]
        terms = terms.copy()
        terms[:, :, 0] = terms[:, :, 0] * n_fields + np.array(harm.robot_fields(k), dtype=np.int64)[None, :]
    base = np.zeros((len(disp) * n_fields, h + 2 * p, w + 2 * p))
    for d, v in enumerate(disp):
        for f in range(n_fields):
            acc = base[d * n_fields + f]
            for r, c, coef in segment_stencil((0, 0), v):
                acc += coef * shifted(lns[f], p, r, c, acc.shape)
    del lns
    move_cost = lat.move_cost if lat.costed_moves else None
    return StencilWeights(base, terms, team == "tsvi", np.dtype(_edge_dtype(len(lat.moves), h, w)), move_cost)


def _stencil(size: LatticeSize, shape: tuple[int, int]) -> bool:
    """The continuous model computes its weights in the search (:class:`StencilWeights`) on a lattice of ``size``."""
    h, w = shape
    itemsize = np.dtype(_edge_dtype(size.moves, h, w)).itemsize
    return size.layers * h * w * size.moves_per_layer * itemsize > STENCIL_ABOVE


class Discrete(MoveModel):
    """The paper's discrete model: a robot entering a cell survives it with ``s`` of that cell."""

    name = "discrete"
    counts_start = True
    shields = True

    def weights(self, lat, harm, team):
        harm = Harm.of(harm)
        if lat.has_reshape and _node_edges(lat_size(lat)):
            return _discrete_edge_weights(lat, harm, team)
        weights = _discrete_weights(lat, harm, team)
        if lat.costed_moves:  # reshape moves cost more than the pose they enter
            return NodeWeights(weights.node_cost, weights.legal, lat.move_cost)
        return weights

    def weights_size(self, size, shape, fields=1):
        if _node_edges(size):  # as the continuous model's, with the node costs besides
            h, w = shape
            dtype = np.dtype(_edge_dtype(size.moves, h, w))
            poses = size.layers * h * w
            cost = poses * size.moves_per_layer * dtype.itemsize
            padded = fields * ((h + 2 * size.pad) * (w + 2 * size.pad) * 8 + 2 * h * w * 8)
            return WeightsSize(EdgeWeights, dtype, padded + 2 * poses * 8 + cost + h * w, cost + poses * 8, None)
        flags = _flags_dtype(size.moves_per_layer)  # checked first: it is the one limit of this model
        h, w = shape
        poses = size.layers * h * w
        # ln s, padded and not (one of each per robot field)
        padded = fields * ((h + 2 * size.pad) * (w + 2 * size.pad) * 8 + 2 * h * w * 8)
        # every pose's ln TSC is stacked, then negated into node_cost; the legal bits come after
        held = poses * (8 + flags.itemsize)
        if size.costed_moves:  # the costed search keeps a label and a state per pose
            held += poses * 9
        peak = padded + max(2 * poses * 8, held + 3 * h * w * flags.itemsize)
        return WeightsSize(NodeWeights, np.dtype(np.float64), peak, held, flags)

    def step_log_survival(self, harm, cells):
        harm = Harm.of(harm)
        cells = np.asarray(cells, dtype=np.int64)
        if harm.shielded:
            return harm.pose_log_survival(cells.reshape(-1, cells.shape[-2], 2)).reshape(cells.shape[:-1])
        robots = np.arange(cells.shape[-2]) if cells.ndim >= 2 else 0
        return _robot_cell_logs(harm, robots, cells[..., 0], cells[..., 1])


class Continuous(MoveModel):
    """The paper's continuous model (section IV-D): each robot's unit square swept along its segment."""

    name = "continuous"
    counts_start = False

    def weights(self, lat, harm, team):
        harm = Harm.of(harm)
        self.check(harm)
        if _stencil(lat_size(lat), lat.shape):
            return _stencil_weights(lat, harm, team)
        return _continuous_weights(lat, harm, team)

    def weights_size(self, size, shape, fields=1):
        h, w = shape
        p = size.pad
        dtype = np.dtype(_edge_dtype(size.moves, h, w))
        lns = fields * ((h + 4 * p) * (w + 4 * p) * 8 + 2 * h * w * 8)  # ln s, padded and not, per robot field
        base = fields * size.displacements * (h + 2 * p) * (w + 2 * p) * 8
        terms = size.moves * size.robots * 3 * 8
        if _stencil(size, shape):  # the fields are the weights, held by the search
            return WeightsSize(StencilWeights, dtype, lns + base + terms, base + terms, None)
        cost = size.layers * h * w * size.moves_per_layer * dtype.itemsize
        gather = size.moves_per_layer * h * w + size.moves * size.robots * 3 * 8  # one layer's legality, the terms
        return WeightsSize(EdgeWeights, dtype, lns + base + cost + gather, cost, None)

    def step_log_survival(self, harm, cells):
        harm = Harm.of(harm)
        self.check(harm)
        cells = np.asarray(cells, dtype=np.int64)
        n, k = cells.shape[:2]
        out = np.zeros((max(n - 1, 0), k))
        a, d = cells[:-1], cells[1:] - cells[:-1]
        # one stencil per displacement, read where the robots making it stand
        for v in {tuple(x) for x in d.reshape(-1, 2).tolist()}:
            t, i = np.nonzero((d[..., 0] == v[0]) & (d[..., 1] == v[1]))
            acc = np.zeros(len(t))
            for rr, cc, coef in segment_stencil((0, 0), v):
                ln = _robot_cell_logs(harm, i, a[t, i, 0] + rr, a[t, i, 1] + cc)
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
