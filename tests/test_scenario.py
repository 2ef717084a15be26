"""Scenario files: validation, round trips, building the map, and the examples run through the CLI."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sraf
from sraf import memory
from sraf.cli import main
from sraf.formats.mapfiles import load_map
from sraf.formats.scenario import Scenario, ScenarioError, load_scenario, save_scenario
from sraf.model.formation import DEFAULT_FORMATION
from sraf.search.ranking import solve_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
# named, not globbed: a missing example fails here instead of leaving nothing to test (sweeps: test_experiment)
EXAMPLE_FILES = [EXAMPLES / n for n in ("field.toml", "gap.toml", "paper.toml", "warehouse.toml")]


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.name)
def test_examples_round_trip_through_dict_and_file(path, tmp_path):
    sc = load_scenario(path)
    again = Scenario.from_dict(sc.to_dict(), base_dir=sc.base_dir, source="again")
    assert again == sc
    # saved elsewhere, a relative map file is rewritten relative to the new file
    (tmp_path / "sub").mkdir()
    out = tmp_path / "sub" / "copy.toml"
    save_scenario(sc, out)
    back = load_scenario(out)
    assert back.to_dict(relative_to=".") == sc.to_dict(relative_to=".")
    a, b = sc.threat_map(), back.threat_map()
    assert np.array_equal(a.harm, b.harm)


def test_paper_example_matches_the_library_called_by_hand(capsys):
    assert main(["plan", str(EXAMPLES / "paper.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    res = sraf.plan(sraf.paper_environment(3), "column", robots=3, rotation_step=90, model="continuous",
                    team="tspr", path="pts", start="bottom", goal="top")
    assert out["objective"] == pytest.approx(res.objective, rel=1e-12)
    assert [tuple(p) for p in out["poses"]] == list(res.poses)


def test_gap_example_is_a_choice_over_a_hand_built_map(capsys):
    assert main(["plan", str(EXAMPLES / "gap.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    threats = [sraf.Threat((4, 5), 4.0, "gaussian", 0.9, 0.8), sraf.Threat((8, 13), 3.0, "linear", 1.0, 0.6)]
    obstacles = np.zeros((12, 16), bool)
    obstacles[6, 0:4] = obstacles[6, 6:12] = obstacles[6, 14:16] = True
    harm = sraf.threat_field((12, 16), threats).harm
    ch = sraf.choose(harm, robots=3, rotation_steps=[0, 90], obstacles=obstacles)
    assert out["objective"] == pytest.approx(ch.best.objective, rel=1e-12)
    assert len(out["table"]) == len(ch.table) == 6
    assert {(r["formation"], r["rotation_step"]) for r in out["table"]} == {
        (f, s) for f in ("column", "line", "wedge") for s in (0, 90)}


def test_ros_example_keeps_obstacles_resolution_and_adds_threats(capsys):
    sc = load_scenario(EXAMPLES / "warehouse.toml")
    tmap = sc.threat_map()
    base = load_map(EXAMPLES / "warehouse.yaml")
    assert tmap.resolution == 0.5 and tmap.origin == (-5.0, -4.0)
    assert np.array_equal(tmap.obstacles, base.obstacles) and base.obstacles.any()
    expect = sraf.threat_field(tmap.shape, sc.threats).harm  # base harm is 0 (trinary map)
    assert np.allclose(tmap.harm, expect)
    assert main(["plan", str(EXAMPLES / "warehouse.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    free = ~tmap.obstacles
    assert all(free[r, c] for step in out["cells"] for r, c in step)


def test_field_example_with_custom_offsets_runs(capsys):
    assert main(["plan", str(EXAMPLES / "field.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["formation"]["offsets"] == [[0, 0], [1, 0], [1, 1]]
    assert out["cells"][-1][0] == [0, 6]


def test_flags_override_the_file_and_only_what_was_given(capsys):
    assert main(["plan", str(EXAMPLES / "paper.toml"), "--model", "discrete", "--robots", "2", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)["settings"]
    assert (s["model"], s["robots"], s["rotation_step"], s["map"]) == ("discrete", 2, 90, "paper-env-3")
    # giving the default value explicitly still overrides the file
    assert main(["plan", str(EXAMPLES / "paper.toml"), "--rotation-step", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["rotation_step"] == 0


def test_map_flag_replaces_the_map_table_and_keeps_threats(tmp_path, capsys):
    np.savetxt(tmp_path / "flat.csv", np.full((16, 20), 0.1), delimiter=",")
    sc_path = EXAMPLES / "warehouse.toml"
    assert main(["plan", str(sc_path), "--map", str(tmp_path / "flat.csv"), "--save-scenario",
                 str(tmp_path / "used.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    used = load_scenario(tmp_path / "used.toml")
    assert Path(used.map_file).resolve() == (tmp_path / "flat.csv").resolve()
    assert used.threats == load_scenario(sc_path).threats
    expect = 1 - 0.9 * (1 - sraf.threat_field((16, 20), used.threats).harm)
    res = sraf.plan(expect, "line", robots=2, rotation_step=90)
    assert out["objective"] == pytest.approx(res.objective, rel=1e-9)
    # the saved scenario reproduces the run
    assert main(["plan", str(tmp_path / "used.toml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["objective"] == out["objective"]


def test_formation_flag_switches_between_one_formation_and_a_choice(capsys):
    gap = str(EXAMPLES / "gap.toml")
    assert main(["plan", gap, "--formation", "column", "--rotation-step", "90", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "table" not in out and out["formation"]["name"] == "column"
    assert main(["plan", str(EXAMPLES / "paper.toml"), "--formation", "line,wedge", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(r["formation"] for r in out["table"]) == ["line", "wedge"]


# ----------------------------------------------------------------------------- validation


def test_defaults_and_equivalent_spellings():
    sc = Scenario.from_dict({"map": {"shape": [5, 5]}})
    assert (sc.formation, sc.team, sc.path, sc.model, sc.start, sc.goal, sc.connectivity) == (
        "column", "tspr", "pts", "discrete", "bottom", "top", 8)
    # the unset fields are the library's defaults, formation included
    assert sc.formation == DEFAULT_FORMATION and sc.plan_settings() == sraf.PlanSettings()
    a = Scenario.from_dict({"map": {"shape": [5, 5]}, "plan": {"start": "4,2"}, "formation": {"name": "Line"}})
    b = Scenario.from_dict({"map": {"shape": [5, 5]}, "plan": {"start": [4, 2]}, "formation": {"name": "line"}})
    assert a == b and a.start == (4, 2)


def test_generator_without_seed_or_size_is_the_generators_default():
    m = Scenario.from_dict({"map": {"generator": "paper"}}).threat_map()
    assert np.array_equal(m.harm, sraf.paper_environment().harm)
    m = Scenario.from_dict({"map": {"generator": "paper", "seed": 4, "size": 9}}).threat_map()
    assert np.array_equal(m.harm, sraf.paper_environment(4, size=9).harm)


def test_obstacles_and_threats_build_the_map():
    sc = Scenario.from_dict({"map": {"shape": [4, 6], "obstacles": [[0, 0], [2, 1, 3, 3]]},
                             "threats": [{"position": [0, 5], "range": 1.5, "profile": "step", "p_harm": 0.4}]})
    m = sc.threat_map()
    expect_obs = np.zeros((4, 6), bool)
    expect_obs[0, 0] = True
    expect_obs[2:4, 1:4] = True
    assert np.array_equal(m.obstacles, expect_obs)
    rr, cc = np.mgrid[0:4, 0:6]
    within = np.hypot(rr - 0, cc - 5) <= 1.5
    assert np.allclose(m.harm, np.where(within, 0.4, 0.0))


def test_file_threats_combine_with_the_file_harm(tmp_path):
    np.savetxt(tmp_path / "m.csv", np.full((3, 3), 0.5), delimiter=",")
    (tmp_path / "s.toml").write_text('[map]\nfile = "m.csv"\n[[threats]]\nposition = [1, 1]\nrange = 0.5\n'
                                     'profile = "step"\np_harm = 0.5\n')
    m = load_scenario(tmp_path / "s.toml").threat_map()
    assert m.harm[1, 1] == pytest.approx(0.75) and m.harm[0, 0] == pytest.approx(0.5)


@pytest.mark.parametrize("data, fragment", [
    ({"map": {"shape": [5, 5]}, "colour": 1}, "unknown key 'colour'"),
    ({"map": {"shape": [5, 5], "fil": "x.csv"}}, "[map]: unknown key 'fil'"),
    ({"map": {"shape": [5, 5]}, "criteria": {"teem": "tspr"}}, "[criteria]: unknown key 'teem'"),
    ({"map": {"shape": [5, 5]}, "threats": [{"position": [1, 1], "range": 1, "power": 2}]},
     "threats[0]: unknown key 'power'"),
    ({"map": {"shape": [5, 5]}, "formation": {"robots": "three"}}, "formation.robots must be an integer"),
    ({"map": {"shape": [5, 5]}, "formation": {"robots": True}}, "formation.robots must be an integer"),
    ({"map": {"shape": [5, 5]}, "criteria": {"team": "best"}}, "criteria.team: team criterion 'best' is unknown"),
    ({"map": {"shape": [5, 5]}, "criteria": {"model": 3}}, "criteria.model: model 3 is unknown"),
    ({"map": {"shape": [5, 5]}, "plan": {"start": "middle"}}, "plan.start 'middle' is neither"),
    ({"map": {"shape": [5, 5]}, "plan": {"goal": [1, 2, 3]}}, "plan.goal"),
    ({"map": {"shape": [5, 5]}, "plan": {"connectivity": 6}}, "plan.connectivity must be 4, 8 or 16"),
    ({"map": {"shape": [5, 5]}, "formation": {"rotation_step": 7}}, "formation.rotation_step 7 does not divide 360"),
    ({"map": {"shape": [5, 5]}, "formation": {"name": "diamond", "robots": 3}}, "exactly 4 robots"),
    ({"map": {"shape": [5, 5]}, "formation": {"offsets": [[0, 0], [0, 0]]}}, "formation '0,0;0,0'"),
    ({"map": {"shape": [5, 5]}, "formation": {"name": "column", "offsets": [[0, 0]]}}, "not both"),
    ({"map": {"shape": [5, 5]}, "formation": {"candidates": ["column", "blob"]}}, "formation 'blob' is unknown"),
    ({"map": {"shape": [5, 5], "generator": "paper"}}, "exactly one of file, generator, shape"),
    ({"map": {"generator": "maze"}}, "map generator 'maze' is unknown"),
    ({"map": {"shape": [5, 5], "seed": 3}}, "'seed' and 'size' go with generator"),
    ({"map": {"shape": [0, 5]}}, "map.shape must be [rows, cols]"),
    ({"map": {"shape": [5, 5], "obstacles": [[1, 2, 3]]}}, "map.obstacles[0] must be a cell"),
    ({"map": {"shape": [5, 5]}, "threats": [{"position": [1, 1]}]}, "threats[0] is missing 'range'"),
    ({"map": {"shape": [5, 5]}, "threats": [{"position": [1, 1], "range": 2, "p_harm": 1.5}]},
     "threats[0]: threat p_harm = 1.5 is outside [0, 1]"),
    ({"map": {"shape": [5, 5]}, "threats": [{"position": [1, 1], "range": 2, "profile": "cone"}]},
     "threats[0].profile: threat profile 'cone' is unknown"),
    ({"map": {"shape": [5, 5]}, "threats": {"position": [1, 1]}}, "threats must be a list"),
    ({"map": "m.csv"}, "[map] must be a table"),
    ({"map": {"shape": [5, 5]}, "formation": {"rotation_step": []}}, "formation.rotation_step is an empty list"),
    ({"map": {"shape": [5, 5]}, "formation": {"rotation_step": [0, 7]}}, "formation.rotation_step 7 does not divide"),
    ({"map": {"shape": [5, 5]}, "formation": {"offsets": "1,x"}}, "formation.offsets formation offsets '1,x'"),
    ({"map": {"shape": [5, 5]}, "formation": {"sensing_range": 0}}, "formation.sensing_range must be positive"),
    ({"map": {"shape": [5, 5]}, "formation": {"candidates": [{"name": "line", "colour": 1}]}},
     "formation.candidates[0]: unknown key 'colour'"),
    ({"map": {"shape": [5, 5]}, "formation": {"candidates": [{"robots": 2}]}},
     "formation.candidates[0]: give either 'name' or 'offsets'"),
    ({"map": {"shape": [5, 5]}, "formation": {"candidates": [{"name": "diamond", "robots": 3}]}},
     "formation.candidates[0]: the diamond formation has exactly 4 robots"),
    ({"map": {"shape": [5, 5]}, "formation": {"candidates": ["line", "diamond"], "robots": 3}},
     "formation.candidates 'diamond': the diamond formation has exactly 4 robots"),
])
def test_bad_scenario_fields_name_the_file_and_field(data, fragment):
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(data, source="my.toml")
    msg = str(exc.value)
    assert msg.startswith("my.toml") and fragment in msg and "\n" not in msg


def test_obstacles_off_the_map_are_found_when_the_map_is_built():
    sc = Scenario.from_dict({"map": {"shape": [3, 3], "obstacles": [[5, 5]]}}, source="s.toml")
    with pytest.raises(ScenarioError, match=r"s.toml: map.obstacles\[0\] \[5, 5\] is off the 3x3 map"):
        sc.threat_map()


def test_bad_files(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("[map\nshape = [1, 2]\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: invalid TOML \(.*line 1"):
        load_scenario(tmp_path / "bad.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(tmp_path / "bin.toml")
    (tmp_path / "s.json").write_text("{}")
    with pytest.raises(ScenarioError, match="must end in .toml"):
        load_scenario(tmp_path / "s.json")


def test_updated_validates_with_the_given_labels():
    sc = Scenario.from_dict({"map": {"shape": [5, 5]}})
    with pytest.raises(ScenarioError, match="^--robots must be at least 1, got 0$"):
        sc.updated({"robots": "--robots"}, robots=0)
    assert sc.updated(model="continuous").model == "continuous" and sc.model == "discrete"


# ----------------------------------------------------------------------------- Formation values


def test_a_formation_value_is_saved_as_the_same_team(tmp_path):
    team = sraf.make_formation("column", robots=5, spacing=2, rotation_step=90)
    sc = Scenario.from_dict({"map": {"shape": [14, 6]}}).updated(formation=team)
    assert (sc.robots, sc.spacing, sc.sensing_range, sc.rotation_step) == (5, 2, 2.0, 90)
    save_scenario(sc, tmp_path / "team.toml")
    back = load_scenario(tmp_path / "team.toml")
    assert (back.formation, back.robots, back.spacing, back.rotation_step) == ("column", 5, 2, 90)
    res, choice = solve_scenario(back)
    assert choice is None
    f = res.formation
    assert (f.robots, f.spacing, f.rotation_step, len(f.layers)) == (5, 2, 90, 4)
    assert f.offsets == ((0, 0), (2, 0), (4, 0), (6, 0), (8, 0))
    # planned from the file, it is the plan of the Formation value itself
    direct = sraf.plan(np.zeros((14, 6)), team)
    assert res.poses == direct.poses and res.objective == direct.objective


def test_a_custom_formation_value_is_saved_as_unspaced_offsets(tmp_path):
    team = sraf.make_formation("0,0;1,1", spacing=3, sensing_range=4.5)
    sc = Scenario.from_dict({"map": {"shape": [9, 9]}}).updated(formation=team)
    assert sc.to_dict()["formation"] == {"offsets": [[0, 0], [1, 1]], "spacing": 3, "sensing_range": 4.5,
                                         "rotation_step": 0}
    save_scenario(sc, tmp_path / "l.toml")
    assert load_scenario(tmp_path / "l.toml").plan_settings().formation == team


def test_a_formation_value_refuses_contradicting_team_fields():
    team = sraf.make_formation("line", robots=3)
    with pytest.raises(ScenarioError, match="robots=4 contradicts the Formation given"):
        Scenario.from_dict({"map": {"shape": [5, 5]}}).updated(formation=team, robots=4)
    sc = Scenario.from_dict({"map": {"shape": [5, 5]}}).updated(formation=team, rotation_step=90)
    assert sc.plan_settings().formation == team.with_rotation_step(90)


def test_candidates_may_be_formation_values_offsets_and_tables(tmp_path):
    wide = sraf.make_formation("0,0;1,1", spacing=2)
    sc = Scenario.from_dict({"map": {"shape": [9, 9]}, "formation": {"rotation_step": [0, 90]}}).updated(
        formation=None, candidates=[wide, "line", [[0, 0], [0, 1]]])
    save_scenario(sc, tmp_path / "c.toml")
    back = load_scenario(tmp_path / "c.toml")
    assert back == sc
    got = [(s.formation.offsets, s.formation.spacing, s.formation.rotation_step) for s in back.candidate_settings()]
    assert got == [(((0, 0), (2, 2)), 2, 0), (((0, 0), (2, 2)), 2, 90),
                   (((0, 0), (0, -1), (0, 1)), 1, 0), (((0, 0), (0, -1), (0, 1)), 1, 90),
                   (((0, 0), (0, 1)), 1, 0), (((0, 0), (0, 1)), 1, 90)]
    # a candidate table in a file is its own team
    tab = Scenario.from_dict({"map": {"shape": [9, 9]},
                              "formation": {"candidates": [{"name": "wedge", "robots": 5, "spacing": 2}, "column"]}})
    assert [s.formation.offsets for s in tab.candidate_settings()] == [
        sraf.make_formation("wedge", robots=5, spacing=2).offsets, sraf.make_formation("column").offsets]


def test_team_fields_apply_to_every_named_candidate():
    sc = Scenario.from_dict({"map": {"shape": [8, 8]}, "formation": {
        "candidates": ["line", "column"], "robots": 2, "spacing": 2, "sensing_range": 3.0}})
    assert [s.formation for s in sc.candidate_settings()] == [
        sraf.make_formation(n, robots=2, spacing=2, sensing_range=3.0) for n in ("line", "column")]


# ----------------------------------------------------------------------------- fuzzing

_LEAF = st.one_of(st.none(), st.booleans(), st.integers(-3, 400), st.floats(allow_nan=True), st.text(max_size=6),
                  st.sampled_from(["column", "all", "paper", "bottom", "3,4", "tspr", "pmm", "continuous", "gaussian"]))
_VALUE = st.recursive(_LEAF, lambda inner: st.lists(inner, max_size=4), max_leaves=8)
_TABLE_KEYS = {s: st.sampled_from(list(keys) + ["bogus"]) for s, keys in [
    ("map", ("file", "generator", "seed", "size", "shape", "obstacles")),
    ("formation", ("name", "offsets", "candidates", "robots", "spacing", "sensing_range", "rotation_step")),
    ("criteria", ("team", "path", "model")),
    ("plan", ("start", "goal", "connectivity"))]}
_THREAT = st.dictionaries(st.sampled_from(["position", "range", "profile", "p_exist", "p_harm"]), _VALUE, max_size=5)
_DOC = st.fixed_dictionaries({}, optional={
    **{s: st.one_of(st.dictionaries(k, _VALUE, max_size=4), _VALUE) for s, k in _TABLE_KEYS.items()},
    "threats": st.one_of(st.lists(_THREAT, max_size=2), _VALUE),
    "name": _VALUE})


@settings(max_examples=300, deadline=2000)
@given(doc=_DOC)
def test_fuzz_scenario_dicts_give_a_scenario_or_a_scenario_error(doc):
    try:
        sc = Scenario.from_dict(doc, source="f.toml")
    except ScenarioError as exc:
        assert str(exc).startswith("f.toml") and "\n" not in str(exc)
        return
    assert Scenario.from_dict(sc.to_dict(), source="again") == sc


# ----------------------------------------------------------------------------- hostile files and sizes


def test_hostile_scenario_files_are_one_line_errors(tmp_path):
    from test_io import assert_deep_toml_refused, assert_special_files_refused

    assert_deep_toml_refused(tmp_path, load_scenario, ScenarioError)
    # (/dev/null is refused for its name: a scenario file must end in .toml)
    assert_special_files_refused(tmp_path, load_scenario, ScenarioError, "s.toml", "scenario file", device=False)
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(ScenarioError, match="is a directory, not a scenario file"):
        load_scenario(tmp_path / "d.toml")


@pytest.mark.parametrize("table, label", [
    ({"shape": [100000000, 100000000]}, "map.shape"),
    ({"generator": "paper", "size": 1000000}, "map.size"),
])
def test_a_map_that_cannot_fit_is_refused_before_it_is_built(table, label, monkeypatch):

    with pytest.raises(ScenarioError, match=rf"^s.toml: {label}: the harm grid of a \d+x\d+ map alone needs .*, "
                                            r"but .* of memory is available; use a smaller map$"):
        Scenario.from_dict({"map": table}, source="s.toml")
    # the limit is the machine's: 1000 x 1000 float64 (7.6 MiB) fits 16 MiB, not 4 MiB
    monkeypatch.setattr(memory, "available_memory", lambda: 16 << 20)
    Scenario.from_dict({"map": {"shape": [1000, 1000]}})
    monkeypatch.setattr(memory, "available_memory", lambda: 4 << 20)
    with pytest.raises(ScenarioError, match=r"a 1000x1000 map alone needs 7.6 MiB, but 4.0 MiB of memory"):
        Scenario.from_dict({"map": {"shape": [1000, 1000]}})


def test_map_seeds_are_64_bit():
    top = 2**63 - 1
    assert Scenario.from_dict({"map": {"generator": "paper", "seed": top, "size": 6}}).seed == top
    for bad, fragment in ((2**63, "must be at most 2\\*\\*63 - 1"), (-1, "must be at least 0")):
        with pytest.raises(ScenarioError, match=rf"^s.toml: map.seed {fragment}"):
            Scenario.from_dict({"map": {"generator": "paper", "seed": bad}}, source="s.toml")


MERGED = {"map": {"shape": [10, 9], "obstacles": [[5, 0, 5, 3]]},
          "formation": {"name": "column", "robots": 3},
          "threats": [{"position": [3, 2], "range": 3.0, "profile": "gaussian", "p_harm": 0.7},
                      {"position": [-1, 4], "range": 12.0, "profile": "step", "p_harm": 0.2, "line_of_sight": True},
                      {"position": [6, 7], "range": 2.0, "profile": "linear", "p_harm": 0.5}],
          "plan": {"start": "bottom", "goal": "top"}}


@pytest.mark.parametrize("vulnerability", [None, [1, 1, 1]])
def test_threats_merged_into_the_grid_are_still_reported(vulnerability, tmp_path, capsys):
    """Issue 24: threats combined into the harm grid were dropped from res.threats, --json and pictures (docs/model.md §5.6),
    and a vulnerability of all 1 kept them as sources though the README says they are combined then.

    Now they are combined exactly when the README says (no line of sight, every vulnerability 1), the map lists
    them, every output reports them, the evaluators do not count them twice, and the plan is what it was.
    """
    import matplotlib.pyplot as plt

    from sraf.plot.plans import plot_plan, step_log_survival
    from sraf.search.planner import run_plan

    doc = MERGED | ({} if vulnerability is None else {"vulnerability": vulnerability})
    sc = Scenario.from_dict(doc)
    tmap = sc.threat_map()
    sight, *merged = sorted(sc.threats, key=lambda t: t.line_of_sight, reverse=True)
    assert tmap.threats == (sight,) and set(tmap.merged_threats) == set(merged)  # the README's condition
    plain = Scenario.from_dict(MERGED).threat_map()
    assert np.array_equal(tmap.harm, plain.harm)  # vulnerability 1 is no vulnerability: the same grid
    res, _ = solve_scenario(sc, tmap)
    assert len(res.threats) == 3 and set(res.threats) == set(sc.threats)
    # the plan is the one made on the same grid and sources without the list: only the report changed
    bare = sraf.ThreatMap(tmap.harm, tmap.obstacles, name=tmap.name, threats=tmap.threats)
    again = run_plan(bare, sc.plan_settings())
    assert again.poses == res.poses and again.log_objective == res.log_objective and again.threats == (sight,)
    # the evaluators read each threat once: on the scenario's map (merged ones in the grid) ...
    np.testing.assert_allclose(step_log_survival(res, tmap), res.step_log_survival, rtol=1e-12, atol=0)
    # ... and on the map without the merged threats, where the plan's threats are added as sources
    background = Scenario.from_dict(MERGED | {"threats": []}).threat_map()
    np.testing.assert_allclose(step_log_survival(res, background), res.step_log_survival, rtol=1e-9, atol=1e-12)
    # --json
    path = tmp_path / "s.toml"
    save_scenario(sc, path)
    assert main(["plan", str(path), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(t["position"] for t in out["threats"]) == sorted([float(x) for x in t["position"]]
                                                                   for t in doc["threats"])
    # pictures: every threat centre is drawn
    fig, ax = plt.subplots()
    try:
        plot_plan(res, tmap, ax)
        centres = {(ln.get_ydata()[0], ln.get_xdata()[0]) for ln in ax.lines if ln.get_marker() == "X"}
    finally:
        plt.close(fig)
    assert centres == {tuple(float(x) for x in t["position"]) for t in doc["threats"]}


def test_merged_threats_of_a_patrol_scenario_are_reported():
    """The fixed threats a patrol scenario combines into each step's map are reported too (the guard moves)."""
    sc = load_scenario(EXAMPLES / "patrol.toml")
    tmap = sc.threat_map()
    sniper, = (t for t in sc.threats if isinstance(t, sraf.Threat))  # the other one is a Patrol
    assert all(m.merged_threats == (sniper,) for m in tmap.maps)
    res, _ = solve_scenario(sc, tmap)
    assert res.threats == (sniper,)
