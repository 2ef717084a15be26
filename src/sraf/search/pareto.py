"""The exact plan for objectives that do not decompose step by step: ``k_of_n`` and ``existence="per_threat"``.

docs/model.md section 6.3.  P(at least ``k`` of ``n`` robots survive) — and the team's survival
when each threat source exists once — is not a sum of per-step values, so a label-setting search
over poses is not exact for it.  This engine keeps, per pose, the **Pareto set** of label vectors:

- ``k_of_n`` (per cell): one coordinate per robot, its ``-ln`` survival so far;
- ``tspr`` with ``per_threat``: the team's ``-ln`` background survival and, for each threat ``t``
  with ``0 < p_exist < 1``, the team's ``-ln S_t`` given ``t`` exists;
- ``k_of_n`` with ``per_threat``: for each robot, its background and each threat's coordinate;

and, last, the reshape cost paid so far.  Every objective here is non-increasing in each
coordinate, and coordinates only grow along a path, so a label that another label at the same pose
is at least as good as in every coordinate (within the tie slack of :mod:`sraf.search.tierule`)
can never do better and is dropped; since survival never rises, revisiting a pose never helps.

**Bounds.**  For each robot's coordinate (and the background's) a backward Dijkstra from the goal
gives the least cost it can still meet from each pose (for ``k_of_n`` per cell: each robot's own
single-criterion optimum to the goal); a threat's coordinate is bounded by 0 (admissible as well:
measured on bench B17, its own search cost more time than the labels it saved).  A label's
*optimistic objective* is the objective of its coordinates plus those bounds: no completion of
it does better (the objective is monotone).  Labels are expanded best first by that bound,
the first goal label found is the incumbent, and a label whose bound does not exceed
the incumbent is dropped: when the best bound left does not exceed the incumbent, the
incumbent is optimal.  A search that makes more than a few labels a pose starts again with
tspr's optimal path (one label-setting search) as the incumbent to beat.

**Tolerance** ``eps``: labels whose bound is at most ``incumbent + eps`` are dropped too, and the
search stops when the best bound left is at most ``incumbent + eps``.  Every path dropped or
never reached has a log objective ``<= bound <= log incumbent + eps``, hence the returned plan has
``log objective >= log optimum - eps`` (dominance stays exact).

**Bounded up front.**  The coordinates (``threats x robots``) and the threat sets summed over
(``2^T`` for ``k_of_n`` with ``per_threat``) are capped before anything is built; the labels are
rows of one array whose capacity comes from the memory available (:mod:`sraf.budget`): a search
that outgrows it is refused, saying how many labels it held and how much memory that took.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .. import budget, memory
from ..errors import NoPathError, ResourceError, SettingsError
from ..interrupt import in_worker, interruptible
from ..model.criteria import team_criterion
from ..model.geometry import segment_stencil
from ..model.harm import Harm
from ..model.lattice import Lattice, pad_grid, shifted
from ..model.maps import ThreatMap
from ..model.survival import step_log_survival
from ..results import PlanResult
from ._paretokernel import (
    FOUND,
    FULL,
    MODE_KOFN,
    MODE_KOFN_THREATS,
    MODE_TSPR_THREATS,
    SEED,
    backward_bounds,
    backward_hops,
    build_graph,
    log_objective,
    reverse_graph,
    search_labels,
)
from .pipeline import Pipeline

__all__ = ["run_pareto", "needs_pareto", "evaluate_objective", "MAX_COORDINATES", "MAX_THREAT_SETS", "MAX_LABELS_PER_POSE"]

#: at most this many coordinates per label (``k_of_n`` per threat: robots x (1 + threats))
MAX_COORDINATES = 64
#: ``k_of_n`` with ``per_threat`` sums over the sets of threats that exist: at most this many sets
MAX_THREAT_SETS = 1 << 10
#: the labels' capacity is at most this many per valid pose (work bounded with memory)
MAX_LABELS_PER_POSE = 512
#: labels a pose the search may make before tspr's optimal path is computed as the incumbent to beat
SEEDLESS_LABELS_PER_POSE = 4


def needs_pareto(settings) -> bool:
    """The plan's objective does not decompose step by step: :func:`run_pareto` searches it."""
    return not team_criterion(settings.team).decomposes or settings.existence != "per_cell"


# ----------------------------------------------------------------------------- what the labels hold


@dataclasses.dataclass(frozen=True)
class _Objective:
    """The objective's mode and parameters, and the harm parts whose per-robot logs make the coordinates."""

    mode: int
    k: int
    n: int
    parts: tuple  # Harm parts: (the whole harm,) per cell; (background, threat 0, ...) per threat
    logp: np.ndarray  # (T,) ln p_exist of the threats that may be absent
    log1mp: np.ndarray  # (T,) ln (1 - p_exist)

    @property
    def n_threats(self) -> int:
        return len(self.logp)

    @property
    def dim(self) -> int:
        """Coordinates per label, the reshape cost's included."""
        if self.mode == MODE_KOFN:
            return self.n + 1
        if self.mode == MODE_TSPR_THREATS:
            return self.n_threats + 2
        return self.n * (1 + self.n_threats) + 1

    def searched_bound(self, d: int) -> bool:
        """Coordinate ``d`` is bounded by a backward search (each robot's, the background's); a threat's
        coordinate is bounded by 0, admissible too: on B17 its search cost more than the labels it saved."""
        if self.mode == MODE_KOFN:
            return True
        return d % (1 + self.n_threats) == 0 if self.mode == MODE_KOFN_THREATS else d == 0

    def coordinates(self, logs: np.ndarray) -> np.ndarray:
        """``-ln`` coordinates (without the reshape cost) from each part's per-robot logs ``(parts, ..., n)``."""
        if self.mode == MODE_KOFN:
            return 0.0 - logs[0]
        if self.mode == MODE_TSPR_THREATS:
            return np.moveaxis(0.0 - logs.sum(axis=-1), 0, -1)
        # robot-major: robot i's parts side by side
        return np.moveaxis(0.0 - logs, 0, -1).reshape(logs.shape[1:-1] + (-1,))

    def value(self, c: np.ndarray) -> float:
        """The log objective of a full coordinate vector (the reshape cost last)."""
        c = np.ascontiguousarray(c, dtype=np.float64)
        return float(log_objective(c, self.mode, self.k, self.n, self.n_threats, self.logp, self.log1mp,
                                   np.empty(max(self.n, 1)), np.empty(max(self.n, 1) + 1)))


def _objective(tmap: ThreatMap, settings, pipe: Pipeline) -> _Objective:
    """The mode, parts and threat probabilities of ``settings`` on ``tmap`` (refusing what cannot be planned)."""
    n = settings.formation.robots
    k = settings.k if team_criterion(settings.team).takes_k else n
    harm = pipe.harm()
    if settings.existence == "per_cell":
        return _Objective(MODE_KOFN, k, n, (harm,), np.zeros(0), np.zeros(0))
    if not tmap.threats and not tmap.merged_threats:
        raise SettingsError("existence per_threat needs threat sources (--threat / [[threats]]); this map has none")
    merged = [t for t in tmap.merged_threats if 0.0 < t.p_exist < 1.0]
    if merged:
        raise SettingsError(f"existence per_threat: {len(merged)} threat(s) with p_exist < 1 are combined into the "
                            "map's grid; give them as threat sources")
    maybe = tuple(t for t in tmap.threats if 0.0 < t.p_exist < 1.0)
    sure = tuple(t for t in tmap.threats if t not in maybe)
    if not maybe:  # every threat exists (or never does): per cell exactly
        return _Objective(MODE_KOFN, k, n, (harm,), np.zeros(0), np.zeros(0))
    mode = MODE_TSPR_THREATS if k == n and not team_criterion(settings.team).takes_k else MODE_KOFN_THREATS
    dim = len(maybe) + 2 if mode == MODE_TSPR_THREATS else n * (1 + len(maybe)) + 1
    if dim - 1 > MAX_COORDINATES:
        what = f"{len(maybe)} + 1" if mode == MODE_TSPR_THREATS else f"{n} robots x (1 + {len(maybe)} threats)"
        raise ResourceError(f"existence per_threat: the labels would need {what} = {dim - 1} coordinates, more than "
                            f"{MAX_COORDINATES}; use fewer threats with 0 < p_exist < 1 or fewer robots")
    if mode == MODE_KOFN_THREATS and (1 << len(maybe)) > MAX_THREAT_SETS:
        raise ResourceError(f"existence per_threat with k_of_n sums over the 2^{len(maybe)} sets of threats that may "
                            f"exist, more than {MAX_THREAT_SETS}; use at most {MAX_THREAT_SETS.bit_length() - 1} "
                            "threats with 0 < p_exist < 1")
    m = tmap
    background = Harm(ThreatMap(m.harm, m.obstacles, m.resolution, m.origin, m.name, threats=sure),
                      harm.shielding, harm.vulnerability)
    zero = np.zeros(m.shape)
    parts = (background,) + tuple(
        Harm(ThreatMap(zero, m.obstacles, m.resolution, m.origin, m.name,
                       threats=(dataclasses.replace(t, p_exist=1.0),)), harm.shielding, harm.vulnerability)
        for t in maybe)
    p = np.array([t.p_exist for t in maybe], dtype=np.float64)
    with np.errstate(divide="ignore"):
        return _Objective(mode, k, n, parts, np.log(p), np.log1p(-p))


# ----------------------------------------------------------------------------- the explicit graph and its weights


@dataclasses.dataclass
class _Graph:
    indptr: np.ndarray  # (N + 1,) each pose's moves, sorted by source
    dst: np.ndarray  # (E,)
    src: np.ndarray | None  # (E,) the source pose (from reverse_graph)
    move: np.ndarray  # (E,) the move type
    anchor: np.ndarray  # (E,) the source anchor r * W + c


def _graph(lat: Lattice) -> _Graph:
    """Every legal move of the lattice as an edge, sorted by source pose (compiled: no sort)."""
    h, w = lat.shape
    indptr, dst, move, anchor = build_graph(lat.valid_padded, lat.free_padded, lat.pad, lat.has_obstacles,
                                            lat.tables, lat.layer_start, h, w)
    return _Graph(indptr, dst, None, move, anchor)


def _node_logs(part: Harm, lat: Lattice) -> np.ndarray:
    """Each robot's ``ln`` survivability at every pose, ``(N, n)`` (0 at invalid poses): the discrete model."""
    n = lat.offsets.shape[1]
    valid = lat.valid
    out = np.zeros((lat.n_layers,) + lat.shape + (n,))
    if part.shielded:
        idx = np.argwhere(valid)
        for a in range(0, len(idx), 1 << 16):
            chunk = idx[a:a + (1 << 16)]
            out[chunk[:, 0], chunk[:, 1], chunk[:, 2]] = part.pose_log_survival(lat.cells(chunk))
    else:
        fields = pad_grid(part.fields(n), lat.pad, 0.0)
        rf = part.robot_fields(n)
        for l in range(lat.n_layers):
            for i in range(n):
                dr, dc = (int(x) for x in lat.offsets[l, i])
                out[l, :, :, i] = np.where(valid[l], shifted(fields[rf[i]], lat.pad, dr, dc, lat.shape), 0.0)
    return out.reshape(-1, n)


def _edge_logs(part: Harm, lat: Lattice, g: _Graph) -> np.ndarray:
    """Each robot's ``ln S`` of every move (its body swept along its segment), ``(E, n)``: the continuous model."""
    n = lat.offsets.shape[1]
    h, w = lat.shape
    p = lat.pad
    fields = pad_grid(part.fields(n), 2 * p, 0.0)
    rf = part.robot_fields(n)
    out = np.zeros((len(g.dst), n))
    # edges of one move type: gathered together
    by_move = np.argsort(g.move, kind="stable")
    bounds = np.searchsorted(g.move[by_move], np.arange(len(lat.moves) + 1))
    for k, mv in enumerate(lat.moves):
        e = by_move[bounds[k]:bounds[k + 1]]
        if not len(e):
            continue
        r, c = np.divmod(g.anchor[e], w)
        for i, (a, b) in enumerate(mv.segments):
            acc = np.zeros(len(e))
            f = fields[rf[i]]
            for rr, cc, coef in segment_stencil((0, 0), (b[0] - a[0], b[1] - a[1])):
                acc += coef * f[2 * p + r + a[0] + rr, 2 * p + c + a[1] + cc]
            out[e, i] = acc
    return out


# ----------------------------------------------------------------------------- the plan


def run_pareto(pipe: Pipeline, tmap: ThreatMap, settings, *, delegate: bool = True) -> PlanResult:
    """The exact plan under ``k_of_n`` and/or ``per_threat`` (see the module docstring).

    ``delegate=False`` searches labels even where another engine gives the same plan (``k = n``:
    tspr's; every threat certain: per cell), which the tests compare.
    """
    from .planner import result_from, run_plan

    if delegate and team_criterion(settings.team).takes_k and settings.k == settings.formation.robots:
        # k = n is tspr exactly (docs/model.md section 6.3): the same search, the same path
        res = run_plan(tmap, settings.replace(team="tspr", k=None))
        return dataclasses.replace(res, settings=settings)
    t0 = time.perf_counter()
    obj = _objective(tmap, settings, pipe)
    # tspr, every threat certain: per cell exactly
    if delegate and obj.mode == MODE_KOFN and not team_criterion(settings.team).takes_k:
        res = run_plan(tmap, settings.replace(existence="per_cell"))
        return dataclasses.replace(res, settings=settings)
    lat = pipe.lattice
    src, goal = pipe.ends()
    n_valid = int(lat.valid.sum())
    discrete = pipe.move.counts_start
    dim = obj.dim
    # the graph, weights and bounds, counted before they are built
    moves_per_pose = max(1, len(lat.moves) // max(1, lat.n_layers))
    edges = n_valid * moves_per_pose
    weights_rows = lat.n_poses if discrete else edges
    fixed = edges * 40 + lat.n_poses * 16 + weights_rows * 8 * (dim - 1) + lat.n_poses * 8 * dim
    label_bytes = 8 * dim + 65
    have = memory.available_memory()
    need = fixed + n_valid * label_bytes
    what = f"{settings.team}{' k=' + str(obj.k) if settings.team == 'k_of_n' else ''}, {settings.existence}"
    if need > have:
        raise ResourceError(f"{what}: the Pareto search needs {budget.format_bytes(need)} (its graph, {dim} "
                            f"coordinates per pose and per label, one label per pose) but "
                            f"{budget.format_bytes(have)} of memory is available; use a smaller map, fewer "
                            "rotation layers, robots or threats")
    cap = int(min((have * 0.6 - fixed) // label_bytes, MAX_LABELS_PER_POSE * n_valid + 4096))
    cap = max(cap, n_valid)

    def setup():
        g = _graph(lat)
        wts = np.empty((lat.n_poses if discrete else len(g.dst), dim - 1))
        stride = len(obj.parts)
        for p, part in enumerate(obj.parts):  # one part's logs at a time, into its coordinates
            logs = _node_logs(part, lat) if discrete else _edge_logs(part, lat, g)
            if obj.mode == MODE_KOFN:
                np.subtract(0.0, logs, out=wts)
            elif obj.mode == MODE_TSPR_THREATS:
                wts[:, p] = 0.0 - logs.sum(axis=1)
            else:
                wts[:, p::stride] = 0.0 - logs
        return g, wts

    try:
        g, wts = in_worker(setup, work=lat.n_poses * len(obj.parts))
        if discrete:
            # every move's inverse is a legal move (translations, rotations through the same pivot,
            # reshapes, knights; tests/test_kofn.py checks it), and a node weight is the pose entered's:
            # the backward searches read each pose's own moves as its incoming ones
            rptr, redge, g.src = g.indptr, np.arange(len(g.dst), dtype=np.int64), g.dst
        else:
            rptr, redge, g.src = reverse_graph(g.indptr, g.dst)
        goal_b = np.ascontiguousarray(goal, dtype=np.bool_)
        nodew = wts if discrete else np.zeros((0, dim - 1))
        edgew = np.zeros((0, dim - 1)) if discrete else wts
        bound = np.zeros((lat.n_poses, dim))
        reach = np.zeros(lat.n_poses, dtype=np.bool_)
        col = np.empty(lat.n_poses)
        for d in range(dim - 1):
            if obj.searched_bound(d):
                interruptible(backward_bounds, len(g.dst), rptr, redge, g.src, g.dst, nodew, edgew, discrete, goal_b,
                              d, col, reach)
                bound[:, d] = col
        # ties are expanded A*-wise on travel: the travel so far plus the fewest moves left times a
        # translation's travel (every robot one cell), deepest first among equal estimates, so that a
        # harm-free stretch is crossed straight rather than breadth first (an order among equal bounds
        # only: the objective stays exact)
        hops = np.empty(lat.n_poses, dtype=np.int64)
        backward_hops(rptr, redge, g.src, goal_b, hops)
        rest = np.maximum(hops, 0) * float(settings.formation.robots)
        t_bounds = time.perf_counter()
        srccost = np.zeros((len(src), dim))
        if discrete:
            srccost[:, :dim - 1] = wts[src]
        ecost = lat.move_cost.astype(np.float64) if lat.costed_moves else np.zeros(0)
        lc = np.empty((cap, dim))
        lnode = np.empty(cap, dtype=np.int64)
        lpred = np.empty(cap, dtype=np.int64)
        ltrav = np.empty(cap)
        stats = np.zeros(5, dtype=np.int64)

        def search(seed: float, n_labels: int) -> float:
            return interruptible(search_labels, len(g.dst) * dim, g.indptr, g.dst, g.move, nodew, edgew, discrete,
                                 ecost, lat.travel.astype(np.float64), rest, bound, reach, goal_b, src.astype(np.int64),
                                 srccost, obj.mode, obj.k, obj.n, obj.n_threats, obj.logp, obj.log1mp,
                                 float(settings.tolerance), seed, lc[:n_labels], lnode[:n_labels], lpred[:n_labels],
                                 ltrav[:n_labels], stats)

        # first without an incumbent and a few labels a pose (what a map with harm-free stretches needs);
        # past them, tspr's optimal path (one search) is the incumbent to beat: on a map where every
        # cell harms a little it prunes most labels from the start
        first = min(cap, SEEDLESS_LABELS_PER_POSE * n_valid + 4096)
        best = search(-np.inf, first)
        seeded = None
        if int(stats[0]) == FULL and first < cap:
            seeded = _seed_path(tmap, settings, lat, pipe, obj)
            if seeded is not None:
                best = search(seeded[1], cap)
    except MemoryError:
        raise ResourceError(f"{what}: the Pareto search ran out of memory ({budget.format_bytes(have)} was "
                            "available); use a smaller map, fewer rotation layers, robots or threats") from None
    status, label, made, expanded, kept = (int(x) for x in stats)
    if status == FULL:
        raise ResourceError(f"{what}: the Pareto labels outgrew their cap of {cap} labels "
                            f"({budget.format_bytes(cap * label_bytes)}, {dim} coordinates each; "
                            f"{cap / max(n_valid, 1):.0f} per pose); use tolerance > 0, fewer robots or threats, "
                            "or a smaller map")
    if status == SEED:
        label = -1
    elif status != FOUND:
        raise NoPathError(pipe.no_path())
    nodes = []
    while label >= 0:
        nodes.append(int(lnode[label]))
        label = int(lpred[label])
    nodes.reverse()
    h, w = lat.shape
    poses = seeded[0] if status == SEED else [(v // (h * w), (v % (h * w)) // w, v % w) for v in nodes]
    t_search = time.perf_counter()
    ev = evaluate_path(lat, pipe, obj, poses, settings)
    stats_out = {
        "poses": int(lat.n_poses), "valid_poses": n_valid, "moves_per_pose": len(lat.moves) // lat.n_layers,
        "settled": expanded, "engine": "pareto", "coordinates": dim, "labels_made": made,
        "labels_expanded": expanded, "labels_kept": kept, "labels_per_pose": round(kept / max(n_valid, 1), 4),
        "label_cap": cap, "seeded": seeded is not None, "log_bound_gap": (round(float(ev["log_objective"] - best), 15)
                                                            if math.isfinite(best) else 0.0),
        "seconds_bounds": round(t_bounds - t0, 6), "seconds_search": round(t_search - t_bounds, 6),
        "seconds_total": round(time.perf_counter() - t0, 6),
    }
    return result_from(ev, lat, poses, settings, stats_out, map_info={"map": tmap.name, "map_shape": list(tmap.shape)},
                       threat_map=tmap, threats=tmap.threats + tmap.merged_threats, harm=pipe.harm())


def _seed_path(tmap, settings, lat: Lattice, pipe: Pipeline, obj: _Objective):
    """``(internal poses, log objective)`` of tspr's optimal path (per cell) under this objective, or None."""
    from .planner import run_plan

    try:
        res = run_plan(tmap, settings.replace(team="tspr", k=None, existence="per_cell", tolerance=0.0))
    except NoPathError:
        return None
    layer = {(lat.shape_of[l] if lat.shape_of else 0, lat.rotation[l]): l for l in range(lat.n_layers)}
    poses = [(layer[(sh, j)], r, c) for (j, r, c), sh in zip(res.poses, res.shapes)]
    return poses, float(evaluate_path(lat, pipe, obj, poses, settings)["log_objective"])


def evaluate_objective(pipe: Pipeline, poses) -> dict:
    """A path of internal poses re-evaluated under the pipeline's ``k_of_n`` / ``per_threat`` objective (its map)."""
    return evaluate_path(pipe.lattice, pipe, _objective(pipe.first, pipe.settings, pipe), poses, pipe.settings)


def evaluate_path(lat: Lattice, pipe: Pipeline, obj: _Objective, poses, settings) -> dict:
    """A path's values re-evaluated from its poses alone (the one path evaluator, per harm part)."""
    from .planner import evaluate_poses

    ev = evaluate_poses(lat, pipe.harm(), poses, team="tspr", path="pts", model=settings.model)
    cells = lat.cells(poses)
    logs = np.stack([step_log_survival(part, cells, settings.model).sum(axis=0) for part in obj.parts])
    extra = 0.0
    if lat.costed_moves and len(poses) > 1:
        index = {id(m): k for k, m in enumerate(lat.moves)}
        extra = float(sum(lat.move_cost[index[id(m)]] for m in lat.path_moves(list(poses))))
    ev = dict(ev)
    c = np.r_[obj.coordinates(logs), extra]
    ev["log_objective"] = ev["log_pts_value"] = obj.value(c)
    if obj.mode != MODE_KOFN:
        # the team and each robot under threats that exist once
        team = _Objective(MODE_TSPR_THREATS, obj.n, obj.n, obj.parts, obj.logp, obj.log1mp)
        ev["log_team_survival"] = team.value(np.r_[team.coordinates(logs), 0.0])
        ev["log_robot_survival"] = np.array([team.value(np.r_[team.coordinates(logs[:, i:i + 1]), 0.0])
                                             for i in range(obj.n)])
    return ev
