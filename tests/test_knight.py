"""Knight moves (connectivity 16, docs/model.md §5.5): exact sweeps, obstacles, the Euclidean bound, the reference,
and the evaluators following knight and reshape segments."""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference as R
import sraf
from cases import Case
from sraf.evaluate.exposure import exact_exposure, sampled_exposure
from sraf.evaluate.montecarlo import montecarlo_survival
from sraf.model.geometry import segment_stencil, sweep_cells
from sraf.model.lattice import build_lattice
from sraf.model.maps import as_threat_map
from test_optimality import FORMATIONS, check_plan_against_reference, make_map

KNIGHTS = [(a, b) for a in (-2, -1, 1, 2) for b in (-2, -1, 1, 2) if abs(a) != abs(b)]


def _numeric(b, n=40001):
    """Midpoint-rule integral of each cell's overlap with the unit square sliding from (0, 0) to ``b``."""
    b = np.array(b, float)
    length = float(np.hypot(*b))
    t = (np.arange(n) + 0.5) / n
    p = t[:, None] * b[None]
    out = {}
    for r in range(-3, 4):
        for c in range(-3, 4):
            ov = np.clip(1 - abs(p[:, 0] - r), 0, 1) * np.clip(1 - abs(p[:, 1] - c), 0, 1)
            if ov.mean() * length > 1e-9:
                out[(r, c)] = ov.mean() * length
    return out


@pytest.mark.parametrize("b", KNIGHTS)
def test_knight_stencils_are_exact(b):
    got = {(r, c): w for r, c, w in segment_stencil((0, 0), b)}
    exact = R.segment_stencil(*b)  # rational integration, written independently
    assert got.keys() == exact.keys() and len(got) == 6  # the two end cells, the two between, two corners grazed
    for k in got:
        assert got[k] == pytest.approx(exact[k], abs=1e-14)
    num = _numeric(b)
    assert num.keys() == got.keys()
    for k in got:
        assert got[k] == pytest.approx(num[k], abs=1e-6)
    assert sum(got.values()) == pytest.approx(math.sqrt(5), rel=1e-13)  # area 1 times the distance


def test_a_knight_move_sweeping_an_obstacle_is_illegal():
    # (0,0) -> (1,2) slides across (0,1) and (1,1), grazing (1,0) and (0,2): each one blocks it
    assert set(sweep_cells((0, 0), (1, 2))) == {(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)}
    for block in [(0, 1), (1, 1), (1, 0), (0, 2)]:
        obst = np.zeros((2, 3), dtype=bool)
        obst[block] = True
        tmap = as_threat_map(np.full((2, 3), 0.1), obst)
        lat = build_lattice(tmap, sraf.make_formation([(0, 0)]), 16)
        k = next(i for i, m in enumerate(lat.moves) if (m.dr, m.dc) == (1, 2))
        assert not lat.legal(k)[0, 0]
    free = build_lattice(as_threat_map(np.full((2, 3), 0.1)), sraf.make_formation([(0, 0)]), 16)
    assert free.legal(next(i for i, m in enumerate(free.moves) if (m.dr, m.dc) == (1, 2)))[0, 0]
    # so a single robot from (0,0) to (1,2) past an obstacle on (0,1) walks round it, in both models
    obst = np.zeros((2, 3), dtype=bool)
    obst[0, 1] = True
    for model in ("discrete", "continuous"):
        res = sraf.plan(np.full((2, 3), 0.1), [(0, 0)], start=(0, 0), goal=(1, 2), obstacles=obst, connectivity=16,
                        model=model)
        assert res.poses == ((0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 1, 2)) if model == "discrete" else \
            res.poses[1] == (0, 1, 0)


def _grid_length(dr: int, dc: int, connectivity: int) -> float:
    """The shortest path length on the lattice between two cells (R, C) apart, by hand.

    The moves' directions cut the plane into cones; a target inside a cone is reached by an integer combination
    of the cone's two edge moves, which is the shortest: 8-connected, a = R - C straight and C diagonal steps
    (R >= C >= 0); 16-connected, (R - 2C) straight and C knight steps when 2C <= R, else (R - C) knight and
    (2C - R) diagonal steps.
    """
    big, small = sorted((abs(dr), abs(dc)), reverse=True)
    if connectivity == 8:
        return (big - small) + small * math.sqrt(2)
    if 2 * small <= big:
        return (big - 2 * small) + small * math.sqrt(5)
    return (big - small) * math.sqrt(5) + (2 * small - big) * math.sqrt(2)


def test_knight_moves_follow_the_euclidean_distance():
    """On a uniform map a robot's continuous ln S is ln s times the distance it slides (overlaps sum to 1).

    The worst ratio of a lattice path to the straight line is 1/cos(alpha/2) for the widest cone alpha between
    neighbouring move directions: 45 degrees with 8 moves (8.2%), atan(1/2) = 26.6 degrees with 16 (2.8%).
    """
    bound16 = 1 / math.cos(math.atan(0.5) / 2)
    bound8 = 1 / math.cos(math.pi / 8)
    assert 1.027 < bound16 < 1.028 and 1.082 < bound8 < 1.083
    n = 41
    h = 0.01
    lam = -math.log1p(-h)
    harm = np.full((n, n), h)
    worst = {8: 0.0, 16: 0.0}
    for target in [(0, 40), (0, 31), (11, 40), (17, 40), (24, 40), (0, 20), (30, 38), (40 - 9, 38), (21, 36)]:
        dist = math.dist((40, 0), target)
        for conn in (8, 16):
            res = sraf.plan(harm, [(0, 0)], start=(40, 0), goal=target, connectivity=conn, model="continuous")
            length = -res.log_objective / lam
            assert length == pytest.approx(_grid_length(40 - target[0], target[1], conn), rel=1e-9)
            ratio = length / dist
            worst[conn] = max(worst[conn], ratio)
            assert 1 - 1e-12 <= ratio <= (bound16 if conn == 16 else bound8) + 1e-12
    assert worst[16] < 1.028 < 1.08 < worst[8] <= bound8 + 1e-12  # the 22.5-degree target shows the 8-connected gap


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("fid", ["single", "column2", "L3"])
@pytest.mark.parametrize("kind", [0, 2, 3])
def test_connectivity_16_matches_reference(model, fid, kind):
    offs, fkw = FORMATIONS[fid]
    harm, obst = make_map(kind, 1600 + kind)
    for team, path in (("tspr", "pts"), ("tsvi", "pmm"), ("tspr", "pmm")):
        check_plan_against_reference(Case(harm, obst, offs, fkw, start="bottom", goal="top", team=team, path=path,
                                          model=model, rotation_step=90 if fid == "L3" else 0, connectivity=16))


# ---------------------------------------------------------------------------
# the evaluators follow knight and reshape segments
# ---------------------------------------------------------------------------


def _knight_reshape_plan():
    """A 2-robot line crossing a wall through a one-cell gap as a column, corner to corner: knights and reshapes."""
    rng = np.random.default_rng(7)
    harm = 0.05 + rng.uniform(0.0, 0.02, size=(9, 9))
    obst = np.zeros((9, 9), dtype=bool)
    obst[4, :] = True
    obst[4, 3] = False
    res = sraf.plan(harm, "line", robots=2, obstacles=obst, start=(8, 1), goal=(0, 8), connectivity=16,
                    model="continuous", reshape=["column"])
    d = np.abs(np.diff(np.asarray(res.cells), axis=0)).max(axis=2)
    assert len(res.reshape_steps) == 2 and (d == 2).any()  # the plan exercises both
    return harm, obst, res


def test_exposure_follows_knight_and_reshape_segments():
    harm, obst, res = _knight_reshape_plan()
    # the exact path integral is each robot's swept square along its straight segment, per the reference
    logs = [[math.log1p(-x) for x in row] for row in harm]
    want = -sum(R.segment_log_survival(logs, a, b) for s0, s1 in zip(res.cells, res.cells[1:]) for a, b in zip(s0, s1))
    ex = exact_exposure(res, harm)
    assert ex.path_integral == pytest.approx(want, rel=1e-12)
    assert ex.path_integral == pytest.approx(-res.log_team_survival, rel=1e-12)
    # the sampled metric converges to the exact one
    assert sampled_exposure(res, harm, n_time=400, n_points=81).metric == pytest.approx(ex.metric, rel=2e-2)


def test_montecarlo_follows_knight_and_reshape_segments():
    harm, obst, res = _knight_reshape_plan()
    est = montecarlo_survival(res, harm, trials=20_000, seed=3)
    assert est.predicted_team == pytest.approx(res.team_survival, rel=1e-12)
    assert est.team.low <= res.team_survival <= est.team.high


def test_replay_follows_knight_and_reshape_segments():
    pytest.importorskip("irsim")
    from sraf.evaluate.replay import replay

    harm, obst, res = _knight_reshape_plan()
    rep = replay(res, harm, n_time=10, n_points=9)
    assert rep.arrived
    for i, tr in enumerate(rep.trajectories):  # each robot ends on its last planned cell
        assert tr[-1, 1:] == pytest.approx([res.cells[-1][i][1], res.cells[-1][i][0]], abs=0.1)
