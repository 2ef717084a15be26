"""The `sraf plan` and `sraf demo` commands (bad input: test_cli_errors.py)."""

import json
import subprocess
import sys

import numpy as np
import pytest

import sraf
from sraf.cli import main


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
    assert len(out["robot_survival"]) == 3


def test_plan_custom_offsets_and_summary(map_csv, capsys):
    path, _ = map_csv
    assert main(["plan", "--map", str(path), "--formation", "0,0;1,0;1,1"]) == 0
    text = capsys.readouterr().out
    assert "objective" in text and "custom, 3 robots" in text and "poses" in text


def test_plan_formation_choice_prints_the_table(map_csv, capsys):
    path, _ = map_csv
    assert main(["plan", "--map", str(path), "--formation", "all", "--robots", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(r["formation"] for r in out["table"]) == ["column", "diamond", "line", "wedge"]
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
    assert "formation choice" in proc.stdout and "objective" in proc.stdout
    assert proc.stderr == ""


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
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
