"""Independent reference for docs/model.md section 5.1: threat sources, line of sight, shielding, vulnerability.

Written from docs/model.md alone, in plain Python with exact rational geometry:
a segment passes through a cell's open interior when its Liang-Barsky
clipping against the closed unit square has positive length and the clipped
piece's midpoint lies strictly inside (a chord of a convex set is interior
everywhere but its ends, or lies on the boundary).  Line of sight tests every
obstacle cell of the map; shields test every teammate.  The lattice (poses,
legal moves, start and goal poses) and the swept-square stencils are those of
``tests/reference.py``; the move values are recomputed here from the
per-robot, per-pose survivabilities, and the optimum found with networkx.
"""

from __future__ import annotations

import math
from fractions import Fraction

import networkx as nx
import numpy as np

import reference as R

NEG_INF = float("-inf")
PROFILE = {
    "step": lambda x: 1.0,
    "linear": lambda x: 1.0 - x,
    "gaussian": lambda x: math.exp(-2.0 * x * x),
    "exponential": lambda x: math.exp(-3.0 * x),
}


def through_interior(p, q, cell) -> bool:
    """The segment p -> q has a piece of positive length inside the open unit square of ``cell``."""
    p = (Fraction(p[0]), Fraction(p[1]))
    q = (Fraction(q[0]), Fraction(q[1]))
    lo = (Fraction(cell[0]) - Fraction(1, 2), Fraction(cell[1]) - Fraction(1, 2))
    hi = (lo[0] + 1, lo[1] + 1)
    t0, t1 = Fraction(0), Fraction(1)
    for axis in (0, 1):
        d = q[axis] - p[axis]
        if d == 0:
            if not (lo[axis] <= p[axis] <= hi[axis]):
                return False
            continue
        a, b = (lo[axis] - p[axis]) / d, (hi[axis] - p[axis]) / d
        a, b = min(a, b), max(a, b)
        t0, t1 = max(t0, a), min(t1, b)
    if t1 <= t0:
        return False
    tm = (t0 + t1) / 2
    m = (p[0] + tm * (q[0] - p[0]), p[1] + tm * (q[1] - p[1]))
    return lo[0] < m[0] < hi[0] and lo[1] < m[1] < hi[1]


def contains(cell, p) -> bool:
    """The closed square of ``cell`` contains the point ``p``."""
    return abs(Fraction(p[0]) - cell[0]) <= Fraction(1, 2) and abs(Fraction(p[1]) - cell[1]) <= Fraction(1, 2)


def cell_blocks(p, q, cell) -> bool:
    """docs/model.md §5.1: ``cell`` blocks the segment from threat position ``p`` to centre ``q``."""
    return not contains(cell, p) and through_interior(p, q, cell)


def threat_harm(t, cell) -> float:
    """Harm of threat ``t`` (position, range, profile, p_exist, p_harm) at a cell centre, sight aside."""
    d = math.hypot(cell[0] - t.position[0], cell[1] - t.position[1]) / t.range
    return t.p_exist * t.p_harm * PROFILE[t.profile](d) if d <= 1.0 else 0.0


def sees(t, cell, obstacles) -> bool:
    if not t.line_of_sight or obstacles is None:
        return True
    h, w = obstacles.shape
    return not any(obstacles[r, c] and cell_blocks(t.position, cell, (r, c)) for r in range(h) for c in range(w))


def _ln1m(x: float) -> float:
    x = min(1.0, x)
    return math.log1p(-x) if x < 1.0 else NEG_INF


def robot_log(bg, obstacles, threats, cells, i, sigma, v) -> float:
    """ln of robot i's survivability at a pose: (1 - min(1, v bg)) prod_t (1 - min(1, v h_t (1 - sigma)^m))."""
    x = cells[i]
    vi = 1.0 if v is None else v[i]
    total = _ln1m(vi * float(bg[x]))
    for t in threats:
        h = threat_harm(t, x)
        if h == 0.0 or not sees(t, x, obstacles):
            continue
        m = 0
        if t.line_of_sight:
            m = sum(1 for j, y in enumerate(cells) if j != i and cell_blocks(t.position, x, y))
        total += _ln1m(vi * h * (1.0 - sigma) ** m)
    return total if total > NEG_INF else NEG_INF


def robot_field(bg, obstacles, threats, v) -> list:
    """Without shielding: a robot of vulnerability ``v``'s ln s over every cell."""
    h, w = bg.shape
    return [[robot_log(bg, obstacles, threats, [(r, c)], 0, 0.0, [v]) for c in range(w)] for r in range(h)]


def move_logs(bg, obstacles, threats, src_cells, dst_cells, *, model, sigma, v, cache=None) -> tuple:
    """Each robot's ln survival for one move (discrete: the pose entered; continuous: its own field swept).

    ``cache`` (a dict) keeps what the move's values are made of, to be reused across moves of one case.
    """
    cache = {} if cache is None else cache
    k = len(src_cells)
    if model == "discrete":
        key = ("pose", tuple(dst_cells))
        if key not in cache:
            cache[key] = tuple(robot_log(bg, obstacles, threats, dst_cells, i, sigma, v) for i in range(k))
        return cache[key]
    assert sigma == 0.0
    out = []
    for i in range(k):
        vi = 1.0 if v is None else v[i]
        if ("field", vi) not in cache:
            cache[("field", vi)] = robot_field(bg, obstacles, threats, vi)
        out.append(R.segment_log_survival(cache[("field", vi)], src_cells[i], dst_cells[i]))
    return tuple(out)


def graph(bg, obstacles, threats, offsets, *, start, goal, team, model, rotation_step, connectivity, sigma, v):
    """networkx DiGraph of the explicit lattice with the section 5.1 move values (``logv``, ``weight``)."""
    lat = R.lattice_for(np.zeros_like(bg), obstacles, offsets, model=model, rotation_step=rotation_step,
                        connectivity=connectivity)
    G = nx.DiGraph()
    G.add_nodes_from([R.SRC, R.SNK, *lat.poses])
    cache: dict = {}
    for p in lat.poses:
        for mv in lat.moves[p]:
            lv = R.tsc(move_logs(bg, obstacles, threats, lat.cells(p), lat.cells(mv.target), model=model, sigma=sigma,
                                 v=v, cache=cache), team)
            G.add_edge(p, mv.target, logv=lv, weight=-lv)
    for s in lat.start_poses(start):
        lv = R.tsc(tuple(robot_log(bg, obstacles, threats, lat.cells(s), i, sigma, v) for i in range(len(offsets))),
                   team) if model == "discrete" else 0.0
        G.add_edge(R.SRC, s, logv=lv, weight=-lv)
    for g in lat.goal_poses(goal):
        G.add_edge(g, R.SNK, logv=0.0, weight=0.0)
    return lat, G


def best(G, path):
    """(log objective, log tie-break pts) of the graph; None if the goal is unreachable."""
    if not nx.has_path(G, R.SRC, R.SNK):
        return None
    if path == "pts":
        x = R._nx_pts(G)
        return (x, x)
    vals = sorted({d["logv"] for _, _, d in G.edges(data=True)})
    lo, hi = 0, len(vals) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if nx.has_path(R._subgraph(G, vals[mid]), R.SRC, R.SNK):
            lo = mid
        else:
            hi = mid - 1
    return (vals[lo], R._nx_pts(R._subgraph(G, vals[lo])))


def path_value(bg, obstacles, threats, lat, poses, *, team, path, model, sigma, v) -> float:
    """The log objective of a pose sequence, recomputed (every move checked legal on the reference lattice)."""
    poses = [tuple(int(x) for x in p) for p in poses]
    steps = []
    if model == "discrete":
        cells = lat.cells(poses[0])
        steps.append(R.tsc(tuple(robot_log(bg, obstacles, threats, cells, i, sigma, v) for i in range(len(cells))),
                           team))
    for a, b in zip(poses, poses[1:]):
        assert lat.move_is_legal(a, b), f"illegal move {a} -> {b}"
        steps.append(R.tsc(move_logs(bg, obstacles, threats, lat.cells(a), lat.cells(b), model=model, sigma=sigma,
                                     v=v), team))
    if path == "pts":
        return R._lsum(steps)
    return min(steps) if steps else 0.0
