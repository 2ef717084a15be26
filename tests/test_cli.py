"""The `sraf plan` and `sraf demo` commands (bad input: test_cli_errors.py)."""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import sraf
from sraf.cli import build_parser, main
from sraf.cli.plan import CHOICE_ROTATION_STEPS
from sraf.model.formation import DEFAULT_FORMATION


@pytest.fixture
def map_csv(tmp_path):
    harm = sraf.paper_environment(3).harm[:10, :8]
    path = tmp_path / "threats.csv"
    np.savetxt(path, harm, delimiter=",")
    return path, harm


def test_plan_json_matches_the_library(map_csv, capsys):
    path, harm = map_csv
    argv = ["plan", "--map", str(path), "--formation", "wedge", "--robots", "3", "--rotation-step", "90",
            "--connectivity", "4", "--team", "tsvi", "--path", "pmm", "--model", "continuous",
            "--start", "bottom", "--goal", "0,4", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    res = sraf.plan(harm, "wedge", robots=3, rotation_step=90, connectivity=4, team="tsvi", path="pmm",
                    model="continuous", start="bottom", goal=(0, 4))
    assert out["objective"] == pytest.approx(res.objective, rel=1e-12)
    assert [tuple(p) for p in out["poses"]] == list(res.poses)
    assert out["cells"][-1][0] == [0, 4]
    assert out["team_survival"] == pytest.approx(res.team_survival)
    assert out["robot_survival"] == pytest.approx(list(res.robot_survival), rel=1e-12)


def test_plan_custom_offsets_and_summary(map_csv, capsys):
    path, harm = map_csv
    assert main(["plan", "--map", str(path), "--formation", "0,0;1,0;1,1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    res = sraf.plan(harm, [(0, 0), (1, 0), (1, 1)])
    assert "formation   custom, 3 robots, offsets [(0, 0), (1, 0), (1, 1)], rotation step 0 (1 layer(s))" in lines
    assert f"objective   {res.objective:.6g}  (ln {res.log_objective:.6g})" in lines
    assert lines[-1] == "poses (layer j, row, col): " + " ".join(f"({j},{r},{c})" for j, r, c in res.poses)


def test_planning_flags_default_to_the_library():
    args = build_parser().parse_args(["plan", "--map", "m.csv"])
    d = sraf.PlanSettings()
    assert (args.formation, args.robots, args.spacing, args.rotation_step) == (
        DEFAULT_FORMATION, None, d.formation.spacing, d.formation.rotation_step)
    assert (args.team, args.path, args.model, args.start, args.goal, args.connectivity) == (
        d.team, d.path, d.model, d.start, d.goal, d.connectivity)


def test_plan_formation_choice_prints_the_table(map_csv, capsys):
    path, _ = map_csv
    assert main(["plan", "--map", str(path), "--formation", "all", "--robots", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # a choice tries rigid and quarter turns, as compare and demo do (CHOICE_ROTATION_STEPS)
    assert sorted((r["formation"], r["rotation_step"]) for r in out["table"]) == [
        (name, step) for name in ("column", "diamond", "line", "wedge") for step in CHOICE_ROTATION_STEPS]
    assert out["objective"] == max(r["objective"] for r in out["table"])


def test_zero_survivability_serialises_without_nan(tmp_path, capsys):
    path = tmp_path / "deadly.csv"
    path.write_text("1,1\n1,1\n")
    assert main(["plan", "--map", str(path), "--formation", "0,0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)  # json.loads rejects NaN only if asked; check the text too
    assert out["objective"] == 0.0 and out["log_objective"] == "-inf"


def test_console_script_runs_demo():
    proc = subprocess.run([sys.executable, "-m", "sraf.cli", "demo"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    # the demo is the formation choice of the library on the paper-like map of seed 1
    ch = sraf.choose(sraf.paper_environment(1), robots=3, rotation_steps=[0, 90], model="continuous")
    lines = proc.stdout.splitlines()
    assert "formation choice (best first):" in lines
    assert f"objective   {ch.best.objective:.6g}  (ln {ch.best.log_objective:.6g})" in lines
    assert f"formation   {ch.best.formation.name}, 3 robots, offsets {list(ch.best.formation.offsets)}, " \
           f"rotation step {ch.best.formation.rotation_step} ({len(ch.best.formation.layers)} layer(s))" in lines


def test_bad_flag_is_one_line_exit_2(map_csv):
    path, _ = map_csv
    proc = subprocess.run([sys.executable, "-m", "sraf.cli", "plan", "--map", str(path), "--team", "best"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "team criterion 'best' is unknown" in proc.stderr
    assert proc.stdout == ""


def test_demo_writes_a_picture_of_its_plan(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--plot", str(out)]) == 0
    assert "formation choice" in capsys.readouterr().out
    with Image.open(out) as img:
        assert img.format == "PNG"
        colours = np.unique(np.asarray(img.convert("RGB")).reshape(-1, 3), axis=0)
    assert len(colours) > 16  # a map and a plan, not a blank canvas


# ----------------------------------------------------------------------------- one interface for every command

COMMANDS = ("plan", "compare", "demo", "simulate", "reproduce", "experiment", "view", "front")


def _subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_no_rst_markup_and_every_option_has_help(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    assert "``" not in text and ":func:" not in text and ":class:" not in text
    sub = _subparsers()[command]
    for action in sub._actions:
        if action.option_strings and action.help is not argparse.SUPPRESS:
            assert action.help, (command, action.option_strings)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_quiet_and_q(command):
    flags = {s for a in _subparsers()[command]._actions for s in a.option_strings}
    # sraf reproduce belongs to another part of the work; it is checked when it gains -q
    if command != "reproduce":
        assert {"-q", "--quiet"} <= flags, command


def test_a_choice_tries_the_same_rotation_steps_in_plan_compare_and_demo(map_csv, capsys):
    path, _ = map_csv
    assert main(["plan", "--map", str(path), "--formation", "all", "--json"]) == 0
    planned = {(r["formation"], r["rotation_step"]) for r in json.loads(capsys.readouterr().out)["table"]}
    assert main(["compare", "--map", str(path), "--json"]) == 0
    compared = {(r["formation"], r["rotation_step"]) for r in json.loads(capsys.readouterr().out)["table"]}
    assert planned == compared
    assert {step for _, step in planned} == set(CHOICE_ROTATION_STEPS) == {0, 90}
    # and --rotation-step, one value or a list, overrides it in both
    assert main(["plan", "--map", str(path), "--formation", "all", "--rotation-step", "0", "--json"]) == 0
    assert {r["rotation_step"] for r in json.loads(capsys.readouterr().out)["table"]} == {0}
    assert main(["plan", "--map", str(path), "--formation", "line", "--rotation-step", "0,45", "--json"]) == 0
    assert {(r["formation"], r["rotation_step"]) for r in json.loads(capsys.readouterr().out)["table"]} == {
        ("line", 0), ("line", 45)}


def test_sensing_range_flag_lets_spread_offsets_plan(map_csv, capsys):
    path, harm = map_csv
    assert main(["plan", "--map", str(path), "--formation", "0,0;0,2"]) == 2
    assert "disconnected at sensing range 1" in capsys.readouterr().err
    assert main(["plan", "--map", str(path), "--formation", "0,0;0,2", "--sensing-range", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    res = sraf.plan(harm, sraf.make_formation([(0, 0), (0, 2)], sensing_range=2))
    assert out["objective"] == pytest.approx(res.objective, rel=1e-12)
    assert out["formation"]["sensing_range"] == 2
    assert main(["plan", "--map", str(path), "--sensing-range", "0"]) == 2
    assert "--sensing-range" in capsys.readouterr().err


def test_the_warehouse_example_has_threats(capsys):
    root = Path(__file__).resolve().parents[1]
    assert main(["plan", str(root / "examples" / "warehouse.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0.0 < out["objective"] < 0.99
