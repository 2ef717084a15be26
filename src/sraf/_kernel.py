"""The compiled label-setting search over the implicit pose lattice.

One kernel, two semirings: ``bottleneck=False`` is Dijkstra on ``-ln``
survivability (path criterion ``pts``), ``bottleneck=True`` minimises the
largest weight on the path (``pmm``, a widest-path search).  Moves whose
weight exceeds ``threshold`` are skipped, which is how the ``pmm`` tie-break
runs a ``pts`` search restricted to bottleneck-optimal paths.

Nodes are ``(l * H + r) * W + c``; neighbours come from the move table, so no
edge list is ever built.  Compiled code is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["search"]


@njit(cache=True, nogil=True, inline="always")
def _push(keys, vals, n, key, val):
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= key:
            break
        keys[i] = keys[p]
        vals[i] = vals[p]
        i = p
    keys[i] = key
    vals[i] = val


@njit(cache=True, nogil=True, inline="always")
def _pop(keys, vals, n):
    """Remove the root of a heap of size ``n`` (the caller reads it first)."""
    n -= 1
    key = keys[n]
    val = vals[n]
    i = 0
    while True:
        ch = 2 * i + 1
        if ch >= n:
            break
        if ch + 1 < n and keys[ch + 1] < keys[ch]:
            ch += 1
        if keys[ch] >= key:
            break
        keys[i] = keys[ch]
        vals[i] = vals[ch]
        i = ch
    keys[i] = key
    vals[i] = val


@njit(cache=True, nogil=True)
def search(cost, mv_dst, mv_dr, mv_dc, layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred):
    """Label-setting search from ``src_nodes`` until the first goal node is settled.

    Parameters
    ----------
    cost : (M, H, W) float array, weights ``>= 0`` (``inf`` allowed), ``< 0`` = illegal.
    mv_dst, mv_dr, mv_dc : (M,) int arrays, each move's target layer and anchor shift.
    layer_start : (L + 1,) int array, the moves of layer ``l`` are ``layer_start[l]:layer_start[l + 1]``.
    src_nodes, src_cost : sources and their initial labels.
    goal : (L * H * W,) bool array.
    bottleneck : max instead of + along the path.
    threshold : moves (and sources) whose weight exceeds it are skipped.
    pred : (L * H * W,) int array, filled with each settled node's predecessor (-1 at sources).

    Returns
    -------
    (goal_node, label, n_settled); ``goal_node`` is -1 when no goal is reachable.
    """
    M, H, W = cost.shape
    HW = H * W
    N = goal.shape[0]
    dist = np.full(N, np.inf)
    state = np.zeros(N, np.uint8)  # 0 unseen, 1 labelled, 2 settled
    cap = 1 << 12
    keys = np.empty(cap, np.float64)
    vals = np.empty(cap, np.int64)
    n = 0
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i]
        if d > threshold:
            continue
        if state[v] == 0 or d < dist[v]:
            dist[v] = d
            state[v] = 1
            pred[v] = -1
            if n == cap:
                cap *= 2
                keys2 = np.empty(cap, np.float64)
                vals2 = np.empty(cap, np.int64)
                keys2[:n] = keys[:n]
                vals2[:n] = vals[:n]
                keys, vals = keys2, vals2
            _push(keys, vals, n, d, v)
            n += 1
    settled = 0
    while n > 0:
        d = keys[0]
        u = vals[0]
        _pop(keys, vals, n)
        n -= 1
        if state[u] == 2 or d > dist[u]:
            continue
        state[u] = 2
        settled += 1
        if goal[u]:
            return u, d, settled
        l = u // HW
        rem = u - l * HW
        r = rem // W
        c = rem - r * W
        for k in range(layer_start[l], layer_start[l + 1]):
            w = cost[k, r, c]
            if w < 0.0 or w > threshold:
                continue
            v = (mv_dst[k] * H + r + mv_dr[k]) * W + c + mv_dc[k]
            if state[v] == 2:
                continue
            if bottleneck:
                nd = d if d >= w else w
            else:
                nd = d + w
            if state[v] == 0 or nd < dist[v]:
                dist[v] = nd
                state[v] = 1
                pred[v] = u
                if n == cap:
                    cap *= 2
                    keys2 = np.empty(cap, np.float64)
                    vals2 = np.empty(cap, np.int64)
                    keys2[:n] = keys[:n]
                    vals2[:n] = vals[:n]
                    keys, vals = keys2, vals2
                _push(keys, vals, n, nd, v)
                n += 1
    return -1, np.inf, settled
