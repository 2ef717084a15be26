"""Threat sources with line of sight, shielding and vulnerability (docs/model.md section 5.1).

Checked against ``tests/reference_sight.py`` (exact rational geometry, explicit
lattice, networkx), on hand-worked cases, and on properties of the model.
"""

from __future__ import annotations

import math
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import sraf
from sraf import Threat, ThreatMap
from sraf.errors import MapError, SettingsError
from sraf.model.harm import Harm, pose_exposure
from sraf.model.sight import blocks, visibility

sys.path.insert(0, str(Path(__file__).parent))
import reference as R  # noqa: E402
import reference_sight as RS  # noqa: E402

# ----------------------------------------------------------------------------- geometry


def test_blocks_matches_exact_geometry_on_random_and_tied_segments():
    rng = np.random.default_rng(0)
    n = 0
    for _ in range(4000):
        # integer and half-integer positions make rays through corners and along edges common
        p = tuple(float(x) for x in rng.integers(-6, 12, 2) / 2)
        q = tuple(int(x) for x in rng.integers(0, 6, 2))
        cell = tuple(int(x) for x in rng.integers(-1, 7, 2))
        want = RS.cell_blocks(p, q, cell)
        assert bool(blocks(p[0], p[1], float(q[0]), float(q[1]), cell[0], cell[1])) == want, (p, q, cell)
        n += want
    assert 100 < n < 3900  # both outcomes were exercised


def test_hand_worked_geometry():
    # straight through the middle of a cell blocks
    assert blocks(0.0, 0.0, 0.0, 4.0, 0, 2)
    # through a corner does not: (0, 0) -> (2, 2) passes the corner (0.5, 0.5) of cell (1, 0) and of (0, 1)
    assert not blocks(0.0, 0.0, 2.0, 2.0, 1, 0) and not blocks(0.0, 0.0, 2.0, 2.0, 0, 1)
    # ... but the cell (1, 1) it runs through does
    assert blocks(0.0, 0.0, 2.0, 2.0, 1, 1)
    # along an edge: row 0.5 is the edge between cells (0, c) and (1, c)
    assert not blocks(0.5, -3.0, 0.5, 3.0, 0, 0) and not blocks(0.5, -3.0, 0.5, 3.0, 1, 0)
    # the cell holding the threat never blocks (a sensor on a wall), even on its edge
    assert not blocks(0.0, 0.0, 0.0, 4.0, 0, 0) and not blocks(0.5, 0.0, 0.5, 4.0, 1, 0)


def test_visibility_matches_brute_force_with_obstacles():
    rng = np.random.default_rng(1)
    for trial in range(30):
        h, w = rng.integers(4, 9, 2)
        obs = rng.random((h, w)) < 0.2
        pos = (float(rng.integers(-4, 2 * h + 4)) / 2, float(rng.integers(-4, 2 * w + 4)) / 2)
        t = Threat(pos, float(rng.uniform(2, 9)), "linear", line_of_sight=True)
        (r0, r1, c0, c1), seen = visibility(t, obs, (h, w))
        for r in range(r0, r1):
            for c in range(c0, c1):
                assert seen[r - r0, c - c0] == RS.sees(t, (r, c), obs), (trial, pos, r, c)


def test_no_obstacles_blocks_nothing():
    t = Threat((2.0, 2.0), 3.0, "step", line_of_sight=True)
    _, seen = visibility(t, None, (5, 5))
    assert seen.all()
    _, seen = visibility(t, np.zeros((5, 5), bool), (5, 5))
    assert seen.all()


# ----------------------------------------------------------------------------- hand-worked harm


def test_behind_a_wall_no_harm():
    # threat at (0, 2) sees down column 2; the wall at (2, 1..3) hides rows 3 and 4 from it
    obs = np.zeros((5, 5), bool)
    obs[2, 1:4] = True
    t = Threat((0.0, 2.0), 10.0, "step", 1.0, 0.5, line_of_sight=True)
    hm = Harm.of(ThreatMap(np.zeros((5, 5)), obs, threats=(t,)))
    f = hm.fields(1)[0]
    assert f[1, 2] == pytest.approx(math.log(0.5))
    assert f[3, 2] == 0.0 and f[4, 2] == 0.0
    # the same threat without line of sight reaches behind the wall
    blind = Harm.of(ThreatMap(np.zeros((5, 5)), obs, threats=(Threat((0.0, 2.0), 10.0, "step", 1.0, 0.5),)))
    assert blind.fields(1)[0][4, 2] == pytest.approx(math.log(0.5))


def test_ray_through_a_corner_is_not_blocked():
    # threat at (0, 0), robot at (2, 2): obstacles at (1, 0) and (0, 1) only touch the ray at their corners
    obs = np.zeros((3, 3), bool)
    obs[1, 0] = obs[0, 1] = True
    t = Threat((0.0, 0.0), 5.0, "step", 1.0, 0.25, line_of_sight=True)
    f = Harm.of(ThreatMap(np.zeros((3, 3)), obs, threats=(t,))).fields(1)[0]
    assert f[2, 2] == pytest.approx(math.log(0.75))
    obs[1, 1] = True  # the cell the ray runs through does block
    f = Harm.of(ThreatMap(np.zeros((3, 3)), obs, threats=(t,))).fields(1)[0]
    assert f[2, 2] == 0.0


def test_column_pointing_at_a_threat_with_full_shielding_leaves_only_the_front_robot():
    # threat 2 rows ahead of a 3-robot column on an empty 6x3 map: at sigma = 1 only robot 0 is harmed
    t = Threat((-2.0, 1.0), 20.0, "step", 1.0, 0.5, line_of_sight=True)
    tmap = ThreatMap(np.zeros((6, 3)), threats=(t,))
    cells = [(0, 1), (1, 1), (2, 1)]
    e = pose_exposure(tmap, cells, shielding=1.0)
    assert e.threat_harm[:, 0].tolist() == [0.5, 0.0, 0.0]
    assert set(e.shields) == {(0, 1, 0), (0, 2, 0), (0, 2, 1)}
    assert e.log_survival.tolist() == [math.log(0.5), 0.0, 0.0]
    # sigma = 0.5: robot 1 has one shield (0.25), robot 2 two (0.125)
    e = pose_exposure(tmap, cells, shielding=0.5)
    assert e.threat_harm[:, 0].tolist() == [0.5, 0.25, 0.125]
    # the plan: column straight up column 1 from the bottom; each of its 4 poses harms robot 0 only
    res = sraf.plan(np.zeros((6, 3)), "column", robots=3, start=(3, 1), goal=(0, 1), threats=[t], shielding=1.0)
    assert res.objective == pytest.approx(0.5 ** 4)
    assert res.robot_survival[1:] == (1.0, 1.0)


def test_zero_vulnerability_makes_a_robot_immune():
    harm = np.full((5, 3), 0.3)
    t = Threat((2.0, 1.0), 4.0, "step", 1.0, 0.9, line_of_sight=True)
    res = sraf.plan(harm, "column", robots=2, start=(3, 1), goal=(0, 1), threats=[t], vulnerability=[1.0, 0.0])
    assert res.robot_survival[1] == 1.0
    assert res.robot_survival[0] < 1.0
    # vulnerability 2 doubles the background's harm (0.3 -> 0.6) and caps the threat's at 1
    e = pose_exposure(ThreatMap(harm, threats=(t,)), [(0, 1), (1, 1)], vulnerability=[2.0, 1.0])
    assert e.background.tolist() == pytest.approx([0.6, 0.3])
    assert e.threat_harm[:, 0].tolist() == [1.0, 0.9]
    assert e.log_survival[0] == -math.inf


def test_off_map_and_on_obstacle_threats():
    obs = np.zeros((4, 4), bool)
    obs[0, 0] = True
    on_wall = Threat((0.0, 0.0), 2.0, "step", 1.0, 0.5, line_of_sight=True)  # a sensor on a wall sees out of it
    f = Harm.of(ThreatMap(np.zeros((4, 4)), obs, threats=(on_wall,))).fields(1)[0]
    assert f[0, 1] == pytest.approx(math.log(0.5)) and f[1, 1] == pytest.approx(math.log(0.5))
    off = Threat((-3.0, 1.0), 4.0, "step", 1.0, 0.5, line_of_sight=True)  # reaches in from off the map
    f = Harm.of(ThreatMap(np.zeros((4, 4)), threats=(off,))).fields(1)[0]
    assert f[0, 1] == pytest.approx(math.log(0.5)) and f[2, 1] == 0.0  # (2, 1) is 5 cells away


# ----------------------------------------------------------------------------- reduction to the paper's model


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("path", ["pts", "pmm"])
def test_switched_off_is_todays_planner_exactly(model, path):
    harm = sraf.paper_environment(4, size=12).harm
    a = sraf.plan(harm, "wedge", robots=3, rotation_step=45, model=model, path=path)
    b = sraf.plan(harm, "wedge", robots=3, rotation_step=45, model=model, path=path, threats=[], shielding=0.0,
                  vulnerability=[1, 1, 1])
    assert a.poses == b.poses and a.objective == b.objective and a.log_pts_value == b.log_pts_value
    np.testing.assert_array_equal(a.step_log_survival, b.step_log_survival)
    da, db = a.to_dict(), b.to_dict()
    assert "shielding" not in da["settings"] and "vulnerability" not in da["settings"] and da["threats"] == []
    for d in (da, db):
        d.pop("stats"), d.pop("settings")
    assert da == db


def test_threat_sources_without_sight_equal_the_baked_map():
    threats = [Threat((3.0, 4.0), 3.5, "gaussian", 0.9, 0.7), Threat((7.5, 2.0), 2.5, "linear", 1.0, 0.6)]
    baked = sraf.threat_field((10, 8), threats).harm
    for model in ("discrete", "continuous"):
        a = sraf.plan(baked, "column", robots=2, model=model)
        b = sraf.plan(np.zeros((10, 8)), "column", robots=2, model=model, threats=threats)
        assert b.log_objective == pytest.approx(a.log_objective, rel=1e-12, abs=1e-12)


# ----------------------------------------------------------------------------- against the reference


def _random_case(rng, h, w):
    obs = rng.random((h, w)) < 0.12
    obs[-1, :] = False  # keep the start row open
    bg = np.where(rng.random((h, w)) < 0.5, rng.uniform(0, 0.3, (h, w)), 0.0)
    threats = []
    for _ in range(int(rng.integers(1, 4))):
        pos = (float(rng.integers(-4, 2 * h + 4)) / 2, float(rng.integers(-4, 2 * w + 4)) / 2)
        threats.append(Threat(pos, float(rng.uniform(2.0, 7.0)), str(rng.choice(["step", "linear", "gaussian"])),
                              float(rng.uniform(0.5, 1.0)), float(rng.uniform(0.2, 0.9)),
                              line_of_sight=bool(rng.random() < 0.7)))
    return bg, obs, threats


FORMS = [("column", 2, 0), ("line", 3, 0), ("wedge", 3, 90), ("column", 3, 45)]


@pytest.mark.parametrize("seed", range(24))
def test_optimum_matches_the_reference(seed):
    rng = np.random.default_rng(100 + seed)
    h, w = 7, 6
    bg, obs, threats = _random_case(rng, h, w)
    name, k, step = FORMS[seed % len(FORMS)]
    offsets = R.builtin_offsets(name, k)
    for model in ("discrete", "continuous"):
        for team in ("tspr", "tsvi"):
            for path in ("pts", "pmm"):
                sigma = 0.0 if model == "continuous" else float(rng.choice([0.0, 0.5, 1.0]))
                v = None if rng.random() < 0.3 else [float(x) for x in rng.choice([0.0, 0.5, 1.0, 2.0], k)]
                lat, G = RS.graph(bg, obs, threats, offsets, start="bottom", goal="top", team=team, model=model,
                                  rotation_step=step, connectivity=8, sigma=sigma, v=v)
                want = RS.best(G, path)
                kw = dict(robots=k, rotation_step=step, obstacles=obs, threats=threats, shielding=sigma,
                          vulnerability=v, team=team, path=path, model=model)
                if want is None:
                    with pytest.raises(sraf.NoPathError):
                        sraf.plan(bg, name, **kw)
                    continue
                res = sraf.plan(bg, name, **kw)
                case = (seed, model, team, path, sigma, v)
                assert res.log_objective == pytest.approx(want[0], rel=1e-9, abs=1e-9), case
                # the returned path, re-evaluated by the reference from its poses alone
                got = RS.path_value(bg, obs, threats, lat, res.poses, team=team, path=path, model=model, sigma=sigma,
                                    v=v)
                assert got == pytest.approx(res.log_objective, rel=1e-9, abs=1e-9), case
                if path == "pmm":
                    assert res.log_pts_value == pytest.approx(want[1], rel=1e-9, abs=1e-9), case


def test_step_logs_match_the_reference_per_robot():
    rng = np.random.default_rng(7)
    bg, obs, threats = _random_case(rng, 7, 7)
    for sigma in (0.0, 0.5, 1.0):
        v = [1.0, 2.0, 0.5]
        res = sraf.plan(bg, "wedge", robots=3, rotation_step=45, obstacles=obs, threats=threats, shielding=sigma,
                        vulnerability=v)
        want = [[RS.robot_log(bg, obs, threats, list(step), i, sigma, v) for i in range(3)] for step in res.cells]
        R.assert_same_step_logs(res.step_log_survival, want, 3, tol=1e-9)


# ----------------------------------------------------------------------------- properties


@pytest.mark.parametrize("seed", range(6))
def test_more_shielding_never_lowers_the_optimum(seed):
    rng = np.random.default_rng(300 + seed)
    bg, obs, threats = _random_case(rng, 8, 8)
    threats = [Threat(t.position, t.range, t.profile, t.p_exist, t.p_harm, line_of_sight=True) for t in threats]
    last = -math.inf
    for sigma in (0.0, 0.25, 0.5, 0.75, 1.0):
        try:
            res = sraf.plan(bg, "wedge", robots=3, rotation_step=45, obstacles=obs, threats=threats, shielding=sigma)
        except sraf.NoPathError:
            return
        assert res.log_objective >= last - 1e-12
        last = res.log_objective


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("kw, msg", [
    (dict(shielding=1.5), "shielding must be in [0, 1]"),
    (dict(shielding=-0.1), "shielding must be in [0, 1]"),
    (dict(shielding=float("nan")), "shielding must be a finite number"),
    (dict(vulnerability=[1, 1]), "vulnerability has 2 values for 3 robots"),
    (dict(vulnerability=[1, -1, 1]), "vulnerability must be finite numbers >= 0"),
    (dict(vulnerability=[1, float("nan"), 1]), "vulnerability must be finite numbers >= 0"),
    (dict(shielding=0.5, model="continuous"), "shielding 0.5 with the continuous model"),
])
def test_bad_settings_are_one_line_errors(kw, msg):
    with pytest.raises(SettingsError) as err:
        sraf.plan(np.zeros((5, 5)), "column", robots=3, **kw)
    assert msg in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("rng_value", [0.0, -2.0, float("nan"), float("inf")])
def test_threat_with_a_non_positive_range_is_refused(rng_value):
    with pytest.raises(MapError, match="threat range must be a positive number"):
        Threat((1.0, 1.0), rng_value)


def test_fraction_reference_is_exact_at_corners():
    # the reference itself: a corner touch is not a pass through, whatever the rounding of floats would say
    assert not RS.through_interior((Fraction(0), Fraction(0)), (2, 2), (1, 0))
    assert RS.through_interior((0, 0), (2, 2), (1, 1))


# ----------------------------------------------------------------------------- memory, before any work


def test_budget_counts_robot_fields_and_threat_tables():
    from sraf import budget

    base = sraf.PlanSettings.build("wedge", robots=3, model="continuous")
    uneven = base.replace(vulnerability=(1.0, 2.0, 0.5))
    plain, fields = budget.estimate((300, 300), base), budget.estimate((300, 300), uneven)
    # three distinct vulnerabilities: two more padded ln s fields and two more rings of each displacement's
    # rows in the weights' compiled gather (a band of at most 256 columns)
    from sraf.model.lattice import lattice_size

    f = base.formation
    size = lattice_size(tuple(f.layers[j] for j in f.order), 8)
    p = size.pad
    one = (300 + 4 * p) * (300 + 4 * p) * 8 + 2 * 300 * 300 * 8 + size.displacements * (2 * p + 1) * (256 + 2 * p) * 8
    assert fields.parts["weights"] - plain.parts["weights"] == 2 * one
    threats = [Threat((150.0, 150.0), 100.0, line_of_sight=True)] * 3
    shielded = sraf.PlanSettings.build("wedge", robots=3, shielding=1.0)
    a = budget.estimate((300, 300), shielded)
    b = budget.estimate((300, 300), shielded, threats=threats)
    # three threat boxes of 201 x 201 cells (harm, sight and the per-cell table entries) and the table's index
    assert b.parts["weights"] - a.parts["weights"] == 3 * 201 * 201 * (8 + 1 + 24) + 300 * 300 * 8
    with pytest.raises(sraf.ResourceError, match="the plan needs"):
        budget.check((300, 300), shielded, threats=threats, available=a.bytes)


def test_continuous_step_logs_sweep_each_robots_own_field():
    rng = np.random.default_rng(8)
    bg, obs, threats = _random_case(rng, 7, 7)
    v = [1.0, 2.0, 0.5]
    res = sraf.plan(bg, "wedge", robots=3, rotation_step=45, obstacles=obs, threats=threats, vulnerability=v,
                    model="continuous")
    want = [RS.move_logs(bg, obs, threats, list(a), list(b), model="continuous", sigma=0.0, v=v)
            for a, b in zip(res.cells, res.cells[1:])]
    R.assert_same_step_logs(res.step_log_survival, want, 3, tol=1e-9)
    assert len(set(map(tuple, np.round(res.step_log_survival, 9).T.tolist()))) > 1  # the robots' fields differ
