"""Compiled kernels of the backward search and its repair (:mod:`sraf.search.incremental`).

The continuous model's weights are computed from the ``ln S`` fields of
:class:`sraf.model.moves.StencilWeights` exactly as the forward search computes them
(:mod:`sraf.search._kernel`'s stencil branch: the same reads, sums and roundings, so the same
floats).  Labels are cost-to-go ``g`` (``-ln`` survival from a pose to the goal) and, among
exactly equal costs, travel-to-go ``t``: a label ``(g, t)`` improves on another when it is
lexicographically smaller.  ``via[x]`` is the move of ``x``'s best label (its successor
towards the goal), ``-1`` at a goal or an unlabelled pose.

The queue is a binary heap of ``(g, t, node)`` with stale entries skipped, kept between calls:
:func:`run` pops until it is empty or its least key exceeds the target's label (the target is
then exact: every pose not queued is consistent with its successors, D* Lite's argument).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["run", "repair", "box_weights", "trace", "reverse_moves"]


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _less(a1, a2, b1, b2):
    return a1 < b1 or (a1 == b1 and a2 < b2)


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _hpush(hg, ht, hv, n, g, t, v):
    i = n
    while i > 0:
        p = (i - 1) >> 1
        if not _less(g, t, hg[p], ht[p]):
            break
        hg[i] = hg[p]
        ht[i] = ht[p]
        hv[i] = hv[p]
        i = p
    hg[i] = g
    ht[i] = t
    hv[i] = v
    return n + 1


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _hpop(hg, ht, hv, n):
    """Remove the root of a heap of ``n`` entries (read first): the new size."""
    n -= 1
    g, t, v = hg[n], ht[n], hv[n]
    i = 0
    while True:
        ch = 2 * i + 1
        if ch >= n:
            break
        if ch + 1 < n and _less(hg[ch + 1], ht[ch + 1], hg[ch], ht[ch]):
            ch += 1
        if not _less(hg[ch], ht[ch], g, t):
            break
        hg[i] = hg[ch]
        ht[i] = ht[ch]
        hv[i] = hv[ch]
        i = ch
    hg[i] = g
    ht[i] = t
    hv[i] = v
    return n


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _weight(fb, reads, k, a, K, use_min, round32, has_cost, move_cost):
    """Move ``k``'s weight from the anchor at padded-plane offset ``a``: as the forward stencil search computes it."""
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
    if has_cost:
        w = w + move_cost[k]
        if round32:
            w = np.float64(np.float32(w))
    return w


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _open(ff, swept, sweep_start, sweeps, k, a):
    if sweeps:
        for j in range(sweep_start[k], sweep_start[k + 1]):
            if not ff[swept[j] + a]:
                return False
    return True


def reverse_moves(lat) -> tuple[np.ndarray, np.ndarray]:
    """``(start, moves)``: the moves into layer ``l`` are ``moves[start[l]:start[l + 1]]``."""
    dst = lat.tables[1]
    order = np.argsort(dst, kind="stable").astype(np.int64)
    start = np.searchsorted(dst[order], np.arange(lat.n_layers + 1)).astype(np.int64)
    return start, order


@njit(cache=True, nogil=True, error_model="numpy")
def run(fb, fv, ff, reads, target, swept, sweep_start, srcoff, use_min, round32, has_cost, move_cost, sweeps,
        vw, msrc, dr, dc, travel, rin_start, rin, H, W, g, t, via, hg, ht, hv, hn, stop_at, budget):
    """Pop the queue (``hn[0]`` entries) until it is empty or its least key exceeds node ``stop_at``'s label.

    ``stop_at < 0``: until it is empty.  Returns 0, 1 when the heap must grow (the caller
    doubles it and calls again) or 2 after ``budget`` pops (the caller calls again: between
    calls, Python sees Ctrl-C).  Relaxes each popped pose's predecessors.
    """
    HW = H * W
    K = reads.shape[1]
    n = hn[0]
    cap = hg.shape[0]
    M = 0
    for l in range(rin_start.shape[0] - 1):
        M = max(M, rin_start[l + 1] - rin_start[l])
    popped = 0
    code = 0
    while n > 0:
        if n + M > cap:
            code = 1
            break
        if popped >= budget:
            code = 2
            break
        gu, tu, u = hg[0], ht[0], hv[0]
        if stop_at >= 0 and _less(g[stop_at], t[stop_at], gu, tu):
            break
        n = _hpop(hg, ht, hv, n)
        if gu != g[u] or tu != t[u]:
            continue  # stale
        popped += 1
        lu = u // HW
        rem = u - lu * HW
        ru = rem // W
        cu = rem - ru * W
        for j in range(rin_start[lu], rin_start[lu + 1]):
            k = rin[j]
            rx = ru - dr[k]
            cx = cu - dc[k]
            if rx < 0 or rx >= H or cx < 0 or cx >= W:
                continue
            a = rx * vw + cx
            if not fv[srcoff[k] + a]:
                continue
            if not _open(ff, swept, sweep_start, sweeps, k, a):
                continue
            x = msrc[k] * HW + rx * W + cx
            nd = _weight(fb, reads, k, a, K, use_min, round32, has_cost, move_cost) + gu
            nt = travel[k] + tu
            if _less(nd, nt, g[x], t[x]):
                g[x] = nd
                t[x] = nt
                via[x] = k
                n = _hpush(hg, ht, hv, n, nd, nt, x)
    hn[0] = n
    hn[1] += popped
    return code


@njit(cache=True, nogil=True, error_model="numpy")
def box_weights(fb, fv, ff, reads, target, swept, sweep_start, srcoff, use_min, round32, has_cost, move_cost,
                sweeps, vw, layer_start, r0, r1, c0, c1, P):
    """Every move's weight from every anchor of rows ``r0:r1``, columns ``c0:c1``: ``(L, rows, cols, P)``, -1 illegal."""
    L = layer_start.shape[0] - 1
    K = reads.shape[1]
    out = np.full((L, r1 - r0, c1 - c0, P), -1.0)
    for l in range(L):
        for r in range(r0, r1):
            for c in range(c0, c1):
                a = r * vw + c
                for k in range(layer_start[l], layer_start[l + 1]):
                    if not fv[srcoff[k] + a] or not fv[target[k] + a]:
                        continue
                    if not _open(ff, swept, sweep_start, sweeps, k, a):
                        continue
                    out[l, r - r0, c - c0, k - layer_start[l]] = _weight(fb, reads, k, a, K, use_min, round32,
                                                                          has_cost, move_cost)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def repair(w0, w1, r0, c0, fb, fv, ff, reads, target, swept, sweep_start, srcoff, use_min, round32, has_cost,
           move_cost, sweeps, vw, layer_start, msrc, mdst, dr, dc, travel, rin_start, rin, H, W, g, t, via, mark,
           hg, ht, hv, hn, limit):
    """Apply the weight changes ``w0 -> w1`` (from :func:`box_weights`, anchors from ``(r0, c0)``) to the labels.

    A move whose weight went up and that is a pose's best (``via``) invalidates that pose and
    every pose whose best path runs through it (its subtree of ``via``): they are reset and
    labelled from their neighbours outside it (Ramalingam & Reps).  A move whose weight went
    down offers its pose a label.  Both are queued; :func:`run` then settles what changed.
    Returns the poses reset, or ``-1`` (nothing changed) when they would exceed ``limit``
    (the caller then searches afresh); the heap must hold ``hn[0]`` plus what is pushed here
    (the caller sizes it: ``hg.shape[0] >= hn[0] + limit + changed moves``).
    """
    L, bh, bw, P = w0.shape
    HW = H * W
    K = reads.shape[1]
    N = g.shape[0]
    # the roots: poses whose best move got worse
    reset = np.empty(min(N, limit + 1), np.int64)
    m = 0
    for l in range(L):
        for i in range(bh):
            for j in range(bw):
                x = l * HW + (r0 + i) * W + c0 + j
                q = via[x] - layer_start[l]
                if q >= 0 and w1[l, i, j, q] > w0[l, i, j, q] and not mark[x]:
                    if m >= limit:
                        for z in range(m):
                            mark[reset[z]] = 0
                        return -1
                    mark[x] = 1
                    reset[m] = x
                    m += 1
    # their subtrees: the poses whose via leads into them
    head = 0
    while head < m:
        y = reset[head]
        head += 1
        ly = y // HW
        rem = y - ly * HW
        ry = rem // W
        cy = rem - ry * W
        for jj in range(rin_start[ly], rin_start[ly + 1]):
            k = rin[jj]
            rx = ry - dr[k]
            cx = cy - dc[k]
            if rx < 0 or rx >= H or cx < 0 or cx >= W:
                continue
            x = msrc[k] * HW + rx * W + cx
            if via[x] == k and not mark[x]:
                if m >= limit:
                    for z in range(m):
                        mark[reset[z]] = 0
                    return -1
                mark[x] = 1
                reset[m] = x
                m += 1
    n = hn[0]
    for z in range(m):
        x = reset[z]
        g[x] = np.inf
        t[x] = np.inf
        via[x] = -1
    # each reset pose labelled from its neighbours outside the subtree
    for z in range(m):
        x = reset[z]
        lx = x // HW
        rem = x - lx * HW
        rx = rem // W
        cx = rem - rx * W
        a = rx * vw + cx
        for k in range(layer_start[lx], layer_start[lx + 1]):
            ry = rx + dr[k]
            cy = cx + dc[k]
            if ry < 0 or ry >= H or cy < 0 or cy >= W:
                continue
            if not fv[target[k] + a] or not _open(ff, swept, sweep_start, sweeps, k, a):
                continue
            y = mdst[k] * HW + ry * W + cy
            if mark[y] or g[y] == np.inf:
                continue
            nd = _weight(fb, reads, k, a, K, use_min, round32, has_cost, move_cost) + g[y]
            nt = travel[k] + t[y]
            if _less(nd, nt, g[x], t[x]):
                g[x] = nd
                t[x] = nt
                via[x] = k
        if g[x] < np.inf:
            n = _hpush(hg, ht, hv, n, g[x], t[x], x)
    for z in range(m):
        mark[reset[z]] = 0
    # moves that got cheaper offer their poses a label
    for l in range(L):
        for i in range(bh):
            for j in range(bw):
                for q in range(layer_start[l + 1] - layer_start[l]):
                    w = w1[l, i, j, q]
                    if not w < w0[l, i, j, q]:
                        continue
                    k = layer_start[l] + q
                    y = mdst[k] * HW + (r0 + i + dr[k]) * W + c0 + j + dc[k]
                    if g[y] == np.inf:
                        continue
                    x = l * HW + (r0 + i) * W + c0 + j
                    nd = w + g[y]
                    nt = travel[k] + t[y]
                    if _less(nd, nt, g[x], t[x]):
                        g[x] = nd
                        t[x] = nt
                        via[x] = k
                        if n >= hg.shape[0]:
                            return -2  # the caller sized the heap too small
                        n = _hpush(hg, ht, hv, n, nd, nt, x)
    hn[0] = n
    return m


@njit(cache=True, nogil=True, error_model="numpy")
def trace(via, g, s, mdst, dr, dc, H, W):
    """The poses from ``s`` along ``via`` to a goal (``via == -1``), flat."""
    HW = H * W
    out = np.empty(64, np.int64)
    n = 0
    x = s
    while True:
        if n == out.shape[0]:
            b = np.empty(2 * n, np.int64)
            for i in range(n):
                b[i] = out[i]
            out = b
        out[n] = x
        n += 1
        k = via[x]
        if k < 0:
            break
        lx = x // HW
        rem = x - lx * HW
        rx = rem // W
        cx = rem - rx * W
        x = mdst[k] * HW + (rx + dr[k]) * W + cx + dc[k]
    return out[:n]
