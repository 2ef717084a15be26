"""The compiled search of the continuous model when its move weights are not stored.

:func:`search_stencil` is :func:`sraf.search._kernel.search_edges` (same labels, queue, ties
and bottleneck semantics) with each move's weight computed when the move is relaxed, from
the per-displacement ``ln S`` fields of :class:`sraf.model.moves.StencilWeights`: robot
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

from ._kernel import _NB, CHECK_EVERY, _deltas, _grow, _pop, _push, _rq_bucket, _rq_grow, _rq_new, _rq_pop, _rq_put, _rq_refill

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


@njit(cache=True, nogil=True, error_model="numpy")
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
    HW = H * W
    N = goal.shape[0]
    mv_dst, mv_dr, mv_dc = tables[1], tables[2], tables[3]
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    reads, target, swept, sweep_start = _stencil_offsets(terms, base.shape, tables, pad, valid_padded.shape)
    K = terms.shape[1]
    fb = base.ravel()
    fv = valid_padded.ravel()
    ff = free_padded.ravel()
    if base.shape[2] != vw:
        raise ValueError("base and valid_padded differ in padded width")
    dist = np.full(N, np.inf)
    state = np.zeros(N, np.uint8)  # 0 unseen, 1 labelled, 2 settled
    one_layer = layer_start.shape[0] == 2
    bk, bv, cnt = _rq_new(pred)
    queued = 0
    last = np.uint64(0)
    full = np.uint64(0)
    tie = walked is not None
    tks = np.empty(1 << 8 if tie else 1, np.float64)
    tvs = np.empty(1 << 8 if tie else 1, pred.dtype)
    m = 0
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i] + 0.0  # never -0.0
        if d <= threshold and (state[v] == 0 or d < dist[v]):
            dist[v] = d
            state[v] = 1
            pred[v] = -1
            b = _rq_bucket(d, last)
            if cnt[b] == bk.shape[1]:
                bk, bv = _rq_grow(bk, bv, cnt)
            full = _rq_put(bk, bv, cnt, full, b, d, v)
            queued += 1
    settled = 0
    d = 0.0
    while True:
        if walked is not None and m > 0:
            wk = tks[0]
            u = tvs[0]
            _pop(tks, tvs, m)
            m -= 1
            if state[u] == 2 or wk > walked[u]:
                continue  # stale: the node was pushed again with less travel, or settled
        else:
            if queued == 0:
                break
            if cnt[0] == 0:
                last, full = _rq_refill(bk, bv, cnt, full)
            if walked is not None and cnt[0] - cnt[_NB] > 1:
                # a cost level of several entries: settled in order of travel
                while cnt[0] > 0:
                    d, u = _rq_pop(bk, bv, cnt)
                    queued -= 1
                    if state[u] != 2 and d == dist[u]:
                        if m == tks.shape[0]:
                            tks, tvs = _grow(tks), _grow(tvs)
                        _push(tks, tvs, m, walked[u], u)
                        m += 1
                continue
            d, u = _rq_pop(bk, bv, cnt)
            queued -= 1
            if state[u] == 2 or d > dist[u]:
                continue  # stale entry
        state[u] = 2
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            return -2, np.inf, settled
        if goal[u]:
            return u, d, settled
        l = 0 if one_layer else u // HW
        rem = u - l * HW
        r = rem // W
        a = r * vw + (rem - r * W)  # the anchor's flat index in a padded plane, less the pad
        for k in range(layer_start[l], layer_start[l + 1]):
            v = u + delta[k]
            # a settled target is skipped before its weight is computed (search_edges skips it after)
            if state[v] == 2 or not fv[target[k] + a]:
                continue
            if sweeps:
                blocked = False
                for j in range(sweep_start[k], sweep_start[k + 1]):
                    if not ff[swept[j] + a]:
                        blocked = True
                        break
                if blocked:
                    continue
            # the team value in the order, and float types, in which sraf.model.moves._gather sums it
            acc = 0.0
            for i in range(K):
                x = fb[reads[k, i] + a]
                if use_min:
                    acc = min(acc, x)
                else:
                    acc += x
            w = -acc
            if round32:
                w = np.float64(np.float32(w))
            if move_cost is not None:
                w = w + move_cost[k]  # as numpy adds a float64 cost to float32 weights: in float64, then rounded
                if round32:
                    w = np.float64(np.float32(w))
            if w > threshold:
                continue
            nd = (d if d >= w else w) if bottleneck else d + w
            if state[v] == 0 or nd < dist[v] or (walked is not None and nd == dist[v] and walked[u] + travel[k] < walked[v]):
                dist[v] = nd
                state[v] = 1
                pred[v] = u
                if walked is not None:
                    walked[v] = walked[u] + travel[k]
                    if nd == d:  # the level being settled: ordered by travel
                        if m == tks.shape[0]:
                            tks, tvs = _grow(tks), _grow(tvs)
                        _push(tks, tvs, m, walked[v], v)
                        m += 1
                        continue
                b = _rq_bucket(nd, last)
                if cnt[b] == bk.shape[1]:
                    bk, bv = _rq_grow(bk, bv, cnt)
                full = _rq_put(bk, bv, cnt, full, b, nd, v)
                queued += 1
    return -1, np.inf, settled
