"""The compiled search of the continuous model when its move weights are not stored.

:func:`search_stencil` is :func:`sraf.search._kernel.search_edges` (the same loop,
``_search_labels``: labels, queue, ties and bottleneck semantics) with each move's weight
computed when the move is relaxed, from the per-displacement ``ln S`` fields of :class:`sraf.model.moves.StencilWeights`: robot
``i``'s ``ln S`` is one read of its displacement's field at its own start cell, and the
move is worth ``-(sum or min over robots)`` of them, rounded to the dtype the stored
weights would have -- the very float the stored weights would hold, so the search, its
optimum and its settled count are those of the stored weights.  Legality is read from the
lattice's validity and free masks as :func:`sraf.model.lattice.legal_into` does.

Memory: the fields (displacements x padded map, float64) instead of a weight per pose and
move; for 8 rotation layers of a 5-robot wedge, 25 fields of 8 bytes a cell against 18 x 8
float32 weights, a third.  The price is a read per robot of each relaxed move: the search
is about 1.4x slower, the weights 3.5x faster to compute (bench B7b).  The fields kept in
their cells' order (all displacements of a cell together) measured no faster.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernel import _search_labels

__all__ = ["search_stencil"]


@njit(cache=True, nogil=True, error_model="numpy")
def _stencil_offsets(terms, base_shape, tables, pad, valid_shape):
    """Flat offsets, from the anchor's padded index ``r * Wp + c``, of what move ``k`` reads.

    ``reads[k, i]``: robot ``i``'s value in the flat ``base``; ``target[k]``: the target pose
    in the flat ``valid_padded``; ``swept[j]``: the sweep cells in the flat ``free_padded``
    (``tables``' ``sweep_start`` delimits each move's).
    """
    _, hp, wp = base_shape
    _, vh, vw = valid_shape
    M, K, _ = terms.shape
    dst, dr, dc, sweep_start, cells = tables[1], tables[2], tables[3], tables[4], tables[5]
    reads = np.empty((M, K), np.int64)
    target = np.empty(M, np.int64)
    for k in range(M):
        for i in range(K):
            reads[k, i] = terms[k, i, 0] * hp * wp + (pad + terms[k, i, 1]) * wp + pad + terms[k, i, 2]
        target[k] = dst[k] * vh * vw + (pad + dr[k]) * vw + pad + dc[k]
    swept = np.empty(cells.shape[0], np.int64)
    for j in range(cells.shape[0]):
        swept[j] = (pad + cells[j, 0]) * vw + pad + cells[j, 1]
    return reads, target, swept, sweep_start


def search_stencil(base, terms, use_min, round32, move_cost, pad, valid_padded, free_padded, sweeps, tables,
                   layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred, travel, walked, stop):
    """Label-setting search of the continuous model, each move's weight computed when it is relaxed.

    Parameters
    ----------
    base : (T, H + 2 pad, W + 2 pad) float64 array, ``ln S`` of each displacement (x field) from
        every padded anchor (:class:`sraf.model.moves.StencilWeights`).
    terms : (M, K, 3) int array, robot ``i`` of move ``k`` reads ``base[terms[k, i, 0]]`` at the
        anchor shifted by ``terms[k, i, 1:]``.
    use_min : the team criterion is the least robot's value (tsvi), not the sum (tspr).
    round32 : each weight is rounded to float32, as stored float32 weights are.
    move_cost : (M,) float array added to each move's weight (a library's reshape cost), or None.
    pad, valid_padded, free_padded, sweeps, tables : the lattice's (:class:`sraf.model.lattice.Lattice`):
        a move is legal where its target pose is valid and, with obstacles (``sweeps``), no sweep
        cell is blocked (its source is: every labelled node is a valid pose).
    layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred, travel, walked, stop :
        as in :func:`sraf.search._kernel.search_edges`.

    Returns
    -------
    (goal_node, label, n_settled); ``goal_node`` is -1 when no goal is reachable, -2 when stopped.
    """
    L, vh, vw = valid_padded.shape
    H, W = vh - 2 * pad, vw - 2 * pad
    if base.shape[2] != vw:
        raise ValueError("base and valid_padded differ in padded width")
    reads, target, swept, sweep_start = _stencil_offsets(terms, base.shape, tables, pad, valid_padded.shape)
    if move_cost is None:
        has_cost = False
        cost = np.zeros(0)
    else:
        has_cost = True
        cost = move_cost
    shape = np.empty((L, H, W, 0), np.float64)  # only its shape is read
    fields = (base.ravel(), valid_padded.ravel(), free_padded.ravel(), reads, target, swept, sweep_start, use_min,
              round32, has_cost, cost, sweeps, vw)
    return _search_labels(shape, tables[1], tables[2], tables[3], layer_start, src_nodes, src_cost, goal, bottleneck,
                          threshold, pred, travel, walked, None, fields, stop)
