"""CLI habits (issue 24 item 11): no flag abbreviations, "did you mean", a wrote-line per output file,
one JSON shape for ``plan --formation all`` and ``compare``, a size hint when a formation fits
nowhere, ``--workers`` capped at the cores."""

import argparse
import json

import numpy as np
import pytest

import sraf
from sraf.cli import build_parser, main


@pytest.fixture
def map_csv(tmp_path):
    path = tmp_path / "m.csv"
    np.savetxt(path, sraf.paper_environment(2).harm[:9, :7], delimiter=",")
    return path


def _parsers(parser):
    """The parser and every subcommand's parser under it."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


def test_no_parser_takes_abbreviations():
    parsers = list(_parsers(build_parser()))
    assert len(parsers) > 8  # sraf and each of its commands
    assert [p.prog for p in parsers if p.allow_abbrev] == []


def test_a_prefix_of_a_flag_is_not_that_flag(map_csv, capsys):
    # argparse's default took --robot 5 as --robots 5 and planned 5 robots
    assert main(["plan", "--map", str(map_csv), "--robot", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "unrecognized arguments: --robot" in err and "(did you mean --robots?)" in err
    assert main(["plan", "--map", str(map_csv), "--robots", "5", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["robot_survival"]) == 5


@pytest.mark.parametrize("argv, hint", [
    (["plan", "--map", "{m}", "--formaton", "line"], "(did you mean --formation?)"),
    (["plan", "--map", "{m}", "--rotation-stepp=90"], "(did you mean --rotation-step?)"),
    (["compare", "--map", "{m}", "--sortt", "objective"], "(did you mean --sort?)"),
    (["demo", "--seeds", "3"], "(did you mean --seed?)"),
    (["plna", "--map", "{m}"], "(did you mean plan?)"),
    (["compare", "--map", "{m}", "--sort", "objectiv"], "(did you mean objective?)"),
])
def test_a_mistyped_flag_or_choice_gets_a_did_you_mean(argv, hint, map_csv, capsys):
    assert main([a.replace("{m}", str(map_csv)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sraf: error: ") and hint in err


def test_no_hint_when_nothing_is_close(map_csv, capsys):
    assert main(["plan", "--map", str(map_csv), "--zzzz"]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --zzzz" in err and "did you mean" not in err


def test_every_output_file_is_said_on_stderr(map_csv, tmp_path, capsys):
    png, html, toml = tmp_path / "p.png", tmp_path / "p.html", tmp_path / "s.toml"
    assert main(["plan", "--map", str(map_csv), "--plot", str(png), "--html", str(html),
                 "--save-scenario", str(toml), "-q"]) == 0
    captured = capsys.readouterr()
    said = [line for line in captured.err.splitlines() if line.startswith("wrote ")]
    assert said == [f"wrote {png}", f"wrote {html}", f"wrote {toml}"]
    assert png.is_file() and html.is_file() and toml.is_file()
    assert "wrote" not in captured.out  # stdout keeps the plan only
    fig = tmp_path / "c.png"
    assert main(["compare", "--map", str(map_csv), "--formation", "column,line", "--plot", str(fig), "-q"]) == 0
    assert f"wrote {fig}" in capsys.readouterr().err.splitlines() and fig.is_file()
    demo = tmp_path / "d.png"
    assert main(["demo", "--plot", str(demo), "-q"]) == 0
    assert f"wrote {demo}" in capsys.readouterr().err.splitlines() and demo.is_file()


def test_view_and_reproduce_say_their_files_on_stderr(map_csv, tmp_path, capsys):
    res = tmp_path / "r.json"
    assert main(["plan", "--map", str(map_csv), "--json", "-q"]) == 0
    res.write_text(capsys.readouterr().out)
    page = tmp_path / "v.html"
    assert main(["view", str(res), "--map", str(map_csv), "-o", str(page)]) == 0
    captured = capsys.readouterr()
    assert f"wrote {page}" in captured.err.splitlines() and "wrote" not in captured.out and page.is_file()
    out = tmp_path / "quick"
    assert main(["reproduce", "--out", str(out), "--runs", "2", "--no-sim", "--robustness-seeds", "1"]) == 0
    captured = capsys.readouterr()
    said = [line for line in captured.err.splitlines() if line.startswith("wrote ")]
    assert f"wrote {out / 'report.md'}" in said and all((out / line[len(f"wrote {out}/"):]).exists() for line in said)
    assert "wrote" not in captured.out  # stdout keeps the table


def test_a_failed_plan_says_it_wrote_nothing(tmp_path, capsys):
    path = tmp_path / "wall.csv"
    harm = np.full((6, 5), 0.1)
    np.savetxt(path, harm, delimiter=",")
    obstacles = tmp_path / "s.toml"
    obstacles.write_text(f'[map]\nfile = "{path}"\nobstacles = [[3, 0, 3, 4]]\n')
    assert main(["plan", str(obstacles), "--plot", str(tmp_path / "p.png")]) == 2
    assert "wrote" not in capsys.readouterr().err and not (tmp_path / "p.png").exists()


def test_plan_s_docstring_names_every_connectivity():
    doc = sraf.plan.__doc__
    assert "connectivity : {4, 8, 16}" in doc


def test_plan_formation_all_and_compare_print_one_json_shape(map_csv, capsys):
    assert main(["plan", "--map", str(map_csv), "--formation", "all", "--json"]) == 0
    planned = json.loads(capsys.readouterr().out)
    assert main(["compare", "--map", str(map_csv), "--json"]) == 0
    compared = json.loads(capsys.readouterr().out)
    assert set(planned) == set(compared)
    # docs/model.md §3's keys at the top, the ranking beside them
    assert {"objective", "poses", "cells", "team_survival", "robot_survival", "sort", "table"} <= set(planned)
    assert planned["sort"] == compared["sort"] == "objective"
    assert planned["table"] == compared["table"]
    assert planned["poses"] == compared["poses"] and planned["objective"] == compared["table"][0]["objective"]
    # a single formation keeps the plain plan object
    assert main(["plan", "--map", str(map_csv), "--json"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert "table" not in single and "sort" not in single and set(single) == set(planned) - {"sort", "table"}


def test_compare_s_sort_is_in_the_json(map_csv, capsys):
    assert main(["compare", "--map", str(map_csv), "--team", "tspr,tsvi", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sort"] == "team_survival"
    assert out["objective"] == out["table"][0]["objective"]


@pytest.mark.parametrize("argv, hint", [
    (["--formation", "column", "--robots", "5"], "it is 5 rows x 1 col; the map is 4x20"),
    (["--formation", "line", "--robots", "5", "--start", "left", "--goal", "right"],
     "it is 1 row x 5 cols; the map is 20x4"),
])
def test_fits_nowhere_says_the_sizes(argv, hint, tmp_path, capsys):
    shape = {"4x20": (4, 20), "20x4": (20, 4)}[hint.rsplit(" ", 1)[1]]
    path = tmp_path / "m.csv"
    np.savetxt(path, np.full(shape, 0.1), delimiter=",")
    assert main(["plan", "--map", str(path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fits nowhere along that edge" in err and hint in err


def test_a_goal_side_with_no_place_says_the_sizes(tmp_path, capsys):
    path = tmp_path / "m.csv"
    np.savetxt(path, np.full((6, 5), 0.1), delimiter=",")
    sc = tmp_path / "s.toml"
    sc.write_text(f'[map]\nfile = "{path}"\nobstacles = [[0, 0, 0, 4]]\n')  # the top row is a wall
    assert main(["plan", str(sc), "--formation", "column", "--robots", "3", "--goal", "top"]) == 2
    hint = "goal side 'top': the formation fits nowhere along that edge: its layer 0 is 3 rows x 1 col; the map is 6x5"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fits nowhere along that edge" in err and hint in err


def test_workers_above_the_cores_are_capped_with_a_notice(tmp_path, monkeypatch, capsys):
    import sraf.cli.experiment as cli_experiment

    seen = {}

    def fake_run_sweep(sweep, db, *, workers, scheduler, show_progress):
        seen["workers"] = workers
        raise sraf.SrafError("stopped here")

    monkeypatch.setattr(cli_experiment, "run_sweep", fake_run_sweep)
    monkeypatch.setattr(cli_experiment, "_cpu_count", lambda: 2)
    cfg = tmp_path / "s.toml"
    cfg.write_text('name = "s"\nformations = ["column"]\nrobots = 2\nrotation_steps = [0]\nmodels = ["discrete"]\n'
                   'seeds = [0]\n[[maps]]\ngenerator = "paper"\nsize = 8\nn_threats = 2\n')
    assert main(["experiment", str(cfg), "--workers", "64"]) == 2
    err = capsys.readouterr().err
    assert seen["workers"] == 2
    assert "--workers 64 is more than the 2 CPU(s) here; using 2" in err
    assert main(["experiment", str(cfg), "--workers", "2"]) == 2
    assert seen["workers"] == 2 and "more than" not in capsys.readouterr().err
    # a remote Dask cluster's workers are not this machine's cores
    assert main(["experiment", str(cfg), "--workers", "64", "--scheduler", "tcp://10.0.0.1:8786"]) == 2
    assert seen["workers"] == 64 and "more than" not in capsys.readouterr().err
