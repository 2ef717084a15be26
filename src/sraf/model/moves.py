"""Move weights: ``-ln`` of each move's team survivability, as numpy stencils.

The two move models are two ways of turning ``ln s`` into move weights in
front of one search engine (like scikit-image's ``MCP`` / ``MCP_Geometric``):

- *discrete*: a move is worth the team survivability of the pose it enters
  (the path also counts its start pose);
- *continuous*: robot ``i`` sliding along its segment gets
  ``ln S_i = sum(coef * ln s)`` over the segment's stencil
  (:func:`sraf.model.geometry.segment_stencil`); a move is worth the team criterion
  over the robots' ``S_i``.

Each stencil is applied to every anchor position at once by shifting the
padded ``ln s`` array; the per-move assembly of the robots' values (and of
legality) is a compiled loop.  Nothing loops over cells in Python.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from ..errors import SettingsError
from .geometry import segment_stencil
from .lattice import Lattice, legal_into, pad_grid, shifted
from .maps import ThreatMap

__all__ = [
    "ILLEGAL",
    "TEAM_CRITERIA",
    "MODELS",
    "pose_log_tsc",
    "discrete_weights",
    "continuous_weights",
    "path_log_survival",
]

#: Weight of a move that may not be taken (weights of legal moves are >= 0).
ILLEGAL = -1.0
TEAM_CRITERIA = ("tspr", "tsvi")
MODELS = ("discrete", "continuous")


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


def discrete_weights(lat: Lattice, tmap: ThreatMap, team: str):
    """Node weights of the discrete model: ``(node_cost, legal_bits)``, both flat over poses.

    ``node_cost[v] = -ln TSC`` of pose ``v`` (what any move into it, or starting there, is
    worth); bit ``q`` of ``legal_bits[v]`` is set when the ``q``-th move of ``v``'s layer is
    legal from ``v``.  The integer type leaves two bits free above the moves' bits, for the
    search's goal and labelled marks (:func:`sraf.search._kernel.search_nodes`).
    """
    lns = pad_grid(tmap.log_survivability(), lat.pad, 0.0)
    node_cost = np.negative(pose_log_tsc(lat, lns, team))
    per_layer = lat.moves_per_layer
    if per_layer + 2 > 64:
        raise SettingsError(
            f"the formation has {per_layer} moves per layer; the discrete model supports at most 62 (27 robots)"
        )
    # the smallest unsigned type that holds a bit per move: less memory traffic in the search
    dtype = next(np.dtype(t) for t in (np.uint8, np.uint16, np.uint32, np.uint64) if np.dtype(t).itemsize * 8 >= per_layer + 2)
    bits = np.zeros((lat.n_layers,) + lat.shape, dtype=dtype)
    for k, m in enumerate(lat.moves):
        q = dtype.type(k - int(lat.layer_start[m.src]))
        bits[m.src] |= lat.legal(k).astype(dtype) << q
    return node_cost.ravel(), bits.ravel()


def continuous_weights(lat: Lattice, tmap: ThreatMap, team: str, dtype=np.float64) -> np.ndarray:
    """Move weights of the continuous model, pose-major: ``cost[l, r, c, q] = -ln TSC``.

    ``q`` is the move's index within layer ``l`` (``lat.moves[lat.layer_start[l] + q]``);
    :data:`ILLEGAL` where the move may not be taken or the layer has fewer moves.  A pose's
    moves are contiguous in memory, which is what the search reads together.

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
    cost = np.full((lat.n_layers, h, w, lat.moves_per_layer), ILLEGAL, dtype=dtype)
    _gather(base, terms, lat.layer_start, p, team == "tsvi", lat.valid_padded, lat.free_padded, lat.has_obstacles,
            lat.tables, cost)
    return cost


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


def path_log_survival(lat: Lattice, tmap: ThreatMap, model: str, poses) -> np.ndarray:
    """Each robot's ``ln`` survivability at each step of a path of internal poses ``(l, r, c)``.

    Discrete model: one row per pose visited (start included), ``ln s`` of each
    robot's cell.  Continuous model: one row per move, each robot's ``ln S_i``.
    Raises ``ValueError`` if two consecutive poses are not joined by a legal move.
    """
    harm, free = tmap.harm, tmap.free
    k = lat.offsets.shape[1]

    def ln_s(r, c):  # only the cells the path touches, not the whole map
        return math.log1p(-harm[r, c]) if harm[r, c] < 1.0 else -math.inf

    by_key = {(m.src, m.dst, m.dr, m.dc): m for m in lat.moves}
    for l, r, c in poses:
        if not lat.valid[l, r, c]:
            raise ValueError(f"pose {(lat.rotation[l], r, c)} is not valid")
    rows = []
    if model == "discrete":
        for l, r, c in poses:
            rows.append([ln_s(r + dr, c + dc) for dr, dc in lat.offsets[l]])
    for (l0, r0, c0), (l1, r1, c1) in zip(poses[:-1], poses[1:]):
        m = by_key.get((l0, l1, r1 - r0, c1 - c0))
        if m is None:
            raise ValueError(f"no move joins pose {(lat.rotation[l0], r0, c0)} to {(lat.rotation[l1], r1, c1)}")
        for a, b in m.segments:
            for rr, cc, _ in segment_stencil(a, b):
                if not free[r0 + rr, c0 + cc]:
                    raise ValueError(f"move from {(lat.rotation[l0], r0, c0)} sweeps across obstacle {(r0 + rr, c0 + cc)}")
        if model == "continuous":
            rows.append(
                [sum(w * ln_s(r0 + rr, c0 + cc) for rr, cc, w in segment_stencil(a, b)) for a, b in m.segments]
            )
    return np.array(rows, dtype=np.float64).reshape(len(rows), k)
