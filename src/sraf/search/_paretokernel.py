"""The compiled part of :mod:`sraf.search.pareto`: objectives in log space, the backward bounds, the label search.

Labels are rows of one float64 array (``-ln`` survivals, one column per coordinate) with their
pose, predecessor label and travel in flat arrays beside it: no Python object per label.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.lattice import legal_span
from .tierule import _REL

__all__ = ["log_objective", "backward_bounds", "search_labels", "build_graph", "reverse_graph", "backward_hops"]

#: what :func:`search_labels` returns in ``status``
FOUND, NO_PATH, FULL, STOPPED, SEED = 0, 1, 2, 3, 4
#: objective modes: k of n robots (per cell); tspr with threats that exist once; k of n with them
MODE_KOFN, MODE_TSPR_THREATS, MODE_KOFN_THREATS = 0, 1, 2

_NEG_INF = -np.inf


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _lae(x, y):
    """``ln(e^x + e^y)``, ``-inf`` when both are (never NaN)."""
    if x == _NEG_INF:
        return y
    if y == _NEG_INF:
        return x
    if x > y:
        return x + np.log1p(np.exp(y - x))
    return y + np.log1p(np.exp(x - y))


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _log1mexp(a):
    """``ln(1 - e^a)`` for ``a <= 0``: ``-inf`` at 0, ``0`` at ``-inf``, stable near both."""
    if a >= 0.0:
        return _NEG_INF
    if a > -0.6931471805599453:
        return np.log(-np.expm1(a))
    return np.log1p(-np.exp(a))


@njit(cache=True, nogil=True, error_model="numpy")
def log_at_least(ls, k, q):
    """``ln P(at least k of the robots survive)`` from their log survivals ``ls`` (Poisson binomial).

    ``q`` is a scratch array of ``len(ls) + 1``.  ``k = n``: the sum of ``ls`` in robot order.
    Linear arithmetic where nothing underflows (every term is positive: no cancellation),
    log space otherwise.
    """
    n = ls.shape[0]
    if k >= n:
        s = 0.0
        for i in range(n):
            s += ls[i]
        return s
    if k <= 0:
        return 0.0
    lo = 0.0
    for i in range(n):
        lo = min(lo, ls[i])
    if lo > -600.0:
        q[0] = 1.0
        for j in range(1, n + 1):
            q[j] = 0.0
        for i in range(n):
            s = np.exp(ls[i])
            f = -np.expm1(ls[i])
            for j in range(i + 1, 0, -1):
                q[j] = q[j] * f + q[j - 1] * s
            q[0] = q[0] * f
        tot = 0.0
        for j in range(k, n + 1):
            tot += q[j]
        if tot > 1e-290:
            return np.log(tot) if tot < 1.0 else 0.0
    q[0] = 0.0
    for j in range(1, n + 1):
        q[j] = _NEG_INF
    for i in range(n):
        a = ls[i]
        b = _log1mexp(a)
        for j in range(i + 1, 0, -1):
            q[j] = _lae(q[j] + b, q[j - 1] + a)
        q[0] = q[0] + b
    tot = _NEG_INF
    for j in range(k, n + 1):
        tot = _lae(tot, q[j])
    return min(tot, 0.0)


@njit(cache=True, nogil=True, error_model="numpy")
def log_objective(c, mode, k, n, n_threats, logp, log1mp, ls, q):
    """The plan's log objective from a label's ``-ln`` coordinates ``c`` (its last one: the reshape cost).

    ``MODE_KOFN``: ``c[i]`` robot ``i``; ``MODE_TSPR_THREATS``: ``c[0]`` the team's background,
    ``c[1 + t]`` the team given threat ``t`` exists; ``MODE_KOFN_THREATS``: robot-major, ``c[i (1 + T)]``
    robot ``i``'s background and ``c[i (1 + T) + 1 + t]`` its survival given threat ``t``, summed over
    the ``2^T`` sets of threats that exist.  ``ls`` (n) and ``q`` (n + 1) are scratch.
    Non-increasing in every coordinate.
    """
    extra = c[c.shape[0] - 1]
    if mode == MODE_KOFN:
        for i in range(n):
            ls[i] = -c[i]
        return log_at_least(ls, k, q) - extra
    if mode == MODE_TSPR_THREATS:
        v = -c[0]
        for t in range(n_threats):
            x = c[1 + t]
            if x > 0.0:  # ln(1 - p + p e^-x) = ln(1 + p (e^-x - 1)); 0 where the threat was never met
                v += np.log1p(np.exp(logp[t]) * np.expm1(-x))
        return v - extra
    stride = 1 + n_threats
    tot = _NEG_INF
    for e in range(1 << n_threats):
        w = 0.0
        for t in range(n_threats):
            w += logp[t] if (e >> t) & 1 else log1mp[t]
        if w == _NEG_INF:
            continue
        for i in range(n):
            s = -c[i * stride]
            for t in range(n_threats):
                if (e >> t) & 1:
                    s -= c[i * stride + 1 + t]
            ls[i] = s
        tot = _lae(tot, w + log_at_least(ls, k, q))
    return tot - extra


# ----------------------------------------------------------------------------- a binary heap of (key, travel, id)


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _before(ka, ta, kb, tb):
    """Heap order: the lower key first; keys within the tie rule's slack: the lower travel first."""
    if ka == kb:
        return ta < tb
    hi = ka if ka > kb else kb
    if hi == np.inf or -hi == np.inf:
        return ka < kb
    if abs(ka - kb) <= _REL * (abs(hi) if abs(hi) > 1.0 else 1.0):
        return ta < tb
    return ka < kb


@njit(cache=True, nogil=True, error_model="numpy")
def _push(hk, ht, hi, size, key, trav, ident):
    j = size
    while j > 0:
        p = (j - 1) >> 1
        if _before(key, trav, hk[p], ht[p]):
            hk[j], ht[j], hi[j] = hk[p], ht[p], hi[p]
            j = p
        else:
            break
    hk[j], ht[j], hi[j] = key, trav, ident
    return size + 1


@njit(cache=True, nogil=True, error_model="numpy")
def _pop(hk, ht, hi, size):
    """Remove the first entry (returned by the caller from index 0 before); returns the new size."""
    size -= 1
    key, trav, ident = hk[size], ht[size], hi[size]
    j = 0
    while True:
        a = 2 * j + 1
        if a >= size:
            break
        b = a + 1
        if b < size and _before(hk[b], ht[b], hk[a], ht[a]):
            a = b
        if _before(hk[a], ht[a], key, trav):
            hk[j], ht[j], hi[j] = hk[a], ht[a], hi[a]
            j = a
        else:
            break
    if size > 0:
        hk[j], ht[j], hi[j] = key, trav, ident
    return size


# ----------------------------------------------------------------------------- the explicit graph


@njit(cache=True, nogil=True, error_model="numpy")
def build_graph(valid_padded, free_padded, pad, sweeps, tables, layer_start, h, w):
    """Every legal move as an edge, by source pose (pose-major, a layer's moves in order): CSR arrays
    ``(indptr, dst, move, anchor)`` (``legal_span``: the one legality rule)."""
    n_layers = layer_start.shape[0] - 1
    n = n_layers * h * w
    hw = h * w
    dl, dr, dc = tables[1], tables[2], tables[3]
    n_q = 0
    for l in range(n_layers):
        n_q = max(n_q, layer_start[l + 1] - layer_start[l])
    ok = np.empty((max(n_q, 1), w), dtype=np.bool_)
    count = np.zeros(n + 1, dtype=np.int64)
    # one pass into arrays of the most edges there can be (views of their filled part are returned)
    cap = n * n_q
    dst = np.empty(cap, dtype=np.int64)
    move = np.empty(cap, dtype=np.int32)
    anchor = np.empty(cap, dtype=np.int64)
    j = 0
    for l in range(n_layers):
        k0, k1 = layer_start[l], layer_start[l + 1]
        for r in range(h):
            for k in range(k0, k1):
                legal_span(ok[k - k0], valid_padded, free_padded, pad, sweeps, tables, k, r, 0)
            for c in range(w):
                for k in range(k0, k1):
                    if ok[k - k0, c]:
                        dst[j] = dl[k] * hw + (r + dr[k]) * w + c + dc[k]
                        move[j] = k
                        anchor[j] = r * w + c
                        j += 1
                count[l * hw + r * w + c + 1] = j
    dst, move, anchor = dst[:j], move[:j], anchor[:j]
    return count, dst, move, anchor


@njit(cache=True, nogil=True, error_model="numpy")
def reverse_graph(indptr, dst):
    """``(rptr, redge, src)``: each pose's incoming edges (a counting sort), and each edge's source."""
    n = indptr.shape[0] - 1
    e_total = dst.shape[0]
    src = np.empty(e_total, dtype=np.int64)
    rptr = np.zeros(n + 1, dtype=np.int64)
    for u in range(n):
        for e in range(indptr[u], indptr[u + 1]):
            src[e] = u
            rptr[dst[e] + 1] += 1
    for v in range(n):
        rptr[v + 1] += rptr[v]
    fill = rptr[:-1].copy()
    redge = np.empty(e_total, dtype=np.int64)
    for e in range(e_total):
        v = dst[e]
        redge[fill[v]] = e
        fill[v] += 1
    return rptr, redge, src


@njit(cache=True, nogil=True, error_model="numpy")
def backward_hops(rptr, redge, esrc, goal, out):
    """``out[v]``: the fewest moves from pose ``v`` to a goal (a breadth-first search; ``-1`` unreachable)."""
    n = out.shape[0]
    queue = np.empty(n, dtype=np.int64)
    head, tail = 0, 0
    for v in range(n):
        out[v] = -1
        if goal[v]:
            out[v] = 0
            queue[tail] = v
            tail += 1
    while head < tail:
        v = queue[head]
        head += 1
        for j in range(rptr[v], rptr[v + 1]):
            u = esrc[redge[j]]
            if out[u] < 0 and not goal[u]:
                out[u] = out[v] + 1
                queue[tail] = u
                tail += 1


# ----------------------------------------------------------------------------- the bounds


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _fpush(hk, hi, size, key, ident):
    j = size
    while j > 0:
        p = (j - 1) >> 1
        if key < hk[p]:
            hk[j], hi[j] = hk[p], hi[p]
            j = p
        else:
            break
    hk[j], hi[j] = key, ident
    return size + 1


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _fpop(hk, hi, size):
    size -= 1
    key, ident = hk[size], hi[size]
    j = 0
    while True:
        a = 2 * j + 1
        if a >= size:
            break
        if a + 1 < size and hk[a + 1] < hk[a]:
            a += 1
        if hk[a] < key:
            hk[j], hi[j] = hk[a], hi[a]
            j = a
        else:
            break
    if size > 0:
        hk[j], hi[j] = key, ident
    return size


@njit(cache=True, nogil=True, error_model="numpy")
def backward_bounds(rptr, redge, esrc, edst, nodew, edgew, node_based, goal, d, out, reach, stop):
    """``out[v]``: the least ``-ln`` of coordinate ``d`` from pose ``v`` to a goal (a backward Dijkstra).

    The moves after ``v`` only (what a label at ``v`` has yet to meet); ``inf`` where no goal is
    reachable (``reach[v]`` False; a pose whose every path meets a survival of 0 is reachable at
    ``inf``).  Admissible: no path from ``v`` does better in coordinate ``d``.  Poses reached at the
    key being settled (moves of weight 0: most of a threat's coordinate, a harm-free region) go
    through a queue, not the heap.
    """
    n = out.shape[0]
    for v in range(n):
        out[v] = np.inf
        reach[v] = False
    cap = edst.shape[0] + n + 1
    hk = np.empty(cap)
    hi = np.empty(cap, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    size = 0
    for v in range(n):
        if goal[v]:
            out[v] = 0.0
            reach[v] = True
            size = _fpush(hk, hi, size, 0.0, v)
    done = np.zeros(n, dtype=np.bool_)
    pops = 0
    while size > 0:
        key, v0 = hk[0], hi[0]
        size = _fpop(hk, hi, size)
        if done[v0] or not key <= out[v0]:
            continue
        qh, qt = 0, 1
        queue[0] = v0
        done[v0] = True
        while qh < qt:
            v = queue[qh]
            qh += 1
            pops += 1
            if (pops & 4095) == 0 and stop[0]:
                return
            for j in range(rptr[v], rptr[v + 1]):
                e = redge[j]
                u = esrc[e]
                if goal[u] or done[u]:
                    continue
                wt = nodew[v, d] if node_based else edgew[e, d]
                nd = key + wt
                if nd == key:  # settled at this key: no heap
                    out[u] = nd
                    reach[u] = True
                    done[u] = True
                    queue[qt] = u
                    qt += 1
                elif nd < out[u] or not reach[u]:
                    out[u] = nd
                    reach[u] = True
                    size = _fpush(hk, hi, size, nd, u)


# ----------------------------------------------------------------------------- the label search


@njit(cache=True, nogil=True, error_model="numpy")
def search_labels(indptr, edst, emove, nodew, edgew, node_based, ecost, travel, rest, bound, reach, goal, src, srccost, mode, k,
                  n, n_threats, logp, log1mp, eps, seed, lc, lnode, lpred, ltrav, stats, stop):
    """Best-first search over Pareto sets of labels (see :mod:`sraf.search.pareto`).

    Writes the labels into ``lc`` (``-ln`` coordinates), ``lnode``, ``lpred``, ``ltrav`` (capacity:
    their length) and ``stats`` = ``[status, best label, labels made, labels expanded, labels kept]``;
    returns the best log objective found.  ``seed`` (``-inf``: none) is the log objective of a known
    path (the incumbent to beat); status :data:`SEED` says that no path beats it.  Labels of tied
    bounds are expanded by least travel so far plus ``rest`` (an estimate of the travel left: A*
    among ties, which crosses a harm-free region straight).
    """
    cap = lnode.shape[0]
    n_nodes = indptr.shape[0] - 1
    dim = lc.shape[1]
    head = np.full(n_nodes, -1, dtype=np.int64)
    # written as labels are made: the capacity is only address space until then
    lnext = np.empty(cap, dtype=np.int64)
    dead = np.empty(cap, dtype=np.bool_)
    hk = np.empty(cap)
    ht = np.empty(cap)
    hi = np.empty(cap, dtype=np.int64)
    size = 0
    ls = np.empty(max(n, 1))
    q = np.empty(max(n, 1) + 1)
    cand = np.empty(dim)
    opt = np.empty(dim)
    best, best_trav, best_label = seed, np.inf, -1
    have = seed > _NEG_INF
    made = 0
    kept = 0
    for j in range(src.shape[0]):
        s = src[j]
        for d in range(dim):
            cand[d] = srccost[j, d]
        if goal[s]:
            val = log_objective(cand, mode, k, n, n_threats, logp, log1mp, ls, q)
            if val > best or not have:
                if made >= cap:
                    stats[0] = FULL
                    return best
                for d in range(dim):
                    lc[made, d] = cand[d]
                lnode[made], lpred[made], ltrav[made] = s, -1, 0.0
                best, best_trav, best_label = val, 0.0, made
                have = True
                dead[made] = True
                made += 1
            continue
        if not reach[s]:
            continue
        for d in range(dim):
            opt[d] = cand[d] + bound[s, d]
        ub = log_objective(opt, mode, k, n, n_threats, logp, log1mp, ls, q)
        if have and ub <= best + eps:
            continue
        if made >= cap:
            stats[0] = FULL
            return best
        if _dominated(lc, head, lnext, dead, s, cand, dim):
            continue
        for d in range(dim):
            lc[made, d] = cand[d]
        lnode[made], lpred[made], ltrav[made] = s, -1, 0.0
        dead[made] = False
        lnext[made] = head[s]
        head[s] = made
        size = _push(hk, ht, hi, size, -ub, rest[s] * (1.0 + 1e-9), made)
        made += 1
        kept += 1
    expanded = 0
    while size > 0:
        key, lab = hk[0], hi[0]
        size = _pop(hk, ht, hi, size)
        if dead[lab]:
            continue
        if have and -key <= best + eps:
            break
        expanded += 1
        if (expanded & 1023) == 0 and stop[0]:
            stats[0] = STOPPED
            stats[1], stats[2], stats[3], stats[4] = best_label, made, expanded, kept
            return best
        u = lnode[lab]
        for e in range(indptr[u], indptr[u + 1]):
            v = edst[e]
            if node_based:
                for d in range(dim - 1):
                    cand[d] = lc[lab, d] + nodew[v, d]
            else:
                for d in range(dim - 1):
                    cand[d] = lc[lab, d] + edgew[e, d]
            cand[dim - 1] = lc[lab, dim - 1] + (ecost[emove[e]] if ecost.shape[0] else 0.0)
            trav = ltrav[lab] + travel[emove[e]]
            if goal[v]:
                val = log_objective(cand, mode, k, n, n_threats, logp, log1mp, ls, q)
                if have and not (val > best or (val == best and trav < best_trav)):
                    continue
                if made >= cap:
                    stats[0] = FULL
                    stats[1], stats[2], stats[3], stats[4] = best_label, made, expanded, kept
                    return best
                for d in range(dim):
                    lc[made, d] = cand[d]
                lnode[made], lpred[made], ltrav[made] = v, lab, trav
                dead[made] = True  # a goal is terminal: never expanded
                best, best_trav, best_label = val, trav, made
                have = True
                made += 1
                continue
            if not reach[v] or _dominated(lc, head, lnext, dead, v, cand, dim):
                continue
            for d in range(dim):
                opt[d] = cand[d] + bound[v, d]
            ub = log_objective(opt, mode, k, n, n_threats, logp, log1mp, ls, q)
            if have and ub <= best + eps:
                continue  # it cannot beat the incumbent (by more than eps)
            if made >= cap:
                stats[0] = FULL
                stats[1], stats[2], stats[3], stats[4] = best_label, made, expanded, kept
                return best
            kept -= _remove_dominated(lc, head, lnext, dead, v, cand, dim)
            for d in range(dim):
                lc[made, d] = cand[d]
            lnode[made], lpred[made], ltrav[made] = v, lab, trav
            dead[made] = False
            lnext[made] = head[v]
            head[v] = made
            # estimated total travel, the travel left weighing a hair more: deepest first among equals
            size = _push(hk, ht, hi, size, -ub, trav + rest[v] * (1.0 + 1e-9), made)
            made += 1
            kept += 1
    stats[0] = FOUND if best_label >= 0 else (SEED if have else NO_PATH)
    stats[1], stats[2], stats[3], stats[4] = best_label, made, expanded, kept
    return best


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _dominated(lc, head, lnext, dead, v, cand, dim):
    """Some live label at ``v`` is at least as good as ``cand`` in every coordinate (within the tie slack)."""
    a = head[v]
    while a >= 0:
        ok = True
        for d in range(dim):
            x = cand[d]
            if lc[a, d] > x + _REL * (x if x > 1.0 else 1.0):
                ok = False
                break
        if ok:
            return True
        a = lnext[a]
    return False


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _remove_dominated(lc, head, lnext, dead, v, cand, dim):
    """Unlink (and mark dead) the labels at ``v`` that ``cand`` is at least as good as; returns how many."""
    removed = 0
    prev = -1
    a = head[v]
    while a >= 0:
        nxt = lnext[a]
        worse = True
        for d in range(dim):
            if cand[d] > lc[a, d]:
                worse = False
                break
        if worse:
            dead[a] = True
            removed += 1
            if prev < 0:
                head[v] = nxt
            else:
                lnext[prev] = nxt
        else:
            prev = a
        a = nxt
    return removed
