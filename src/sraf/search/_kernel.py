"""The compiled label-setting search over the implicit pose lattice.

One algorithm, two semirings: ``bottleneck=False`` is Dijkstra on ``-ln``
survivability (path criterion ``pts``), ``bottleneck=True`` minimises the
largest weight on the path (``pmm``, a widest-path search).  Moves whose
weight exceeds ``threshold`` are skipped, which is how the ``pmm`` tie-break
runs a ``pts`` search restricted to bottleneck-optimal paths.

Nodes are ``(l * H + r) * W + c``; neighbours come from the move table, so no
edge list is ever built.  The loops share one priority queue (a radix heap, below):
:func:`search_edges` for weights per move (the continuous model),
:func:`search_nodes` for weights per pose entered (the discrete model), which
needs a third of the memory traffic, and :func:`search_nodes_costed` for a
library's costed reshape moves (:mod:`sraf.search._stencilkernel` adds the
continuous search that computes its weights).  Compiled code is cached on disk
(``cache=True``).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .compiling import settle
from .tierule import k_tied, level_top

__all__ = ["search_edges", "search_nodes", "search_nodes_costed", "trace_nodes", "tie_arrays", "CHECK_EVERY"]

#: The searches look at their stop flag when ``settled & CHECK_EVERY == 0``: every 16384 settled
#: nodes, a few milliseconds (a settled node costs well under a microsecond).
CHECK_EVERY = (1 << 14) - 1


# The 4-ary min-heap of (key, node) in two arrays, the one heap of every search: half the depth of
# a binary heap, and a node's four children share a cache line.  The 2-D searches order one cost
# level by travel with it (see the queue below); the time searches (sraf.search._timekernel) order
# their labels by cost with it, and take a level's entry of least travel out of its top
# (:func:`_take`).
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
def _sift_down(keys, vals, n, i, key, val):
    """Put ``(key, val)`` into the hole at ``i`` of a heap of size ``n``, moving it down to its place."""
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


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _pop(keys, vals, n):
    """Remove the root of a heap of size ``n`` (the caller reads it first)."""
    _sift_down(keys, vals, n - 1, 0, keys[n - 1], vals[n - 1])


@njit(cache=True, nogil=True, error_model="numpy")
def _take(keys, vals, n, i):
    """Remove entry ``i`` of a heap of size ``n`` (the caller reads it first): the last entry fills its hole."""
    n -= 1
    if i == n:
        return
    key = keys[n]
    val = vals[n]
    if i > 0 and key < keys[(i - 1) >> 2]:
        _push(keys, vals, i, key, val)  # up from the hole: the entries below it stay in order
        return
    _sift_down(keys, vals, n, i, key, val)


@njit(cache=True, nogil=True, error_model="numpy")
def _grow(a):
    b = np.empty(2 * a.shape[0], a.dtype)
    for i in range(a.shape[0]):  # not b[:n] = a: a slice copy compiles numba's error message code (2 s, cold)
        b[i] = a[i]
    return b


# The searches' priority queue: a radix heap (Ahuja, Mehlhorn, Orlin & Tarjan 1990) on the
# bits of the float64 keys, which order non-negative floats as integers do.  A label-setting
# search pops keys in non-decreasing order, so every key in the queue is >= ``last``, the
# key of the latest refill; bucket ``b > 0`` holds the keys whose highest bit differing from
# ``last`` is bit ``b - 1``, bucket 0 the keys equal to ``last``.  Pops come from bucket 0;
# when it is empty the lowest non-empty bucket is emptied into the lower ones around its
# minimum (every entry moves to a lower bucket, so at most 64 times).  Pops are in exact key
# order, ties in a fixed order, and bucket 0 after a refill is one whole cost level: what the
# least-travel tie-break orders by travel.  Measured on bench B1 (2000x2000, 4 M nodes
# settled, each moved 7 times on average): the search 1.6x faster than with a 4-ary heap,
# whose sift-downs mispredict a branch at every level (0.40 s against 0.64 s, min of 5).
#
# Bucket ``b`` is row ``b`` of ``bk`` (keys) and ``bv`` (nodes), with ``cnt[b]`` entries;
# bucket 0 is read from ``cnt[_NB]`` on, oldest first, so that equal keys pop in the order they
# were pushed, as from the 4-ary heap this queue replaced (of equally safe paths, the plans
# stay the ones they were: on a uniform map the straight step before the diagonal).  The
# kernels count the entries queued in a local (in the array, the search took 2x as long), and
# keep a bit per non-empty bucket ``b > 0`` (``full``), so that a refill finds the lowest one
# in one instruction (scanning ``cnt`` read 32 counts a pop on bench B1).
# Rows are allocated uninitialised, so memory is only touched where a bucket has been that
# full (measured: buckets as chunks of a shared pool, linked, made the search 5x slower).
# A push that would overflow its row first doubles the rows (:func:`rq_grown`, by the caller:
# growing inside a helper returns arrays, which costs reference counting on every push); a
# refill cannot overflow, since the buckets below the one it empties are empty.
_NB = 65


@intrinsic
def _clz(typingctx, x):
    """Leading zero bits of a uint64 (LLVM's ctlz)."""
    def codegen(context, builder, signature, args):
        return builder.ctlz(args[0], ir.Constant(ir.IntType(1), 0))
    return types.uint64(types.uint64), codegen


@intrinsic
def _ctz(typingctx, x):
    """Trailing zero bits of a non-zero uint64 (LLVM's cttz)."""
    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))
    return types.uint64(types.uint64), codegen


@intrinsic
def _bits(typingctx, x):
    """The bits of a float64 as a uint64 (a bit cast: no instruction)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.uint64(types.float64), codegen


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _rq_bucket(x, last):
    """The bucket of key ``x >= last`` (a +0.0 key, never -0.0: its sign bit would sort it last)."""
    y = _bits(x) ^ last
    return 0 if y == 0 else 64 - np.int64(_clz(y))


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _rq_put(bk, bv, cnt, full, b, x, v):
    """Queue node ``v`` at key ``x`` in bucket ``b`` (which has room); returns ``full`` with the bucket's bit."""
    c = cnt[b]
    bk[b, c] = x
    bv[b, c] = v
    cnt[b] = c + 1
    return full | (np.uint64(1) << np.uint64(b - 1)) if b > 0 else full


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _rq_pop(bk, bv, cnt):
    """Remove the oldest entry of bucket 0 (there is one): ``(key, node)``."""
    c = cnt[_NB]
    x = bk[0, c]
    v = bv[0, c]
    if c + 1 == cnt[0]:
        cnt[0] = 0
        cnt[_NB] = 0
    else:
        cnt[_NB] = c + 1
    return x, v


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _rq_refill(bk, bv, cnt, full):
    """Refill the empty bucket 0 from the lowest non-empty bucket (entries are queued): ``(last, full)``."""
    i = np.int64(_ctz(full)) + 1
    full ^= np.uint64(1) << np.uint64(i - 1)
    c = cnt[i]
    m = bk[i, 0]
    for j in range(1, c):
        if bk[i, j] < m:
            m = bk[i, j]
    last = _bits(m)
    cnt[i] = 0
    for j in range(c):
        x = bk[i, j]
        y = _bits(x) ^ last
        b = 0 if y == 0 else 64 - np.int64(_clz(y))
        e = cnt[b]
        bk[b, e] = x
        bv[b, e] = bv[i, j]
        cnt[b] = e + 1
        if b > 0:
            full |= np.uint64(1) << np.uint64(b - 1)
    return last, full


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _rq_near(full, last, top):
    """The non-empty buckets ``b > 0`` that may hold keys in ``(last, top]`` (as ``full``'s bits): a level's others.

    Keys between ``last`` and ``top`` share the bits above the highest one where ``top``
    differs from ``last``, so they lie in the buckets up to ``top``'s.
    """
    y = _bits(top) ^ last
    if y == 0:
        return np.uint64(0)
    return full & ((np.uint64(1) << np.uint64(64 - np.int64(_clz(y)))) - np.uint64(1))


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _rq_count(cnt, near):
    """The entries of the buckets whose bits are set in ``near``."""
    n = 0
    x = near
    while x:
        n += cnt[np.int64(_ctz(x)) + 1]
        x &= x - np.uint64(1)
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def _rq_gather(bk, bv, cnt, full, near, top):
    """Move the entries of keys ``<= top`` from the buckets in ``near`` to bucket 0 (which has room): ``full``.

    Bucket 0 then holds a whole level (keys from ``last`` to ``top``, the tie rule's): the caller
    empties it at once into the level's heap, so bucket 0 never holds keys other than ``last`` after.
    """
    x = near
    while x:
        i = np.int64(_ctz(x)) + 1
        x &= x - np.uint64(1)
        c = cnt[i]
        keep = 0
        for j in range(c):
            y = bk[i, j]
            if y <= top:
                e = cnt[0]
                bk[0, e] = y
                bv[0, e] = bv[i, j]
                cnt[0] = e + 1
            else:
                bk[i, keep] = y
                bv[i, keep] = bv[i, j]
                keep += 1
        cnt[i] = keep
        if keep == 0:
            full ^= np.uint64(1) << np.uint64(i - 1)
    return full


# Two kinds of loop below, ``_labels_run`` (labels kept) and ``_nodes_run`` / ``_nodes_ties`` (a
# node's first label is its best), repeat their set-up and the queue's calls on purpose: the
# least-travel tie-break must be a branch on the loop's own ``walked`` / ``ties`` argument for
# numba to prune it (numba prunes ``is None`` branches on a function's own arguments; inside a
# shared helper it cost 10%), and each loop is kept free of what the others need.
#
# The tie-break: among equally safe paths the one in which the robots travel least wins, or a
# zero-harm region lets the plan wander and zigzag.  Ties happen on every map (the same cells
# entered in another order, or by robots in another order, sum to values a few ulps apart; a
# quantized map has many exactly equal ones), so the planner always passes it; "equally safe"
# is :mod:`sraf.search.tierule`'s rule.  The cost *level* being settled -- the queue's entries
# from its least key ``m`` to ``top = level_top(m)`` (bucket 0 after a refill and the entries up
# to ``top`` in the buckets just above, :func:`_rq_near`), and the labels made at most ``top``
# while it is settled -- goes through a small heap ordered by travel (``tks``, ``tvs``, ``m``
# entries, each carrying its travel when pushed): pops in (level, travel) order at the queue's
# speed.  A level of one node, nearly every level on a map of real numbers, skips that heap
# (in the node search, it never leaves ``_nodes_run``): the test is one bucket count and one
# mask of the non-empty buckets.
@njit(cache=True, nogil=True, error_model="numpy")
def _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W):
    """Node index shift of each move: (dst - src) layers, dr rows, dc columns."""
    delta = np.empty(mv_dst.shape[0], np.int64)
    for l in range(layer_start.shape[0] - 1):
        for k in range(layer_start[l], layer_start[l + 1]):
            delta[k] = (mv_dst[k] - l) * H * W + mv_dr[k] * W + mv_dc[k]
    return delta


# (Each loop below scans the rows' counts at its entry with the same five lines: the scan as a
# shared inlined helper made B1's search 6% slower, measured side by side: left repeated.)
#
# The searches' loops never grow an array: a loop that may rebind its queue's arrays runs 25%
# slower (bench B1's search 0.41 s against 0.31-0.33 s, numba then keeps the arrays' references
# counted and their pointers reloaded), even when it never grows them.  So the loop runs in a
# function of its own, which returns when a queue's row, or the tie heap, might not hold what
# the next settled node pushes (P entries at most); the caller grows it and calls again, the
# loop's scalars kept in small arrays in between.
_GROW_QUEUE = 1
_GROW_TIES = 2


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _store(si, su, sf, queued, settled, m, lead, node, last, full, d):
    """A loop's state as its caller keeps it between calls: ``si`` (queued, settled, tie heap size, the
    node handed over, goal node), ``su`` (the queue's ``last`` and ``full``), ``sf`` (``d``, the goal's label)."""
    si[0] = queued
    si[1] = settled
    si[2] = m
    si[3] = lead
    si[4] = node
    su[0] = last
    su[1] = full
    sf[0] = d
    sf[1] = d if node >= 0 else np.inf


# The searches that keep a label per node, one loop for three sources of a move's weight (the
# branches on ``costed`` and ``stencil`` are pruned when compiled, as those on ``walked``):
# stored weights (search_edges), node costs plus a cost per move type (search_nodes_costed),
# and weights computed from ln S fields (sraf.search._stencilkernel.search_stencil).
# The set-up and the calls of the loop are Python, not compiled: a compiled caller links the loop's
# code into its own module and optimises and compiles it all once more (numba's linking), and its
# allocations compile numba's array code: 3.3 s of CPU of the first `sraf demo`, for work that takes
# microseconds (the loop is called again only when an array must grow, a few times a search).
def _search_labels(cost, mv_dst, mv_dr, mv_dc, layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred,
                   travel, walked, costed, stencil, stop):
    """:func:`search_edges`, or with ``costed`` / ``stencil`` another source of each move's weight.

    ``costed``: ``(node_cost, flags, move_cost, goal_bit)``, a move ``k`` into ``v`` weighs
    ``node_cost[v] + move_cost[k]``, legal where bit ``k - k0`` of ``flags[u]`` is set, goals
    marked by ``goal_bit`` (``cost`` and ``goal`` are then only shapes).  ``stencil``: the
    fields and offsets of :func:`sraf.search._stencilkernel.search_stencil`.
    """
    # the loop may be compiling in another process (sraf demo's first run): the path's kernel meanwhile
    settle(lambda: trace_nodes(np.full(1, -1, pred.dtype), -1))
    L, H, W, _ = cost.shape
    N = L * H * W
    delta = deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    dist = np.full(N, np.inf)
    state = np.zeros(N, np.uint8)  # 0 unseen, 1 labelled, 2 settled; "labelled at inf" is still reached
    rows = 256  # the queue's rows hold every source: the loop queues them at its first call
    while rows < src_nodes.shape[0]:
        rows *= 2
    bk, bv, cnt = np.empty((_NB, rows)), np.empty((_NB, rows), pred.dtype), np.zeros(_NB + 1, np.int64)
    tie = walked is not None
    tks = np.empty(1 << 8 if tie else 1, np.float64)
    tvs = np.empty(1 << 8 if tie else 1, pred.dtype)
    si = np.array([0, 0, 0, 1, -1], np.int64)  # queued, settled, tie heap size, sources to queue, goal node
    su = np.zeros(2, np.uint64)  # the queue's last and full
    sf = np.array([0.0, np.inf, 0.0])  # d, label, the top of the level being settled
    while True:
        code = _labels_run(cost, delta, layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred, travel,
                           walked, costed, stencil, dist, state, bk, bv, cnt, tks, tvs, si, su, sf, stop)
        if code == _GROW_QUEUE:
            bk, bv = rq_grown(bk, bv, cnt)
        elif code == _GROW_TIES:
            tks, tvs = grown(tks), grown(tvs)
        else:
            return int(si[4]), float(sf[1]), int(si[1])


def deltas(mv_dst, mv_dr, mv_dc, layer_start, H: int, W: int) -> np.ndarray:
    """:func:`_deltas` by numpy (for callers that are not compiled): the node index shift of each move."""
    layer_start = np.asarray(layer_start, np.int64)
    delta = np.zeros(len(mv_dst), np.int64)
    k = np.arange(layer_start[0], layer_start[-1])
    src = np.repeat(np.arange(len(layer_start) - 1, dtype=np.int64), np.diff(layer_start))
    delta[k] = ((np.asarray(mv_dst, np.int64)[k] - src) * (H * W) + np.asarray(mv_dr, np.int64)[k] * W
                + np.asarray(mv_dc, np.int64)[k])
    return delta


def rq_grown(bk, bv, cnt):
    """The queue's rows doubled, only the entries copied (by numpy: the searches' callers are not compiled)."""
    nk = np.empty((_NB, 2 * bk.shape[1]), bk.dtype)
    nv = np.empty((_NB, 2 * bk.shape[1]), bv.dtype)
    for b in range(_NB):
        c = int(cnt[b])
        if c:
            nk[b, :c] = bk[b, :c]
            nv[b, :c] = bv[b, :c]
    return nk, nv


def grown(a):
    """:func:`_grow` by numpy: twice the length, the entries kept."""
    b = np.empty(2 * a.shape[0], a.dtype)
    b[:a.shape[0]] = a
    return b


@njit(cache=True, nogil=True, error_model="numpy")
def _labels_run(cost, delta, layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred, travel, walked,
                costed, stencil, dist, state, bk, bv, cnt, tks, tvs, si, su, sf, stop):
    """:func:`_search_labels`' loop, from the state in ``si``, ``su``, ``sf`` (see :func:`_nodes_run`).

    At its first call (``si[3]``), it queues the sources first (the queue's rows hold them all).
    """
    if si[3]:
        si[3] = 0
        queued = si[0]
        full = su[1]
        for i in range(src_nodes.shape[0]):
            v = src_nodes[i]
            d = src_cost[i] + 0.0  # never -0.0
            if d <= threshold and (state[v] == 0 or d < dist[v]):
                dist[v] = d
                state[v] = 1
                pred[v] = -1
                b = _rq_bucket(d, np.uint64(0))
                full = _rq_put(bk, bv, cnt, full, b, d, v)
                queued += 1
        si[0] = queued
        su[1] = full
    L, H, W, P = cost.shape
    HW = H * W
    one_layer = layer_start.shape[0] == 2
    flat = cost.ravel()
    if costed is not None:
        node_cost, flags, move_cost, goal_bit = costed
    if stencil is not None:
        fb, fv, ff, reads, target, swept, sweep_start, use_min, round32, has_cost, move_cost, sweeps, vw = stencil
        K = reads.shape[1]
    M = 0  # moves of the largest layer: what a settled node pushes at most
    for l in range(layer_start.shape[0] - 1):
        M = max(M, layer_start[l + 1] - layer_start[l])
    lim = bk.shape[1] - M
    near = False
    for b in range(_NB):
        near |= cnt[b] > lim
    if near:
        return _GROW_QUEUE
    queued, settled, m, _, _ = si
    last, full = su
    d = sf[0]
    top = sf[2]
    tcap = tks.shape[0]
    code = 0
    node = -1
    while True:
        if near or (walked is not None and m + M > tcap):
            code = _GROW_QUEUE if near else _GROW_TIES
            break
        if walked is not None and m > 0:
            wk = tks[0]
            u = tvs[0]
            _pop(tks, tvs, m)
            m -= 1
            if state[u] == 2 or wk > walked[u]:
                continue  # stale: the node was pushed again with less travel, or settled
            d = dist[u]  # a level's labels differ (within the tie rule's slack)
        else:
            if queued == 0:
                break
            if cnt[0] == 0:
                last, full = _rq_refill(bk, bv, cnt, full)
            if walked is not None:
                top = level_top(bk[0, cnt[_NB]])
                lvl = _rq_near(full, last, top)
                if cnt[0] - cnt[_NB] > 1 or lvl:
                    # a cost level of several entries: settled in order of travel
                    more = _rq_count(cnt, lvl)
                    if m + cnt[0] - cnt[_NB] + more > tcap:
                        code = _GROW_TIES
                        break
                    if cnt[0] + more > bk.shape[1]:
                        code = _GROW_QUEUE
                        break
                    if lvl:
                        full = _rq_gather(bk, bv, cnt, full, lvl, top)
                    while cnt[0] > 0:
                        x, u = _rq_pop(bk, bv, cnt)
                        queued -= 1
                        if state[u] != 2 and x == dist[u]:
                            _push(tks, tvs, m, walked[u], u)
                            m += 1
                    continue
            d, u = _rq_pop(bk, bv, cnt)
            queued -= 1
            if state[u] == 2 or d != dist[u]:
                continue  # stale entry (an entry with the current key carries the current label)
        state[u] = 2
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            node = -2
            break
        if costed is not None:
            f = flags[u]
            if f & goal_bit:
                node = u
                break
        elif goal[u]:
            node = u
            break
        l = 0 if one_layer else u // HW  # a division costs 10% of the single-layer search
        k0 = layer_start[l]
        if stencil is not None:
            rem = u - l * HW
            r = rem // W
            a = r * vw + (rem - r * W)  # the anchor's flat index in a padded plane, less the pad
        for k in range(k0, layer_start[l + 1]):
            v = u + delta[k]
            if costed is not None:
                if not (f >> (k - k0)) & 1 or state[v] == 2:
                    continue
                w = node_cost[v] + move_cost[k]
                if w > threshold:
                    continue
            elif stencil is not None:
                # a settled target is skipped before its weight is computed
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
                if has_cost:
                    w = w + move_cost[k]  # as numpy adds a float64 cost to float32 weights: in float64, then rounded
                    if round32:
                        w = np.float64(np.float32(w))
                if w > threshold:
                    continue
            else:
                w = flat[u * P + k - k0]
                if w < 0.0 or w > threshold or state[v] == 2:
                    continue
            nd = (d if d >= w else w) if bottleneck else d + w
            if state[v] == 0:
                better = True
            elif walked is None:
                better = nd < dist[v]
            elif k_tied(nd, dist[v]):
                better = walked[u] + travel[k] < walked[v]  # equally safe (the tie rule): less travel
            else:
                better = nd < dist[v]
            if better:
                dist[v] = nd
                state[v] = 1
                pred[v] = u
                if walked is not None:
                    walked[v] = walked[u] + travel[k]
                    if nd <= top:  # the level being settled: ordered by travel
                        _push(tks, tvs, m, walked[v], v)
                        m += 1
                        continue
                b = _rq_bucket(nd, last)
                full = _rq_put(bk, bv, cnt, full, b, nd, v)
                near |= cnt[b] > lim
                queued += 1
    _store(si, su, sf, queued, settled, m, -1, node, last, full, d)
    sf[2] = top
    return code


def search_edges(cost, mv_dst, mv_dr, mv_dc, layer_start, src_nodes, src_cost, goal, bottleneck, threshold, pred,
                 travel, walked, stop):
    """Label-setting search with a weight per move and anchor, until the first goal settles.

    Parameters
    ----------
    cost : (L, H, W, P) float array; ``cost[l, r, c, q]`` is the weight of the ``q``-th move of
        layer ``l`` from anchor ``(r, c)``, ``>= 0`` (``inf`` allowed), ``< 0`` where illegal.
    mv_dst, mv_dr, mv_dc : (M,) int arrays, each move's target layer and anchor shift.
    layer_start : (L + 1,) int array, the moves of layer ``l`` are ``layer_start[l]:layer_start[l + 1]``.
    src_nodes, src_cost : sources (node ``v = (l * H + r) * W + c``) and their initial labels (``>= 0``).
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
    return _search_labels(cost, mv_dst, mv_dr, mv_dc, layer_start, src_nodes, src_cost, goal, bottleneck, threshold,
                          pred, travel, walked, None, None, stop)


def search_nodes(node_cost, flags, mv_dst, mv_dr, mv_dc, layer_start, H, W, src_nodes, src_cost, bottleneck,
                 threshold, pred, travel, ties, stop):
    """Label-setting search when every move into a node has the same weight (the discrete model).

    A move is worth the pose it enters, ``node_cost[v]``, so the first relaxation of a node
    already has its best cost: each node enters the queue once and no distance array is kept.
    With ``ties``, an equally costly later predecessor that brings less travel relabels the
    node (pushed again, the stale entry skipped), so the path is the best in (cost, travel) order.

    Parameters
    ----------
    node_cost : (N,) float array, ``-ln TSC`` of each pose.
    flags : (N,) unsigned int array, modified in place.  Bit ``q < P`` is set when the ``q``-th
        move of the node's layer is legal from it, bit ``P`` marks goal nodes, bit ``P + 1`` is
        set by the search on labelled nodes; ``P`` is the moves of the largest layer.
    src_nodes, src_cost, bottleneck, threshold, pred, travel, stop : as in :func:`search_edges`.
    ties : None, or :func:`tie_arrays` ``(N, pred.dtype)``: given, equally safe paths are ranked
        by less travel, with these as the search's own labels, travels, marks and stack (see
        :func:`_nodes_run`).

    Returns
    -------
    (goal_node, label, n_settled); ``goal_node`` is -1 when no goal is reachable.

    The set-up is Python, as :func:`_search_labels`' (a compiled caller re-optimised the loops it
    links and compiled numba's array code: seconds of the first plan); only :func:`_nodes_loop` is
    compiled, and it returns here only when an array must grow.
    """
    settle(lambda: trace_nodes(np.full(1, -1, pred.dtype), -1))
    layer_start = np.asarray(layer_start, np.int64)
    P = int(np.diff(layer_start).max())
    delta = deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    rows = 256  # the queue's rows hold every source: the loop queues them at its first call
    while rows < src_nodes.shape[0]:
        rows *= 2
    bk, bv, cnt = np.empty((_NB, rows)), np.empty((_NB, rows), pred.dtype), np.zeros(_NB + 1, np.int64)
    tie = ties is not None
    tks = np.empty(1 << 8 if tie else 1, np.float64)
    tvs = np.empty(1 << 8 if tie else 1, pred.dtype)
    if tie:
        dist, wlk, mark, stack = ties
    else:
        dist, wlk, mark, stack = np.empty(1), np.empty(1), np.zeros(1, np.uint8), np.empty(1, pred.dtype)
    # queued, settled, tie heap size, node with free neighbours, goal node, sources to queue, in _nodes_ties
    si = np.array([0, 0, 0, -1, -1, 1, 0], np.int64)
    su = np.zeros(2, np.uint64)  # the queue's last and full
    sf = np.array([0.0, np.inf, 0.0])  # d, label, the top of the level being settled
    while True:
        code = _nodes_loop(node_cost, flags, delta, layer_start, H * W, P, bottleneck, threshold, pred, travel,
                           src_nodes, src_cost, ties, dist, wlk, mark, stack, bk, bv, cnt, tks, tvs, si, su, sf,
                           stop)
        if code == _GROW_QUEUE:
            bk, bv = rq_grown(bk, bv, cnt)
        elif code == _GROW_TIES:
            tks, tvs = grown(tks), grown(tvs)
        else:
            return int(si[4]), float(sf[1]), int(si[1])


@njit(cache=True, nogil=True, error_model="numpy")
def _nodes_loop(node_cost, flags, delta, layer_start, HW, P, bottleneck, threshold, pred, travel, src_nodes, src_cost,
                ties, dist, wlk, mark, stack, bk, bv, cnt, tks, tvs, si, su, sf, stop):
    """:func:`search_nodes`' loop: :func:`_nodes_run` and, at levels that break ties, :func:`_nodes_ties`.

    At its first call (``si[5]``) it queues the sources (the queue's rows hold them all).  Returns
    0 when done, or what to grow; whether it was in :func:`_nodes_ties` is kept in ``si[6]``.
    """
    if si[5]:
        si[5] = 0
        seen_bit = flags.dtype.type(1) << flags.dtype.type(P + 1)
        queued = si[0]
        full = su[1]
        for i in range(src_nodes.shape[0]):
            v = src_nodes[i]
            d = src_cost[i] + 0.0  # never -0.0
            if d <= threshold and not flags[v] & seen_bit:
                flags[v] |= seen_bit
                pred[v] = -1
                if ties is not None:
                    dist[v] = d
                    wlk[v] = 0.0
                    mark[v] = _KNOWN_LABEL | _KNOWN_TRAVEL
                b = _rq_bucket(d, np.uint64(0))
                full = _rq_put(bk, bv, cnt, full, b, d, v)
                queued += 1
        si[0] = queued
        su[1] = full
    level = si[6] != 0
    while True:
        if level and ties is not None:
            code = _nodes_ties(node_cost, flags, delta, layer_start, HW, P, bottleneck, threshold, pred, travel,
                               dist, wlk, mark, stack, bk, bv, cnt, tks, tvs, si, su, sf, stop)
        else:
            code = _nodes_run(node_cost, flags, delta, layer_start, HW, P, bottleneck, threshold, pred, travel,
                              ties, bk, bv, cnt, si, su, sf, stop)
        if code == _LEVEL or code == _LEVEL_DONE:
            level = code == _LEVEL
        else:
            si[6] = 1 if level else 0
            return code


# The tie-breaking node search's marks of a node (see _nodes_run): a byte a node, since the
# flags have no bit to spare (a 27-robot column turning by quarter turns has 62 moves a layer)
_SETTLED = np.uint8(1)
_KNOWN_TRAVEL = np.uint8(2)
_KNOWN_LABEL = np.uint8(4)


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _along_path(x, label, pred, mark, val, node_cost, flags, delta, layer_start, HW, bottleneck, travel, stack):
    """The label (``label``) or the travel of labelled node ``x``, from its predecessors', memoised in ``val``.

    Each node's value is what the search would have stored when it labelled it: its
    predecessor's plus the pose's cost (``max`` in the bottleneck search) or the move's travel.
    """
    bit = _KNOWN_LABEL if label else _KNOWN_TRAVEL
    n = 0
    y = x
    while not mark[y] & bit:  # a source is known: every labelled node's predecessors lead to one
        stack[n] = y
        n += 1
        y = pred[y]
    acc = val[y]
    one_layer = layer_start.shape[0] == 2
    for i in range(n - 1, -1, -1):
        z = stack[i]
        p = pred[z]
        if label:
            w = node_cost[z]
            acc = (acc if acc >= w else w) if bottleneck else acc + w
        else:
            l = 0 if one_layer else p // HW
            k0 = layer_start[l]
            f = flags[p]
            for k in range(k0, layer_start[l + 1]):
                # the move from p to z: the legal one of that shift (two legal moves to one node are one move)
                if p + delta[k] == z and (f >> (k - k0)) & 1:
                    acc = acc + travel[k]
                    break
        val[z] = acc
        mark[z] |= bit
    return acc


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _free_pose(v, nd, wv, wlk, dist, mark, tks, tvs, m):
    """Node ``v`` labelled at the level being settled (a free pose), with travel ``wv``: into the level's heap."""
    wlk[v] = wv
    dist[v] = nd
    mark[v] |= _KNOWN_TRAVEL | _KNOWN_LABEL
    _push(tks, tvs, m, wv, v)
    return m + 1


_LEVEL = 3  # the tie-breaking search's switch to _nodes_ties, and back
_LEVEL_DONE = 4


@njit(cache=True, nogil=True, error_model="numpy")
def _nodes_run(node_cost, flags, delta, layer_start, HW, P, bottleneck, threshold, pred, travel, ties, bk, bv, cnt,
               si, su, sf, stop):
    """:func:`search_nodes`' loop, from the state in ``si``, ``su``, ``sf``: 0 when done, or what to grow.

    With ties, this loop settles only the cost levels of one node, which break no tie: the first
    node of a level (no other entry within the tie rule's slack of it) has a smaller label than
    every other settled node, so none of its labelled neighbours is taken to tie with it (levels
    are anchored at their least key: a label made just above an earlier level's top starts a new
    one).  A level of several entries, or a node with a free neighbour (one entered within the
    level, left unlabelled here), hands over to :func:`_nodes_ties`
    (``_LEVEL``): this loop is the plain search's but for those two tests (with the tie-break's
    work in it, calls and heap included, the search took 5-10% more).  In the bottleneck search,
    where max(d', w) == max(d, w) for d' < d <= w, every level goes to :func:`_nodes_ties`.
    """
    goal_bit = flags.dtype.type(1) << flags.dtype.type(P)
    seen_bit = flags.dtype.type(1) << flags.dtype.type(P + 1)
    one_layer = layer_start.shape[0] == 2
    lim = bk.shape[1] - P  # a row this full may not hold the next node's pushes
    near = False
    for b in range(_NB):
        near |= cnt[b] > lim
    if near:
        return _GROW_QUEUE
    queued, settled, lead = si[0], si[1], si[3]
    last, full = su
    d = sf[0]
    code = 0
    node = -1
    if ties is not None and bottleneck:
        return _LEVEL
    # The level of bucket 0's key (``last``): its top, and whether it holds other entries (in bucket 0
    # or, up to its top, in the buckets just above).  This loop never queues into bucket 0 (a label
    # within the level is a free pose), so a level is tested once, when ``last`` is set by a refill
    # (each pop of a level of one is followed by one), or here for the bucket 0 left by the last call.
    top = 0.0
    if ties is not None and cnt[0] > 0:
        top = level_top(bk[0, cnt[_NB]])
        if cnt[0] - cnt[_NB] > 1 or _rq_near(full, last, top):
            return _LEVEL
    while True:
        if near:
            code = _GROW_QUEUE
            break
        if queued == 0:
            break
        if cnt[0] == 0:
            last, full = _rq_refill(bk, bv, cnt, full)
            if ties is not None:
                top = level_top(bk[0, 0])
                if cnt[0] > 1 or _rq_near(full, last, top):
                    code = _LEVEL  # a cost level of several entries
                    break
        d, u = _rq_pop(bk, bv, cnt)
        queued -= 1
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            node = -2
            break
        f = flags[u]
        if f & goal_bit:
            node = u
            break
        free = False
        l = 0 if one_layer else u // HW  # a division costs 10% of the single-layer search
        k0 = layer_start[l]
        for k in range(k0, layer_start[l + 1]):
            if not (f >> (k - k0)) & 1:
                continue
            v = u + delta[k]
            if flags[v] & seen_bit:
                continue
            w = node_cost[v]
            if w > threshold:
                continue
            nd = (d if d >= w else w) if bottleneck else d + w
            if ties is not None and nd <= top:
                free = True  # labelled by _nodes_ties, in order of travel
                continue
            flags[v] |= seen_bit
            pred[v] = u
            b = _rq_bucket(nd, last)
            full = _rq_put(bk, bv, cnt, full, b, nd, v)
            near |= cnt[b] > lim
            queued += 1
        if free:
            lead = u
            code = _LEVEL
            break
    _store(si, su, sf, queued, settled, si[2], lead, node, last, full, d)
    return code


@njit(cache=True, nogil=True, error_model="numpy")
def _nodes_ties(node_cost, flags, delta, layer_start, HW, P, bottleneck, threshold, pred, travel, dist, wlk, mark,
                stack, bk, bv, cnt, tks, tvs, si, su, sf, stop):
    """:func:`search_nodes`' loop at a cost level that breaks ties, until it is settled (``_LEVEL_DONE``).

    Breaking ties by travel needs labels: a node's first relaxation has its best cost, but a later
    predecessor of equal cost may bring it with less travel (a straight step instead of a diagonal
    one), so equal-cost improvements are pushed again and stale entries skipped (``mark``'s
    settled bit).  The level's nodes are settled in order of travel through a small heap
    (``tks``, ``tvs``, ``m`` entries): the entries of a level of several, or the free neighbours
    of the node :func:`_nodes_run` settled last (``lead``: its own level's first, marked settled
    here; it labels them first).  Travels and labels are compared only here: a node's are not
    stored when it is labelled but computed when first asked for, from its predecessors'
    (:func:`_along_path`, the same sums in the same order), and memoised (``mark``); a relabel
    stores the new travel.  The other nodes :func:`_nodes_run` settled carry no settled mark:
    each has a smaller label than any this level offers it, so no relabel can pass.  The
    bottleneck search runs here to its end.
    """
    goal_bit = flags.dtype.type(1) << flags.dtype.type(P)
    seen_bit = flags.dtype.type(1) << flags.dtype.type(P + 1)
    one_layer = layer_start.shape[0] == 2
    lim = bk.shape[1] - P
    near = False
    for b in range(_NB):
        near |= cnt[b] > lim
    if near:
        return _GROW_QUEUE
    tcap = tks.shape[0]
    if si[2] + P > tcap:
        return _GROW_TIES
    queued, settled, m, lead = si[0], si[1], si[2], si[3]
    last, full = su
    d = sf[0]
    top = sf[2]
    if lead >= 0:  # its free neighbours, left unlabelled by _nodes_run
        u = lead
        top = level_top(d)  # its level: itself and them
        if not mark[u] & _KNOWN_LABEL:
            dist[u] = d
        mark[u] |= _SETTLED | _KNOWN_LABEL
        d = dist[u]
        f = flags[u]
        wu = _along_path(u, False, pred, mark, wlk, node_cost, flags, delta, layer_start, HW, bottleneck, travel,
                         stack)
        l = 0 if one_layer else u // HW
        k0 = layer_start[l]
        for k in range(k0, layer_start[l + 1]):
            if not (f >> (k - k0)) & 1:
                continue
            v = u + delta[k]
            if flags[v] & seen_bit:
                continue
            w = node_cost[v]
            nd = (d if d >= w else w) if bottleneck else d + w
            if w > threshold or nd > top:
                continue
            flags[v] |= seen_bit
            pred[v] = u
            m = _free_pose(v, nd, wu + travel[k], wlk, dist, mark, tks, tvs, m)
        lead = -1
    wu = 0.0
    code = 0
    node = -1
    while True:
        if near or m + P > tcap:
            code = _GROW_QUEUE if near else _GROW_TIES
            break
        if not bottleneck and m == 0 and cnt[0] == 0:
            code = _LEVEL_DONE
            break
        if m > 0:
            wk = tks[0]
            u = tvs[0]
            _pop(tks, tvs, m)
            m -= 1
            if mark[u] & _SETTLED or wk > wlk[u]:
                continue  # settled already, or pushed again with less travel
            wu = wk
            known = True
        else:
            if queued == 0:
                break
            if cnt[0] == 0:
                last, full = _rq_refill(bk, bv, cnt, full)
            top = level_top(bk[0, cnt[_NB]])
            lvl = _rq_near(full, last, top)
            if cnt[0] - cnt[_NB] > 1 or lvl:
                # a cost level of several entries: settled in order of travel
                more = _rq_count(cnt, lvl)
                if m + cnt[0] - cnt[_NB] + more > tcap:
                    code = _GROW_TIES
                    break
                if cnt[0] + more > bk.shape[1]:
                    code = _GROW_QUEUE
                    break
                if lvl:
                    full = _rq_gather(bk, bv, cnt, full, lvl, top)
                while cnt[0] > 0:
                    x, u = _rq_pop(bk, bv, cnt)
                    queued -= 1
                    if mark[u] & _SETTLED:
                        continue  # a duplicate entry of a settled node
                    if mark[u] & _KNOWN_LABEL:
                        if x != dist[u]:
                            continue  # stale: relabelled since, and queued again with its label
                    else:
                        dist[u] = x  # the label it was queued with (a node's first label is its key)
                        mark[u] |= _KNOWN_LABEL
                    wv = _along_path(u, False, pred, mark, wlk, node_cost, flags, delta, layer_start, HW,
                                     bottleneck, travel, stack)
                    _push(tks, tvs, m, wv, u)
                    m += 1
                continue
            x, u = _rq_pop(bk, bv, cnt)  # (the bottleneck search: a level of one entry)
            queued -= 1
            if mark[u] & _SETTLED or (mark[u] & _KNOWN_LABEL and x != dist[u]):
                continue
            dist[u] = x
            mark[u] |= _KNOWN_LABEL
            known = False
        mark[u] |= _SETTLED
        d = dist[u]  # the node's own label: a level's labels differ within the tie rule's slack
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            node = -2
            break
        f = flags[u]
        if f & goal_bit:
            node = u
            break
        if not known:
            wu = _along_path(u, False, pred, mark, wlk, node_cost, flags, delta, layer_start, HW, bottleneck, travel,
                             stack)
        l = 0 if one_layer else u // HW
        k0 = layer_start[l]
        for k in range(k0, layer_start[l + 1]):
            if not (f >> (k - k0)) & 1:
                continue
            v = u + delta[k]
            wv = wu + travel[k]
            if flags[v] & seen_bit:
                if mark[v] & _SETTLED or not wv < _along_path(v, False, pred, mark, wlk, node_cost, flags, delta,
                                                              layer_start, HW, bottleneck, travel, stack):
                    continue
                w = node_cost[v]
                nd = (d if d >= w else w) if bottleneck else d + w
                if not k_tied(nd, _along_path(v, True, pred, mark, dist, node_cost, flags, delta, layer_start, HW,
                                              bottleneck, travel, stack)):
                    continue  # an equally costly label (the tie rule) with less travel: relabel it
                pred[v] = u
                wlk[v] = wv
                dist[v] = nd
                if nd <= top:  # the level being settled: ordered by travel
                    _push(tks, tvs, m, wv, v)
                    m += 1
                    continue
            else:
                w = node_cost[v]
                if w > threshold:
                    continue
                nd = (d if d >= w else w) if bottleneck else d + w
                flags[v] |= seen_bit
                pred[v] = u
                if nd <= top:
                    m = _free_pose(v, nd, wv, wlk, dist, mark, tks, tvs, m)
                    continue
            b = _rq_bucket(nd, last)
            full = _rq_put(bk, bv, cnt, full, b, nd, v)
            near |= cnt[b] > lim
            queued += 1
    _store(si, su, sf, queued, settled, m, lead, node, last, full, d)
    sf[2] = top
    return code


def search_nodes_costed(node_cost, flags, move_cost, mv_dst, mv_dr, mv_dc, layer_start, H, W, src_nodes, src_cost,
                        bottleneck, threshold, pred, travel, walked, stop):
    """:func:`search_nodes` when some moves add a cost of their own to the pose they enter (a library's reshape cost).

    A move ``k`` into ``v`` weighs ``node_cost[v] + move_cost[k]``, so a node's first relaxation
    is no longer its best: labels are kept as in :func:`search_edges` (the weights computed on the
    fly from the node costs, not stored per move: a tenth of the memory).  ``flags`` is only read
    (legal moves, the goal bit); other parameters as in :func:`search_nodes`.  Used only with a
    costed library, so the plain node search is untouched.
    """
    P = int(np.diff(layer_start).max())
    goal_bit = flags.dtype.type(1) << flags.dtype.type(P)
    shape = np.empty((len(layer_start) - 1, H, W, 0), np.float64)  # only its shape is read
    return _search_labels(shape, mv_dst, mv_dr, mv_dc, layer_start, src_nodes, src_cost, np.zeros(1, np.bool_),
                          bottleneck, threshold, pred, travel, walked, (node_cost, flags, move_cost, goal_bit), None,
                          stop)


@njit(cache=True, nogil=True, error_model="numpy")
def trace_nodes(pred, node):
    """The nodes of the path ending at ``node``, from its source (``pred`` is -1 there)."""
    n = 0
    v = node
    while v >= 0:
        n += 1
        v = pred[v]
    out = np.empty(n, np.int64)
    v = node
    for i in range(n - 1, -1, -1):
        out[i] = v
        v = pred[v]
    return out


def tie_arrays(n: int, index_dtype) -> tuple:
    """The tie-breaking node search's work arrays for ``n`` nodes: labels, travels, marks (zeroed), stack.

    Allocated here by numpy, in the caller's thread, not inside the search: allocated inside a
    search running in a worker thread (what the planner does, for Ctrl-C) they made its
    random reads slower (bench B1z's search 0.38 s against 0.35 s; in the caller's own thread
    either way 0.34 s).  ``np.empty`` leaves the pages that are never written unallocated.
    """
    return np.empty(n), np.empty(n), np.zeros(n, np.uint8), np.empty(n, index_dtype)
