"""``sraf mission`` (docs/model.md §6.4): the command, the scenario's [mission] table, bad input, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.formats.scenario import Scenario, load_scenario
from sraf.model.maps import Threat

SCENARIO = """
[map]
file = "truth.csv"
obstacles = [[4, 0, 4, 4]]

[[threats]]
position = [2, 6]
range = 1.5
profile = "step"
p_harm = 0.8

[formation]
name = "column"
robots = 2

[plan]
start = [7, 1]
goal = [0, 1]

[mission]
prior = "prior.csv"
sensing_radius = 2.5
replan = "on_change"
"""


@pytest.fixture
def files(tmp_path):
    rng = np.random.default_rng(0)
    truth = np.where(rng.random((9, 8)) < 0.7, 0.0, rng.uniform(0, 0.3, (9, 8)))
    np.savetxt(tmp_path / "truth.csv", truth, delimiter=",")
    np.savetxt(tmp_path / "prior.csv", truth * 0.5, delimiter=",")
    np.savetxt(tmp_path / "small.csv", np.zeros((3, 8)), delimiter=",")
    np.save(tmp_path / "stack.npy", np.zeros((3, 9, 8)))
    (tmp_path / "m.toml").write_text(SCENARIO)
    return tmp_path


def run_cli(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_scenario_mission_json_is_the_library_mission(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    code, out, err = run_cli(["mission", "m.toml", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    truth = np.loadtxt(files / "truth.csv", delimiter=",")
    obstacles = np.zeros_like(truth, dtype=bool)
    obstacles[4, 0:5] = True
    m = sraf.mission(truth, "column", robots=2, obstacles=obstacles, start=(7, 1), goal=(0, 1),
                     threats=[Threat((2, 6), 1.5, "step", p_harm=0.8)],
                     prior=np.loadtxt(files / "prior.csv", delimiter=","), sensing_radius=2.5, replan="on_change")
    assert d["poses"] == [list(p) for p in m.poses]
    assert [p["step"] for p in d["plans"]] == [p.step for p in m.plans]
    assert d["team_survival"] == pytest.approx(m.team_survival, rel=1e-12)
    for key in ("omniscient_survival", "first_plan_survival", "robot_survival", "sensed", "cells"):
        assert key in d
    assert d["settings"]["sensing_radius"] == 2.5 and d["settings"]["replan"] == "on_change"


def test_flags_override_the_mission_table(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    code, out, err = run_cli(["mission", "m.toml", "--json", "--replan", "never", "--sensing-radius", "0"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["settings"]["replan"] == "never" and all(p["step"] == 0 for p in d["plans"])
    assert d["poses"] == d["plans"][-1]["poses"]


def test_mission_table_round_trips(files):
    sc = load_scenario(files / "m.toml")
    assert (sc.sensing_radius, sc.replan, Path(sc.prior).name) == (2.5, "on_change", "prior.csv")
    assert Scenario.from_dict(sc.to_dict(), base_dir=sc.base_dir) == sc


@pytest.mark.parametrize("args,msg", [
    (["--sensing-radius", "-1"], "--sensing-radius must be a number >= 0"),
    (["--sensing-radius", "nan"], "--sensing-radius must be a number >= 0"),
    (["--replan", "sometimes"], "replan policy 'sometimes' is unknown"),
    (["--prior", "small.csv"], "--prior small.csv: its shape 3x8 differs from the map's 9x8"),
    (["--map", "stack.npy"], "stack of 3 maps; missions run on one 2-D map"),
    (["--formation", "all"], "give one formation"),
])
def test_bad_input_is_one_line_exit_2(files, capsys, monkeypatch, args, msg):
    monkeypatch.chdir(files)
    before = sorted(os.listdir(files))
    code, out, err = run_cli(["mission", "m.toml", *args], capsys)
    assert code == 2 and out == ""
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err
    assert sorted(os.listdir(files)) == before  # no file written


def test_bad_mission_table_names_the_field(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    (files / "bad.toml").write_text(SCENARIO.replace('replan = "on_change"', 'replan = "often"'))
    code, _, err = run_cli(["mission", "bad.toml"], capsys)
    assert code == 2 and "bad.toml: mission.replan: replan policy 'often' is unknown" in err


def test_needs_a_sensing_radius(files, capsys):
    code, _, err = run_cli(["mission", "--map", str(files / "truth.csv")], capsys)
    assert code == 2 and "give --sensing-radius R" in err


def test_ctrl_c_stops_a_mission(tmp_path):
    # a long mission: a 300x300 map replanned every step; Ctrl-C once it is under way
    rng = np.random.default_rng(1)
    np.save(tmp_path / "big.npy", rng.uniform(0, 0.2, (300, 300)))
    env = dict(os.environ, PYTHONPATH=str(Path(sraf.__file__).parents[1]), MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "sraf", "mission", "--map", str(tmp_path / "big.npy"),
                             "--sensing-radius", "4", "--replan", "every_step", "--json", "--formation", "wedge",
                             "--robots", "3"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(8.0)
    assert proc.poll() is None, "the mission ended before it could be interrupted"
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    waited = time.perf_counter() - t0
    assert proc.returncode == 130 and b"interrupted" in err and out == b""
    assert waited < 5.0  # a second is the target (measured: see the report); 5 s for a noisy machine
