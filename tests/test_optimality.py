"""Optimality tests: the planner against the independent reference model.

``tests/reference.py`` re-implements docs/model.md §1 without looking at the
planner: exact rational sweep geometry, value iteration over all walks (Pareto
labels for pmm), and a networkx lattice.  The tests here

* check the reference against itself (brute force vs networkx vs simple-path
  enumeration, stencils vs numerical integration, the paper's constants);
* compare ``sraf.plan`` with the reference on an exhaustive grid of settings
  on tiny maps, re-evaluating every returned path move by move;
* pin a few hand-worked maps whose answers are derived in the comments.
"""

from __future__ import annotations

import itertools
import math
import zlib

import numpy as np
import pytest

import reference as R
import sraf
from cases import FORMATIONS, Case
from reference import assert_log_close

SQ2 = math.sqrt(2.0)
NEG_INF = float("-inf")


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def ln(x: float) -> float:
    return math.log(x) if x > 0 else NEG_INF



def seed_of(text: str) -> int:
    return zlib.crc32(text.encode())


def make_map(kind: int, seed: int):
    """Tiny maps: 0 plain 4x5, 1 5x5 with exact 0.0 / 1.0, 2 5x5 with
    obstacles, 3 4x5 with obstacles and exact 0.0 / 1.0."""
    rng = np.random.default_rng(seed)
    shape = (4, 5) if kind in (0, 3) else (5, 5)
    harm = rng.uniform(0.0, 0.9, size=shape)
    obst = None
    if kind in (1, 3):
        cells = rng.choice(harm.size, size=4, replace=False)
        harm.flat[cells[:2]] = 0.0
        harm.flat[cells[2:]] = 1.0
    if kind in (2, 3):
        obst = np.zeros(shape, dtype=bool)
        # keep obstacles off the outer rows so that sides stay reachable-ish
        inner = [(r, c) for r in range(1, shape[0] - 1) for c in range(shape[1])]
        pick = rng.choice(len(inner), size=2, replace=False)
        for p in pick:
            obst[inner[p]] = True
    return harm, obst


def norm_layers(d) -> dict:
    return {int(j): tuple((int(a), int(b)) for a, b in offs) for j, offs in d.items()}


def check_plan_against_reference(case: Case):
    """Plan ``case``, compare with brute force, and re-evaluate the returned path."""
    ref = case.brute_force()
    lat = case.lattice()
    if ref is None:
        if not lat.start_poses(case.start):
            with pytest.raises(sraf.SettingsError, match="^start "):
                case.plan()
        elif not lat.goal_poses(case.goal):  # a goal the formation cannot stand on at all
            with pytest.raises(sraf.SettingsError, match="^goal "):
                case.plan()
        else:
            with pytest.raises(sraf.NoPathError):
                case.plan()
        return None
    res = case.plan()
    my_layers = case.layers()
    assert norm_layers(res.layers) == my_layers
    # objective
    assert_log_close(res.log_objective, ref.log_objective, "log_objective")
    assert math.isclose(res.objective, ref.objective, rel_tol=1e-9, abs_tol=0.0), (res.objective, ref.objective)
    # pmm tie-break: the best pts among the optimal-pmm paths
    if case.path == "pmm":
        # (exact ties give lo; a planner resolving float near-ties of the
        # bottleneck differently may land anywhere up to hi)
        got = ln(res.pts_value)
        lo, hi = ref.log_tiebreak_pts, ref.log_tiebreak_pts_loose
        if hi == NEG_INF:
            assert got == NEG_INF, f"tie-break pts: got {got}, want -inf"
        else:
            assert got <= hi + 1e-9 * max(1.0, abs(hi)), f"tie-break pts {got} above the best possible {hi}"
            if lo > NEG_INF:
                assert got >= lo - 1e-9 * max(1.0, abs(lo)), f"tie-break pts: got {got}, want {lo}"
    else:
        assert_log_close(ln(res.pts_value), ln(res.objective), "pts_value == objective for pts")
    # the returned path: starts at a start pose, ends at a goal pose, legal moves
    poses = [tuple(int(x) for x in p) for p in res.poses]
    assert poses[0] in lat.start_poses(case.start), poses[0]
    assert poses[-1] in lat.goal_poses(case.goal), poses[-1]
    ev = case.evaluate(poses)
    assert_log_close(ev.log_objective, res.log_objective, "re-evaluated objective")
    assert_log_close(ev.log_pts, ln(res.pts_value), "re-evaluated pts")
    assert math.isclose(ev.team_survival, res.team_survival, rel_tol=1e-9), (ev.team_survival, res.team_survival)
    assert len(res.robot_survival) == len(case.offsets)
    for i, (a, b) in enumerate(zip(ev.robot_survival, res.robot_survival)):
        assert math.isclose(a, b, rel_tol=1e-9), (i, a, b)
    # each robot's ln survival at each step: poses (discrete) or moves (continuous)
    R.assert_same_step_logs(res.step_log_survival, ev.step_logs, len(case.offsets), tol=1e-9)
    # cells per step, per robot
    assert len(res.cells) == len(poses)
    for p, cells in zip(poses, res.cells):
        assert [tuple(int(x) for x in rc) for rc in cells] == lat.cells(p)
    return ref, res


# ---------------------------------------------------------------------------
# 1. Reference self-checks (no planner)
# ---------------------------------------------------------------------------


class TestReferenceLayers:
    def test_ring_order_radius1(self):
        # clockwise on screen from the top-left corner
        assert R.chebyshev_ring(1) == [(-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1)]

    def test_column_45_is_diagonal(self):
        L = R.layers(R.builtin_offsets("column", 3), 45)
        assert L[1] == ((0, 0), (1, -1), (2, -2))
        assert L[2] == ((0, 0), (0, -1), (0, -2))
        assert sorted(L) == list(range(8))

    def test_diamond_45_keeps_quarter_turns(self):
        L = R.layers(R.builtin_offsets("diamond", 4), 45)
        assert sorted(L) == [0, 2, 4, 6]

    def test_quarter_turn_is_clockwise(self):
        # a robot straight ahead (up, row -1) goes to the right on screen
        assert R.rotate_quarter((-1, 0), 1) == (0, 1)
        assert R.rotate_euclid((-1, 0), 90) == (0, 1)
        assert R.rotate_ring((-1, 0), 2) == (0, 1)
        assert R.rotate_ring((-1, 0), 1) == (-1, 1)

    @pytest.mark.parametrize("seed", range(5))
    def test_two_45_steps_are_a_quarter_turn(self, seed):
        rng = np.random.default_rng(seed)
        offs = [(0, 0)] + [tuple(int(x) for x in rng.integers(-3, 4, size=2)) for _ in range(4)]
        r45, r90 = R.raw_layers(offs, 45), R.raw_layers(offs, 90)
        for j in range(4):
            assert r45[2 * j] == r90[j]
            # and the Euclidean rotation agrees on quarter turns
            assert tuple(R.rotate_euclid(o, 90 * j) for o in offs) == r90[j]

    def test_invalid_base_rejected(self):
        with pytest.raises(ValueError, match="base formation invalid"):
            R.layers(((0, 0), (2, 0)), 0)
        assert R.layers(((0, 0), (2, 0)), 0, sensing_range=2) == {0: ((0, 0), (2, 0))}


def numeric_weights(dr, dc, n=20000):
    """Midpoint-rule integral of each cell's overlap along the segment."""
    t = (np.arange(n) + 0.5) / n
    pr, pc = t * dr, t * dc
    length = math.hypot(dr, dc)
    out = {}
    for R_ in range(min(0, dr) - 1, max(0, dr) + 2):
        for C in range(min(0, dc) - 1, max(0, dc) + 2):
            ov = np.clip(1 - np.abs(pr - R_), 0, None) * np.clip(1 - np.abs(pc - C), 0, None)
            w = ov.mean() * length
            if w > 0:
                out[(R_, C)] = w
    return out


class TestReferenceStencils:
    def test_paper_orthogonal(self):
        for d in [(0, 1), (1, 0), (0, -1), (-1, 0)]:
            w = R.segment_stencil(*d)
            assert set(w) == {(0, 0), d}
            assert w[(0, 0)] == pytest.approx(0.5, abs=1e-15)
            assert w[d] == pytest.approx(0.5, abs=1e-15)

    def test_paper_diagonal(self):
        w = R.segment_stencil(-1, 1)
        assert set(w) == {(0, 0), (-1, 1), (-1, 0), (0, 1)}
        assert w[(0, 0)] == pytest.approx(SQ2 / 3, abs=1e-15)
        assert w[(-1, 1)] == pytest.approx(SQ2 / 3, abs=1e-15)
        assert w[(-1, 0)] == pytest.approx(SQ2 / 6, abs=1e-15)
        assert w[(0, 1)] == pytest.approx(SQ2 / 6, abs=1e-15)
        assert w[(0, 0)] == pytest.approx(0.4714, abs=1e-4)
        assert w[(0, 1)] == pytest.approx(0.2357, abs=1e-4)

    @pytest.mark.parametrize("d", [(0, 2), (2, -2), (2, 1), (-1, 3), (3, -2), (-2, -2), (4, 0), (1, -4)])
    def test_against_numeric_integration(self, d):
        exact = R.segment_stencil(*d)
        num = numeric_weights(*d)
        assert set(exact) == set(num)
        for cell in exact:
            assert exact[cell] == pytest.approx(num[cell], abs=1e-6)
        # overlap areas sum to 1 at every instant: total weight = length
        assert sum(exact.values()) == pytest.approx(math.hypot(*d), abs=1e-12)

    def test_sweep_sets(self):
        assert R.swept_cells((0, 0), (1, 1)) == {(0, 0), (0, 1), (1, 0), (1, 1)}
        assert R.swept_cells((2, 0), (2, 2)) == {(2, 0), (2, 1), (2, 2)}
        # (0,0)->(2,1): crosses the corner regions of (0,1) and (2,0) only briefly
        assert R.swept_cells((0, 0), (2, 1)) == {(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)}
        assert R.swept_cells((3, 3), (3, 3)) == set()

    def test_zero_survivability_is_minus_inf_not_nan(self):
        logs = [[0.0, NEG_INF], [math.log(0.5), 0.0]]
        assert R.segment_log_survival(logs, (0, 0), (0, 1)) == NEG_INF
        assert R.segment_log_survival(logs, (1, 0), (1, 1)) == pytest.approx(0.5 * math.log(0.5))
        assert R.segment_log_survival(logs, (1, 1), (1, 1)) == 0.0


class TestReferenceEvaluate:
    def test_illegal_moves_rejected(self):
        harm = np.full((3, 3), 0.1)
        obst = np.zeros((3, 3), bool)
        obst[0, 0] = True
        L = R.layers(((0, 0),), 0)
        kw = dict(team="tspr", path="pts", model="discrete", connectivity=8)
        # diagonal past the obstacle's corner: swept
        with pytest.raises(AssertionError):
            R.evaluate(harm, obst, L, [(0, 1, 0), (0, 0, 1)], **kw)
        # a jump of two cells
        with pytest.raises(AssertionError):
            R.evaluate(harm, obst, L, [(0, 2, 0), (0, 2, 2)], **kw)
        # diagonal with connectivity 4
        with pytest.raises(AssertionError):
            R.evaluate(harm, obst, L, [(0, 2, 0), (0, 1, 1)], **{**kw, "connectivity": 4})
        # onto the obstacle / off the map
        with pytest.raises(AssertionError):
            R.evaluate(harm, obst, L, [(0, 1, 0), (0, 0, 0)], **kw)
        with pytest.raises(AssertionError):
            R.evaluate(harm, obst, L, [(0, 0, 2), (0, -1, 2)], **kw)
        # a legal one
        ev = R.evaluate(harm, obst, L, [(0, 2, 0), (0, 1, 1), (0, 0, 1)], **kw)
        assert ev.objective == pytest.approx(0.9**3)

    def test_rotation_sweep(self):
        # column 3 at anchor (0,2) (cells (0,2),(1,2),(2,2)) turns a quarter
        # about robot 0 to layer 1 (cells (0,2),(0,1),(0,0)): robot 1 slides
        # (1,2)->(0,1) and robot 2 slides (2,2)->(0,0), across (1,1).
        harm = np.full((3, 3), 0.1)
        L = R.layers(R.builtin_offsets("column", 3), 90)
        kw = dict(team="tspr", path="pts", model="discrete", connectivity=8)
        ok = R.evaluate(harm, None, L, [(0, 0, 2), (1, 0, 2)], **kw)
        assert ok.objective == pytest.approx(0.9**6)
        obst = np.zeros((3, 3), bool)
        obst[1, 1] = True  # on the line from (2,2) to (0,0)
        with pytest.raises(AssertionError):
            R.evaluate(harm, obst, L, [(0, 0, 2), (1, 0, 2)], **kw)

    def test_continuous_values(self):
        harm = np.array([[0.2, 0.5], [0.3, 0.4]])
        L = R.layers(((0, 0),), 0)
        s = 1 - harm
        ev = R.evaluate(harm, None, L, [(0, 1, 0), (0, 0, 1)], team="tspr", path="pts", model="continuous", connectivity=8)
        want = s[1, 0] ** (SQ2 / 3) * s[0, 1] ** (SQ2 / 3) * s[0, 0] ** (SQ2 / 6) * s[1, 1] ** (SQ2 / 6)
        assert ev.objective == pytest.approx(want, rel=1e-12)
        ev0 = R.evaluate(harm, None, L, [(0, 1, 0)], team="tspr", path="pmm", model="continuous", connectivity=8)
        assert ev0.objective == 1.0 and ev0.pts_value == 1.0
        evd = R.evaluate(harm, None, L, [(0, 1, 0)], team="tspr", path="pmm", model="discrete", connectivity=8)
        assert evd.objective == pytest.approx(0.7)


def simple_path_best(lat, start, goal, team, path):
    """Enumerate all simple paths (tiny lattices only)."""
    starts, goals = lat.start_poses(start), set(lat.goal_poses(goal))
    moves = {p: {m.target: R.tsc(m.robot_logs, team) for m in lat.moves[p]} for p in lat.poses}
    best = None

    def rec(p, visited, b, q):
        nonlocal best
        if p in goals:
            lab = (b, q) if path == "pmm" else (q,)
            if best is None or lab > best:
                best = lab
        for t, w in moves[p].items():
            if t not in visited:
                visited.add(t)
                rec(t, visited, min(b, w), q + w)
                visited.remove(t)

    for s in starts:
        v = R._start_label(lat, s, team)
        rec(s, {s}, v, v)
    return best


class TestReferenceSelfConsistency:
    @pytest.mark.parametrize("model", R.MODELS)
    @pytest.mark.parametrize("team", R.TEAMS)
    @pytest.mark.parametrize("path", R.PATHS)
    @pytest.mark.parametrize("seed", range(3))
    def test_brute_force_vs_simple_paths(self, seed, path, team, model):
        rng = np.random.default_rng(seed)
        harm = rng.uniform(0, 0.9, size=(3, 3))
        if seed == 1:
            harm[1, 1] = 1.0
        if seed == 2:
            harm[0, 2] = 0.0
        case = Case(harm, None, ((0, 0),), start="bottom", goal=(0, 1), team=team, path=path, model=model,
                    rotation_step=0, connectivity=8)
        lat = case.lattice()
        bf = R.brute_force_lattice(lat, case.start, case.goal, team, path)
        sp = simple_path_best(lat, case.start, case.goal, team, path)
        assert_log_close(bf.log_objective, sp[0])
        if path == "pmm":
            assert_log_close(bf.log_tiebreak_pts, sp[1])

    CASES = [
        ("column3", 0, 8, "discrete"),
        ("column3", 45, 8, "continuous"),
        ("wedge3", 90, 4, "discrete"),
        ("line3", 45, 4, "continuous"),
        ("L3", 90, 8, "continuous"),
        ("single", 45, 8, "continuous"),
    ]

    @pytest.mark.parametrize("fname,rot,conn,model", CASES, ids=[f"{a}-rot{b}-c{c}-{d}" for a, b, c, d in CASES])
    @pytest.mark.parametrize("seed", range(2))
    def test_brute_force_vs_networkx(self, fname, rot, conn, model, seed):
        rng = np.random.default_rng(100 + seed)
        harm = rng.uniform(0, 0.9, size=(6, 7))
        obst = np.zeros((6, 7), bool)
        obst[2, 3] = obst[3, 1] = True
        if seed:
            harm[4, 4] = 1.0
            harm[1, 2] = 0.0
        offs = FORMATIONS[fname][0]
        for team, path in itertools.product(R.TEAMS, R.PATHS):
            for start, goal in [("bottom", "top"), ("left", "right")]:
                case = Case(harm, obst, offs, start=start, goal=goal, team=team, path=path, model=model,
                            rotation_step=rot, connectivity=conn)
                bf = case.brute_force()
                nxb = case.networkx_best()
                assert (bf is None) == (nxb is None)
                if bf is None:
                    continue
                assert_log_close(bf.log_objective, nxb[0], f"{team}/{path} objective")
                assert_log_close(bf.log_tiebreak_pts, nxb[1], f"{team}/{path} tie-break")

    def test_bellman_ford_agrees_with_dijkstra(self):
        rng = np.random.default_rng(7)
        harm = rng.uniform(0, 0.9, size=(5, 5))
        case = Case.named("column2", harm, start="bottom", goal="top", team="tspr", path="pts", model="continuous",
                          rotation_step=90, connectivity=8)
        a = case.networkx_best()
        b = case.networkx_best(method="bellman-ford")
        assert_log_close(a[0], b[0])

    def test_zero_value_path_is_not_unreachable(self):
        # the only way across is through an s = 0 cell
        harm = np.array([[0.1], [1.0], [0.1]])
        for model in R.MODELS:
            for path in R.PATHS:
                case = Case(harm, None, ((0, 0),), start="bottom", goal="top", team="tspr", path=path, model=model,
                            rotation_step=0, connectivity=8)
                bf = case.brute_force()
                assert bf is not None and bf.objective == 0.0
                assert case.networkx_best()[0] == NEG_INF

    def test_pmm_tiebreak_is_exercised(self):
        # hand map of TestHandWorked.test_pmm_tiebreak on the reference
        harm = np.array([[0.1, 0.4, 0.4], [0.5, 0.5, 0.5], [0.1, 0.4, 0.4]])
        case = Case(harm, None, ((0, 0),), start="bottom", goal="top", team="tspr", path="pmm", model="discrete",
                    rotation_step=0, connectivity=4)
        bf = case.brute_force()
        assert bf.objective == pytest.approx(0.5)
        assert bf.tiebreak_pts == pytest.approx(0.9 * 0.5 * 0.9)
        # another optimal-pmm path with a worse pts exists: the tie-break matters
        assert case.layers() == {0: ((0, 0),)}
        ev = case.evaluate([(0, 2, 1), (0, 1, 1), (0, 0, 1)])
        assert ev.objective == pytest.approx(0.5) and ev.pts_value == pytest.approx(0.6 * 0.5 * 0.6)


# ---------------------------------------------------------------------------
# 2. Exhaustive grid: planner vs brute force on tiny maps
# ---------------------------------------------------------------------------

SG_KINDS = ("side2side", "side2cell", "cell2side", "cell2cell")
OPPOSITE = {"bottom": "top", "top": "bottom", "left": "right", "right": "left"}


def pick_start_goal(kind, lat, rng):
    sides = list(R.SIDES)
    H, W = lat.H, lat.W
    if kind.startswith("side"):
        start = sides[rng.integers(4)]
    else:
        anchors = [(r, c) for (j, r, c) in lat.poses if j == 0]
        if anchors and rng.random() < 0.9:
            start = anchors[rng.integers(len(anchors))]
        else:  # possibly invalid start: must raise ValueError
            start = (int(rng.integers(H)), int(rng.integers(W)))
    if kind == "side2side":
        goal = OPPOSITE[start]
    elif kind.endswith("side"):
        goal = sides[rng.integers(4)]
    else:
        goal = (int(rng.integers(H)), int(rng.integers(W)))
    return start, goal


GRID = list(itertools.product(FORMATIONS, (0, 90, 45), (4, 8), R.MODELS, R.TEAMS, R.PATHS, SG_KINDS, (0, 1)))
GRID_IDS = [f"{f}-rot{r}-c{c}-{m}-{t}-{p}-{sg}-map{i}" for f, r, c, m, t, p, sg, i in GRID]


@pytest.mark.parametrize("fname,rot,conn,model,team,path,sg,rep", GRID, ids=GRID_IDS)
def test_grid_planner_matches_brute_force(fname, rot, conn, model, team, path, sg, rep):
    case_id = f"{fname}-{rot}-{conn}-{sg}" + (f"-{rep}" if rep else "")
    seed = seed_of(case_id)
    # the map depends on formation/rotation/connectivity/start-goal kind, so
    # the team/path/model variants of one case share the map and lattice
    kind = seed % 4
    harm, obst = make_map(kind, seed)
    case = Case.named(fname, harm, obst, team=team, path=path, model=model, rotation_step=rot, connectivity=conn)
    start, goal = pick_start_goal(sg, case.lattice(), np.random.default_rng(seed))
    check_plan_against_reference(case.replace(start=start, goal=goal))


QUANT_CASES = list(itertools.product(("single", "column2", "line3", "wedge3"), (0, 90, 45), R.MODELS))


@pytest.mark.parametrize("fname,rot,model", QUANT_CASES, ids=[f"{f}-rot{r}-{m}" for f, r, m in QUANT_CASES])
def test_pmm_ties_on_quantized_maps(fname, rot, model):
    # harm takes only three values, so many paths share the optimal pmm value
    # and the pts tie-break decides; both teams, sides and cells.
    rng = np.random.default_rng(seed_of(f"quant-{fname}-{rot}"))
    harm = rng.choice([0.1, 0.3, 0.5], size=(5, 5))
    for team in R.TEAMS:
        for start, goal in [("bottom", "top"), ("right", (2, 0))]:
            check_plan_against_reference(Case.named(fname, harm, start=start, goal=goal, team=team, path="pmm",
                                                    model=model, rotation_step=rot, connectivity=8))


# ---------------------------------------------------------------------------
# 3. networkx agreement on bigger random maps
# ---------------------------------------------------------------------------

NX_CASES = [
    ("column3", 0, 8, "discrete", "tspr", "pts"),
    ("column3", 45, 8, "continuous", "tspr", "pts"),
    ("column3", 90, 4, "continuous", "tsvi", "pmm"),
    ("wedge3", 45, 8, "discrete", "tsvi", "pts"),
    ("wedge3", 0, 8, "continuous", "tspr", "pmm"),
    ("line3", 90, 8, "discrete", "tspr", "pmm"),
    ("line3", 45, 4, "continuous", "tsvi", "pts"),
    ("diamond4", 45, 8, "continuous", "tspr", "pts"),
    ("diamond4", 90, 8, "discrete", "tsvi", "pmm"),
    ("L3", 45, 8, "continuous", "tspr", "pmm"),
    ("single", 0, 8, "continuous", "tspr", "pts"),
    ("column2", 45, 8, "discrete", "tspr", "pts"),
]
NX_FORMATIONS = dict(FORMATIONS, diamond4=(R.builtin_offsets("diamond", 4), {"formation": "diamond", "robots": 4}))


@pytest.mark.parametrize("fname,rot,conn,model,team,path", NX_CASES, ids=["-".join(map(str, c)) for c in NX_CASES])
@pytest.mark.parametrize("start,goal", [("bottom", "top"), ("left", "right")])
def test_networkx_agreement(fname, rot, conn, model, team, path, start, goal):
    rng = np.random.default_rng(seed_of(f"nx-{fname}-{rot}-{start}"))
    harm = rng.uniform(0, 0.9, size=(6, 7))
    obst = np.zeros((6, 7), bool)
    obst[2, 0] = obst[3, 6] = True
    case = Case(harm, obst, *NX_FORMATIONS[fname], start=start, goal=goal, team=team, path=path, model=model,
                rotation_step=rot, connectivity=conn)
    want = case.networkx_best()
    assert want is not None
    res = case.plan()
    assert_log_close(res.log_objective, want[0], "objective vs networkx")
    if path == "pmm":
        # exact ties only: the networkx tie-break is on edges >= the optimum
        assert_log_close(ln(res.pts_value), want[1], "tie-break vs networkx", tol=1e-8)
    ev = case.evaluate(res.poses)
    assert_log_close(ev.log_objective, res.log_objective, "re-evaluated")


# ---------------------------------------------------------------------------
# 4. The paper's constants, through the reference and the planner
# ---------------------------------------------------------------------------


class TestPaperConstants:
    def test_orthogonal_step_reference_and_planner(self):
        harm = np.array([[0.3, 0.6]])
        s1, s2 = 0.7, 0.4
        want = s1**0.5 * s2**0.5
        ev = R.evaluate(
            harm, None, {0: ((0, 0),)}, [(0, 0, 0), (0, 0, 1)], team="tspr", path="pts", model="continuous", connectivity=4
        )
        assert ev.objective == pytest.approx(want, rel=1e-12)
        res = sraf.plan(harm, formation=[(0, 0)], start=(0, 0), goal=(0, 1), model="continuous")
        assert res.objective == pytest.approx(want, rel=1e-12)
        assert res.log_objective == pytest.approx(0.5 * math.log(s1) + 0.5 * math.log(s2), rel=1e-12)
        # vertical, moving up (forward)
        res = sraf.plan(harm.T.copy(), formation=[(0, 0)], start=(1, 0), goal=(0, 0), model="continuous")
        assert res.objective == pytest.approx(want, rel=1e-12)

    def test_diagonal_step_planner(self):
        # 2x2 map; robot goes from s1 = (1,0) to s3 = (0,1) across s2 = (0,0), s4 = (1,1).
        # Diagonal: ln = (sqrt2/3)(ln .8 + ln .7) + (sqrt2/6)(2 ln .6) = -0.5141
        # beats two orthogonal steps via (0,0): .5 ln .8 + ln .6 + .5 ln .7 = -0.8007.
        harm = np.array([[0.4, 0.3], [0.2, 0.4]])
        s1, s2, s3, s4 = 0.8, 0.6, 0.7, 0.6
        want = s1 ** (SQ2 / 3) * s2 ** (SQ2 / 6) * s4 ** (SQ2 / 6) * s3 ** (SQ2 / 3)
        res = sraf.plan(harm, formation=[(0, 0)], start=(1, 0), goal=(0, 1), model="continuous", connectivity=8)
        assert res.objective == pytest.approx(want, rel=1e-12)
        assert [tuple(p) for p in res.poses] == [(0, 1, 0), (0, 0, 1)]
        assert res.objective == pytest.approx(s1**0.4714 * s2**0.2357 * s4**0.2357 * s3**0.4714, rel=1e-4)

    def test_diagonal_blocked_by_corner_obstacle(self):
        # obstacle at (0,0): the diagonal (1,0)->(0,1) sweeps it, so the robot must
        # go (1,0)->(1,1)->(0,1); discrete pts = .8 * .6 * .7 (start counted).
        harm = np.array([[0.4, 0.3], [0.2, 0.4]])
        obst = np.array([[True, False], [False, False]])
        for model, want in [("discrete", 0.8 * 0.6 * 0.7), ("continuous", (0.8**0.5 * 0.6**0.5) * (0.6**0.5 * 0.7**0.5))]:
            res = sraf.plan(harm, formation=[(0, 0)], start=(1, 0), goal=(0, 1), model=model, connectivity=8, obstacles=obst)
            assert res.objective == pytest.approx(want, rel=1e-12)
            assert [tuple(p) for p in res.poses] == [(0, 1, 0), (0, 1, 1), (0, 0, 1)]
        obst[1, 1] = True
        with pytest.raises(sraf.NoPathError):
            sraf.plan(harm, formation=[(0, 0)], start=(1, 0), goal=(0, 1), connectivity=8, obstacles=obst)


# ---------------------------------------------------------------------------
# 5. Hand-worked maps
# ---------------------------------------------------------------------------


class TestHandWorked:
    SAFE_COLUMN = np.array([[0.9, 0.1, 0.9], [0.9, 0.1, 0.9], [0.9, 0.1, 0.9]])

    def test_safe_column_discrete(self):
        # Any bottom->top path visits >= 3 poses (one per row), each with s <= 0.9,
        # so pts <= 0.9^3 = 0.729, reached by the middle column.  pmm: 0.9.
        for path, want in [("pts", 0.729), ("pmm", 0.9)]:
            res = sraf.plan(self.SAFE_COLUMN, formation=[(0, 0)], start="bottom", goal="top", path=path)
            assert res.objective == pytest.approx(want, rel=1e-12)
            assert res.pts_value == pytest.approx(0.729, rel=1e-12)
            assert [tuple(p) for p in res.poses] == [(0, 2, 1), (0, 1, 1), (0, 0, 1)]
            assert res.team_survival == pytest.approx(0.729, rel=1e-12)
        b = Case(self.SAFE_COLUMN, None, ((0, 0),), start="bottom", goal="top", team="tspr", path="pts",
                 model="discrete", rotation_step=0, connectivity=8).brute_force()
        assert b.objective == pytest.approx(0.729)

    def test_safe_column_continuous(self):
        # Total stencil weight of a path = its length >= 2 and every ln s <= ln 0.9,
        # so pts <= 0.9^2 = 0.81: two vertical steps up the middle column.
        res = sraf.plan(self.SAFE_COLUMN, formation=[(0, 0)], start="bottom", goal="top", model="continuous")
        assert res.objective == pytest.approx(0.81, rel=1e-12)
        res = sraf.plan(self.SAFE_COLUMN, formation=[(0, 0)], start="bottom", goal="top", model="continuous", path="pmm")
        assert res.objective == pytest.approx(0.9, rel=1e-12)
        assert res.pts_value == pytest.approx(0.81, rel=1e-12)

    def test_column_two_safe_column(self):
        # column of 2 on a 3x3 map with the middle column safe (s = .9) and the
        # rest s = .1: the team crosses in the middle column, robot 0 leading:
        # poses anchor (1,1) then (0,1); discrete tspr pts = (.9*.9) * (.9*.9).
        res = sraf.plan(self.SAFE_COLUMN, formation="column", robots=2, start="bottom", goal="top")
        assert res.objective == pytest.approx(0.9**4, rel=1e-12)
        assert [tuple(p) for p in res.poses] == [(0, 1, 1), (0, 0, 1)]
        # tsvi: min per pose = .9, two poses
        res = sraf.plan(self.SAFE_COLUMN, formation="column", robots=2, start="bottom", goal="top", team="tsvi")
        assert res.objective == pytest.approx(0.81, rel=1e-12)

    def test_pmm_tiebreak(self):
        # s = [[.9 .6 .6] [.5 .5 .5] [.9 .6 .6]], single robot, 4-connected.
        # Every bottom->top path crosses row 1 (s = .5) and no other cell is
        # worse: pmm = .5 for many paths.  Among those, the best pts is the left
        # column: .9 * .5 * .9 = .405 (>= 3 poses, each <= .9, one of them
        # <= .5), not e.g. the middle column (.6 * .5 * .6 = .18).
        harm = np.array([[0.1, 0.4, 0.4], [0.5, 0.5, 0.5], [0.1, 0.4, 0.4]])
        res = sraf.plan(harm, formation=[(0, 0)], start="bottom", goal="top", path="pmm", connectivity=4)
        assert res.objective == pytest.approx(0.5, rel=1e-12)
        assert res.pts_value == pytest.approx(0.405, rel=1e-12)
        assert [tuple(p) for p in res.poses] == [(0, 2, 0), (0, 1, 0), (0, 0, 0)]

    def test_pmm_tiebreak_symmetric_goal_poses(self):
        # s = [[.8 .6 .9] [.5 .3 .2] [.7 .9 .6]], line of 3 (abreast), quarter
        # turns, start 'right', goal (1,0) (robot 0 there, any layer).  Robot 0
        # on (1,0) needs the line vertical: layer 1 (offsets (0,0),(-1,0),(1,0))
        # or layer 3 ((0,0),(1,0),(-1,0)), both on the cells of column 0:
        # TSC .8*.5*.7 = .28, the worst pose of every path, so pmm = .28.
        # Starts are the three rows: .432 (top), .03 (middle), .378 (bottom).
        # Top row -> layer 1 about robot 1 on (0,0): pts .432*.28 = .12096;
        # bottom row -> layer 3 about robot 1 on (2,0): .378*.28 = .10584.
        # Both goal poses hold the same team on the same three cells, so their
        # pmm values are equal and the tie-break must pick .12096.
        harm = np.array([[0.2, 0.4, 0.1], [0.5, 0.7, 0.8], [0.3, 0.1, 0.4]])
        kw = dict(formation="line", robots=3, start="right", goal=(1, 0), rotation_step=90)
        res = sraf.plan(harm, path="pts", **kw)
        assert res.objective == pytest.approx(0.432 * 0.28, rel=1e-12)
        res = sraf.plan(harm, path="pmm", **kw)
        assert res.objective == pytest.approx(0.28, rel=1e-12)
        assert res.pts_value == pytest.approx(0.432 * 0.28, rel=1e-12)
        assert [tuple(p) for p in res.poses] == [(0, 0, 1), (1, 1, 0)]

    # Column of 2 in a 3x3 room: obstacles at (0,2) and the whole row 2.
    #     . . X
    #     . . .
    #     X X X
    # Layer 0 (vertical) fits only at anchors (0,0), (0,1); the right side
    # (column 2) is only reachable horizontally on row 1: layer 1 (offsets
    # (0,0),(0,-1)) anchor (1,2) or layer 3 ((0,0),(0,1)) anchor (1,1).
    # Start 'left' = pose (0,0,0).  Shortest: rotate about robot 1 at (1,0) to
    # layer 1 (robot 0 slides (0,0)->(1,1), sweeping (0,1),(1,0): free) giving
    # (1,1,1), then step right to (1,1,2).  No 2-pose path exists, so discrete
    # tspr pts = .9^(2 robots * 3 poses) = .9^6, tsvi = .9^3.  Continuous:
    # robots travel sqrt2 + 1 (robot 0) and 1 (robot 1) at least (robot 1 must
    # reach (1,1) or (1,2), robot 0 the other, along lattice segments avoiding
    # (0,2)), so pts = .9^(2 + sqrt2).  Without rotations there is no path.
    ROOM_HARM = np.full((3, 3), 0.1)
    ROOM_OBST = np.array([[False, False, True], [False, False, False], [True, True, True]])

    def test_room_rotation_needed(self):
        kw = dict(formation="column", robots=2, start="left", goal="right", obstacles=self.ROOM_OBST)
        res = sraf.plan(self.ROOM_HARM, rotation_step=90, **kw)
        assert res.objective == pytest.approx(0.9**6, rel=1e-12)
        assert len(res.poses) == 3 and tuple(res.poses[0]) == (0, 0, 0)
        res = sraf.plan(self.ROOM_HARM, rotation_step=90, team="tsvi", **kw)
        assert res.objective == pytest.approx(0.9**3, rel=1e-12)
        res = sraf.plan(self.ROOM_HARM, rotation_step=90, model="continuous", **kw)
        assert res.objective == pytest.approx(0.9 ** (2 + SQ2), rel=1e-12)
        assert [tuple(p) for p in res.poses] == [(0, 0, 0), (1, 1, 1), (1, 1, 2)]
        # rigid, the column stands only at anchors (0,0) and (0,1): no pose touches the right side
        with pytest.raises(sraf.SettingsError, match="goal side 'right': the formation fits nowhere"):
            sraf.plan(self.ROOM_HARM, rotation_step=0, **kw)

    def test_room_on_reference(self):
        case = Case.named("column2", self.ROOM_HARM, self.ROOM_OBST, start="left", goal="right", team="tspr",
                          path="pts", model="discrete", rotation_step=90, connectivity=8)
        b = case.brute_force()
        assert b.objective == pytest.approx(0.9**6)
        b = case.replace(model="continuous").brute_force()
        assert b.objective == pytest.approx(0.9 ** (2 + SQ2))
        assert case.replace(rotation_step=0).brute_force() is None

    def test_start_is_goal(self):
        # the start pose already touches the goal side: no move needed.
        harm = np.array([[0.2, 0.3], [0.4, 0.5]])
        res = sraf.plan(harm, formation="column", robots=2, start="left", goal="top")
        # discrete: the start pose is counted: best layer-0 pose is anchor (0,0): .8*.6
        assert res.objective == pytest.approx(0.8 * 0.6, rel=1e-12)
        assert len(res.poses) == 1
        res = sraf.plan(harm, formation="column", robots=2, start="left", goal="top", model="continuous")
        assert res.objective == 1.0 and len(res.poses) == 1


# ---------------------------------------------------------------------------
# 6. Layers vs the planner, spacing / sensing range, errors
# ---------------------------------------------------------------------------


class TestLayersAgainstPlanner:
    MAP = np.full((7, 7), 0.2)

    @pytest.mark.parametrize("name,k", [("column", 3), ("line", 3), ("wedge", 3), ("diamond", 4), ("wedge", 5), ("line", 4)])
    @pytest.mark.parametrize("rot", [0, 90, 45])
    def test_builtin_layers(self, name, k, rot):
        res = sraf.plan(self.MAP, formation=name, robots=k, start=(3, 3), goal="top", rotation_step=rot)
        assert norm_layers(res.layers) == R.layers(R.builtin_offsets(name, k), rot)

    def test_column_45_and_diamond_45(self):
        res = sraf.plan(self.MAP, formation="column", robots=3, start=(2, 3), goal="top", rotation_step=45)
        assert tuple(map(tuple, res.layers[1])) == ((0, 0), (1, -1), (2, -2))
        with pytest.warns(UserWarning, match="rotation layers dropped: 45 deg"):
            res = sraf.plan(self.MAP, formation="diamond", robots=4, start=(2, 3), goal="top", rotation_step=45)
        assert sorted(int(j) for j in res.layers) == [0, 2, 4, 6]

    def test_custom_layers(self):
        offs = [(0, 0), (1, 0), (1, 1), (2, 1)]
        res = sraf.plan(self.MAP, formation=offs, start=(2, 3), goal="top", rotation_step=45)
        assert norm_layers(res.layers) == R.layers(offs, 45)

    def test_spacing_two(self):
        # column with spacing 2: offsets (0,0),(2,0), sensing range defaults to 2
        rng = np.random.default_rng(3)
        harm = rng.uniform(0, 0.9, size=(6, 6))
        offs = R.builtin_offsets("column", 2, spacing=2)
        assert offs == ((0, 0), (2, 0))
        for model, rot in [("discrete", 45), ("continuous", 90), ("continuous", 45)]:
            check_plan_against_reference(Case(harm, None, offs, {"formation": "column", "robots": 2, "spacing": 2},
                                              start="bottom", goal="top", team="tspr", path="pts", model=model,
                                              rotation_step=rot, connectivity=8, sensing_range=2))

    def test_sensing_range_custom(self):
        rng = np.random.default_rng(4)
        harm = rng.uniform(0, 0.9, size=(5, 6))
        offs = ((0, 0), (2, 1))
        with pytest.raises(sraf.FormationError, match="disconnected at sensing range 1"):
            sraf.plan(harm, formation=list(offs), start="bottom", goal="top")
        check_plan_against_reference(Case(harm, None, offs, {"formation": list(offs)}, start="left", goal="right",
                                          team="tsvi", path="pmm", model="continuous", rotation_step=45,
                                          connectivity=8, sensing_range=2))


EUCLID_CASES = [("wedge3", 60), ("column3", 180), ("wedge3", 30), ("L3", 72)]


@pytest.mark.parametrize("fname,rot", EUCLID_CASES, ids=[f"{f}-rot{r}" for f, r in EUCLID_CASES])
@pytest.mark.parametrize("model", R.MODELS)
@pytest.mark.parametrize("path", R.PATHS)
def test_other_rotation_steps(fname, rot, model, path):
    # rotation steps other than 0/90/45: Euclidean rotation, rounded (no
    # exact .5 ties occur for these formations and steps)
    rng = np.random.default_rng(seed_of(f"euclid-{fname}-{rot}"))
    harm = rng.uniform(0, 0.9, size=(5, 5))
    check_plan_against_reference(Case.named(fname, harm, start="bottom", goal="top", team="tspr", path=path,
                                            model=model, rotation_step=rot, connectivity=8))


class TestErrors:
    def test_unreachable_goal(self):
        harm = np.full((3, 3), 0.1)
        obst = np.zeros((3, 3), bool)
        obst[1, :] = True
        with pytest.raises(sraf.NoPathError):
            sraf.plan(harm, formation=[(0, 0)], start="bottom", goal="top", obstacles=obst)
        assert issubclass(sraf.NoPathError, ValueError)
        assert Case(harm, obst, ((0, 0),), start="bottom", goal="top", team="tspr", path="pts", model="discrete",
                    rotation_step=0, connectivity=8).brute_force() is None

    def test_invalid_start_cell(self):
        harm = np.full((3, 3), 0.1)
        # a column of 3 cannot stand with robot 0 on row 1 of a 3-row map
        with pytest.raises(sraf.SettingsError, match=r"start \(1, 1\) is invalid: robot 2 would be at \(3, 1\), off the 3x3"):
            sraf.plan(harm, formation="column", robots=3, start=(1, 1), goal="top")

    def test_zero_survivability_path(self):
        harm = np.array([[0.1], [1.0], [0.1]])
        for model in R.MODELS:
            for path in R.PATHS:
                res = sraf.plan(harm, formation=[(0, 0)], start="bottom", goal="top", model=model, path=path)
                assert res.objective == 0.0 and res.log_objective == NEG_INF
                assert not math.isnan(res.pts_value) and res.pts_value == 0.0
