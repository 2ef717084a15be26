import json

import numpy as np
import pytest

import reference as R
import sraf
from sraf import Formation, FormationError, make_formation
from sraf.model.formation import builtin_offsets, rotation_layers


def test_builtins_match_design():
    assert builtin_offsets("column", 4) == ((0, 0), (1, 0), (2, 0), (3, 0))
    assert builtin_offsets("line", 5) == ((0, 0), (0, -1), (0, 1), (0, -2), (0, 2))
    assert builtin_offsets("wedge", 4) == ((0, 0), (1, -1), (1, 1), (2, -2))
    assert builtin_offsets("diamond", 4) == ((0, 0), (1, -1), (1, 1), (2, 0))


def test_spacing_multiplies_offsets_and_sets_sensing_range():
    f = make_formation("wedge", robots=3, spacing=2)
    assert f.offsets == ((0, 0), (2, -2), (2, 2))
    assert f.sensing_range == 2


@pytest.mark.parametrize(
    "spec, kwargs, fragment",
    [
        ("diamond", {"robots": 3}, "exactly 4"),
        ("0,0;5,5", {}, "disconnected"),
        ("0,0;0,0", {}, "share a cell"),
        ("hexagon", {}, "unknown"),
        ("0,0;x,1", {}, "r,c"),
        ("column", {"rotation_step": 7}, "does not divide 360"),
        ("column", {"rotation_step": -90}, "does not divide 360"),
        ("column", {"robots": 0}, "at least 1"),
        ("column", {"spacing": 0}, "spacing"),
        ("wedge", {"robots": 3, "spacing": 2, "sensing_range": 1}, "disconnected"),
    ],
)
def test_invalid_formations_are_rejected(spec, kwargs, fragment):
    with pytest.raises(FormationError) as info:
        make_formation(spec, **kwargs)
    assert fragment in str(info.value)


def test_quarter_turns_are_clockwise_on_screen():
    f = make_formation("column", robots=3, rotation_step=90)
    # robot 1 starts below the anchor (row +1); clockwise on screen: below -> left -> above -> right
    assert [f.layers[j][1] for j in range(4)] == [(1, 0), (0, -1), (-1, 0), (0, 1)]


def test_45_degree_layers_walk_the_chebyshev_ring():
    f = make_formation("column", robots=3, rotation_step=45)
    assert f.order == tuple(range(8))
    assert f.layers[1] == ((0, 0), (1, -1), (2, -2))
    for j in range(8):  # two 45-degree steps are exactly a quarter turn
        assert f.layers[(j + 2) % 8] == tuple((dc, -dr) for dr, dc in f.layers[j])


def test_diamond_at_45_keeps_only_quarter_turns_and_warns():
    with pytest.warns(UserWarning, match="dropped"):
        layers = rotation_layers(builtin_offsets("diamond", 4), 45, 1)
    assert sorted(layers) == [0, 2, 4, 6]


def test_other_divisors_rotate_and_round():
    f = make_formation("line", robots=3, rotation_step=180)
    assert f.layers[1] == ((0, 0), (0, 1), (0, -1))
    # (1, 0) turned 120 and 240 degrees clockwise on screen is (-0.5, -0.87) and (-0.5, 0.87): rounded away from 0
    f = make_formation("column", robots=2, rotation_step=120)
    assert f.layers == {0: ((0, 0), (1, 0)), 1: ((0, 0), (-1, -1)), 2: ((0, 0), (-1, 1))}
    assert f.layers == R.layers(((0, 0), (1, 0)), 120)


def test_custom_offsets_are_reanchored_and_round_trip():
    f = make_formation("1,1;2,1;2,2")
    assert f.offsets == ((0, 0), (1, 0), (1, 1))
    g = make_formation(f.to_dict()["offsets"])
    assert g.offsets == f.offsets


# -- Formations are first-class values: planned as they are, kept through results and choices ------


@pytest.fixture(scope="module")
def harm():
    return np.random.default_rng(11).uniform(0.0, 0.6, size=(12, 12))


def test_a_formation_value_is_planned_with_its_own_team(harm):
    f = make_formation("column", robots=5, spacing=2, rotation_step=90)
    res = sraf.plan(harm, f)
    assert res.formation is f
    assert res.formation.offsets == ((0, 0), (2, 0), (4, 0), (6, 0), (8, 0))
    assert len(res.layers) == 4 and res.settings.formation.rotation_step == 90
    assert (res.settings.formation.robots, res.settings.formation.spacing, res.settings.formation.sensing_range) == (5, 2, 2.0)
    assert len(res.robot_survival) == 5
    # the robots stand 2 cells apart, in the pose's own layer (layer 1 of a column points left)
    for (j, r, c), cells in zip(res.poses, res.cells):
        assert cells == tuple((r + dr, c + dc) for dr, dc in f.layers[j])
    assert res.cells[0] == tuple((res.poses[0][1] + 2 * i, res.poses[0][2]) for i in range(5))
    # the same as asking by name
    named = sraf.plan(harm, "column", robots=5, spacing=2, rotation_step=90)
    assert named.poses == res.poses and named.log_objective == res.log_objective


def test_replanning_a_results_formation_gives_the_same_plan(harm):
    res = sraf.plan(harm, "wedge", robots=5, spacing=2, rotation_step=45, model="continuous", start=(3, 6))
    again = sraf.plan(harm, res.formation, model="continuous", start=(3, 6))
    assert again.formation == res.formation and again.formation.robots == 5
    assert again.poses == res.poses and again.cells == res.cells
    assert again.log_objective == res.log_objective and again.settings == res.settings
    # and from the JSON of the result
    back = Formation.from_dict(json.loads(json.dumps(res.to_dict()["formation"])))
    assert back == res.formation
    assert sraf.plan(harm, back, model="continuous", start=(3, 6)).poses == res.poses


@pytest.mark.parametrize(
    "kwargs, says",
    [({"robots": 3}, "robots=3 contradicts the Formation given (robots 5)"),
     ({"spacing": 1}, "spacing=1 contradicts the Formation given (spacing 2)"),
     ({"sensing_range": 3}, "sensing_range=3 contradicts the Formation given (sensing_range 2.0)")],
)
def test_contradicting_a_formation_value_is_an_error(harm, kwargs, says):
    f = make_formation("column", robots=5, spacing=2)
    with pytest.raises(FormationError) as info:
        make_formation(f, **kwargs)
    assert str(info.value).startswith(says)
    with pytest.raises(FormationError, match=says.split(" (")[0]):
        sraf.plan(harm, f, **kwargs)
    # agreeing with it is not
    assert make_formation(f, robots=5, spacing=2, sensing_range=2) is f


def test_with_rotation_step_keeps_the_team():
    f = make_formation("line", robots=4, spacing=2)
    g = f.with_rotation_step(90)
    assert (g.name, g.offsets, g.spacing, g.sensing_range) == (f.name, f.offsets, f.spacing, f.sensing_range)
    assert g.layers[1] == ((0, 0), (-2, 0), (2, 0), (-4, 0))
    assert f.with_rotation_step(0) is f and make_formation(g, rotation_step=0) == f
    with pytest.raises(FormationError, match="rotation step 50 does not divide 360"):
        f.with_rotation_step(50)


def test_formation_dict_round_trip():
    for f in (make_formation("diamond", rotation_step=45), make_formation("0,0;2,1", sensing_range=2, rotation_step=90),
              make_formation("wedge", robots=4, spacing=3)):
        d = f.to_dict()
        assert Formation.from_dict(json.loads(json.dumps(d))) == f
    with pytest.raises(FormationError, match="must start with the anchor"):
        Formation.from_dict({"offsets": [[1, 0], [0, 0]]})
    with pytest.raises(FormationError, match="incomplete or malformed"):
        Formation.from_dict({"spacing": 1})


def test_choose_keeps_a_formation_values_team(harm):
    f = make_formation("column", robots=5, spacing=2)
    ch = sraf.choose(harm, [f, "line"], robots=3, rotation_steps=[0, 90])
    teams = sorted((row.formation, row.robots, row.rotation_step) for row in ch.table)
    assert teams == [("column", 5, 0), ("column", 5, 90), ("line", 3, 0), ("line", 3, 90)]
    for row in ch.table:  # each row is the plan of its own team
        if row.formation == "column":
            direct = sraf.plan(harm, f, rotation_step=row.rotation_step)
        else:
            direct = sraf.plan(harm, "line", robots=3, rotation_step=row.rotation_step)
        assert row.log_objective == direct.log_objective
    best = ch.best.formation
    assert (best.robots, best.spacing) == ((5, 2) if ch.table[0].formation == "column" else (3, 1))
