"""The compiled searches over the time-expanded pose lattice (docs/model.md section 5.2).

A *time state* ``tau`` stands for the steps the search tells apart: ``min(n, T - 1)`` (hold)
or ``n mod T`` (cycle) without a horizon, ``n`` itself (``0..N``) with a horizon ``N``.
``nxt[tau]`` is the time state one step later (``-1``: none, the horizon's end) and
``mp[tau]`` the index of the map in force.  A node is ``tau * NP + v`` for a pose ``v`` of
the lattice (numbered as in :mod:`sraf.search._kernel`); nodes are never listed: the moves
come from the static move table and the legality bits, the weights from the per-map arrays.

Every move takes one step; a *wait* stays at the pose.  Weights:

- node weights (the discrete model): a move or a wait into pose ``v`` at time state ``tau'``
  costs ``node_cost[mp[tau'], v]`` (the pose occupied at step ``n`` counts under map ``n``);
- edge weights (the continuous model): a move leaving ``u`` at ``tau`` costs
  ``edge_cost[mp[tau], u * P + q]``, a wait ``node_cost[mp[tau], u]`` (each robot ``1 ln s`` of
  its own cell under the map at departure).

Two algorithms, one per shape of the time states:

- :func:`search_time`: label-setting (Dijkstra, or the bottleneck search for ``pmm``) over
  the finite states without a horizon, until the first goal settles;
- :func:`sweep_time`: a forward pass by step over ``n = 0..N`` (the time-expanded graph of a
  horizon is acyclic, so one pass in step order is exact), which records the best arrival at
  every step: the plan with a horizon and the survival / arrival-time front are the same pass.

Both rank equally safe labels (:mod:`sraf.search.tierule`'s rule) by the robots' travel (least
first), as the 2-D kernels do, then by arrival (earliest first: a harmless wait ties with going
at once), and
both stop on the ``stop`` flag (Ctrl-C, see :func:`sraf.interrupt.interruptible`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernel import CHECK_EVERY, _deltas, _grow, _pop, _push, _take
from .tierule import k_tied, level_top

__all__ = ["search_time", "sweep_time", "steps_to_goal", "WAIT", "SOURCE", "UNREACHED"]

#: move codes in :func:`sweep_time`'s ``choice``: a wait, a source (the start), not reached
WAIT = -2
SOURCE = -1
UNREACHED = -3


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _better(k1, w1, s1, k2, w2, s2):
    """Label (k1, w1, s1) replaces (k2, w2, s2): less cost beyond the tie rule's slack, or tied and less travel,
    or tied, as much travel and fewer steps (a harmless wait would otherwise tie with going)."""
    if k_tied(k1, k2):
        return w1 < w2 or (w1 == w2 and s1 < s2)
    return k1 < k2  # (the common case: costs that differ)


#: :func:`search_time`'s ``state`` of a settled node; 0 is unseen, 1..254 labelled (the level's stamp)
_SETTLED = np.uint8(255)


@njit(cache=True, nogil=True, error_model="numpy")
def _level_pick(keys, vals, n, lab, state, scan):
    """The heap index of the entry to settle: of the live entries tied with the root (the level), least travel, then steps.

    The root is live (the caller drops stale roots).  The entries of keys up to the level's top
    form a subtree at the root, walked with ``scan`` as the stack (as long as the heap).
    """
    top = level_top(keys[0])
    best = 0
    s0 = vals[0]
    bw = lab[s0, 1]
    bs = lab[s0, 2]
    m = 0
    for c in range(1, min(5, n)):
        if keys[c] <= top:
            scan[m] = c
            m += 1
    while m > 0:
        m -= 1
        i = scan[m]
        x = vals[i]
        if state[x] != _SETTLED and keys[i] == lab[x, 0] and (lab[x, 1] < bw or (lab[x, 1] == bw and lab[x, 2] < bs)):
            best = i
            bw = lab[x, 1]
            bs = lab[x, 2]
        for c in range(4 * i + 1, min(4 * i + 5, n)):
            if keys[c] <= top:
                scan[m] = c
                m += 1
    return best


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _move_weight(edges, node_cost, edge_cost, move_cost, P, m_from, m_to, u, v, q, k):
    """Weight of move ``k``, the ``q``-th of ``u``'s layer, into ``v`` (``q < 0``: a wait)."""
    if edges:
        if q < 0:
            return node_cost[m_from, u]
        return edge_cost[m_from, u * P + q]
    if q < 0:
        return node_cost[m_to, v]
    return node_cost[m_to, v] + move_cost[k]


@njit(cache=True, nogil=True, error_model="numpy")
def search_time(node_cost, edge_cost, edges, flags, goal, mv_dst, mv_dr, mv_dc, layer_start, H, W, nxt, mp, wait,
                src_nodes, src_cost, bottleneck, threshold, pred, travel, move_cost, ties, stop):
    """Label-setting search over the time states ``nxt`` / ``mp``, until the first goal settles.

    Parameters
    ----------
    node_cost : (maps, NP) float array (see the module's docstring).
    edge_cost : (maps, NP * P) float array of the edge weights, or any (1, 1) array when ``edges`` is False.
    edges : the weights are per move (continuous) rather than per pose entered (discrete).
    flags : (NP,) unsigned ints, bit ``q`` set when the ``q``-th move of the pose's layer is legal.
    goal : (NP,) bool, the goal poses (terminal).
    mv_dst, mv_dr, mv_dc, layer_start, H, W : the move table, as :func:`sraf.search._kernel.search_nodes` reads it.
    nxt, mp : (Tn,) int arrays, the next time state (-1: none) and the map index of each time state.
    wait : waiting is allowed.
    src_nodes, src_cost : start poses (at time state 0) and their labels.
    bottleneck, threshold : as in :func:`sraf.search._kernel.search_edges`.
    pred : (Tn * NP,) int array, filled with each labelled node's predecessor node (-1 at sources).
    travel : (M,) float, the robots' travel in each move (a wait travels 0).
    move_cost : (M,) float, a cost of each move's own added to the pose it enters (node weights only:
        a library's reshape cost; zeros otherwise).
    ties : equally safe labels (the tie rule's) are ranked by (travel, steps): the planner always
        asks it.  Without, node weights (the weight of a node is that of every way into it) give
        a node its best label at its first relaxation, and later ones are skipped unread.
    stop : (1,) uint8, non-zero stops the search.

    Returns
    -------
    (goal_node, label, n_settled); ``goal_node`` is -1 when no goal is reachable, -2 when stopped.
    """
    NP = flags.shape[0]
    P = np.int64(0)  # not 0: a literal 0 compiled _time_run twice (an int literal and an int64 are two signatures)
    for l in range(layer_start.shape[0] - 1):
        P = max(P, layer_start[l + 1] - layer_start[l])
    HW = H * W
    Tn = nxt.shape[0]
    N = Tn * NP
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    # a node's weight is that of every way into it only without move costs of their own
    node_first = not edges
    for k in range(move_cost.shape[0]):
        if move_cost[k] != 0.0:
            node_first = False
    first_is_best = node_first and not ties
    # With ties and node weights (pts), a later way into a labelled node is worth reading only if the
    # node was labelled in this level or the one before: from older levels its label is less by more
    # than the slack (the same weight added to a smaller label).  ``state`` stamps each label with its
    # level (1..254, cycling: a stamp met again only costs a comparison), so the rest are skipped unread.
    stamps = node_first and ties and not bottleneck
    # a node's label (cost, travel, steps) side by side: one cache line read per neighbour, not three
    # (the search is memory-bound: a large stack's nodes are far apart); steps as floats are exact
    lab = np.empty((N, 3))
    state = np.zeros(N, np.uint8)  # 0 unseen, 1..254 labelled (the level's stamp), _SETTLED
    # the heap of (cost, node) (sraf.search._kernel's): a node's travel and steps are read from its label;
    # an entry whose cost is not its node's label's is stale (the node was relabelled and queued again)
    keys = np.empty(1 << 12, np.float64)
    vals = np.empty(1 << 12, pred.dtype)
    scan = np.empty(1 << 12, np.int64)
    n = 0
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i]
        if d <= threshold and (state[v] == 0 or d < lab[v, 0]):
            lab[v, 0] = d
            lab[v, 1] = 0.0
            lab[v, 2] = 0.0
            state[v] = 1
            pred[v] = -1
            if n == keys.shape[0]:
                keys, vals, scan = _grow(keys), _grow(vals), _grow(scan)
            _push(keys, vals, n, d, v)
            n += 1
    si = np.array([n, 0, -1, 1, 1])  # heap size, settled, goal node, the level's stamp, the previous level's
    sf = np.array([np.inf, -1.0])  # the goal's label, the level's top
    while True:
        if _time_run(node_cost, edge_cost, edges, flags, goal, delta, layer_start, HW, P, nxt, mp, wait, bottleneck,
                     threshold, pred, travel, move_cost, first_is_best, ties, stamps, lab, state, keys, vals, scan,
                     si, sf, stop):
            keys, vals, scan = _grow(keys), _grow(vals), _grow(scan)
        else:
            return si[2], sf[0], si[1]


@njit(cache=True, nogil=True, error_model="numpy")
def _time_run(node_cost, edge_cost, edges, flags, goal, delta, layer_start, HW, P, nxt, mp, wait, bottleneck,
              threshold, pred, travel, move_cost, first_is_best, ties, stamps, lab, state, keys, vals, scan, si, sf,
              stop):
    """:func:`search_time`'s loop, from the state in ``si``: True when the heap must grow first.

    The loop never grows an array itself (see :mod:`sraf.search._kernel`: a loop that may rebind
    its arrays runs slower); it returns when the heap might not hold a settled node's pushes.
    """
    NP = flags.shape[0]
    n, settled, _, cur, prev = si
    ltop = sf[1]
    node = -1
    label = np.inf
    grow = False
    while n > 0:
        if n + P + 1 > keys.shape[0]:
            grow = True
            break
        s = vals[0]
        if state[s] == _SETTLED or keys[0] != lab[s, 0]:
            _pop(keys, vals, n)  # stale: settled, or pushed again with another label
            n -= 1
            continue
        if stamps and keys[0] > ltop:  # a new level, anchored at the least key
            ltop = level_top(keys[0])
            prev = cur
            cur = cur % 254 + 1
        i = _level_pick(keys, vals, n, lab, state, scan) if ties else 0
        s = vals[i]
        _take(keys, vals, n, i)
        n -= 1
        d = lab[s, 0]
        wk = lab[s, 1]
        st = lab[s, 2]
        state[s] = _SETTLED
        settled += 1
        if settled & CHECK_EVERY == 0 and stop[0]:
            node = -2
            break
        tau = s // NP
        u = s - tau * NP
        if goal[u]:
            node = s
            label = d
            break
        t2 = nxt[tau]
        if t2 < 0:
            continue
        m_from = mp[tau]
        m_to = mp[t2]
        base = t2 * NP
        f = flags[u]
        l = u // HW
        k0 = layer_start[l]
        nk = layer_start[l + 1] - k0
        for q in range(-1, nk):
            if q < 0:
                if not wait or t2 == tau:
                    continue  # a wait at the held last map comes back to the same node
                v = u
                tr = 0.0
            else:
                if not (f >> q) & 1:
                    continue
                v = u + delta[k0 + q]
                tr = travel[k0 + q]
            x = base + v
            sx = state[x]
            if sx == _SETTLED or (sx != 0 and (first_is_best or (stamps and sx != cur and sx != prev))):
                continue
            w = _move_weight(edges, node_cost, edge_cost, move_cost, P, m_from, m_to, u, v, q, k0 + q)
            if w > threshold:
                continue
            nd = (d if d >= w else w) if bottleneck else d + w
            nw = wk + tr
            if sx == 0 or (_better(nd, nw, st + 1, lab[x, 0], lab[x, 1], lab[x, 2]) if ties
                           else nd < lab[x, 0]):
                lab[x, 0] = nd
                lab[x, 1] = nw
                lab[x, 2] = st + 1
                state[x] = cur
                pred[x] = s
                _push(keys, vals, n, nd, x)
                n += 1
    si[0] = n
    si[1] = settled
    si[2] = node
    si[3] = cur
    si[4] = prev
    sf[0] = label
    sf[1] = ltop
    return grow


@njit(cache=True, nogil=True, error_model="numpy")
def _incoming(mv_dst, layer_start):
    """The moves into each layer: ``moves[start[l]:start[l + 1]]`` are the move indices whose target layer is ``l``."""
    L = layer_start.shape[0] - 1
    M = mv_dst.shape[0]
    count = np.zeros(L + 1, np.int64)
    for k in range(M):
        count[mv_dst[k] + 1] += 1
    start = np.cumsum(count)
    moves = np.empty(M, np.int64)
    fill = start[:-1].copy()
    for k in range(M):
        moves[fill[mv_dst[k]]] = k
        fill[mv_dst[k]] += 1
    return start, moves


@njit(cache=True, nogil=True, error_model="numpy")
def steps_to_goal(flags, goal, mv_dst, mv_dr, mv_dc, layer_start, H, W):
    """The fewest moves from each pose to a goal pose (-1: none), by a breadth-first search backwards."""
    NP = flags.shape[0]
    HW = H * W
    L = layer_start.shape[0] - 1
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    src_layer = np.empty(mv_dst.shape[0], np.int64)
    for l in range(L):
        for k in range(layer_start[l], layer_start[l + 1]):
            src_layer[k] = l
    inc_start, inc = _incoming(mv_dst, layer_start)
    togo = np.full(NP, -1, np.int32)
    queue = np.empty(NP, np.int64)
    head = tail = 0
    for v in range(NP):
        if goal[v]:
            togo[v] = 0
            queue[tail] = v
            tail += 1
    while head < tail:
        v = queue[head]
        head += 1
        l = v // HW
        for i in range(inc_start[l], inc_start[l + 1]):
            k = inc[i]
            u = v - delta[k]
            if u < 0 or u >= NP or togo[u] >= 0 or u // HW != src_layer[k]:
                continue
            if (flags[u] >> (k - layer_start[src_layer[k]])) & 1:
                togo[u] = togo[v] + 1
                queue[tail] = u
                tail += 1
    return togo


@njit(cache=True, nogil=True, error_model="numpy")
def sweep_time(node_cost, edge_cost, edges, flags, goal, mv_dst, mv_dr, mv_dc, layer_start, H, W, mp, wait,
               src_nodes, src_cost, bottleneck, threshold, choice, travel, move_cost, best_cost, best_walk, best_node,
               togo, stop):
    """The best label of every pose at every step ``n = 0..N`` (``N + 1 = mp.shape[0]``), in one pass by step.

    Arguments as in :func:`search_time`, except:

    mp : (N + 1,) int array, the map index of each step.
    choice : (N + 1, NP) int16 array, filled with the move that reached each pose at each step:
        the move's index in the move table, :data:`WAIT`, :data:`SOURCE` or :data:`UNREACHED`.
    best_cost, best_walk, best_node : (N + 1,) arrays, filled with the best (label, travel) of a
        goal pose reached at exactly step ``n`` and that pose (-1: none).  Goal poses are terminal.
    togo : (NP,) int array, the fewest moves from each pose to a goal (:func:`steps_to_goal`): a
        pose at step ``n`` with ``n + togo > N`` cannot arrive in time, and is not labelled.

    Each step *pulls*: every pose takes the best of the labels that can reach it (its own, by a
    wait, and its predecessors' through each move into its layer), so each label is written once
    a step (``move_cost`` as in :func:`search_time`).  A label worse than the best arrival so far is
    not carried on: weights are >= 0, so it can reach the goal no better than that arrival (which
    still leaves every strict improvement, the front's points, and every tie, the tie-break's).

    Returns
    -------
    (n_labelled, stopped): labels set over all steps; ``stopped`` when the stop flag ended the pass.
    """
    NP = flags.shape[0]
    L = layer_start.shape[0] - 1
    steps = mp.shape[0]
    delta = _deltas(mv_dst, mv_dr, mv_dc, layer_start, H, W)
    src_layer = np.empty(mv_dst.shape[0], np.int64)
    for l in range(L):
        for k in range(layer_start[l], layer_start[l + 1]):
            src_layer[k] = l
    P = np.int64(0)
    for l in range(L):
        P = max(P, layer_start[l + 1] - layer_start[l])
    inc_start, inc = _incoming(mv_dst, layer_start)
    reach = np.int64(0)  # how many rows a move shifts the anchor at most
    for k in range(mv_dr.shape[0]):
        reach = max(reach, abs(mv_dr[k]))
    dist = np.full(NP, np.inf)
    walk = np.zeros(NP)
    seen = np.zeros(NP, np.bool_)
    dist2 = np.full(NP, np.inf)
    walk2 = np.zeros(NP)
    seen2 = np.zeros(NP, np.bool_)
    choice[0, :] = UNREACHED
    last = steps - 1
    for i in range(src_nodes.shape[0]):
        v = src_nodes[i]
        d = src_cost[i]
        if d <= threshold and (not seen[v] or d < dist[v]) and 0 <= togo[v] <= last:
            dist[v] = d
            seen[v] = True
            choice[0, v] = SOURCE
    labelled = 0
    bound = np.inf  # the best arrival so far
    for n in range(steps):
        # a step of its own, called with the two label sets swapped: a loop that rebinds its arrays
        # runs slower (see sraf.search._kernel), and this one swapped them every step
        if n % 2 == 0:
            more, bound = _sweep_step(n, dist, walk, seen, dist2, walk2, seen2, node_cost, edge_cost, edges, flags,
                                      goal, delta, layer_start, src_layer, inc_start, inc, P, reach, H, W, mp, wait,
                                      bottleneck, threshold, choice, travel, move_cost, best_cost, best_walk,
                                      best_node, togo, bound)
        else:
            more, bound = _sweep_step(n, dist2, walk2, seen2, dist, walk, seen, node_cost, edge_cost, edges, flags,
                                      goal, delta, layer_start, src_layer, inc_start, inc, P, reach, H, W, mp, wait,
                                      bottleneck, threshold, choice, travel, move_cost, best_cost, best_walk,
                                      best_node, togo, bound)
        if more < 0:
            break
        labelled += more
        if stop[0]:
            return labelled, True
    return labelled, False


@njit(cache=True, nogil=True, error_model="numpy")
def _sweep_step(n, dist, walk, seen, dist2, walk2, seen2, node_cost, edge_cost, edges, flags, goal, delta, layer_start,
                src_layer, inc_start, inc, P, reach, H, W, mp, wait, bottleneck, threshold, choice, travel, move_cost,
                best_cost, best_walk, best_node, togo, bound):
    """Step ``n`` of :func:`sweep_time`: the arrivals at ``n``, then the labels of step ``n + 1`` (into the ``2`` arrays).

    Returns (labels set, bound); -1 labels when the pass ends at this step.
    """
    NP = flags.shape[0]
    HW = H * W
    L = layer_start.shape[0] - 1
    steps = mp.shape[0]
    last = steps - 1
    labelled = 0
    for u in range(NP):
        if seen[u] and goal[u]:
            if best_node[n] < 0 or _better(dist[u], walk[u], 0.0, best_cost[n], best_walk[n], 0.0):
                best_cost[n] = dist[u]
                best_walk[n] = walk[u]
                best_node[n] = u
    if best_node[n] >= 0 and best_cost[n] < bound:
        bound = best_cost[n]
    # a label tied with the best arrival is still carried on: it may arrive with less travel
    btop = level_top(bound) if bound < np.inf else np.inf
    # the rows holding labels still carried on: the next step's labels are within a move of them
    lo, hi = H, -1
    for u in range(NP):
        if seen[u] and not goal[u] and dist[u] <= btop:
            r = (u % HW) // W
            lo = min(lo, r)
            hi = max(hi, r)
    if n + 1 == steps or hi < 0:
        return -1, bound
    m_from = mp[n]
    m_to = mp[n + 1]
    row = choice[n + 1]
    r0 = max(0, lo - reach)
    r1 = min(H, hi + reach + 1)
    for l in range(L):
        i0, i1 = inc_start[l], inc_start[l + 1]
        # outside the rows in reach nothing is labelled at this step
        seen2[l * HW:l * HW + r0 * W] = False
        row[l * HW:l * HW + r0 * W] = UNREACHED
        seen2[l * HW + r1 * W:(l + 1) * HW] = False
        row[l * HW + r1 * W:(l + 1) * HW] = UNREACHED
        for v in range(l * HW + r0 * W, l * HW + r1 * W):
            if togo[v] < 0 or n + 1 + togo[v] > last:
                seen2[v] = False  # it cannot reach the goal by the last step
                row[v] = UNREACHED
                continue
            bd = np.inf
            bw = 0.0
            bk = UNREACHED
            wv = 0.0 if edges else node_cost[m_to, v]  # the weight of entering v (node weights)
            if wait and seen[v] and not goal[v] and dist[v] <= btop:
                w = node_cost[m_from, v] if edges else wv
                if w <= threshold:
                    bd = (dist[v] if dist[v] >= w else w) if bottleneck else dist[v] + w
                    bw = walk[v]
                    bk = WAIT
            for i in range(i0, i1):
                k = inc[i]
                u = v - delta[k]
                if u < 0 or u >= NP or not seen[u] or goal[u] or u // HW != src_layer[k]:
                    continue
                q = k - layer_start[src_layer[k]]
                if not (flags[u] >> q) & 1:
                    continue
                d = dist[u]
                if d > btop:
                    continue
                w = edge_cost[m_from, u * P + q] if edges else wv + move_cost[k]
                if w > threshold:
                    continue
                nd = (d if d >= w else w) if bottleneck else d + w
                nw = walk[u] + travel[k]
                if bk == UNREACHED or _better(nd, nw, 0.0, bd, bw, 0.0):
                    bd = nd
                    bw = nw
                    bk = k
            if bk == UNREACHED:
                seen2[v] = False
                row[v] = UNREACHED
                continue
            seen2[v] = True
            dist2[v] = bd
            walk2[v] = bw
            row[v] = bk
            labelled += 1
    return labelled, bound
