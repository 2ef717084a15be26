"""The compiled label-setting search over the implicit pose lattice.

One algorithm, two semirings: ``bottleneck=False`` is Dijkstra on ``-ln``
survivability (path criterion ``pts``), ``bottleneck=True`` minimises the
largest weight on the path (``pmm``, a widest-path search).  Moves whose
weight exceeds ``threshold`` are skipped, which is how the ``pmm`` tie-break
runs a ``pts`` search restricted to bottleneck-optimal paths.

Nodes are ``(l * H + r) * W + c``; neighbours come from the move table, so no
edge list is ever built.  Two loops share the heap: :func:`search_edges` for
weights per move (the continuous model) and :func:`search_nodes` for weights
per pose entered (the discrete model), which needs a third of the memory
traffic.  Compiled code is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["search_edges", "search_nodes", "search_nodes_costed", "CHECK_EVERY"]

#: The searches look at their stop flag when ``settled & CHECK_EVERY == 0``: every 16384 settled
#: nodes, a few milliseconds (a settled node costs well under a microsecond).
CHECK_EVERY = (1 << 14) - 1


# A 4-ary min-heap of (key, node) in two arrays: half the depth of a binary heap, and a
# node's four children share a cache line.  Stale entries are skipped when popped.
@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _push(keys, vals, n, key, val):
    i = n
    while i > 0:
        p = (i - 1) >> 2
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        vals[i] = vals[p]
        i = p
    keys[i] = key
    vals[i] = val


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _pop(keys, vals, n):
    """Remove the root of a heap of size ``n`` (the caller reads it first)."""
    n -= 1
    key = keys[n]
    val = vals[n]
    i = 0
    while True:
        ch = 4 * i + 1
        if ch >= n:
            break
        best = ch
        bk = keys[ch]
        last = ch + 4 if ch + 4 <= n else n
        for j in range(ch + 1, last):
            if keys[j] < bk:
                bk = keys[j]
                best = j
        if bk >= key:
            break
        keys[i] = bk
        vals[i] = vals[best]
        i = best
    keys[i] = key
    vals[i] = val


# The same heap with ties between equal keys broken by the robots' travel to the node when it
# was pushed (``wks``, carried by the entry so that a later improvement of the node's travel
# never breaks the heap order): among equally safe paths the one in which the robots travel
# least wins, or a zero-harm region lets the plan wander and zigzag.  Ties only
# happen where moves cost exactly 0 and the tie test costs 10-40% of the search's speed,
# so the planner passes ``walked=None`` when no move is free and the kernels, branching on
# that argument (numba prunes ``is None`` branches on a function's own arguments), then
# use the plain heap above.  (search_nodes keeps the plain heap and orders only the nodes of
# one cost level by travel: see there.)
@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _push_tie(keys, wks, vals, n, key, wk, val):
    i = n
    while i > 0:
        p = (i - 1) >> 2
        kp = keys[p]
        if kp < key or (kp == key and wks[p] <= wk):
            break
        keys[i] = kp
        wks[i] = wks[p]
        vals[i] = vals[p]
        i = p
    keys[i] = key
    wks[i] = wk
    vals[i] = val


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _pop_tie(keys, wks, vals, n):
    n -= 1
    key = keys[n]
    wk = wks[n]
    val = vals[n]
    i = 0
    while True:
        ch = 4 * i + 1
        if ch >= n:
            break
        best = ch
        bk = keys[ch]
        bw = wks[ch]
        last = ch + 4 if ch + 4 <= n else n
        for j in range(ch + 1, last):
            kj = keys[j]
            if kj < bk or (kj == bk and wks[j] < bw):
                bk = kj
                bw = wks[j]
                best = j
        if key < bk or (key == bk and wk <= bw):
            break
        keys[i] = bk
        wks[i] = bw
        vals[i] = vals[best]
        i = best
    keys[i] = key
    wks[i] = wk
    vals[i] = val


# The two kernels below repeat their source set-up and heap calls on purpose.  Growing is
# written out at each push: a helper returning the arrays costs reference counting on every
# push (measured: the discrete search 40% slower); and the plain/tie heap choice must be a
# branch on the kernel's own ``walked`` argument for numba to prune it (inside a shared
# helper it cost 10%).
@njit(cache=True, nogil=True, error_model="numpy")
def _grow(a):
    b = np.empty(2 * a.shape[0], a.dtype)
    b[: a.shape[0]] = a
    return b


@njit(cache=True, nogil=True, error_model="numpy")
def _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W):
    """Node index shift of each move: (dst - src) layers, dr rows, dc columns."""
    delta = np.empty(mv_dst.shape[0], np.int64)
    for l in range(layer_start.shape[0] - 1):
        for k in range(layer_start[l], layer_start[l + 1]):
            delta[k] = (mv_dst[k] - l) * H * W + mv_dr[k] * W + mv_dc[k]
    return delta


@njit(cache=True, nogil=True, error_model="numpy")
def search_edges(cost, mv_dst, mv_dr, mv_dc, layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred,
                 travel, walked, stop):
    """Label-setting search with a weight per move and anchor, until the first goal settles.

    Parameters
    ----------
    cost : (L, H, W, P) float array; ``cost[l, r, c, q]`` is the weight of the ``q``-th move of
        layer ``l`` from anchor ``(r, c)``, ``>= 0`` (``inf`` allowed), ``< 0`` where illegal.
    mv_dst, mv_dr, mv_dc : (M,) int arrays, each move's target layer and anchor shift.
    layer_start : (L + 1,) int array, the moves of layer ``l`` are ``layer_start[l]:layer_start[l + 1]``.
    src_nodes, src_cost : sources (node ``v = (l * H + r) * W + c``) and their initial labels.
    goal : (L * H * W,) bool array.
    bottleneck : max instead of + along the path.
    threshold : moves (and sources) whose weight exceeds it are skipped.
    pred : (L * H * W,) int array, filled with each labelled node's predecessor (-1 at sources).
    travel : (M,) float array, the distance the robots travel in each move (summed over robots).
    walked : (L * H * W,) float array of zeros, or None.  Given, it is filled with the robots'
        travel to each labelled node, and equally safe paths are ranked by less travel.
    stop : (1,) uint8 array, read every :data:`CHECK_EVERY` settled nodes; non-zero stops the
        search (another thread sets it on Ctrl-C: compiled code cannot see signals).

    Returns
    -------
    (goal_node, label, n_settled); ``goal_node`` is -1 when no goal is reachable, -2 when stopped.
    """
    L, H, W, P = cost.shape
    HW = H * W
    N = goal.shape[0]
    flat = cost.ravel()
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    dist = np.full(N, np.inf)
    state = np.zeros(N, np.uint8)  # 0 unseen, 1 labelled, 2 settled; "labelled at inf" is still reached
    keys = np.empty(1 << 12, np.float64)
    vals = np.empty(1 << 12, pred.dtype)
    wks = np.empty(1 << 12 if walked is not None else 1, np.float64)
    n = 0
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i]
        if d <= threshold and (state[v] == 0 or d < dist[v]):
            dist[v] = d
            state[v] = 1
            pred[v] = -1
            if n == keys.shape[0]:
                keys, vals = _grow(keys), _grow(vals)
                if walked is not None:
                    wks = _grow(wks)
            if walked is None:
                _push(keys, vals, n, d, v)
            else:
                _push_tie(keys, wks, vals, n, d, 0.0, v)
            n += 1
    settled = 0
    while n > 0:
        d = keys[0]
        u = vals[0]
        if walked is None:
            _pop(keys, vals, n)
            n -= 1
            if state[u] == 2 or d > dist[u]:
                continue  # stale entry (an entry with the current key carries the current label)
        else:
            wk = wks[0]
            _pop_tie(keys, wks, vals, n)
            n -= 1
            if state[u] == 2 or d > dist[u] or wk > walked[u]:
                continue  # stale: the node was pushed again with a better (cost, travel) label
        state[u] = 2
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            return -2, np.inf, settled
        if goal[u]:
            return u, d, settled
        l = u // HW
        k0 = layer_start[l]
        for k in range(k0, layer_start[l + 1]):
            w = flat[u * P + k - k0]
            if w < 0.0 or w > threshold:
                continue
            v = u + delta[k]
            if state[v] == 2:
                continue
            nd = (d if d >= w else w) if bottleneck else d + w
            if state[v] == 0 or nd < dist[v] or (walked is not None and nd == dist[v] and walked[u] + travel[k] < walked[v]):
                dist[v] = nd
                state[v] = 1
                pred[v] = u
                if n == keys.shape[0]:
                    keys, vals = _grow(keys), _grow(vals)
                    if walked is not None:
                        wks = _grow(wks)
                if walked is None:
                    _push(keys, vals, n, nd, v)
                else:
                    walked[v] = walked[u] + travel[k]
                    _push_tie(keys, wks, vals, n, nd, walked[v], v)
                n += 1
    return -1, np.inf, settled


@njit(cache=True, nogil=True, error_model="numpy")
def search_nodes(node_cost, flags, mv_dst, mv_dr, mv_dc, layer_start, H, W, src_nodes, src_cost, bottleneck,
                 threshold, pred, travel, walked, stop):
    """Label-setting search when every move into a node has the same weight (the discrete model).

    A move is worth the pose it enters, ``node_cost[v]``, so the first relaxation of a node
    already has its best cost: without ties to break (``walked`` None) each node enters the heap
    once and no distance array is kept.  With ``walked``, an equally costly later predecessor
    that brings less travel relabels the node (pushed again, the stale entry skipped), so the
    path is the best in (cost, travel) order.

    Parameters
    ----------
    node_cost : (N,) float array, ``-ln TSC`` of each pose.
    flags : (N,) unsigned int array, modified in place.  Bit ``q < P`` is set when the ``q``-th
        move of the node's layer is legal from it, bit ``P`` marks goal nodes, bit ``P + 1`` is
        set by the search on labelled nodes; ``P = flag_bits``.
    src_nodes, src_cost, bottleneck, threshold, pred, travel, walked, stop : as in :func:`search_edges`.

    Returns
    -------
    (goal_node, label, n_settled); ``goal_node`` is -1 when no goal is reachable.
    """
    P = 0
    for l in range(layer_start.shape[0] - 1):
        P = max(P, layer_start[l + 1] - layer_start[l])
    goal_bit = flags.dtype.type(1) << flags.dtype.type(P)
    seen_bit = flags.dtype.type(1) << flags.dtype.type(P + 1)
    HW = H * W
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    keys = np.empty(1 << 12, np.float64)
    vals = np.empty(1 << 12, pred.dtype)  # int32 below 2**31 poses: a smaller heap
    # Breaking ties by travel needs labels: a node's first relaxation has its best cost, but a
    # later predecessor of equal cost may bring it with less travel (a straight step instead of
    # a diagonal one), so equal-cost improvements are pushed again and stale entries skipped.
    # A settled node's travel is set to -inf: no equal-cost relabel can pass it (a node settled
    # before its neighbour carries no more travel), and its stale entries are skipped.
    # Ties are rare (moves of cost exactly 0), so the main heap stays the plain one, ordered by
    # cost alone, and only the nodes of the cost level being settled -- all entries whose key
    # equals the popped one -- go through a second heap ordered by travel (`tks`, `tvs`, `m`
    # entries, each carrying its travel when pushed).  A level of one node, nearly every level
    # on a map with a few harm-free cells, skips that heap: one comparison with the main heap's
    # root.  That pops in (cost, travel) order, as a heap of (cost, travel) keys would, at the
    # plain heap's speed (measured on bench B1z: a heap of (cost, travel) entries cost 2x).
    tie = walked is not None
    tks = np.empty(1 << 8 if tie else 1, np.float64)
    tvs = np.empty(1 << 8 if tie else 1, pred.dtype)
    m = 0
    dist = np.empty(flags.shape[0] if tie else 1, np.float64)
    wu = 0.0
    n = 0
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i]
        if d <= threshold and not flags[v] & seen_bit:
            flags[v] |= seen_bit
            pred[v] = -1
            if walked is not None:
                dist[v] = d  # travel 0: `walked` comes zeroed
            if n == keys.shape[0]:
                keys, vals = _grow(keys), _grow(vals)
            _push(keys, vals, n, d, v)
            n += 1
    settled = 0
    d = 0.0
    while n > 0 or m > 0:
        if walked is None:
            d = keys[0]
            u = vals[0]
            _pop(keys, vals, n)
            n -= 1
        elif m == 0:
            # a new cost level: settle a lone node at once, or queue the level by travel
            d = keys[0]
            u = vals[0]
            _pop(keys, vals, n)
            n -= 1
            if n > 0 and keys[0] == d:
                while True:
                    if walked[u] != -np.inf:  # not settled (a duplicate entry of a relabelled node)
                        if m == tks.shape[0]:
                            tks, tvs = _grow(tks), _grow(tvs)
                        _push(tks, tvs, m, walked[u], u)
                        m += 1
                    if n == 0 or keys[0] != d:
                        break
                    u = vals[0]
                    _pop(keys, vals, n)
                    n -= 1
                continue
            wu = walked[u]
            if wu == -np.inf:
                continue  # settled already
            walked[u] = -np.inf
        else:
            wk = tks[0]
            u = tvs[0]
            _pop(tks, tvs, m)
            m -= 1
            if wk > walked[u]:
                continue  # stale: pushed again with less travel, or settled already
            wu = wk
            walked[u] = -np.inf
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            return -2, np.inf, settled
        f = flags[u]
        if f & goal_bit:
            return u, d, settled
        l = u // HW
        k0 = layer_start[l]
        for k in range(k0, layer_start[l + 1]):
            if not (f >> (k - k0)) & 1:
                continue
            v = u + delta[k]
            if flags[v] & seen_bit:
                if walked is None or not wu + travel[k] < walked[v]:
                    continue
                w = node_cost[v]
                nd = (d if d >= w else w) if bottleneck else d + w
                if nd != dist[v]:
                    continue  # an equally costly label with less travel: relabel it below
            else:
                w = node_cost[v]
                if w > threshold:
                    continue
                nd = (d if d >= w else w) if bottleneck else d + w
                flags[v] |= seen_bit
                if walked is not None:
                    dist[v] = nd
            pred[v] = u
            if walked is not None:
                walked[v] = wu + travel[k]
                if nd == d:  # the level being settled: ordered by travel
                    if m == tks.shape[0]:
                        tks, tvs = _grow(tks), _grow(tvs)
                    _push(tks, tvs, m, walked[v], v)
                    m += 1
                    continue
            if n == keys.shape[0]:
                keys, vals = _grow(keys), _grow(vals)
            _push(keys, vals, n, nd, v)
            n += 1
    return -1, np.inf, settled


@njit(cache=True, nogil=True, error_model="numpy")
def search_nodes_costed(node_cost, flags, move_cost, mv_dst, mv_dr, mv_dc, layer_start, H, W, src_nodes, src_cost,
                        bottleneck, threshold, pred, travel, walked, stop):
    """:func:`search_nodes` when some moves add a cost of their own to the pose they enter (a library's reshape cost).

    A move ``k`` into ``v`` weighs ``node_cost[v] + move_cost[k]``, so a node's first relaxation
    is no longer its best: labels are kept as in :func:`search_edges` (the weights computed on the
    fly from the node costs, not stored per move: a tenth of the memory).  ``flags`` is only read
    (legal moves, the goal bit); other parameters as in :func:`search_nodes`.  Used only with a
    costed library, so the plain node search is untouched.
    """
    P = 0
    for l in range(layer_start.shape[0] - 1):
        P = max(P, layer_start[l + 1] - layer_start[l])
    goal_bit = flags.dtype.type(1) << flags.dtype.type(P)
    HW = H * W
    N = flags.shape[0]
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    dist = np.full(N, np.inf)
    state = np.zeros(N, np.uint8)  # 0 unseen, 1 labelled, 2 settled
    keys = np.empty(1 << 12, np.float64)
    vals = np.empty(1 << 12, pred.dtype)
    wks = np.empty(1 << 12 if walked is not None else 1, np.float64)
    n = 0
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i]
        if d <= threshold and (state[v] == 0 or d < dist[v]):
            dist[v] = d
            state[v] = 1
            pred[v] = -1
            if n == keys.shape[0]:
                keys, vals = _grow(keys), _grow(vals)
                if walked is not None:
                    wks = _grow(wks)
            if walked is None:
                _push(keys, vals, n, d, v)
            else:
                _push_tie(keys, wks, vals, n, d, 0.0, v)
            n += 1
    settled = 0
    while n > 0:
        d = keys[0]
        u = vals[0]
        if walked is None:
            _pop(keys, vals, n)
            n -= 1
            if state[u] == 2 or d > dist[u]:
                continue
        else:
            wk = wks[0]
            _pop_tie(keys, wks, vals, n)
            n -= 1
            if state[u] == 2 or d > dist[u] or wk > walked[u]:
                continue
        state[u] = 2
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            return -2, np.inf, settled
        f = flags[u]
        if f & goal_bit:
            return u, d, settled
        l = u // HW
        k0 = layer_start[l]
        for k in range(k0, layer_start[l + 1]):
            if not (f >> (k - k0)) & 1:
                continue
            v = u + delta[k]
            if state[v] == 2:
                continue
            w = node_cost[v] + move_cost[k]
            if w > threshold:
                continue
            nd = (d if d >= w else w) if bottleneck else d + w
            if state[v] == 0 or nd < dist[v] or (walked is not None and nd == dist[v] and walked[u] + travel[k] < walked[v]):
                dist[v] = nd
                state[v] = 1
                pred[v] = u
                if n == keys.shape[0]:
                    keys, vals = _grow(keys), _grow(vals)
                    if walked is not None:
                        wks = _grow(wks)
                if walked is None:
                    _push(keys, vals, n, nd, v)
                else:
                    walked[v] = walked[u] + travel[k]
                    _push_tie(keys, wks, vals, n, nd, walked[v], v)
                n += 1
    return -1, np.inf, settled
