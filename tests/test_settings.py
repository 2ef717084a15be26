"""The settings layer: every parser, PlanSettings' normalisation and round trips, candidate formations."""

import json
import math
from pathlib import Path

import pytest

from sraf import Formation, PlanSettings, SettingsError, make_formation
from sraf.settings import (
    candidate_formations,
    end_to_json,
    parse_candidates,
    parse_choice,
    parse_connectivity,
    parse_end,
    parse_formation,
    parse_int,
    parse_number,
    parse_path,
    parse_positive,
    parse_rotation_step,
    parse_rotation_steps,
)

LABEL = "run.toml: plan.x"  # a label as a file's field would give it, with spaces and punctuation


def fails(parse, *args, says, **kwargs):
    """``parse`` raises a one-line SettingsError that starts with LABEL and contains ``says``."""
    with pytest.raises(SettingsError) as info:
        parse(LABEL, *args, **kwargs)
    msg = str(info.value)
    assert msg.startswith(LABEL + " ") or msg.startswith(LABEL + ": "), msg
    assert says in msg, msg
    assert "\n" not in msg
    return msg


# ----------------------------------------------------------------------------- scalar parsers


@pytest.mark.parametrize("v, want", [(5, 5), ("5", 5), (" 12 ", 12), (3.0, 3), (-2, -2)])
def test_parse_int_accepts_integers_and_their_strings(v, want):
    got = parse_int(LABEL, v)
    assert got == want and type(got) is int


@pytest.mark.parametrize("v", ["x", "2.5", 2.5, True, None, [1]])
def test_parse_int_rejects_what_is_not_an_integer(v):
    fails(parse_int, v, says=f"must be an integer, got {v!r}")


def test_parse_int_lower_bound():
    assert parse_int(LABEL, 1, lo=1) == 1
    fails(parse_int, 0, lo=1, says="must be at least 1, got 0")
    fails(parse_int, "-3", lo=0, says="must be at least 0, got -3")


@pytest.mark.parametrize("v, want", [(1, 1.0), (2.5, 2.5), (-0.25, -0.25), (0, 0.0)])
def test_parse_number(v, want):
    got = parse_number(LABEL, v)
    assert got == want and type(got) is float


@pytest.mark.parametrize("v", [math.nan, math.inf, -math.inf, "1.0", True, None])
def test_parse_number_rejects_non_finite_and_non_numbers(v):
    fails(parse_number, v, says=f"must be a finite number, got {v!r}")


def test_parse_positive():
    assert parse_positive(LABEL, 0.5) == 0.5
    fails(parse_positive, 0, says="must be positive, got 0")
    fails(parse_positive, -1.5, says="must be positive, got -1.5")
    fails(parse_positive, math.nan, says="must be a finite number")


def test_parse_choice_is_case_insensitive_and_lists_the_options():
    assert parse_choice(LABEL, " TSVI ", ("tspr", "tsvi"), "team criterion") == "tsvi"
    msg = fails(parse_choice, "tsxx", ("tspr", "tsvi"), "team criterion",
                says="team criterion 'tsxx' is unknown; choose one of tspr, tsvi")
    assert msg.startswith(LABEL + ": ")
    fails(parse_choice, 4, ("tspr", "tsvi"), "team criterion", says="team criterion 4 is unknown")
    # a label that is the thing's own name is not repeated
    with pytest.raises(SettingsError) as info:
        parse_choice("model", "fuzzy", ("discrete", "continuous"), "model")
    assert str(info.value) == "model 'fuzzy' is unknown; choose one of discrete, continuous"


def test_parse_path():
    assert parse_path(LABEL, "maps/a.csv") == "maps/a.csv"
    assert parse_path(LABEL, Path("a.csv")) == "a.csv"
    for bad in ("", "   ", None, 3):
        fails(parse_path, bad, says=f"must be a file name, got {bad!r}")


def test_parse_connectivity():
    assert parse_connectivity(LABEL, 4) == 4 and parse_connectivity(LABEL, "8") == 8
    fails(parse_connectivity, 6, says="must be 4, 8 or 16, got 6")
    fails(parse_connectivity, "x", says="must be an integer")


# ----------------------------------------------------------------------------- start / goal


@pytest.mark.parametrize(
    "v, want",
    [("bottom", "bottom"), (" TOP ", "top"), ("Left", "left"), ("right", "right"),
     ("3,4", (3, 4)), (" 0 , 7 ", (0, 7)), ((2, 1), (2, 1)), ([5, 0], (5, 0)), ((1.0, 2.0), (1, 2))],
)
def test_parse_end_normalises_sides_and_cells(v, want):
    got = parse_end(LABEL, v)
    assert got == want
    if isinstance(want, tuple):
        assert type(got) is tuple and all(type(x) is int for x in got)


@pytest.mark.parametrize(
    "v, says",
    [("middle", "'middle' is neither a cell 'R,C' nor a side (bottom, top, left, right)"),
     ("1,2,3", "neither a cell 'R,C'"),
     ("1;2", "neither a cell 'R,C'"),
     ((1,), "(1,) is neither a cell (row, col)"),
     ((1.5, 2), "(1.5, 2) is neither a cell (row, col)"),
     (None, "None is neither a cell"),
     ("-1,2", "cell [-1, 2] has a negative row or column"),
     ((0, -3), "cell [0, -3] has a negative row or column")],
)
def test_parse_end_rejects(v, says):
    fails(parse_end, v, says=says)


def test_parse_end_checks_the_cell_against_the_map_shape():
    assert parse_end(LABEL, (2, 4), (3, 5)) == (2, 4)
    fails(parse_end, (3, 0), (3, 5), says="cell (3, 0) is off the 3x5 map")
    fails(parse_end, "-1,0", (3, 5), says="cell (-1, 0) is off the 3x5 map")
    assert parse_end(LABEL, "top", (3, 5)) == "top"


def test_end_to_json():
    assert end_to_json("left") == "left"
    assert end_to_json((3, 4)) == [3, 4]
    assert json.dumps(end_to_json(parse_end(LABEL, "3,4"))) == "[3, 4]"


# ----------------------------------------------------------------------------- rotation steps


@pytest.mark.parametrize("v, want", [(0, 0), (90, 90), ("45", 45), (120, 120), (360, 0), (1, 1), (180.0, 180)])
def test_parse_rotation_step(v, want):
    assert parse_rotation_step(LABEL, v) == want


@pytest.mark.parametrize("v", [50, -90, 720, 7])
def test_parse_rotation_step_rejects_non_divisors(v):
    fails(parse_rotation_step, v, says=f"{v} does not divide 360; use 0 (rigid), 90, 45")


def test_parse_rotation_steps():
    assert parse_rotation_steps(LABEL, "0,90") == (0, 90)
    assert parse_rotation_steps(LABEL, [90, 45, 90]) == (90, 45)  # repeats dropped, order kept
    assert parse_rotation_steps(LABEL, 45) == (45,)
    assert parse_rotation_steps(LABEL, "0, 360") == (0,)
    fails(parse_rotation_steps, [], says="is an empty list")
    fails(parse_rotation_steps, " , ", says="is an empty list")
    fails(parse_rotation_steps, "0,50", says="50 does not divide 360")


# ----------------------------------------------------------------------------- formations


def test_parse_formation():
    f = make_formation("wedge", robots=5)
    assert parse_formation(LABEL, f) is f
    assert parse_formation(LABEL, " Wedge ") == "wedge"
    assert parse_formation(LABEL, "0,0;1,0;1,1") == ((0, 0), (1, 0), (1, 1))
    assert parse_formation(LABEL, [(2, 2), (3, 2)]) == ((2, 2), (3, 2))  # offsets as given: make_formation re-anchors
    fails(parse_formation, "hexagon", says="formation 'hexagon' is unknown; choose one of column, line, wedge, diamond")
    fails(parse_formation, "0,0;x,1", says="are not of the form 'r,c;r,c;...'")
    fails(parse_formation, [(0, 0, 0)], says="(row, col) pairs")
    fails(parse_formation, [(0, 0.5)], says="must be integers")


def test_parse_candidates():
    f = make_formation("line", robots=4)
    assert parse_candidates(LABEL, "all") == "all"
    assert parse_candidates(LABEL, " ALL ") == "all"
    assert parse_candidates(LABEL, "line, Wedge") == ("line", "wedge")
    assert parse_candidates(LABEL, "0,0;0,1") == (((0, 0), (0, 1)),)
    assert parse_candidates(LABEL, f) == (f,)
    assert parse_candidates(LABEL, [f, "column", [(0, 0), (1, 0)]]) == (f, "column", ((0, 0), (1, 0)))
    fails(parse_candidates, [], says='must be "all" or a non-empty list of formations, got []')
    fails(parse_candidates, 5, says='must be "all" or a non-empty list of formations, got 5')
    fails(parse_candidates, "line,hexagon", says="formation 'hexagon' is unknown")


def test_candidate_formations_is_the_one_expansion_of_all():
    assert candidate_formations("all", 4) == ("column", "line", "wedge", "diamond")
    assert candidate_formations("all", 3) == ("column", "line", "wedge")
    assert candidate_formations(None, 5) == ("column", "line", "wedge")
    assert candidate_formations(None) == ("column", "line", "wedge")  # 3 robots by default: no diamond
    f = make_formation("column", robots=2)
    assert candidate_formations([f, "line"], 4) == (f, "line")


# ----------------------------------------------------------------------------- PlanSettings


def test_defaults():
    s = PlanSettings()
    assert (s.team, s.path, s.model, s.start, s.goal, s.connectivity) == ("tspr", "pts", "discrete", "bottom", "top", 8)
    assert (s.formation.name, s.formation.robots, s.formation.rotation_step) == ("column", 3, 0)
    assert PlanSettings.build() == s


def test_fields_are_normalised():
    s = PlanSettings(formation=make_formation("line"), team="TSVI", path=" PMM", model="Continuous",
                     start="3,4", goal=" Left ", connectivity="4")
    assert (s.team, s.path, s.model, s.start, s.goal, s.connectivity) == ("tsvi", "pmm", "continuous", (3, 4), "left", 4)
    assert PlanSettings(formation=make_formation("line"), start=[1, 2]).start == (1, 2)


@pytest.mark.parametrize(
    "field, value, message",
    [("team", "tsxx", "team criterion 'tsxx' is unknown; choose one of tspr, tsvi"),
     ("path", "ptx", "path criterion 'ptx' is unknown; choose one of pts, pmm"),
     ("model", "fuzzy", "model 'fuzzy' is unknown; choose one of discrete, continuous"),
     ("start", "middle", "start 'middle' is neither a cell"),
     ("goal", (1, -1), "goal cell [1, -1] has a negative row or column"),
     ("connectivity", 6, "connectivity must be 4, 8 or 16, got 6"),
     ("formation", "column", "formation must be a Formation (see make_formation), got 'column'")],
)
def test_bad_fields_are_named(field, value, message):
    with pytest.raises(SettingsError) as info:
        PlanSettings(**{"formation": make_formation("column"), field: value})
    assert str(info.value).startswith(message)


def test_settings_are_frozen():
    s = PlanSettings()
    with pytest.raises(AttributeError):
        s.team = "tsvi"  # type: ignore[misc]


def test_build_from_plan_arguments():
    s = PlanSettings.build("wedge", robots=5, spacing=2, rotation_step=45, path="PMM", start="3,4", team=None)
    assert s.formation.offsets == ((0, 0), (2, -2), (2, 2), (4, -4), (4, 4))
    assert (s.formation.sensing_range, s.formation.rotation_step, len(s.formation.layers)) == (2.0, 45, 8)
    assert (s.path, s.start, s.team) == ("pmm", (3, 4), "tspr")  # None keeps the default
    with pytest.raises(TypeError, match="unknown planner setting\\(s\\): colour"):
        PlanSettings.build("line", colour="red")
    with pytest.raises(SettingsError, match="^formation: formation 'hexagon' is unknown"):
        PlanSettings.build("hexagon")


def test_build_with_a_formation_keeps_its_team():
    f = make_formation("column", robots=5, spacing=2, rotation_step=90)
    s = PlanSettings.build(f, team="tsvi")
    assert s.formation is f
    # only the rotation step may change: the same robots, re-layered
    s45 = PlanSettings.build(f, rotation_step=45)
    assert s45.formation.offsets == f.offsets and s45.formation.spacing == 2
    assert s45.formation.rotation_step == 45 and s45.formation.order == tuple(range(8))


def test_replace_rotation_step_relayers_the_formation():
    s = PlanSettings.build("column", robots=4, spacing=2, model="continuous")
    r = s.replace(rotation_step=90)
    assert r.formation.offsets == s.formation.offsets and r.formation.spacing == 2
    assert r.formation.layers[1] == ((0, 0), (0, -2), (0, -4), (0, -6))
    assert (r.model, r.team) == ("continuous", "tspr") and s.formation.rotation_step == 0  # s is unchanged
    # with a new formation too: the new one is re-layered
    w = s.replace(formation=make_formation("wedge"), rotation_step=90)
    assert w.formation.name == "wedge" and w.formation.order == (0, 1, 2, 3)
    assert s.replace(team="TSVI").team == "tsvi"
    with pytest.raises(SettingsError, match="^team criterion 'x' is unknown"):
        s.replace(team="x")


@pytest.mark.parametrize(
    "settings",
    [
        lambda: PlanSettings.build("wedge", robots=5, spacing=2, rotation_step=45, path="pmm", start=(3, 4)),
        lambda: PlanSettings.build("diamond", rotation_step=90, model="continuous", goal="left", connectivity=4),
        lambda: PlanSettings.build([(1, 1), (2, 1), (2, 2)], rotation_step=90, team="tsvi"),
        lambda: PlanSettings.build("0,0;2,1", sensing_range=2, goal=(0, 3)),
    ],
    ids=["wedge", "diamond", "custom", "custom-range"],
)
def test_to_dict_from_dict_round_trip(settings):
    s = settings()
    d = s.to_dict()
    back = PlanSettings.from_dict(json.loads(json.dumps(d)))  # through JSON, as --json and sweeps store it
    assert back == s
    assert back.formation.layers == s.formation.layers
    assert back.formation.name == s.formation.name
    assert PlanSettings.from_dict(d | {"map": "a.csv", "map_shape": [3, 3]}) == s  # other keys are ignored


def test_to_dict_is_the_json_settings():
    s = PlanSettings.build([(1, 1), (2, 1)], start="2,0", model="continuous")
    assert s.to_dict() == {
        "team": "tspr", "path": "pts", "model": "continuous", "rotation_step": 0, "connectivity": 8,
        "start": [2, 0], "goal": "top", "formation": "custom", "robots": 2, "spacing": 1,
        "sensing_range": 1.0, "offsets": [[0, 0], [1, 0]],
    }


def test_from_dict_defaults_what_is_left_out():
    s = PlanSettings.from_dict({"offsets": [[0, 0], [0, 1]], "spacing": 1, "sensing_range": 1, "rotation_step": 90})
    assert isinstance(s.formation, Formation) and s.formation.name == "custom" and s.formation.order == (0, 1, 2, 3)
    assert (s.team, s.path, s.model, s.start, s.goal) == ("tspr", "pts", "discrete", "bottom", "top")
