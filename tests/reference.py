"""Independent reference implementation of the sraf model (docs/model.md §1).

Written without looking at ``src/sraf``: everything here is derived from
docs/model.md and the paper, and is deliberately simple (pure Python, exact
rational geometry, plain value iteration).  Speed is irrelevant; it is meant
for tiny maps only.

Conventions
-----------
* A cell ``(r, c)`` has its centre at ``(r, c)`` and side 1; row 0 is the top
  of the map, rows grow downward.
* A pose is ``(j, r, c)``: rotation index ``j`` (layer), anchor (robot 0) at
  ``(r, c)``; robot ``i`` sits on ``(r + dr_i^j, c + dc_i^j)``.
* All survivabilities are handled as natural logs; ``s = 0`` is ``-inf``.
  "Unreachable" is ``None``, never ``-inf``: a path through an ``s = 0`` cell
  is a path of value 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import networkx as nx
import numpy as np

NEG_INF = float("-inf")
SIDES = ("bottom", "top", "left", "right")
TEAMS = ("tspr", "tsvi")
PATHS = ("pts", "pmm")
MODELS = ("discrete", "continuous")


# ---------------------------------------------------------------------------
# Formations and layers
# ---------------------------------------------------------------------------


def assert_log_close(got: float, want: float, what: str = "", tol: float = 1e-9):
    """A planner's log value against the reference's: equal infinities, else within ``tol`` relative (at least 1)."""
    if want == NEG_INF or got == NEG_INF:
        assert got == want, f"{what}: got {got}, want {want}"
        return
    assert abs(got - want) <= tol * max(1.0, abs(want)), f"{what}: got {got!r}, want {want!r}"


def builtin_offsets(name: str, k: int, spacing: int = 1) -> tuple:
    """Offsets of a built-in formation (docs/model.md §1 table), spacing applied."""
    if name == "column":
        offs = [(i, 0) for i in range(k)]
    elif name == "line":
        offs = [(0, 0)]
        m = 1
        while len(offs) < k:
            offs.append((0, -m))
            if len(offs) < k:
                offs.append((0, m))
            m += 1
    elif name == "wedge":
        offs = [(0, 0)]
        m = 1
        while len(offs) < k:
            offs.append((m, -m))
            if len(offs) < k:
                offs.append((m, m))
            m += 1
    elif name == "diamond":
        if k != 4:
            raise ValueError("diamond needs k = 4")
        offs = [(0, 0), (1, -1), (1, 1), (2, 0)]
    else:
        raise ValueError(f"unknown formation {name!r}")
    return tuple((spacing * a, spacing * b) for a, b in offs)


def chebyshev_ring(d: int) -> list:
    """Cells of the Chebyshev ring of radius d, in clockwise order on screen.

    Starts at the top-left corner (-d, -d), walks right along the top edge,
    down the right edge, left along the bottom edge and up the left edge.
    Rows grow downward, so this is clockwise as seen on the screen.
    """
    if d == 0:
        return [(0, 0)]
    ring = []
    for c in range(-d, d):  # top edge, left to right (excluding top-right)
        ring.append((-d, c))
    for r in range(-d, d):  # right edge, top to bottom
        ring.append((r, d))
    for c in range(d, -d, -1):  # bottom edge, right to left
        ring.append((d, c))
    for r in range(d, -d, -1):  # left edge, bottom to top
        ring.append((r, -d))
    assert len(ring) == 8 * d and len(set(ring)) == 8 * d
    return ring


def rotate_ring(off, j: int) -> tuple:
    """45-degree step j: move the offset j*d cells clockwise along its ring."""
    dr, dc = off
    d = max(abs(dr), abs(dc))
    if d == 0:
        return (0, 0)
    ring = chebyshev_ring(d)
    idx = ring.index((dr, dc))
    return ring[(idx + j * d) % (8 * d)]


def rotate_quarter(off, j: int) -> tuple:
    """90-degree step j: (dr, dc) -> (dc, -dr) applied j times."""
    dr, dc = off
    for _ in range(j % 4):
        dr, dc = dc, -dr
    return (dr, dc)


def _round_half_away(x: float) -> int:
    x = round(x, 9)  # snap floating noise such as cos(90deg) = 6e-17
    return int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1)


def rotate_euclid(off, degrees: float) -> tuple:
    """Rotate clockwise on screen by ``degrees`` and round to the nearest cell.

    Screen coordinates: x = c, y = -r.  A clockwise rotation by t maps
    r -> r cos t + c sin t and c -> c cos t - r sin t (t = 90 gives
    (dr, dc) -> (dc, -dr), as for the quarter turns).
    """
    dr, dc = off
    t = math.radians(degrees)
    r2 = dr * math.cos(t) + dc * math.sin(t)
    c2 = dc * math.cos(t) - dr * math.sin(t)
    return (_round_half_away(r2), _round_half_away(c2))


def formation_ok(offs, sensing_range) -> bool:
    """Distinct cells and a connected control graph (Chebyshev <= range)."""
    offs = list(offs)
    if len(set(offs)) != len(offs):
        return False
    n = len(offs)
    seen = {0}
    stack = [0]
    while stack:
        a = stack.pop()
        for b in range(n):
            if b not in seen:
                cheb = max(abs(offs[a][0] - offs[b][0]), abs(offs[a][1] - offs[b][1]))
                if cheb <= sensing_range:
                    seen.add(b)
                    stack.append(b)
    return len(seen) == n


def raw_layers(offsets, rotation_step) -> dict:
    """All rotated layers {j: offsets}, before dropping invalid ones."""
    offs = tuple((int(a), int(b)) for a, b in offsets)
    if rotation_step == 0:
        return {0: offs}
    if rotation_step <= 0 or 360 % rotation_step != 0:
        raise ValueError(f"rotation step {rotation_step} does not divide 360")
    n = 360 // rotation_step
    out = {}
    for j in range(n):
        if rotation_step == 90:
            out[j] = tuple(rotate_quarter(o, j) for o in offs)
        elif rotation_step == 45:
            out[j] = tuple(rotate_ring(o, j) for o in offs)
        else:
            out[j] = tuple(rotate_euclid(o, j * rotation_step) for o in offs)
    return out


def layers(offsets, rotation_step, sensing_range=None) -> dict:
    """Kept layers {rotation index j: tuple of (dr, dc)} (docs/model.md §1 'Layers').

    ``sensing_range`` defaults to 1 (raw offsets; for a built-in with spacing
    d pass d).  Raises ValueError if the base layer itself is invalid.
    """
    sr = 1 if sensing_range is None else sensing_range
    offs = tuple((int(a), int(b)) for a, b in offsets)
    if not offs or offs[0] != (0, 0):
        raise ValueError("robot 0 must be at offset (0, 0)")
    if not formation_ok(offs, sr):
        raise ValueError("base formation invalid")
    return {j: lay for j, lay in raw_layers(offs, rotation_step).items() if formation_ok(lay, sr)}


# ---------------------------------------------------------------------------
# Geometry of one robot's straight move (exact, rational)
# ---------------------------------------------------------------------------

_STENCIL_CACHE: dict = {}


def _linear_factor(delta: int, R: int, t_mid: Fraction):
    """Overlap factor 1 - |t*delta - R| on a piece, as (alpha, beta): alpha + beta*t."""
    p = t_mid * delta
    if delta == 0:
        # p == 0 for all t; factor is 1 for R == 0 (only R with |R| < 1)
        assert R == 0
        return Fraction(1), Fraction(0)
    sign = 1 if p > R else -1  # p != R inside an open piece
    # 1 - sign*(t*delta - R) = (1 + sign*R) - sign*delta*t
    return Fraction(1 + sign * R), Fraction(-sign * delta)


def segment_weights_exact(dr: int, dc: int) -> dict:
    """Exact rational weights for a unit square sliding from (0,0) to (dr,dc).

    Returns {(R, C): F} where ln S = |b - a| * sum F * ln s(R, C); i.e.
    F = integral over t in [0, 1] of overlap_area(t) with cell (R, C).  The
    centre's path is split at every t where a coordinate crosses an integer;
    on each open piece the set of overlapped cells is constant and each
    overlap is a product of two linear functions of t, integrated exactly.
    Only cells with positive overlap on a piece are listed, so the keys are
    exactly the cells the body sweeps with positive area.
    """
    key = (dr, dc)
    if key in _STENCIL_CACHE:
        return _STENCIL_CACHE[key]
    out: dict = {}
    if dr == 0 and dc == 0:
        _STENCIL_CACHE[key] = out
        return out
    bps = {Fraction(0), Fraction(1)}
    for delta in (dr, dc):
        if delta != 0:
            for m in range(abs(delta) + 1):
                bps.add(Fraction(m, abs(delta)))
    bps = sorted(bps)
    for t0, t1 in zip(bps, bps[1:]):
        tm = (t0 + t1) / 2
        pr, pc = tm * dr, tm * dc
        rows = {R for R in (math.floor(pr), math.ceil(pr)) if abs(pr - R) < 1}
        cols = {C for C in (math.floor(pc), math.ceil(pc)) if abs(pc - C) < 1}
        for R in rows:
            a1, b1 = _linear_factor(dr, R, tm)
            for C in cols:
                a2, b2 = _linear_factor(dc, C, tm)
                # integral of (a1 + b1 t)(a2 + b2 t) over [t0, t1]
                val = a1 * a2 * (t1 - t0) + (a1 * b2 + b1 * a2) * (t1**2 - t0**2) / 2 + b1 * b2 * (t1**3 - t0**3) / 3
                assert val > 0
                out[(R, C)] = out.get((R, C), Fraction(0)) + val
    _STENCIL_CACHE[key] = out
    return out


def segment_stencil(dr: int, dc: int) -> dict:
    """Float weights w = |b-a| * F: ln S = sum w * ln s over swept cells."""
    length = math.hypot(dr, dc)
    return {cell: length * float(F) for cell, F in segment_weights_exact(dr, dc).items()}


def swept_cells(a, b) -> set:
    """Absolute cells the unit-square body overlaps with positive area
    over a positive length when sliding from centre a to centre b."""
    dr, dc = b[0] - a[0], b[1] - a[1]
    return {(a[0] + R, a[1] + C) for (R, C) in segment_weights_exact(dr, dc)}


def segment_log_survival(logs, a, b) -> float:
    """ln S of one robot sliding from cell centre a to cell centre b."""
    dr, dc = b[0] - a[0], b[1] - a[1]
    total = 0.0
    for (R, C), w in segment_stencil(dr, dc).items():
        ls = logs[a[0] + R][a[1] + C]
        if ls == NEG_INF:
            return NEG_INF
        total += w * ls
    return total


# ---------------------------------------------------------------------------
# The lattice of poses and moves
# ---------------------------------------------------------------------------


def _log(s: float) -> float:
    return math.log(s) if s > 0 else NEG_INF


@dataclass
class Move:
    target: tuple
    robot_logs: tuple  # per robot: discrete ln s(entered cell), continuous ln S_i
    extra: float = 0.0  # added to the move's ln team value (a reshape move: -reshape_cost)


@dataclass
class Lattice:
    H: int
    W: int
    logs: list
    free: list
    layers: dict
    connectivity: int
    model: str
    poses: list = field(default_factory=list)
    valid: set = field(default_factory=set)
    moves: dict = field(default_factory=dict)

    # -- geometry ---------------------------------------------------------
    def cells(self, pose) -> list:
        j, r, c = pose
        return [(r + dr, c + dc) for dr, dc in self.layers[j]]

    def pose_is_valid(self, pose) -> bool:
        if pose[0] not in self.layers:
            return False
        for r, c in self.cells(pose):
            if not (0 <= r < self.H and 0 <= c < self.W) or not self.free[r][c]:
                return False
        return True

    def pose_robot_logs(self, pose) -> tuple:
        return tuple(self.logs[r][c] for r, c in self.cells(pose))

    def neighbour_layers(self, j) -> list:
        ids = sorted(self.layers)
        i = ids.index(j)
        n = len(ids)
        return sorted({ids[(i + 1) % n], ids[(i - 1) % n]} - {j})

    def candidate_targets(self, pose) -> set:
        j, r, c = pose
        out = set()
        steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
        if self.connectivity in (8, 16):
            steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
        if self.connectivity == 16:  # knight moves (docs/model.md §5.5)
            steps += [(a, b) for a in (-2, -1, 1, 2) for b in (-2, -1, 1, 2) if abs(a) != abs(b)]
        for a, b in steps:
            out.add((j, r + a, c + b))
        for j2 in self.neighbour_layers(j):
            for (r1, c1), (r2, c2) in zip(self.layers[j], self.layers[j2]):
                # pivot robot keeps its cell: anchor moves by off^j - off^j2
                out.add((j2, r + r1 - r2, c + c1 - c2))
        out.discard(pose)
        return out

    def move_is_legal(self, src, dst) -> bool:
        if not (self.pose_is_valid(src) and self.pose_is_valid(dst)) or src == dst:
            return False
        if dst not in self.candidate_targets(src):
            return False
        for a, b in zip(self.cells(src), self.cells(dst)):
            for R, C in swept_cells(a, b):
                assert 0 <= R < self.H and 0 <= C < self.W
                if not self.free[R][C]:
                    return False
        return True

    def move_robot_logs(self, src, dst) -> tuple:
        if self.model == "discrete":
            return self.pose_robot_logs(dst)
        return tuple(segment_log_survival(self.logs, a, b) for a, b in zip(self.cells(src), self.cells(dst)))

    # -- construction -----------------------------------------------------
    def build(self) -> Lattice:
        reach = max(max(abs(a), abs(b)) for lay in self.layers.values() for a, b in lay)
        for j in sorted(self.layers):
            for r in range(-reach, self.H + reach):
                for c in range(-reach, self.W + reach):
                    if self.pose_is_valid((j, r, c)):
                        self.poses.append((j, r, c))
        self.valid = set(self.poses)
        for p in self.poses:
            ms = []
            for t in sorted(self.candidate_targets(p)):
                if self.move_is_legal(p, t):
                    ms.append(Move(t, self.move_robot_logs(p, t)))
            self.moves[p] = ms
        return self

    # -- start / goal -----------------------------------------------------
    def on_side(self, pose, side) -> bool:
        for r, c in self.cells(pose):
            if (
                (side == "top" and r == 0)
                or (side == "bottom" and r == self.H - 1)
                or (side == "left" and c == 0)
                or (side == "right" and c == self.W - 1)
            ):
                return True
        return False

    def start_poses(self, start) -> list:
        if isinstance(start, str):
            if start not in SIDES:
                raise ValueError(start)
            return [p for p in self.poses if p[0] == 0 and self.on_side(p, start)]
        p = (0, int(start[0]), int(start[1]))
        return [p] if p in self.valid else []

    def goal_poses(self, goal) -> list:
        if isinstance(goal, str):
            if goal not in SIDES:
                raise ValueError(goal)
            return [p for p in self.poses if self.on_side(p, goal)]
        return [p for p in self.poses if (p[1], p[2]) == (int(goal[0]), int(goal[1]))]


def tsc(robot_logs, team) -> float:
    """Team criterion in log space: tspr = sum of logs, tsvi = min of logs."""
    if team == "tspr":
        return math.fsum(robot_logs) if all(x != NEG_INF for x in robot_logs) else NEG_INF
    if team == "tsvi":
        return min(robot_logs)
    raise ValueError(team)


_LATTICE_CACHE: dict = {}


def _prep_map(harm, obstacles):
    harm = np.asarray(harm, dtype=float)
    if harm.ndim != 2:
        raise ValueError("harm must be 2-D")
    obst = np.zeros(harm.shape, dtype=bool) if obstacles is None else np.asarray(obstacles, dtype=bool)
    return harm, obst


def get_lattice(harm, obstacles, layer_dict, connectivity, model) -> Lattice:
    harm, obst = _prep_map(harm, obstacles)
    key = (
        harm.shape,
        harm.tobytes(),
        obst.tobytes(),
        tuple(sorted(layer_dict.items())),
        connectivity,
        model,
    )
    lat = _LATTICE_CACHE.get(key)
    if lat is None:
        H, W = harm.shape
        logs = [[_log(1.0 - float(harm[r, c])) for c in range(W)] for r in range(H)]
        free = [[not bool(obst[r, c]) for c in range(W)] for r in range(H)]
        lat = Lattice(H, W, logs, free, dict(layer_dict), connectivity, model).build()
        _LATTICE_CACHE[key] = lat
    return lat


def lattice_for(harm, obstacles, offsets, *, model, rotation_step, connectivity, sensing_range=None) -> Lattice:
    return get_lattice(harm, obstacles, layers(offsets, rotation_step, sensing_range), connectivity, model)


# ---------------------------------------------------------------------------
# Brute force: value iteration over all walks
# ---------------------------------------------------------------------------


@dataclass
class BruteResult:
    log_objective: float
    log_tiebreak_pts: float  # best pts among paths with exactly optimal pmm
    log_tiebreak_pts_loose: float  # best pts among paths within 1e-9 of optimal pmm
    pareto: list  # goal Pareto front (pmm only): [(log bottleneck, log pts)]

    @property
    def objective(self) -> float:
        return math.exp(self.log_objective)

    @property
    def tiebreak_pts(self) -> float:
        return math.exp(self.log_tiebreak_pts)

    @property
    def tiebreak_pts_loose(self) -> float:
        return math.exp(self.log_tiebreak_pts_loose)


def _start_label(lat: Lattice, pose, team) -> float:
    if lat.model == "discrete":
        return tsc(lat.pose_robot_logs(pose), team)
    return 0.0  # continuous: no move yet, value 1


def _insert_label(front: list, new) -> bool:
    """Insert (b, q) into a Pareto front (maximise both); True if inserted."""
    b, q = new
    for b2, q2 in front:
        if b2 >= b and q2 >= q:
            return False
    front[:] = [(b2, q2) for b2, q2 in front if not (b >= b2 and q >= q2)]
    front.append(new)
    return True


def _close_tol(x: float) -> float:
    return 1e-9 * max(1.0, abs(x))


def brute_force_lattice(lat: Lattice, start, goal, team, path):
    starts = lat.start_poses(start)
    goals = lat.goal_poses(goal)
    if not starts or not goals:
        return None
    wts = {p: [(m.target, tsc(m.robot_logs, team) + m.extra) for m in lat.moves[p]] for p in lat.poses}
    if path == "pts":
        best = {p: None for p in lat.poses}
        for s in starts:
            v = _start_label(lat, s, team)
            if best[s] is None or v > best[s]:
                best[s] = v
        changed = True
        while changed:
            changed = False
            for p in lat.poses:
                v = best[p]
                if v is None:
                    continue
                for t, w in wts[p]:
                    nv = v + w
                    if best[t] is None or nv > best[t]:
                        best[t] = nv
                        changed = True
        vals = [best[g] for g in goals if best[g] is not None]
        if not vals:
            return None
        v = max(vals)
        return BruteResult(v, v, v, [])
    if path == "pmm":
        fronts = {p: [] for p in lat.poses}
        for s in starts:
            v = _start_label(lat, s, team)
            _insert_label(fronts[s], (v, v))
        changed = True
        while changed:
            changed = False
            for p in lat.poses:
                for b, q in list(fronts[p]):
                    for t, w in wts[p]:
                        if _insert_label(fronts[t], (min(b, w), q + w)):
                            changed = True
        goal_front: list = []
        for g in goals:
            for lab in fronts[g]:
                _insert_label(goal_front, lab)
        if not goal_front:
            return None
        bstar = max(b for b, _ in goal_front)
        tie = max(q for b, q in goal_front if b == bstar)
        if bstar == NEG_INF:
            loose = tie
        else:
            loose = max(q for b, q in goal_front if b >= bstar - _close_tol(bstar))
        return BruteResult(bstar, tie, loose, sorted(goal_front))
    raise ValueError(path)


def brute_force(harm, obstacles, offsets, *, start, goal, team, path, **lattice):
    """Best objective by value iteration over all walks; None if unreachable.

    ``lattice`` is what :func:`lattice_for` takes: ``model``, ``rotation_step``,
    ``connectivity`` and optionally ``sensing_range`` (tests/cases.py's ``Case`` passes them all).
    """
    return brute_force_lattice(lattice_for(harm, obstacles, offsets, **lattice), start, goal, team, path)


# ---------------------------------------------------------------------------
# networkx model
# ---------------------------------------------------------------------------

SRC = "SOURCE"
SNK = "SINK"


def networkx_model(harm, obstacles, offsets, *, start, goal, team, **lattice) -> nx.DiGraph:
    """DiGraph of the lattice: nodes = valid poses + SOURCE + SINK.

    Edge attributes: ``logv`` (ln of the move value), ``weight`` = -logv.
    SOURCE -> start pose carries the start pose's TSC (discrete) or 1
    (continuous); goal -> SINK carries 1.  ``lattice`` as in :func:`brute_force`.
    """
    lat = lattice_for(harm, obstacles, offsets, **lattice)
    G = nx.DiGraph()
    G.add_node(SRC)
    G.add_node(SNK)
    G.add_nodes_from(lat.poses)
    for p in lat.poses:
        for m in lat.moves[p]:
            lv = tsc(m.robot_logs, team) + m.extra
            G.add_edge(p, m.target, logv=lv, weight=-lv)
    for s in lat.start_poses(start):
        lv = _start_label(lat, s, team)
        G.add_edge(SRC, s, logv=lv, weight=-lv)
    for g in lat.goal_poses(goal):
        G.add_edge(g, SNK, logv=0.0, weight=0.0)
    return G


def _subgraph(G, threshold, finite_only=False):
    H = nx.DiGraph()
    H.add_nodes_from(G.nodes)
    for u, v, d in G.edges(data=True):
        if d["logv"] >= threshold and (not finite_only or d["logv"] > NEG_INF):
            H.add_edge(u, v, **d)
    return H


def _nx_pts(G, method="dijkstra"):
    Gf = _subgraph(G, NEG_INF, finite_only=True)
    if nx.has_path(Gf, SRC, SNK):
        if method == "dijkstra":
            d = nx.dijkstra_path_length(Gf, SRC, SNK, weight="weight")
        else:
            d = nx.bellman_ford_path_length(Gf, SRC, SNK, weight="weight")
        return -d
    if nx.has_path(G, SRC, SNK):
        return NEG_INF
    return None


def networkx_best(harm, obstacles, offsets, *, path, method="dijkstra", **graph):
    """(log objective, log tie-break pts) via networkx; None if unreachable.

    pts: shortest path on -ln weights (edges of value 0 removed; if only
    paths through them exist the value is -inf).  pmm: widest path by binary
    search on the threshold over the sorted distinct edge values with a
    reachability test, then the best pts on the edges above the threshold.
    ``graph`` is what :func:`networkx_model` takes (start, goal, team and the lattice's settings).
    """
    G = networkx_model(harm, obstacles, offsets, **graph)
    if not nx.has_path(G, SRC, SNK):
        return None
    if path == "pts":
        v = _nx_pts(G, method)
        return (v, v)
    vals = sorted({d["logv"] for _, _, d in G.edges(data=True)})
    lo, hi = 0, len(vals) - 1  # vals[lo] always feasible (lowest threshold = all edges)
    assert nx.has_path(_subgraph(G, vals[0]), SRC, SNK)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if nx.has_path(_subgraph(G, vals[mid]), SRC, SNK):
            lo = mid
        else:
            hi = mid - 1
    tau = vals[lo]
    tie = _nx_pts(_subgraph(G, tau), method)
    return (tau, tie)


# ---------------------------------------------------------------------------
# Evaluation of a given pose sequence
# ---------------------------------------------------------------------------


@dataclass
class Evaluation:
    log_objective: float
    log_pts: float
    log_team: float
    log_robot: list
    step_logs: list  # per counted step (pose visited or move made), per robot: ln survival

    @property
    def objective(self):
        return math.exp(self.log_objective)

    @property
    def pts_value(self):
        return math.exp(self.log_pts)

    @property
    def team_survival(self):
        return math.exp(self.log_team)

    @property
    def robot_survival(self):
        return [math.exp(x) for x in self.log_robot]

    def __iter__(self):
        return iter((self.objective, self.pts_value, self.team_survival, self.robot_survival))


def _lsum(xs) -> float:
    xs = list(xs)
    return NEG_INF if any(x == NEG_INF for x in xs) else math.fsum(xs)


def evaluate(harm, obstacles, layers_dict, poses, *, team, path, model, connectivity) -> Evaluation:
    """Recompute a path's values from its poses, asserting every move is legal.

    Returns an Evaluation, iterable as (objective, pts_value, team_survival,
    robot_survival); log-space fields are attributes.
    """
    layers_dict = {int(j): tuple((int(a), int(b)) for a, b in offs) for j, offs in layers_dict.items()}
    lat = get_lattice(harm, obstacles, layers_dict, connectivity, model)
    poses = [tuple(int(x) for x in p) for p in poses]
    assert len(poses) >= 1, "empty path"
    for p in poses:
        assert lat.pose_is_valid(p), f"invalid pose {p}"
    k = len(layers_dict[0])
    values = []  # per counted step: tuple of per-robot logs
    if model == "discrete":
        values.append(lat.pose_robot_logs(poses[0]))
    for a, b in zip(poses, poses[1:]):
        assert lat.move_is_legal(a, b), f"illegal move {a} -> {b}"
        values.append(lat.move_robot_logs(a, b))
    assert values == step_log_survival(harm, [lat.cells(p) for p in poses], model)
    step_tsc = [tsc(v, team) for v in values]
    log_pts = _lsum(step_tsc)
    if path == "pts":
        log_obj = log_pts
    elif path == "pmm":
        log_obj = min(step_tsc) if step_tsc else 0.0
    else:
        raise ValueError(path)
    log_robot = [_lsum(v[i] for v in values) for i in range(k)]
    log_team = _lsum(log_robot)
    return Evaluation(log_obj, log_pts, log_team, log_robot, values)


def step_log_survival(harm, cells, model) -> list:
    """Each robot's ln survival at each step of a path, from its cells alone.

    ``cells[n][i]`` is robot i's cell at pose n.  Discrete: one row per pose
    visited, ``ln s`` of the cell each robot is on (the start included).
    Continuous: one row per move, each robot's exact sweep from its cell to
    the next (``ln S = 0`` for a robot that stays).  No legality check.
    """
    harm = np.asarray(harm, dtype=float)
    logs = [[_log(1.0 - float(x)) for x in row] for row in harm]
    cells = [[(int(r), int(c)) for r, c in step] for step in cells]
    if model == "discrete":
        return [tuple(logs[r][c] for r, c in step) for step in cells]
    if model == "continuous":
        return [tuple(segment_log_survival(logs, a, b) for a, b in zip(s0, s1)) for s0, s1 in zip(cells, cells[1:])]
    raise ValueError(model)


def assert_same_step_logs(got, want, robots: int, tol: float = 1e-12) -> None:
    """A planner's per-step, per-robot logs ``got`` equal the reference's ``want``.

    Same shape (rows x robots), no NaN, ``-inf`` exactly where the reference
    has it, finite entries within ``tol`` (relative and absolute).
    """
    got = np.asarray(got, dtype=float)
    want = np.array(want, dtype=float).reshape(len(want), robots)
    assert got.shape == want.shape, (got.shape, want.shape)
    assert not np.isnan(got).any(), got
    assert np.array_equal(np.isneginf(got), np.isneginf(want)), (got, want)
    fin = np.isfinite(want)
    assert np.allclose(got[fin], want[fin], rtol=tol, atol=tol), (got, want)


# ---------------------------------------------------------------------------
# A library of shapes (docs/model.md §5.4): poses (shape, j, r, c)
# ---------------------------------------------------------------------------


@dataclass
class LibraryLattice(Lattice):
    """The lattice of a team that may change shape, written from docs/model.md §5.4 alone.

    ``library[s]`` is shape ``s``'s kept layers ``{j: offsets}`` (shape 0 = the
    formation).  A pose is ``(s, j, r, c)``.  Moves: translations and rotations
    inside a shape as in section 1; a *reshape move* goes to any kept layer of
    any other shape and any anchor such that every robot (same index) moves at
    most ``reach`` cells (Chebyshev) -- found by trying every anchor near the
    pose, not from a formula; a layer with the very offsets of the pose's own is
    no other shape.  A reshape move's ln team value gains ``-cost``.
    """

    library: list = field(default_factory=list)
    reach: int = 1
    cost: float = 0.0

    def cells(self, pose) -> list:
        s, j, r, c = pose
        return [(r + dr, c + dc) for dr, dc in self.library[s][j]]

    def pose_is_valid(self, pose) -> bool:
        s, j = pose[0], pose[1]
        if not (0 <= s < len(self.library)) or j not in self.library[s]:
            return False
        return all(0 <= r < self.H and 0 <= c < self.W and self.free[r][c] for r, c in self.cells(pose))

    def candidate_targets(self, pose) -> set:
        s, j, r, c = pose
        one = Lattice(self.H, self.W, self.logs, self.free, self.library[s], self.connectivity, self.model)
        out = {(s, *t) for t in one.candidate_targets((j, r, c))}
        here = self.cells(pose)
        # robot 0 sits on the anchor in every layer, so it moving at most reach bounds the anchor's shift
        span = self.reach
        for s2, lays in enumerate(self.library):
            if s2 == s:
                continue
            for j2 in lays:
                if lays[j2] == self.library[s][j]:
                    continue  # the same robots on the same offsets: no change of shape
                for r2 in range(r - span, r + span + 1):
                    for c2 in range(c - span, c + span + 1):
                        there = self.cells((s2, j2, r2, c2))
                        if all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= self.reach for a, b in zip(here, there)):
                            out.add((s2, j2, r2, c2))
        out.discard(pose)
        return out

    def build(self) -> LibraryLattice:
        reach = max(max(abs(a), abs(b)) for lays in self.library for lay in lays.values() for a, b in lay)
        for s, lays in enumerate(self.library):
            for j in sorted(lays):
                for r in range(-reach, self.H + reach):
                    for c in range(-reach, self.W + reach):
                        if self.pose_is_valid((s, j, r, c)):
                            self.poses.append((s, j, r, c))
        self.valid = set(self.poses)
        for p in self.poses:
            ms = []
            for t in sorted(self.candidate_targets(p)):
                if self.move_is_legal(p, t):
                    ms.append(Move(t, self.move_robot_logs(p, t), -self.cost if t[0] != p[0] else 0.0))
            self.moves[p] = ms
        return self

    def start_poses(self, start) -> list:
        if isinstance(start, str):
            return [p for p in self.poses if p[:2] == (0, 0) and self.on_side(p, start)]
        p = (0, 0, int(start[0]), int(start[1]))
        return [p] if p in self.valid else []

    def goal_poses(self, goal) -> list:
        if isinstance(goal, str):
            return [p for p in self.poses if self.on_side(p, goal)]
        return [p for p in self.poses if (p[2], p[3]) == (int(goal[0]), int(goal[1]))]


_LIBRARY_CACHE: dict = {}


def library_lattice(harm, obstacles, shapes, *, model, rotation_step, connectivity, reach=1, cost=0.0,
                    sensing_range=None) -> LibraryLattice:
    """The reference lattice of a library: ``shapes`` = offsets of each shape, the formation first."""
    harm, obst = _prep_map(harm, obstacles)
    library = [layers(o, rotation_step, sensing_range) for o in shapes]
    key = (harm.shape, harm.tobytes(), obst.tobytes(), repr(library), connectivity, model, reach, cost)
    lat = _LIBRARY_CACHE.get(key)
    if lat is None:
        H, W = harm.shape
        logs = [[_log(1.0 - float(harm[r, c])) for c in range(W)] for r in range(H)]
        free = [[not bool(obst[r, c]) for c in range(W)] for r in range(H)]
        lat = LibraryLattice(H, W, logs, free, library[0], connectivity, model, library=library, reach=reach,
                             cost=cost).build()
        _LIBRARY_CACHE[key] = lat
    return lat


def evaluate_library(lat: LibraryLattice, poses, *, team, path) -> Evaluation:
    """Recompute a library path's values from its poses ``(s, j, r, c)``, asserting every move is legal.

    The objective and pts value count each reshape move's ``-cost``; the robots'
    survivals (and the team's, their product) do not: a cost is not a harm.
    """
    poses = [tuple(int(x) for x in p) for p in poses]
    for p in poses:
        assert lat.pose_is_valid(p), f"invalid pose {p}"
    values, extra = [], []
    if lat.model == "discrete":
        values.append(lat.pose_robot_logs(poses[0]))
        extra.append(0.0)
    for a, b in zip(poses, poses[1:]):
        assert lat.move_is_legal(a, b), f"illegal move {a} -> {b}"
        values.append(lat.move_robot_logs(a, b))
        extra.append(-lat.cost if a[0] != b[0] else 0.0)
    step_tsc = [tsc(v, team) + e for v, e in zip(values, extra)]
    log_pts = _lsum(step_tsc)
    log_obj = log_pts if path == "pts" else (min(step_tsc) if step_tsc else 0.0)
    k = len(lat.cells(poses[0]))
    log_robot = [_lsum(v[i] for v in values) for i in range(k)]
    return Evaluation(log_obj, log_pts, _lsum(log_robot), log_robot, values)


def exhaustive_best(lat: Lattice, start, goal, team, path):
    """Best objective over every simple path from a start pose to a goal pose (tiny lattices only); None if none.

    With every move's ln value <= 0 a cycle never helps (``pts`` adds, ``pmm``
    takes a minimum), so the best walk is a simple path.
    """
    G = nx.DiGraph()
    for p in lat.poses:
        for m in lat.moves[p]:
            G.add_edge(p, m.target, logv=tsc(m.robot_logs, team) + m.extra)
    goals = set(lat.goal_poses(goal))
    best = None
    for s in lat.start_poses(start):
        first = _start_label(lat, s, team)
        if s in goals:
            best = first if best is None or first > best else best
        if s not in G:
            continue
        for g in goals:
            if g == s or g not in G:
                continue
            for route in nx.all_simple_paths(G, s, g):
                vals = [G.edges[a, b]["logv"] for a, b in zip(route, route[1:])]
                if lat.model == "discrete":
                    vals = [first] + vals
                v = _lsum(vals) if path == "pts" else min(vals)
                best = v if best is None or v > best else best
    return best


# ---------------------------------------------------------------------------
# Ties: least travel among equally safe paths (docs/model.md §1), exactly
# ---------------------------------------------------------------------------


def least_travel(lat: Lattice, start, goal):
    """``(log objective, travel)`` of the least-travel path among the optimal ones (discrete, tspr, pts); None if none.

    Exact in the values: a path's cost is kept as the multiset of the ``ln s`` of the cells its
    robots enter (start pose included), so two paths are equally safe when their multisets are
    equal -- what exact arithmetic says whatever the order of the sums -- and ordered by the
    correctly rounded sum otherwise.  A lexicographic Dijkstra over (cost, travel), travel being
    the robots' summed Euclidean displacement per move.
    """
    import heapq
    from collections import Counter

    def key(cnt):
        items = tuple(sorted(cnt.items()))
        return -math.fsum(n * x for x, n in items), items  # the cost, -ln

    goals = set(lat.goal_poses(goal))
    heap = []
    for p in lat.start_poses(start):
        c = Counter(lat.pose_robot_logs(p))
        heapq.heappush(heap, (*key(c), 0.0, p, c))
    done = set()
    while heap:
        cost, _, travel, p, c = heapq.heappop(heap)
        if p in done:
            continue
        done.add(p)
        if p in goals:
            return -cost, travel
        for mv in lat.moves[p]:
            if mv.target in done:
                continue
            c2 = c + Counter(mv.robot_logs)
            t2 = travel + math.fsum(math.dist(a, b) for a, b in zip(lat.cells(p), lat.cells(mv.target)))
            heapq.heappush(heap, (*key(c2), t2, mv.target, c2))
    return None
