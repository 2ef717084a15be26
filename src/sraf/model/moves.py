"""Move models: how a move's survivability comes from ``ln s``, for the search and for a path.

A *move model* turns the map's ``ln s`` into what the search needs (the
weights of the lattice's moves) and re-evaluates a path: each robot's
``ln`` survivability at each step.  The two models of docs/model.md §1 are two such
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

The discrete model's pose values are numpy sums of the robots' shifted ``ln s``
grids; the continuous model's stencils, the per-move assembly of the robots'
values and legality are compiled loops (:func:`_gather`, a band of map rows at a
time).  Nothing loops over cells in Python.

A new move model is a subclass of :class:`MoveModel` added to
:data:`MOVE_MODELS`; nothing else dispatches on the model's name.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from ..errors import SettingsError
from .criteria import TEAM_CRITERIA, team_criterion
from .geometry import segment_stencil, stencil_table
from .harm import Harm, ln_s
from .lattice import Lattice, LatticeSize, legal_into, legal_span, pad_grid, shifted
from .maps import ThreatMap

__all__ = [
    "ILLEGAL",
    "TEAM_CRITERIA",
    "MODELS",
    "MOVE_MODELS",
    "MoveModel",
    "Weights",
    "SearchKernels",
    "NodeWeights",
    "EdgeWeights",
    "StencilWeights",
    "WeightsSize",
    "move_model",
    "register_move_model",
    "team_log_value",
    "cell_log_survival",
    "pose_log_tsc",
]

#: Weight of a move that may not be taken (weights of legal moves are >= 0).
ILLEGAL = -1.0
#: float32 edge weights, a memory option: ``None`` (the default) keeps every weight float64, so
#: the plan is optimal (to the tie rule's slack, :mod:`sraf.search.tierule`); a number stores the
#: continuous model's weights as float32 above that many entries (half their memory).  Each
#: weight is then rounded by at most ``2**-24`` of itself, so the plan found is optimal for the
#: rounded weights and its ``-ln`` value within a relative ``2**-23`` (1.2e-7) of the optimum:
#: two routes closer than that (mirror routes 3e-8 apart in harm) may be taken for one another.
#: Sums stay float64, and the reported objective is re-evaluated in float64 from the poses.
FLOAT32_ABOVE: int | None = None
#: Above this many bytes of stored edge weights, the continuous model's weights are computed by the
#: search from the displacements' ``ln S`` fields when it relaxes each move (:class:`StencilWeights`).
#: A 5-robot wedge's 8 rotation layers have 18 moves a layer and 25 displacements: the fields take
#: a third of the stored float32 weights.  Measured (fresh processes, 2 shared cores): 2000 x 2000
#: stored 42 s at 3.3 GB peak, in the search 42 s at 1.5 GB; 4000 x 4000 (min of 3) stored 95 s at
#: 12.8 GB (weights 24.6 s + search 70.5 s), in the search 104 s at 5.2 GB (7.0 s + 97.1 s; bench B7b).
#: With float64 weights by default (exactly optimal, issue 24) the limit is 512 MiB: at 1000 x 1000 x
#: 8 layers (bench B3, B5; side by side, this session) stored float64 weights took 4.48 s at 1455 MB peak,
#: computed in the search 4.29 s at 543 MB (the float32 weights of before: 3.57 s at 900 MB).
STENCIL_ABOVE = 2**29


class SearchKernels(NamedTuple):
    """The compiled searches the kinds of weights run on, handed in by the search layer.

    The model layer names what each kind needs; :mod:`sraf.search.planner` fills it from
    :mod:`sraf.search._kernel` and :mod:`sraf.search._stencilkernel` (the model never imports
    the search).  Every kernel takes a stop flag as its last argument (Ctrl-C).
    """

    nodes: Callable  # search_nodes
    nodes_costed: Callable  # search_nodes_costed
    edges: Callable  # search_edges
    stencil: Callable  # search_stencil
    tie_arrays: Callable  # the tie-breaking node search's work arrays


#: one pass of a search: ``(bottleneck, threshold) -> (kernel, its arguments but the stop flag)``
SearchPass = Callable[[bool, float], tuple[Callable, tuple]]


def _walked(lat: Lattice, ties: bool):
    """Each search's own travelled distances (only when there are ties to break)."""
    return np.zeros(lat.n_poses) if ties else None


class Weights(ABC):
    """A kind of weights: what a move model gives the search, with the search it runs on and what that costs.

    Each kind owns its kernel (:meth:`search`), its form for the time-expanded search
    (:meth:`time_stack`) and the memory of its search (:meth:`search_bytes`), so that the
    planners and :mod:`sraf.budget` call one method whatever the kind.
    """

    #: the kind in a plan's description (``"node"``: ``node weights float64``)
    label: ClassVar[str]

    @property
    @abstractmethod
    def dtype(self) -> np.dtype:
        """The type of the weights the search reads."""

    @abstractmethod
    def search(self, kernels: SearchKernels, lat: Lattice, src: np.ndarray, goal_mask: np.ndarray,
               pred: np.ndarray, ties: bool, bottleneck_path: bool) -> SearchPass:
        """Set up the search on these weights; returns what each pass of the path criterion runs.

        ``src``: the start poses (flat); ``goal_mask``: the goal poses (flat, bool); ``pred``: the
        predecessors, written by the search; ``ties``: equally safe paths are ranked by travel;
        ``bottleneck_path``: the path criterion runs two passes (pmm), the first a bottleneck one.
        """

    def time_stack(self, per: list, waits: Callable[[], np.ndarray], flags: np.dtype) -> tuple:
        """``(node_cost, edge_cost, edges, flags, move_cost)`` of the time-expanded search over one map's weights each.

        ``per``: this kind's weights of every map of the stack (``self`` is the first);
        ``waits()``: the stack of wait weights, ``(maps, poses)``; ``flags``: the integer type of
        the legal-move bits (:class:`sraf.search.timed.TimeWeights`).  ``move_cost`` is each move
        type's own cost added to the pose it enters, or ``None`` (edge weights carry theirs).
        """
        raise TypeError(f"no time-expanded search for weights of type {type(self).__name__}")

    @staticmethod
    def search_bytes(size: WeightsSize, poses: int, index_bytes: int, ties: bool, bottleneck_path: bool
                     ) -> tuple[int, int]:
        """``(kernel, walked)``: the bytes the search allocates besides its predecessors and heap.

        ``kernel``: its distances and states; ``walked``: each pose's travel, when ranking ties.
        The label-keeping searches' (edge and stencil weights): a distance and a state per pose.
        """
        return poses * (8 + 1), poses * (8 if ties else 0)


@dataclass(frozen=True, eq=False)
class NodeWeights(Weights):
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

    label: ClassVar[str] = "node"

    @property
    def dtype(self) -> np.dtype:
        return self.node_cost.dtype

    def search(self, kernels, lat, src, goal_mask, pred, ties, bottleneck_path):
        h, w = lat.shape
        dst, dr, dc = lat.move_arrays()
        node_cost, legal = self.node_cost, self.legal
        goal_bit = legal.dtype.type(1) << legal.dtype.type(lat.moves_per_layer)
        legal[goal_mask] |= goal_bit

        if self.move_cost is not None:  # a library's costed reshape moves: labels kept, flags only read
            def run(bottleneck, threshold):
                return kernels.nodes_costed, (node_cost, legal, self.move_cost, dst, dr, dc, lat.layer_start, h, w,
                                              src, node_cost[src], bottleneck, threshold, pred, lat.travel,
                                              _walked(lat, ties))
            return run

        def run(bottleneck, threshold):
            flags = legal.copy() if bottleneck_path else legal  # the search marks nodes in place
            return kernels.nodes, (node_cost, flags, dst, dr, dc, lat.layer_start, h, w, src, node_cost[src],
                                   bottleneck, threshold, pred, lat.travel,
                                   kernels.tie_arrays(lat.n_poses, pred.dtype) if ties else None)
        return run

    def time_stack(self, per, waits, flags):
        node = np.stack([w.node_cost for w in per])
        return node, np.zeros((1, 1)), False, self.legal.astype(flags), self.move_cost

    @staticmethod
    def search_bytes(size, poses, index_bytes, ties, bottleneck_path):
        # the flags' copy (pmm marks them twice); when ranking ties the search's own labels, travels,
        # marks and stack (written only where asked for: at most every pose); no travel array
        flags = poses * size.flags.itemsize if bottleneck_path else 0
        return flags + (poses * (17 + index_bytes) if ties else 0), 0


@dataclass(frozen=True, eq=False)
class EdgeWeights(Weights):
    """Weights of an edge-weighted model, pose-major: ``cost[l, r, c, q] = -ln TSC`` of the move.

    ``q`` is the move's index within layer ``l`` (``lat.moves[lat.layer_start[l] + q]``);
    :data:`ILLEGAL` where the move may not be taken or the layer has fewer moves.
    ``start_cost`` (flat over poses), when given, is what a path starting at a pose counts
    for it (the discrete model's start pose); ``None``: a start counts nothing.
    """

    cost: np.ndarray
    start_cost: np.ndarray | None = None

    label: ClassVar[str] = "edge"

    @property
    def dtype(self) -> np.dtype:
        return self.cost.dtype

    def search(self, kernels, lat, src, goal_mask, pred, ties, bottleneck_path):
        dst, dr, dc = lat.move_arrays()
        src_cost = np.zeros(len(src)) if self.start_cost is None else self.start_cost[src].astype(np.float64)

        def run(bottleneck, threshold):
            return kernels.edges, (self.cost, dst, dr, dc, lat.layer_start, src, src_cost, goal_mask, bottleneck,
                                   threshold, pred, lat.travel, _walked(lat, ties))
        return run

    def time_stack(self, per, waits, flags):
        edge = np.stack([w.cost.reshape(-1) for w in per])
        node = waits()
        legal = self.cost >= 0  # the same under every map: legality is static
        bits = np.zeros(legal.shape[:-1], dtype=flags)
        for q in range(legal.shape[-1]):
            bits |= legal[..., q].astype(flags) << flags.type(q)
        return node, edge, True, bits.ravel(), None


@dataclass(frozen=True, eq=False)
class StencilWeights(Weights):
    """Edge weights of the continuous model that the search computes when it relaxes each move, not stored.

    ``base[t, R, C]`` is ``ln S`` of the ``t``-th displacement (x robot field, field-minor) from the
    padded anchor ``(R - pad, C - pad)``; robot ``i`` of move ``k`` from anchor ``(r, c)`` reads
    ``base[terms[k, i, 0], r + pad + terms[k, i, 1], c + pad + terms[k, i, 2]]``, and the move is
    worth ``-(sum or min, use_min, over robots)`` of them plus ``move_cost[k]``, rounded to
    ``dtype``: the value :class:`EdgeWeights` would store (:func:`sraf.search._stencilkernel.search_stencil`).
    The time-expanded search reads stored weights (``stored=True``), never these.
    """

    base: np.ndarray
    terms: np.ndarray
    use_min: bool
    weight_dtype: np.dtype
    move_cost: np.ndarray | None = None

    label: ClassVar[str] = "stencil"

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(self.weight_dtype)

    def search(self, kernels, lat, src, goal_mask, pred, ties, bottleneck_path):
        def run(bottleneck, threshold):
            return kernels.stencil, (self.base, self.terms, self.use_min, self.dtype == np.float32, self.move_cost,
                                     lat.pad, lat.valid_padded, lat.free_padded, lat.has_obstacles, lat.tables,
                                     lat.layer_start, src, np.zeros(len(src)), goal_mask, bottleneck, threshold,
                                     pred, lat.travel, _walked(lat, ties))
        return run


class WeightsSize(NamedTuple):
    """What a move model's weights will take, known before they are computed (:meth:`MoveModel.weights_size`)."""

    kind: type[Weights]  # NodeWeights, EdgeWeights or StencilWeights: which search runs on them
    dtype: np.dtype  # of the weights
    peak: int  # bytes while they are computed
    held: int  # bytes of the weights themselves, held during the search
    flags: np.dtype | None  # the integer type of NodeWeights.legal (None for edge weights)

    def describe(self) -> str:
        """E.g. ``"edge weights float32"`` (``stencil``: computed by the search, rounded to that dtype)."""
        return f"{self.kind.label} weights {np.dtype(self.dtype).name}"

    def search_bytes(self, poses: int, index_bytes: int, ties: bool, bottleneck_path: bool) -> tuple[int, int]:
        """``(kernel, walked)`` bytes of the search on these weights (:meth:`Weights.search_bytes`)."""
        return self.kind.search_bytes(self, poses, index_bytes, ties, bottleneck_path)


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
    return np.float32 if FLOAT32_ABOVE is not None and n_moves * h * w > FLOAT32_ABOVE else np.float64


def team_log_value(rows: np.ndarray, team: str) -> np.ndarray:
    """Team criterion over per-robot logs, per row: sum (tspr) or min (tsvi)."""
    if rows.shape[0] == 0:
        return np.zeros(0)
    return team_criterion(team).combine(rows)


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
    #: bytes per pose and map its time-expanded search keeps beyond the weights (a per-pose field of its own)
    time_bytes_per_pose: ClassVar[int] = 0

    @abstractmethod
    def weights(self, lat: Lattice, harm: Harm | ThreatMap, team: str,
                stored: bool = False) -> NodeWeights | EdgeWeights | StencilWeights:
        """The weights of every move of the lattice, for the search.

        ``harm`` is what the robots meet (:class:`~sraf.model.harm.Harm`: the map with its
        threat sources, shielding and vulnerabilities); a bare ThreatMap is the paper's model.
        ``stored``: never :class:`StencilWeights` (the time-expanded search reads stored weights).
        """

    @abstractmethod
    def weights_size(self, size: LatticeSize, shape: tuple[int, int], fields: int = 1,
                     stored: bool = False) -> WeightsSize:
        """What :meth:`weights` will take for a lattice of ``size`` on a map of ``shape``, before any work.

        ``fields`` is how many distinct per-robot fields the harm has (one per distinct
        vulnerability); ``stored`` as in :meth:`weights`.  Raises
        :class:`~sraf.errors.SettingsError` when the model cannot take the lattice.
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

        The same in every model (docs/model.md section 5.2): the discrete model counts the pose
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


def pose_log_tsc(lat: Lattice, lns: np.ndarray, team: str, robot_fields=None) -> np.ndarray:
    """``ln TSC`` of every pose, shape ``(L, H, W)`` (meaningless where invalid).

    ``lns`` is one ``ln s`` grid ``(H, W)``, or with ``robot_fields`` a stack of them of which
    robot ``i`` reads ``lns[robot_fields[i]]``.  Team criterion over the robots: sum (tspr) or
    min (tsvi), in robot order, written into one array (no per-layer temporaries, no padded
    copy of the grid): each robot adds its cells over the anchors that keep it on the map, and
    reads 0 elsewhere (poses that are invalid anyway).
    """
    h, w = lat.shape
    weakest = team_criterion(team).weakest
    out = np.empty((lat.n_layers,) + lat.shape)
    for l in range(lat.n_layers):
        acc = out[l]
        for i, (dr, dc) in enumerate(lat.offsets[l]):
            grid = lns if robot_fields is None else lns[robot_fields[i]]
            dr, dc = int(dr), int(dc)
            r0, r1, c0, c1 = max(0, -dr), min(h, h - dr), max(0, -dc), min(w, w - dc)  # anchors, robot on the map
            if r0 >= r1 or c0 >= c1:
                if i == 0:
                    acc[...] = 0.0
                continue
            part = grid[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            box = acc[r0:r1, c0:c1]
            if i == 0:
                if (r0, r1, c0, c1) != (0, h, 0, w):
                    acc[...] = 0.0
                box[...] = part
            elif not weakest:
                box += part
            else:
                np.minimum(box, part, out=box)
    return out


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
    if harm.uniform and lat.n_layers == 1 and not lat.offsets.any():  # one robot: its cell's ln s, a fresh array
        tsc = harm.tmap.log_survivability()[None]
    elif harm.uniform:
        tsc = pose_log_tsc(lat, harm.tmap.log_survivability(), team)
    else:
        tsc = pose_log_tsc(lat, harm.fields(k), team, harm.robot_fields(k))
    return np.negative(tsc, out=tsc)


def _discrete_weights(lat: Lattice, harm: Harm, team: str) -> NodeWeights:
    """Node weights of the discrete model (see :class:`NodeWeights`)."""
    node_cost = _node_costs(lat, harm, team)
    bits = np.empty((lat.n_layers,) + lat.shape, dtype=_flags_dtype(lat.moves_per_layer))
    if lat.has_obstacles:
        _legal_bits(bits, lat.layer_start, lat.pad, lat.valid_padded, lat.free_padded, lat.has_obstacles, lat.tables)
    else:
        _open_legal_bits(bits, lat.layer_start, lat.tables, _valid_boxes(lat))
    return NodeWeights(node_cost.ravel(), bits.ravel())


def _valid_boxes(lat: Lattice) -> np.ndarray:
    """On a map without obstacles, each layer's valid anchors: ``(L, 4)`` inclusive ``r0, r1, c0, c1``.

    An anchor is valid when every robot is on the map, ``0 <= r + dr_i < H`` and ``0 <= c + dc_i < W``
    for every offset: a box, empty when ``r0 > r1`` or ``c0 > c1``.
    """
    h, w = lat.shape
    off = lat.offsets  # (L, robots, 2)
    lo = np.maximum(0, -off.min(axis=1))
    hi = np.minimum(np.array([h - 1, w - 1]), np.array([h - 1, w - 1]) - off.max(axis=1))
    return np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1).astype(np.int64)


@njit(cache=True, nogil=True, error_model="numpy")
def _open_legal_bits(bits, layer_start, tables, boxes):
    """:func:`_legal_bits` on a map without obstacles, where a move is legal on a box of anchors.

    A move ``k`` of layer ``l`` is legal where its source anchor is in ``l``'s box and its target
    in ``dst[k]``'s box: a box too.  Inside every move's box (all but a few rows and columns at
    the map's edges) a pose's bits are all set, written a row at a time; only the edges test
    each move (2000x2000, one robot: 7 ms against 42 ms for a pass per move).
    """
    dst, dr, dc = tables[1], tables[2], tables[3]
    one = bits.dtype.type(1)
    for l in range(layer_start.shape[0] - 1):
        plane = bits[l]
        plane[:] = 0
        r0, r1, c0, c1 = boxes[l, 0], boxes[l, 1], boxes[l, 2], boxes[l, 3]
        k0, k1 = layer_start[l], layer_start[l + 1]
        box = np.empty((k1 - k0, 4), np.int64)
        i0, i1, j0, j1 = r0, r1, c0, c1  # inside every move's box
        every = bits.dtype.type(0)
        for k in range(k0, k1):
            q = k - k0
            d, a, b = dst[k], dr[k], dc[k]
            box[q, 0] = max(r0, boxes[d, 0] - a)
            box[q, 1] = min(r1, boxes[d, 1] - a)
            box[q, 2] = max(c0, boxes[d, 2] - b)
            box[q, 3] = min(c1, boxes[d, 3] - b)
            i0, i1 = max(i0, box[q, 0]), min(i1, box[q, 1])
            j0, j1 = max(j0, box[q, 2]), min(j1, box[q, 3])
            every |= one << bits.dtype.type(q)
        for r in range(r0, r1 + 1):
            inner = i0 <= r <= i1 and j0 <= j1
            if inner:
                plane[r, j0:j1 + 1] = every
            # the columns that test each move: the whole row, or the row's two edges beside its inside
            for e in range(2 if inner else 1):
                lo, hi = (c0, c1) if not inner else (c0, j0 - 1) if e == 0 else (j1 + 1, c1)
                for c in range(lo, hi + 1):
                    f = bits.dtype.type(0)
                    for q in range(k1 - k0):
                        if box[q, 0] <= r <= box[q, 1] and box[q, 2] <= c <= box[q, 3]:
                            f |= one << bits.dtype.type(q)
                    plane[r, c] = f


@njit(cache=True, nogil=True, error_model="numpy")
def _legal_bits(bits, layer_start, pad, valid_padded, free_padded, sweeps, tables):
    """``bits[l, r, c]``: bit ``q`` set where the ``q``-th move of layer ``l`` is legal from ``(r, c)``.

    One compiled pass per move over a reused mask (numpy's per-move casts, shifts and ors
    took three passes and temporaries each: 0.061 s against 0.042 s on a 2000x2000 map, one
    robot); on a map without obstacles :func:`_open_legal_bits` is used instead.
    """
    _, h, w = bits.shape
    one = bits.dtype.type(1)
    ok = np.empty((h, w), dtype=np.bool_)
    for l in range(layer_start.shape[0] - 1):
        plane = bits[l]
        plane[:] = 0
        for k in range(layer_start[l], layer_start[l + 1]):
            legal_into(ok, valid_padded, free_padded, pad, sweeps, tables, k)
            q = bits.dtype.type(k - layer_start[l])
            for r in range(h):
                for c in range(w):
                    if ok[r, c]:
                        plane[r, c] |= one << q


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
    ``b - a`` applied at ``a``.  One compiled loop (:func:`_gather`) applies each
    displacement's stencil to ``ln s`` and gathers, for every move, its robots' values into
    the team criterion, a band of map rows at a time: a whole-map field per displacement
    (25 of them for a wedge of 5) would be written to memory and read back, the one part of
    the weights that grew faster than the map (27x for 16x the cells).
    """
    h, w = lat.shape
    p = lat.pad
    lns, disp, terms = _channels(lat, harm)
    start, cells, coef = stencil_table(tuple(disp))
    # every entry is written by _gather (ILLEGAL included): no first pass over the array
    cost = np.empty((lat.n_layers, h, w, lat.moves_per_layer), dtype=_edge_dtype(len(lat.moves), h, w))
    _gather(lns, start, cells, coef, terms, lat.layer_start, p, team_criterion(team).weakest, lat.valid_padded, lat.free_padded,
            lat.has_obstacles, lat.tables, cost)
    if lat.costed_moves:
        _add_move_costs(lat, cost)
    return EdgeWeights(cost)


def _channels(lat: Lattice, harm: Harm):
    """What the continuous weights read: ``(lns, displacements, terms)``.

    ``lns`` holds one ``ln s`` field per distinct robot field (one, the map's, in the paper's
    model), padded by ``2 pad``; channel ``d * F + f`` is displacement ``d`` over field ``f``
    (displacement-major, field-minor), and ``terms[k, i]`` is robot ``i`` of move ``k``'s
    ``(channel, start row, start column)``.
    """
    k = lat.offsets.shape[1]
    lns = pad_grid(harm.fields(k), 2 * lat.pad, 0.0)
    disp, terms = _gather_table(lat.moves)
    if len(lns) > 1:
        terms = terms.copy()
        terms[:, :, 0] = terms[:, :, 0] * len(lns) + np.array(harm.robot_fields(k), dtype=np.int64)[None, :]
    return lns, disp, terms


@lru_cache(maxsize=64)
def _gather_table(moves):
    """Displacements of the robots' segments, and for each move each robot's (displacement index, start)."""
    disp = sorted({(b[0] - a[0], b[1] - a[1]) for m in moves for a, b in m.segments})
    index = {v: i for i, v in enumerate(disp)}
    terms = np.array([[(index[(b[0] - a[0], b[1] - a[1])], a[0], a[1]) for a, b in m.segments] for m in moves],
                     dtype=np.int64).reshape(len(moves), len(moves[0].segments), 3)
    terms.setflags(write=False)
    return disp, terms


#: map columns per band of :func:`_gather`: its buffers stay in the core's own cache
_GATHER_COLUMNS = 256


@njit(cache=True, nogil=True, error_model="numpy")
def _gather(lns, st_start, st_cells, st_coef, terms, layer_start, pad, use_min, valid_padded, free_padded, sweeps,
            tables, cost):
    """``cost[l, r, c, q] = -(sum or min over robots i of ln S_i)`` for the ``q``-th move of layer ``l``
    where it is legal from ``(r, c)``, :data:`ILLEGAL` elsewhere (and past the layer's moves).

    Robot ``i`` of move ``k`` reads channel ``ch = terms[k, i, 0]`` (displacement
    ``ch // F`` of the stencil table, field ``ch % F`` of ``lns``, ``F = len(lns)``) at
    ``(r + terms[k, i, 1], c + terms[k, i, 2])``; channel ``ch`` at padded ``(R, C)`` is the
    stencil's sum over ``lns[f]`` (padded by ``2 pad``) at ``(R + pad + row, C + pad + col)``,
    accumulated in the stencil's order from 0.0.

    By bands of :data:`_GATHER_COLUMNS` columns, row by row: each channel row is computed
    once into a ring of the rows the robots' starts span, a layer's moves are summed into a
    buffer of one band row each, then written pose-major, so every array but ``lns`` and
    ``cost`` stays in cache (whole-map fields per channel made it memory-bound).
    """
    n_layers, h, w, n_q = cost.shape
    n_fields = lns.shape[0]
    n_ch = (st_start.shape[0] - 1) * n_fields
    a_lo, a_hi, c_lo, c_hi = 0, 0, 0, 0
    for k in range(terms.shape[0]):
        for i in range(terms.shape[1]):
            a_lo, a_hi = min(a_lo, terms[k, i, 1]), max(a_hi, terms[k, i, 1])
            c_lo, c_hi = min(c_lo, terms[k, i, 2]), max(c_hi, terms[k, i, 2])
    m = a_hi - a_lo + 1  # ring rows: channel row R lives in ring[:, R % m]
    span = min(w, _GATHER_COLUMNS)
    ring = np.empty((n_ch, m, span + c_hi - c_lo))
    acc = np.empty((n_q, span))
    ok = np.empty((n_q, span), dtype=np.bool_)
    for c0 in range(0, w, span):
        tw = min(span, w - c0)
        bw = tw + c_hi - c_lo  # ring column j is padded column C = c0 + pad + c_lo + j
        nxt = pad + a_lo  # the next channel row to compute
        for r in range(h):
            while nxt <= r + pad + a_hi:
                s = nxt % m
                for ch in range(n_ch):
                    d, f = ch // n_fields, ch % n_fields
                    out = ring[ch, s]
                    out[:bw] = 0.0
                    for e in range(st_start[d], st_start[d + 1]):
                        off = c0 + 2 * pad + c_lo + st_cells[e, 1]
                        # a slice from 0, not row[off + j]: an index of unknown sign keeps numba's
                        # negative-index check in the loop, which then does not vectorise
                        row = lns[f, nxt + pad + st_cells[e, 0], off:off + bw]
                        x = st_coef[e]
                        for j in range(bw):
                            out[j] += x * row[j]
                nxt += 1
            for l in range(n_layers):
                k0, k1 = layer_start[l], layer_start[l + 1]
                for k in range(k0, k1):
                    legal_span(ok[k - k0, :tw], valid_padded, free_padded, pad, sweeps, tables, k, r, c0)
                    out = acc[k - k0]
                    out[:tw] = 0.0
                    for i in range(terms.shape[1]):
                        j0 = terms[k, i, 2] - c_lo
                        row = ring[terms[k, i, 0], (r + pad + terms[k, i, 1]) % m, j0:j0 + tw]
                        if use_min:
                            for c in range(tw):
                                out[c] = min(out[c], row[c])
                        else:
                            for c in range(tw):
                                out[c] += row[c]
                dst = cost[l, r, c0:c0 + tw]
                for c in range(tw):
                    for q in range(k1 - k0):
                        dst[c, q] = -acc[q, c] if ok[q, c] else ILLEGAL
                    for q in range(k1 - k0, n_q):
                        dst[c, q] = ILLEGAL


def _stencil_weights(lat: Lattice, harm: Harm, team: str) -> StencilWeights:
    """The continuous model's weights as :class:`StencilWeights`: its ``ln S`` fields, not a weight per pose and move.

    Each field is the stencil's sum over ``ln s`` from 0.0 in the stencil's order, products then sums,
    as :func:`_gather` computes its channel rows: the same floats (tests/test_stencil.py checks the
    plans against the stored weights' to the settled count).
    """
    h, w = lat.shape
    p = lat.pad
    lns, disp, terms = _channels(lat, harm)
    n_fields = len(lns)
    base = np.zeros((len(disp) * n_fields, h + 2 * p, w + 2 * p))
    for d, v in enumerate(disp):
        for f in range(n_fields):
            acc = base[d * n_fields + f]
            for r, c, coef in segment_stencil((0, 0), v):
                acc += coef * shifted(lns[f], p, r, c, acc.shape)
    del lns
    move_cost = lat.move_cost if lat.costed_moves else None
    return StencilWeights(base, terms, team_criterion(team).weakest, np.dtype(_edge_dtype(len(lat.moves), h, w)), move_cost)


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

    def weights(self, lat, harm, team, stored=False):
        harm = Harm.of(harm)
        if lat.has_reshape and _node_edges(lat_size(lat)):
            return _discrete_edge_weights(lat, harm, team)
        weights = _discrete_weights(lat, harm, team)
        if lat.costed_moves:  # reshape moves cost more than the pose they enter
            return NodeWeights(weights.node_cost, weights.legal, lat.move_cost)
        return weights

    def weights_size(self, size, shape, fields=1, stored=False):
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
    time_bytes_per_pose = 8  # each pose's ln S of standing still: a wait's weight over the stack

    def weights(self, lat, harm, team, stored=False):
        harm = Harm.of(harm)
        self.check(harm)
        if not stored and _stencil(lat_size(lat), lat.shape):
            return _stencil_weights(lat, harm, team)
        return _continuous_weights(lat, harm, team)

    def weights_size(self, size, shape, fields=1, stored=False):
        h, w = shape
        p = size.pad
        dtype = np.dtype(_edge_dtype(size.moves, h, w))
        lns = fields * ((h + 4 * p) * (w + 4 * p) * 8 + 2 * h * w * 8)  # ln s, padded and not, per robot field
        terms = size.moves * size.robots * 3 * 8
        if not stored and _stencil(size, shape):  # the fields are the weights, held by the search
            base = fields * size.displacements * (h + 2 * p) * (w + 2 * p) * 8
            return WeightsSize(StencilWeights, dtype, lns + base + terms, base + terms, None)
        cost = size.layers * h * w * size.moves_per_layer * dtype.itemsize
        # _gather's ring of channel rows (a band of columns), its band buffers, the terms
        span = min(w, _GATHER_COLUMNS)
        ring = fields * size.displacements * (2 * p + 1) * (span + 2 * p) * 8
        gather = ring + size.moves_per_layer * span * 9 + terms
        return WeightsSize(EdgeWeights, dtype, lns + cost + gather, cost, None)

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
#: their names: a live view, so that a model registered later is offered and accepted everywhere
MODELS = MOVE_MODELS.keys()


def register_move_model(model: MoveModel) -> MoveModel:
    """Add a move model: ``model=model.name`` then works in :func:`sraf.plan`, ``--model``, scenario files,
    sweeps, Monte Carlo, the exposure metric and the pictures (none of them branches on a model's name)."""
    if not isinstance(model, MoveModel):
        raise TypeError(f"a move model must be a MoveModel, got {type(model).__name__}")
    MOVE_MODELS[model.name] = model
    return model


def move_model(name: str) -> MoveModel:
    """The registered move model called ``name``."""
    try:
        return MOVE_MODELS[name]
    except KeyError:
        raise SettingsError(f"model {name!r} is unknown; choose one of {', '.join(MOVE_MODELS)}") from None
