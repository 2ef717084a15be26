"""``sraf compare``: every candidate planned once, ranked best first, each row re-checked against ``sraf.plan``."""

from __future__ import annotations

import io
import itertools
import json
import math

import numpy as np
import pytest
from PIL import Image

import sraf
from sraf.cli import main
from sraf.search.ranking import candidates, compare


@pytest.fixture(scope="module")
def harm():
    rng = np.random.default_rng(7)
    h = rng.uniform(0.0, 0.6, size=(7, 6))
    h[:, 2] = 0.02  # a cheap column that suits a column formation
    return h


@pytest.fixture
def mapfile(tmp_path, harm):
    p = tmp_path / "m.csv"
    np.savetxt(p, harm, delimiter=",")
    return p


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def log_of(row, key):
    v = row[key]
    return -math.inf if v == "-inf" else v


def test_default_candidates_every_builtin_rigid_and_rotating(capsys, mapfile, harm):
    out = run_json(capsys, ["compare", "--map", str(mapfile), "--json"])
    rows = out["table"]
    assert out["sort"] == "objective"
    combos = {(r["formation"], r["rotation_step"]) for r in rows}
    assert combos == set(itertools.product(["column", "line", "wedge"], [0, 90]))
    assert len(rows) == 6
    ok = [r for r in rows if r["error"] is None]
    logs = [log_of(r, "log_objective") for r in ok]
    assert logs == sorted(logs, reverse=True)
    # each row is what sraf.plan says for that candidate
    for r in ok:
        res = sraf.plan(harm, r["formation"], robots=3, rotation_step=r["rotation_step"])
        assert r["objective"] == pytest.approx(res.objective, rel=1e-12)
        assert r["team_survival"] == pytest.approx(res.team_survival, rel=1e-12)
        assert r["expected_survivors"] == pytest.approx(res.expected_survivors, rel=1e-12)
        assert r["steps"] == res.steps
    best = out  # the best plan's keys at the top (the shape of plan --json)
    assert best["objective"] == pytest.approx(ok[0]["objective"])
    assert best["formation"]["name"] == ok[0]["formation"]


def test_criteria_lists_cover_the_product_and_rank_by_team_survival(capsys, mapfile, harm):
    out = run_json(capsys, ["compare", "--map", str(mapfile), "--formation", "column,wedge", "--robots", "2",
                            "--rotation-steps", "0", "--teams", "tspr,tsvi", "--paths", "pts,pmm",
                            "--models", "discrete,continuous", "--json"])
    rows = out["table"]
    assert out["sort"] == "team_survival"  # objectives of different criteria are not comparable
    assert len(rows) == 2 * 2 * 2 * 2
    assert {(r["formation"], r["team"], r["path"], r["model"]) for r in rows} == set(
        itertools.product(["column", "wedge"], ["tspr", "tsvi"], ["pts", "pmm"], ["discrete", "continuous"]))
    surv = [log_of(r, "log_team_survival") for r in rows]
    assert surv == sorted(surv, reverse=True)
    r = rows[-1]
    res = sraf.plan(harm, r["formation"], robots=2, team=r["team"], path=r["path"], model=r["model"])
    assert r["objective"] == pytest.approx(res.objective, rel=1e-12)


def test_explicit_sort_and_single_value_flags(capsys, mapfile):
    out = run_json(capsys, ["compare", "--map", str(mapfile), "--robots", "2", "--rotation-step", "0",
                            "--team", "tsvi", "--sort", "expected_survivors", "--json"])
    rows = out["table"]
    assert {r["rotation_step"] for r in rows} == {0} and {r["team"] for r in rows} == {"tsvi"}
    exp = [r["expected_survivors"] for r in rows]
    assert exp == sorted(exp, reverse=True)


def test_candidate_that_cannot_plan_is_an_error_row_last(capsys, tmp_path):
    harm = np.full((6, 3), 0.1)
    p = tmp_path / "narrow.csv"
    np.savetxt(p, harm, delimiter=",")
    # a 5-robot line is 5 cells wide: it fits nowhere on a 3-column map
    out = run_json(capsys, ["compare", "--map", str(p), "--formation", "line,column", "--robots", "5",
                            "--rotation-steps", "0", "--json"])
    rows = out["table"]
    assert [r["formation"] for r in rows] == ["column", "line"]
    assert rows[0]["error"] is None and rows[1]["error"] and rows[1]["steps"] is None


def test_text_table_best_first(capsys, mapfile):
    assert main(["compare", "--map", str(mapfile), "--formation", "column,line", "--rotation-steps", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("2 candidate(s), best first by objective")
    assert "objective" in lines[1] and "team surv" in lines[1] and "survivors" in lines[1] and "steps" in lines[1]
    first, second = lines[2].split(), lines[3].split()
    assert first[0] == "1" and second[0] == "2"
    assert float(first[6]) >= float(second[6])


def test_plot_of_the_best_plans(tmp_path, capsys, mapfile):
    out = tmp_path / "cmp.png"
    assert main(["compare", "--map", str(mapfile), "--formation", "column,line", "--rotation-steps", "0",
                 "--plot", str(out), "--plot-top", "2"]) == 0
    with open(out, "rb") as fh:
        img = Image.open(io.BytesIO(fh.read()))
    assert img.format == "PNG"
    assert img.width > 1.5 * img.height  # two panels side by side


def test_compare_plans_api_ties_keep_the_order_named():
    harm = np.zeros((5, 5))
    cmp = compare(harm, candidates(sraf.PlanSettings(), ["line", "column", "wedge"], robots=2, rotation_steps=[0]))
    # every plan survives with certainty; ties go to the shorter path, then the order named
    assert all(r.objective == 1.0 for r in cmp.rows)
    steps = [r.steps for r in cmp.rows]
    assert steps == sorted(steps)
    same = [r.formation for r in cmp.rows if r.steps == steps[0]]
    assert same == [f for f in ["line", "column", "wedge"] if f in same]
    assert cmp.best is cmp.results[0]


@pytest.mark.parametrize("flags, needle", [
    (["--teams", "tspr,xx"], "'xx' is unknown"),
    (["--paths", "pts,"], None),
    (["--paths", ","], "is empty"),
    (["--models", "analog"], "'analog' is unknown"),
    (["--rotation-steps", "0,abc"], "'abc' is not a whole number"),
    (["--rotation-steps", "0,7"], "--rotation-steps 7 does not divide 360"),
    (["--paths", "pts,widest"], "--paths: path criterion 'widest' is unknown"),
    (["--team", "tspr", "--teams", "tsvi"], "not both"),
    (["--formation", "colum"], "colum"),
    (["--plot", "x.bmp"], ".bmp"),
    (["--plot-top", "0"], "at least 1"),
    (["--sort", "fastest"], "fastest"),
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, mapfile, flags, needle):
    code = main(["compare", "--map", str(mapfile), "--formation", "column", "--rotation-steps", "0", *flags]
                if flags[0] != "--formation" else ["compare", "--map", str(mapfile), *flags])
    err = capsys.readouterr().err
    if needle is None:  # a trailing comma is harmless
        assert code == 0
        return
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("flags, needle", [(["--teams", "nope"], "nope"), (["--rotation-steps", "90,7"], "7"),
                                           (["--formation", "line,diamond", "--robots", "3"], "diamond")])
def test_bad_flags_are_reported_before_the_map_is_read(capsys, tmp_path, flags, needle):
    assert main(["compare", "--map", str(tmp_path / "missing.csv"), *flags]) == 2
    err = capsys.readouterr().err
    assert needle in err and "missing.csv" not in err


def test_a_warning_shared_by_many_candidates_is_printed_once(capsys, mapfile):
    # the diamond at 45 degrees drops its four diagonal layers, once per criteria combination
    assert main(["compare", "--map", str(mapfile), "--formation", "diamond", "--robots", "4",
                 "--rotation-steps", "45", "--teams", "tspr,tsvi", "--models", "discrete,continuous"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["sraf: warning: rotation layers dropped: 45 deg (its control graph is disconnected at sensing "
                   "range 1); 135 deg (its control graph is disconnected at sensing range 1); 225 deg (its control "
                   "graph is disconnected at sensing range 1); 315 deg (its control graph is disconnected at sensing "
                   "range 1)"]


def test_no_candidate_has_a_path(capsys, tmp_path):
    harm = np.full((4, 2), 0.1)
    p = tmp_path / "tiny.csv"
    np.savetxt(p, harm, delimiter=",")
    assert main(["compare", "--map", str(p), "--formation", "line", "--robots", "3", "--rotation-steps", "0"]) == 2
    assert "no candidate has a path" in capsys.readouterr().err


def test_scenario_file_supplies_map_and_defaults(capsys, tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('[map]\nshape = [6, 5]\nobstacles = [[3, 0, 3, 1]]\n'
                  '[[threats]]\nposition = [2, 3]\nrange = 2.0\np_harm = 0.7\n'
                  '[formation]\nname = "wedge"\nrobots = 2\nrotation_step = 90\n'
                  '[criteria]\nmodel = "continuous"\n')
    out = run_json(capsys, ["compare", str(sc), "--json"])
    rows = out["table"]
    # the file's formation is not a restriction: compare tries every built-in, with the file's rotation and model
    assert {(r["formation"], r["rotation_step"], r["model"]) for r in rows} == {
        (f, 90, "continuous") for f in ("column", "line", "wedge")}
    assert out["settings"]["map_shape"] == [6, 5]
    # flags override the file
    out = run_json(capsys, ["compare", str(sc), "--formation", "column", "--models", "discrete,continuous", "--json"])
    assert {(r["formation"], r["model"]) for r in out["table"]} == {("column", "discrete"), ("column", "continuous")}


def test_no_map_is_a_usage_error(capsys):
    assert main(["compare"]) == 2
    assert "no map" in capsys.readouterr().err


def test_one_flag_per_setting_takes_a_comma_list(capsys, mapfile):
    """``--team tspr,tsvi`` is the flag (as in sraf plan); the plural spellings are hidden aliases of it."""
    singular = run_json(capsys, ["compare", "--map", str(mapfile), "--formation", "column,wedge", "--robots", "2",
                                 "--rotation-step", "0,90", "--team", "tspr,tsvi", "--path", "pts,pmm",
                                 "--model", "discrete,continuous", "--json"])
    plural = run_json(capsys, ["compare", "--map", str(mapfile), "--formation", "column,wedge", "--robots", "2",
                               "--rotation-steps", "0,90", "--teams", "tspr,tsvi", "--paths", "pts,pmm",
                               "--models", "discrete,continuous", "--json"])
    assert singular["table"] == plural["table"] and len(singular["table"]) == 2 * 2 * 2 * 2 * 2
    assert singular["poses"] == plural["poses"]
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    text = capsys.readouterr().out
    assert "--rotation-step " in text and "--team " in text
    assert not any(f in text for f in ("--rotation-steps", "--teams", "--paths", "--models"))


def test_a_bad_rotation_step_in_a_list_exits_2_as_in_plan(capsys, mapfile):
    for command in ("compare", "plan"):
        assert main([command, "--map", str(mapfile), "--rotation-step", "0,7"]) == 2
        err = capsys.readouterr().err
        assert "--rotation-step 7 does not divide 360" in err and err.count("\n") == 1
