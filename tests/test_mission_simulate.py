"""``sraf simulate --mission``: IR-SIM drives the path a mission executed (as tests/test_simulate.py drives a plan)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.evaluate.exposure import sampled_exposure
from sraf.evaluate.replay import replay
from sraf.formats.mapfiles import load_map
from sraf.model.maps import Threat


@pytest.fixture(scope="module")
def irsim():
    return pytest.importorskip("irsim")


ARGS = ["--start", "5,2", "--goal", "0,2", "--robots", "1", "--threat", "2,2,1.2,step,p_harm=0.8"]


@pytest.fixture
def field(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    np.savetxt("f.csv", np.zeros((6, 5)), delimiter=",")
    return tmp_path


def _library_mission():
    return sraf.mission(load_map("f.csv"), "column", robots=1, start=(5, 2), goal=(0, 2),
                        threats=[Threat((2, 2), 1.2, "step", p_harm=0.8)], sensing_radius=2)


def test_drives_the_executed_path(irsim, field, capsys):
    assert main(["simulate", "--map", "f.csv", *ARGS, "--mission", "--sensing-radius", "2", "--json",
                 "--world", "w.yaml"]) == 0
    out = json.loads(capsys.readouterr().out)
    m = _library_mission()
    assert m.replans >= 1 and m.team_survival > m.first_plan_survival  # the replan turned the team aside
    assert out["poses"] == [list(p) for p in m.poses]
    assert out["team_survival"] == pytest.approx(m.team_survival, rel=1e-12)
    truth = load_map("f.csv").with_threats([Threat((2, 2), 1.2, "step", p_harm=0.8)])
    cells = np.asarray(m.cells)
    rep = replay(cells, truth)
    assert out["arrived"] is True and out["sim_steps"] == rep.sim_steps
    assert out["simulated_metric"] == rep.exposure.metric
    assert out["planned_metric"] == sampled_exposure(cells, truth).metric
    assert (field / "w.yaml").read_text() == rep.world
    # the first plan, driven unrevised, is another path, with more exposure under the truth
    first = np.asarray(sraf.plan(np.zeros((6, 5)), "column", robots=1, start=(5, 2), goal=(0, 2)).cells)
    assert first.tolist() != cells.tolist()
    assert replay(first, truth).exposure.metric > out["simulated_metric"]


def test_summary_names_the_mission(irsim, field, capsys):
    assert main(["simulate", "--map", "f.csv", *ARGS, "--mission", "--sensing-radius", "2"]) == 0
    text = capsys.readouterr().out
    assert "sensing radius 2, replan on_change" in text and "driven in IR-SIM" in text


@pytest.mark.parametrize("args,msg", [
    (["--mission", "--sensing-radius", "-1"], "--sensing-radius must be a number >= 0"),
    (["--mission"], "sraf simulate --mission: give --sensing-radius R"),
    (["--mission", "--sensing-radius", "2", "--replan", "sometimes"], "replan policy 'sometimes' is unknown"),
    (["--mission", "--sensing-radius", "2", "--prior", "small.csv"], "--prior small.csv: its shape 2x5 differs"),
    (["--sensing-radius", "2"], "sraf simulate: --sensing-radius goes with --mission"),
    (["--mission", "--sensing-radius", "2", "--gif", "x.png"], "unknown animation format"),
])
def test_bad_input_is_one_line_exit_2(field, capsys, args, msg):
    np.savetxt("small.csv", np.zeros((2, 5)), delimiter=",")
    before = sorted(os.listdir(field))
    assert main(["simulate", "--map", "f.csv", *ARGS, *args, "--world", "w.yaml"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and msg in err and err.count("\n") == 1 and "Traceback" not in err
    assert sorted(os.listdir(field)) == before
