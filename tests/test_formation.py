import pytest

from sraf import FormationError, make_formation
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
    f = make_formation("column", robots=2, rotation_step=120)
    assert f.order[0] == 0 and all(len(set(lay)) == 2 for lay in f.layers.values())


def test_custom_offsets_are_reanchored_and_round_trip():
    f = make_formation("1,1;2,1;2,2")
    assert f.offsets == ((0, 0), (1, 0), (1, 1))
    g = make_formation(f.to_dict()["offsets"])
    assert g.offsets == f.offsets
