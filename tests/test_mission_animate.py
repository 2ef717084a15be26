"""``sraf mission --animate``: the belief beside the truth, step by step (sraf.plot.mission)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from PIL import Image

import sraf
from sraf.cli import main
from sraf.model.maps import ThreatMap
from sraf.plot.mission import _remaining, animate_mission, combined_harm, mission_steps

SCENARIO = """
[map]
file = "truth.csv"
obstacles = [[3, 7, 11, 7]]

[[threats]]
position = [8, 11]
range = 2.0
profile = "step"
p_harm = 0.8

[formation]
name = "column"
robots = 2

[plan]
start = [9, 2]
goal = [1, 13]

[mission]
sensing_radius = 4
"""


def _mission():
    obstacles = np.zeros((12, 16), dtype=bool)
    obstacles[3:, 7] = True
    threats = (sraf.Threat((8, 11), 2.0, "step", p_harm=0.8), sraf.Threat((2, 3), 2.0, "linear", p_harm=0.9))
    truth = ThreatMap(np.zeros((12, 16)), obstacles, threats=threats)
    m = sraf.mission(truth, "column", robots=2, start=(9, 2), goal=(9, 13), sensing_radius=4)
    return m, truth


@pytest.fixture(scope="module")
def run():
    return _mission()


def test_steps_rebuild_the_belief_and_the_plans(run):
    m, truth = run
    steps = mission_steps(m, truth)
    n = len(m.poses)
    # the observed cells grow, hold every cell sensed so far and nothing else
    for t in range(n):
        cells = {c for s in m.sensed[: t + 1] for c in s.cells}
        assert {tuple(map(int, rc)) for rc in np.argwhere(steps.observed[t])} == cells
    # each plan starts where the team stood when it was made, and the plan followed at each step passes there
    for i, p in enumerate(m.plans):
        assert np.array_equal(steps.plan_cells[i][0], np.asarray(m.cells[p.step]))
    for t in range(n):
        p = m.plans[steps.plan_index[t]]
        assert p.step <= t and np.array_equal(steps.plan_cells[steps.plan_index[t]][t - p.step], m.cells[t])
    # the plan drawn at each step starts where the team stands and ends at the goal
    for t in range(n):
        drawn = _remaining(steps, m, t)
        assert np.array_equal(drawn[0], m.cells[t]) and np.array_equal(drawn[-1], m.cells[-1])
    # the plan drawn from a replan step on is the new plan, not the rest of the one before (it was not kept)
    for i, p in enumerate(m.plans):
        if p.step > 0 and not p.kept:
            drawn = _remaining(steps, m, p.step)
            assert np.array_equal(drawn, steps.plan_cells[i])
            before = steps.plan_cells[i - 1][p.step - m.plans[i - 1].step:]
            assert not np.array_equal(before, drawn)
    # a threat is in the belief's harm only from the step it is sensed
    joined = next(t for t, s in enumerate(m.sensed) if 0 in s.threats)
    assert joined > 0
    assert combined_harm(steps.belief(joined - 1))[8, 11] == 0.0
    assert combined_harm(steps.belief(joined))[8, 11] == pytest.approx(0.8)
    assert combined_harm(truth)[8, 11] == pytest.approx(0.8)


def _frames(path):
    out = []
    with Image.open(path) as im:
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB")))
    return out


def test_animation_shows_each_replan_and_is_deterministic(run, tmp_path):
    m, truth = run
    assert m.replans >= 1
    n = animate_mission(m, truth, tmp_path / "a.gif", max_frames=8)
    frames = _frames(tmp_path / "a.gif")
    assert len(frames) == n >= 8
    # every replan step is a frame, beside the subsampled ones
    assert n >= len({p.step for p in m.plans} | {0, len(m.poses) - 1})
    # the belief's panel (left half) changes from the first frame to the last; the map is the same size
    w = frames[0].shape[1]
    assert not np.array_equal(frames[0][:, : w // 2], frames[-1][:, : w // 2])
    animate_mission(m, truth, tmp_path / "b.gif", max_frames=8)
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()


def test_animation_refuses_bad_arguments(run, tmp_path):
    m, truth = run
    with pytest.raises(sraf.SrafError, match="unknown animation format"):
        animate_mission(m, truth, tmp_path / "a.png")
    with pytest.raises(sraf.SrafError, match="max_frames"):
        animate_mission(m, truth, tmp_path / "a.gif", max_frames=1)
    with pytest.raises(sraf.SrafError, match="prior"):
        animate_mission(m, truth, tmp_path / "a.gif", prior=np.zeros((3, 3)))
    assert os.listdir(tmp_path) == []


@pytest.fixture
def files(tmp_path):
    np.savetxt(tmp_path / "truth.csv", np.zeros((12, 16)), delimiter=",")
    (tmp_path / "m.toml").write_text(SCENARIO)
    return tmp_path


def test_cli_writes_the_animation(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    code = main(["mission", "m.toml", "--animate", "m.gif", "--animate-frames", "6"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "wrote m.gif" in err.splitlines()
    assert len(_frames(files / "m.gif")) >= 6


@pytest.mark.parametrize("args,msg", [
    (["--animate", "m.png"], "unknown animation format '.png'"),
    (["--animate", "nodir/m.gif"], "does not exist"),
    (["--animate", "truth.csv"], "unknown animation format"),
    (["--animate", "m.gif", "--animate-frames", "1"], "at least 2 frames"),
    (["--animate", "m.gif", "--sensing-radius", "-1"], "--sensing-radius must be a number >= 0"),
])
def test_cli_bad_animation_is_one_line_exit_2(files, capsys, monkeypatch, args, msg):
    monkeypatch.chdir(files)
    before = sorted(os.listdir(files))
    code = main(["mission", "m.toml", *args])
    assert code == 2
    _, err = capsys.readouterr()
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err
    assert sorted(os.listdir(files)) == before


def test_cli_animation_onto_a_directory_is_refused_before_the_mission(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    (files / "d.gif").mkdir()
    code = main(["mission", "m.toml", "--animate", "d.gif"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and "is a directory" in err and err.count("\n") == 1
    assert os.listdir(files / "d.gif") == []
