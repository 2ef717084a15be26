"""Independent reference for plans over time (docs/model.md §5.2, §5.3), on tiny stacks.

Written from docs/model.md, on top of the explicit lattice of ``reference.py`` (one
explicit lattice per map: the same poses and moves, that map's logs).  The
time-expanded graph is built explicitly: nodes ``(time state, pose)``, edges
one per move and one per wait.

* Every move takes one step; a wait stays at the pose.
* Discrete: the pose occupied at step n counts under map n (the start under map 0).
* Continuous: a move leaving at step n is swept over map n; a wait costs each robot
  1 * ln s of its own cell under map n.
* Map of step n: min(n, T-1) (hold) or n mod T (cycle).  Goal poses are terminal.
* Without a horizon, the optimum over the finite states (min(n, T-1) or n mod T, pose)
  (networkx Dijkstra; pmm: the largest threshold that still connects, then pts);
  with a horizon N, a plain DP over n = 0..N (value iteration over all walks).
"""

from __future__ import annotations

import itertools
import math

import networkx as nx

import reference as R

NEG_INF = float("-inf")


def map_of(n: int, t: int, after: str) -> int:
    return min(n, t - 1) if after == "hold" else n % t


def lattices(stack, obstacles, offsets, *, model, rotation_step, connectivity):
    """One reference lattice per map (same poses and moves, each map's logs)."""
    return [R.lattice_for(h, obstacles, offsets, model=model, rotation_step=rotation_step, connectivity=connectivity)
            for h in stack]


def step_value(lats, t, after, n, src, dst, team):
    """ln TSC of the step from pose ``src`` at step n to ``dst`` at step n + 1 (``src == dst``: a wait)."""
    model = lats[0].model
    if model == "discrete":
        lat = lats[map_of(n + 1, t, after)]
        return R.tsc(lat.pose_robot_logs(dst), team)
    lat = lats[map_of(n, t, after)]
    if src == dst:
        return R.tsc(lat.pose_robot_logs(src), team)
    return R.tsc(lat.move_robot_logs(src, dst), team)


def start_value(lats, team):
    return (lambda p: R.tsc(lats[0].pose_robot_logs(p), team)) if lats[0].model == "discrete" else (lambda p: 0.0)


def successors(lat, pose, wait):
    """Poses one step after ``pose``: its legal moves, and itself when waiting is allowed."""
    out = [m.target for m in lat.moves[pose]]
    return out + [pose] if wait else out


def _lsum(xs) -> float:
    xs = list(xs)
    return NEG_INF if any(x == NEG_INF for x in xs) else math.fsum(xs)


def horizon_best(lats, t, after, starts, goals, team, path, wait, horizon):
    """Best log objective (and pmm's best pts tie-break) of a path reaching a goal by step ``horizon``; None if none.

    Returns ``(log_objective, log_pts, per_step)`` where ``per_step[n]`` is the best pts of a path
    arriving at exactly step n (None: none).
    """
    lat0 = lats[0]
    goals = set(goals)
    sv = start_value(lats, team)

    def dp(floor):
        # best pts (and best bottleneck) per pose at step n, keeping steps >= floor only
        cur_pts = {p: sv(p) for p in starts if sv(p) >= floor or lat0.model != "discrete"}
        cur_mm = {p: (sv(p) if lat0.model == "discrete" else math.inf) for p in cur_pts}
        arrive_pts, arrive_mm = [], []
        for n in range(horizon + 1):
            here = [p for p in cur_pts if p in goals]
            arrive_pts.append(max((cur_pts[p] for p in here), default=None))
            arrive_mm.append(max((cur_mm[p] for p in here), default=None))
            if n == horizon:
                break
            nxt_pts, nxt_mm = {}, {}
            for p in cur_pts:
                if p in goals:
                    continue
                for q in successors(lat0, p, wait):
                    v = step_value(lats, t, after, n, p, q, team)
                    if v < floor:
                        continue
                    a = _lsum([cur_pts[p], v])
                    b = min(cur_mm[p], v)
                    if q not in nxt_pts or a > nxt_pts[q]:
                        nxt_pts[q] = a
                    if q not in nxt_mm or b > nxt_mm[q]:
                        nxt_mm[q] = b
            cur_pts, cur_mm = nxt_pts, nxt_mm
        return arrive_pts, arrive_mm

    pts, mm = dp(NEG_INF)
    if all(x is None for x in pts):
        return None
    best_pts = max(x for x in pts if x is not None)
    if path == "pts":
        return best_pts, best_pts, pts
    best_mm = max(x for x in mm if x is not None)
    best_mm = 0.0 if best_mm == math.inf else best_mm
    tie, _ = dp(best_mm - 1e-12 * max(1.0, abs(best_mm)) if best_mm > NEG_INF else NEG_INF)
    return best_mm, max(x for x in tie if x is not None), pts


def time_graph(lats, t, after, team, wait, floor=NEG_INF):
    """The explicit time-expanded graph of the unbounded problem: nodes (time state, pose)."""
    g = nx.DiGraph()
    lat0 = lats[0]
    for tau in range(t):
        nxt = min(tau + 1, t - 1) if after == "hold" else (tau + 1) % t
        for p in lat0.poses:
            for q in successors(lat0, p, wait):
                if (nxt, q) == (tau, p):
                    continue
                v = step_value(lats, t, after, tau, p, q, team)
                if v >= floor:
                    g.add_edge((tau, p), (nxt, q), log=v, cost=-v)
    return g


def unbounded_best(lats, t, after, starts, goals, team, path, wait):
    """The optimum without a horizon over the finite time states (None: unreachable)."""
    sv = start_value(lats, team)
    goals = set(goals)

    def best_pts(floor):
        g = time_graph(lats, t, after, team, wait, floor)
        # goal poses are terminal: drop their out-edges
        g.remove_edges_from([(a, b) for a, b in list(g.edges) if a[1] in goals])
        src, dst = ("S", None), ("G", None)
        for p in starts:
            if sv(p) >= floor:
                g.add_edge(src, (0, p), cost=-sv(p))
        for tau in range(t):
            for p in goals:
                g.add_edge((tau, p), dst, cost=0.0)
        if src not in g or dst not in g or not nx.has_path(g, src, dst):
            return None
        # -inf logs are +inf costs: networkx needs finite weights, so paths through them are
        # ranked apart (any finite path beats them)
        def w(a, b, d):
            return d["cost"] if d["cost"] != math.inf else 1e300
        c = nx.dijkstra_path_length(g, src, dst, weight=w)
        return -c if c < 1e299 else NEG_INF

    best = best_pts(NEG_INF)
    if best is None:
        return None
    if path == "pts":
        return best, best
    # pmm: the largest floor (a step value or the start value) that still connects
    g = time_graph(lats, t, after, team, wait)
    values = sorted({d["log"] for _, _, d in g.edges(data=True)} | {sv(p) for p in starts}, reverse=True)
    # connecting is monotone in the floor: bisect for the first (largest) value that connects
    lo, hi = 0, len(values) - 1  # values[hi] = the smallest connects (the unrestricted best exists)
    while lo < hi:
        mid = (lo + hi) // 2
        if best_pts(values[mid]) is not None:
            hi = mid
        else:
            lo = mid + 1
    # every step of the path is values[lo] or above and values[lo] is a step value: its bottleneck
    # (the start is never a goal in these tests, so the path has a step)
    return values[lo], best_pts(values[lo])


def evaluate(stack, obstacles, layers_dict, poses, *, team, path, model, connectivity, after, wait):
    """Recompute a path's per-step logs and objective over a stack from its poses, checking every step."""
    lats = [R.get_lattice(h, obstacles, layers_dict, connectivity, model) for h in stack]
    t = len(stack)
    poses = [tuple(int(x) for x in p) for p in poses]
    lat = lats[0]
    for p in poses:
        assert lat.pose_is_valid(p), p
    rows = []
    if model == "discrete":
        rows.append(lats[0].pose_robot_logs(poses[0]))
    for n, (a, b) in enumerate(zip(poses, poses[1:])):
        if a == b:
            assert wait, f"a wait at step {n} with waits off"
            m = lats[map_of(n + 1 if model == "discrete" else n, t, after)]
            rows.append(m.pose_robot_logs(a))
        else:
            assert lat.move_is_legal(a, b), (a, b)
            m = lats[map_of(n + 1 if model == "discrete" else n, t, after)]
            rows.append(m.move_robot_logs(a, b))
    step = [R.tsc(r, team) for r in rows]
    pts = _lsum(step)
    obj = pts if path == "pts" else (min(step) if step else 0.0)
    return obj, pts, rows


def all_walks(lats, t, after, starts, goals, team, wait, horizon):
    """Every walk of at most ``horizon`` steps from a start that ends at its first goal: (poses, log pts)."""
    lat0 = lats[0]
    sv = start_value(lats, team)
    goals = set(goals)
    out = []

    def rec(walk, value):
        p = walk[-1]
        if p in goals:
            out.append((tuple(walk), value))
            return
        n = len(walk) - 1
        if n == horizon:
            return
        for q in successors(lat0, p, wait):
            rec(walk + [q], _lsum([value, step_value(lats, t, after, n, p, q, team)]))

    for s in starts:
        rec([s], sv(s))
    return out


__all__ = ["map_of", "lattices", "horizon_best", "unbounded_best", "evaluate", "all_walks", "itertools"]
