"""Planner behaviour: API, errors, hand-worked cases and symmetry properties.

Optimality against brute force and networkx is in test_optimality.py.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reference as R
import sraf
from sraf import FormationError, NoPathError, SettingsError


def recompute_from_cells(harm, cells, model):
    """Team and robot log survival from the cells alone, by the reference model (not sraf's stencils)."""
    rows = R.step_log_survival(harm, cells, model)
    per_robot = [math.fsum(r[i] for r in rows) if all(r[i] > -math.inf for r in rows) else -math.inf
                 for i in range(len(cells[0]))]
    team = -math.inf if -math.inf in per_robot else math.fsum(per_robot)
    return team, per_robot


def test_hand_worked_safe_column():
    # 4x3, middle column is safe (harm 0.1), sides are dangerous; a 2-robot column from (2,1)
    # walks up the middle: 3 poses x 2 robots, all on harm 0.1 cells.
    harm = np.full((4, 3), 0.6)
    harm[:, 1] = 0.1
    res = sraf.plan(harm, "column", robots=2, start=(2, 1), goal=(0, 1))
    assert [p[1:] for p in res.poses] == [(2, 1), (1, 1), (0, 1)]
    assert res.objective == pytest.approx(0.9**6)
    res_c = sraf.plan(harm, "column", robots=2, start=(2, 1), goal=(0, 1), model="continuous")
    # two unit moves, each robot s^0.5 s^0.5 = 0.9 per move
    assert res_c.objective == pytest.approx(0.9**4)


def test_diagonal_weights_are_the_papers():
    harm = np.array([[0.2, 0.5], [0.3, 0.4]])
    s = 1 - harm
    res = sraf.plan(harm, [(0, 0)], start=(1, 0), goal=(0, 1), model="continuous")
    assert res.steps == 1
    expected = s[1, 0] ** (math.sqrt(2) / 3) * s[0, 0] ** (math.sqrt(2) / 6) * s[1, 1] ** (math.sqrt(2) / 6) \
        * s[0, 1] ** (math.sqrt(2) / 3)
    assert res.objective == pytest.approx(expected, rel=1e-12)


def test_pmm_breaks_ties_by_pts():
    # Every path's weakest cell is the 0.5 in the bottom row, so all bottom-to-top paths tie on pmm;
    # the tie-break must still pick the best product: column 0 (all 0.99) over column 2 (0.7s).
    harm = np.array([[0.01, 0.3, 0.3], [0.01, 0.3, 0.3], [0.5, 0.5, 0.5]])
    res = sraf.plan(harm, [(0, 0)], start="bottom", goal="top", path="pmm", connectivity=4)
    assert res.objective == pytest.approx(0.5)
    assert res.pts_value == pytest.approx(0.5 * 0.99 * 0.99)
    assert [p[2] for p in res.poses] == [0, 0, 0]


def test_obstacles_block_diagonal_sweeps():
    harm = np.zeros((2, 2))
    obstacles = np.array([[True, False], [False, True]])
    with pytest.raises(NoPathError, match="unreachable"):
        sraf.plan(harm, [(0, 0)], start=(1, 0), goal=(0, 1), obstacles=obstacles)
    # one obstacle corner is enough to block the diagonal in both models
    obstacles = np.array([[True, False], [False, False]])
    for model in ("discrete", "continuous"):
        res = sraf.plan(harm, [(0, 0)], start=(1, 0), goal=(0, 1), obstacles=obstacles, model=model)
        assert res.poses == ((0, 1, 0), (0, 1, 1), (0, 0, 1))


def test_certain_harm_is_a_path_of_value_zero_not_nan():
    harm = np.ones((3, 2))
    for model in ("discrete", "continuous"):
        for path in ("pts", "pmm"):
            res = sraf.plan(harm, [(0, 0)], model=model, path=path)
            assert res.objective == 0.0 and res.log_objective == -math.inf
            assert not any(math.isnan(x) for x in (res.team_survival, *res.robot_survival))


def test_long_paths_keep_a_finite_log_objective():
    harm = np.full((900, 1), 0.6)
    res = sraf.plan(harm, [(0, 0)], start="bottom", goal="top", connectivity=4)
    assert res.objective == 0.0  # underflows
    assert res.log_objective == pytest.approx(900 * math.log(0.4))


def test_zero_move_path_has_value_one_in_continuous_model():
    harm = np.full((3, 3), 0.5)
    res = sraf.plan(harm, "column", robots=3, start=(0, 1), goal=(0, 1), model="continuous")
    assert res.steps == 0 and res.objective == 1.0
    res = sraf.plan(harm, "column", robots=3, start=(0, 1), goal=(0, 1), model="discrete")
    assert res.objective == pytest.approx(0.125)


def test_result_is_frozen_and_deterministic():
    harm = sraf.paper_environment(2)
    a = sraf.plan(harm, "wedge", robots=3, rotation_step=90, model="continuous")
    b = sraf.plan(harm, "wedge", robots=3, rotation_step=90, model="continuous")
    assert a.poses == b.poses and a.objective == b.objective
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.objective = 1.0  # type: ignore[misc]
    d = a.to_dict()
    assert {"objective", "poses", "cells", "team_survival", "robot_survival"} <= d.keys()


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"start": (9, 9)}, SettingsError, "start cell (9, 9) is off the 4x5 map"),
        ({"goal": (-1, 0)}, SettingsError, "goal cell (-1, 0) is off the 4x5 map"),
        ({"start": (0, 0)}, SettingsError, "start (0, 0) is invalid: robot 1 would be at (0, -1), off the 4x5 map"),
        ({"start": "middle"}, SettingsError, "start 'middle' is neither a cell"),
        ({"team": "tsxx"}, SettingsError, "team criterion 'tsxx' is unknown; choose one of tspr, tsvi"),
        ({"path": "ptx"}, SettingsError, "path criterion 'ptx' is unknown; choose one of pts, pmm"),
        ({"model": "fuzzy"}, SettingsError, "model 'fuzzy' is unknown; choose one of discrete, continuous"),
        ({"connectivity": 6}, SettingsError, "connectivity must be 4, 8 or 16, got 6"),
        ({"rotation_step": 50}, FormationError, "rotation step 50 does not divide 360"),
    ],
)
def test_bad_settings_say_what_to_fix(kwargs, error, message):
    with pytest.raises(error) as info:
        sraf.plan(np.zeros((4, 5)), "line", robots=3, **kwargs)
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_start_on_obstacle_and_unreachable_goal_are_named():
    harm = np.zeros((4, 4))
    obs = np.zeros((4, 4), bool)
    obs[3, 2] = True
    with pytest.raises(SettingsError, match="obstacle at \\(3, 2\\)"):
        sraf.plan(harm, [(0, 0)], start=(3, 2), obstacles=obs)
    obs[1, :] = True  # a wall
    with pytest.raises(NoPathError):
        sraf.plan(harm, [(0, 0)], start=(3, 0), goal="top", obstacles=obs)


def test_formation_choice_returns_best_and_full_table():
    harm = sraf.paper_environment(4)
    ch = sraf.choose(harm, robots=4, rotation_steps=[0, 90], model="continuous")
    objectives = [row.objective for row in ch.table]
    assert len(ch.table) == 8
    assert objectives == sorted(objectives, reverse=True)
    assert ch.best.objective == max(objectives)
    for row in ch.table:
        direct = sraf.plan(harm, row.formation, robots=4, rotation_step=row.rotation_step, model="continuous")
        assert direct.objective == pytest.approx(row.objective, rel=1e-12)


# -- properties -----------------------------------------------------------------------------------

SIDE_ROT = {"bottom": "left", "left": "top", "top": "right", "right": "bottom"}
SIDE_MIRROR = {"bottom": "bottom", "top": "top", "left": "right", "right": "left"}
FORMS = [((0, 0),), ((0, 0), (1, 0)), ((0, 0), (1, 0), (1, 1)), ((0, 0), (1, -1), (1, 1)), ((0, 0), (0, 1), (0, 2))]


@st.composite
def scenarios(draw):
    h = draw(st.integers(3, 6))
    w = draw(st.integers(3, 6))
    harm = draw(st.lists(st.sampled_from([0.0, 0.05, 0.2, 0.5, 0.8, 1.0]), min_size=h * w, max_size=h * w))
    return dict(
        harm=np.array(harm).reshape(h, w),
        formation=draw(st.sampled_from(FORMS)),
        start=draw(st.sampled_from(list(SIDE_ROT))),
        goal=draw(st.sampled_from(list(SIDE_ROT))),
        team=draw(st.sampled_from(["tspr", "tsvi"])),
        path=draw(st.sampled_from(["pts", "pmm"])),
        model=draw(st.sampled_from(["discrete", "continuous"])),
        rotation_step=draw(st.sampled_from([0, 90, 45])),
        connectivity=draw(st.sampled_from([4, 8])),
    )


def _plan_or_none(**kw):
    try:
        return sraf.plan(**kw)
    except NoPathError:
        return None
    except SettingsError as exc:  # formation fits nowhere along a side
        assert "fits nowhere" in str(exc)
        return None


def _same(a, b):
    assert (a is None) == (b is None)
    if a is not None:
        assert a.log_objective == pytest.approx(b.log_objective, rel=1e-9, abs=1e-12)
        if a.settings.path == "pmm":
            assert a.log_pts_value == pytest.approx(b.log_pts_value, rel=1e-9, abs=1e-12)


prop = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@prop
@given(scenarios())
def test_rotating_map_and_formation_together_keeps_the_objective(sc):
    base = _plan_or_none(**sc)
    rot = dict(sc, harm=np.rot90(sc["harm"], k=-1), formation=tuple((dc, -dr) for dr, dc in sc["formation"]),
               start=SIDE_ROT[sc["start"]], goal=SIDE_ROT[sc["goal"]])
    _same(base, _plan_or_none(**rot))


@prop
@given(scenarios())
def test_mirroring_map_and_formation_together_keeps_the_objective(sc):
    base = _plan_or_none(**sc)
    mir = dict(sc, harm=sc["harm"][:, ::-1], formation=tuple((dr, -dc) for dr, dc in sc["formation"]),
               start=SIDE_MIRROR[sc["start"]], goal=SIDE_MIRROR[sc["goal"]])
    _same(base, _plan_or_none(**mir))


@prop
@given(scenarios())
def test_allowing_rotations_never_lowers_the_objective(sc):
    rigid = _plan_or_none(**dict(sc, rotation_step=0))
    rotating = _plan_or_none(**dict(sc, rotation_step=90))
    if rigid is not None:
        assert rotating is not None
        assert rotating.log_objective >= rigid.log_objective - 1e-12


@prop
@given(scenarios())
def test_team_survival_is_the_product_recomputed_from_cells(sc):
    res = _plan_or_none(**sc)
    if res is None:
        return
    team, per_robot = recompute_from_cells(sc["harm"], res.cells, sc["model"])
    assert res.log_team_survival == pytest.approx(team, rel=1e-9, abs=1e-12)
    assert len(res.robot_survival) == len(per_robot)
    for got, want in zip(res.robot_survival, per_robot):
        assert got == pytest.approx(math.exp(want), rel=1e-9, abs=1e-300)
    if sc["team"] == "tspr" and sc["path"] == "pts":
        assert res.log_objective == pytest.approx(team, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("path", ["pts", "pmm"])
def test_equally_safe_paths_prefer_the_least_travel(model, path):
    # Every path across a harm-free region is equally safe; without the tie-break the search
    # returns whichever it settles first (417 moves here instead of 59).
    res = sraf.plan(np.zeros((60, 60)), [(0, 0)], start=(59, 0), goal=(0, 59), model=model, path=path)
    assert res.objective == 1.0 and res.steps == 59
    harm = np.zeros((60, 60))
    harm[55:, :] = 0.2  # a harmful band first: the tie-break must survive a nonzero cost
    res = sraf.plan(harm, "wedge", robots=3, rotation_step=90, start="bottom", goal="top", model=model, path=path)
    assert res.steps == 58  # the wedge is 2 rows deep: anchor row 58 (robots on the bottom edge) to row 0
    # a zigzag of diagonal moves takes as many moves as going straight, but is longer
    res = sraf.plan(np.zeros((12, 7)), "column", robots=3, start=(9, 3), goal=(0, 3), model=model, path=path)
    assert [(b[1] - a[1], b[2] - a[2]) for a, b in zip(res.poses, res.poses[1:])] == [(-1, 0)] * 9
