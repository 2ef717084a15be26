"""IR-SIM replay: waypoints in world coordinates, recorded trajectories, exposure, GIF, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import sraf
from sraf.cli import main
from sraf.errors import SettingsError
from sraf.evaluate.exposure import sampled_exposure
from sraf.evaluate.replay import replay, world_yaml
from sraf.formats.mapfiles import cell_to_world, save_map


@pytest.fixture(scope="module")
def tiny():
    harm = np.array([
        [0.1, 0.6, 0.3, 0.2],
        [0.2, 0.7, 0.1, 0.4],
        [0.3, 0.1, 0.5, 0.2],
        [0.0, 0.2, 0.3, 0.6],
        [0.4, 0.1, 0.2, 0.1],
    ])
    return sraf.ThreatMap(harm, resolution=0.5, origin=(2.0, -1.0), name="tiny")


def test_world_file_places_robots_on_their_cells(tiny):
    res = sraf.plan(tiny, "column", robots=2, model="continuous")
    world = yaml.safe_load(world_yaml(res, tiny, kinematics="diff", speed=0.5))
    assert world["world"]["width"] == 4 * 0.5 and world["world"]["height"] == 5 * 0.5
    assert world["world"]["offset"] == [2.0, -1.0]
    assert len(world["robot"]) == 2
    for i, robot in enumerate(world["robot"]):
        x, y = cell_to_world(tiny, *res.cells[0][i])
        assert robot["state"][:2] == pytest.approx([x, y])
        assert robot["kinematics"]["name"] == "diff"
        assert robot["vel_max"][0] == 0.5


def test_straight_replay_matches_the_plan():
    # a column walking straight up: orthogonal unit moves at constant speed, exactly the plan's motion
    harm = np.tile(np.array([[0.5], [0.1], [0.3], [0.0], [0.2], [0.4]]), (1, 3))
    res = sraf.plan(harm, "column", robots=2, start=(4, 1), goal=(0, 1), connectivity=4)
    assert all(c == 1 for step in res.cells for _, c in step)
    rep = replay(res, harm, n_time=10, n_points=9)
    assert rep.arrived and rep.exposure.outside == 0
    assert rep.sim_steps == res.steps * 10  # 1 m cells, 1 m/s, 0.1 s steps
    planned = sampled_exposure(res, harm, n_time=10, n_points=9)
    assert rep.exposure.metric == pytest.approx(planned.metric, rel=1e-6)
    # the recorded trajectory ends on each robot's last planned cell
    for i, tr in enumerate(rep.trajectories):
        assert tr[-1, 1:] == pytest.approx([res.cells[-1][i][1], res.cells[-1][i][0]], abs=0.07)


@pytest.mark.parametrize("kinematics", ["omni", "diff"])
def test_replay_rotating_plan_is_deterministic(tiny, kinematics):
    res = sraf.plan(tiny, "line", robots=2, model="continuous", rotation_step=90, start="bottom", goal="top")
    a = replay(res, tiny, kinematics=kinematics)
    b = replay(res, tiny, kinematics=kinematics)
    assert a.arrived
    assert len(a.trajectories) == 2
    for ta, tb in zip(a.world_trajectories, b.world_trajectories):
        assert np.array_equal(ta, tb)
    assert a.exposure == b.exposure
    # every waypoint was visited, in order: the driven path passes close to each planned cell centre
    for i, tr in enumerate(a.trajectories):
        k = 0
        for step in res.cells:
            r, c = step[i]
            d = np.hypot(tr[:, 1] - c, tr[:, 2] - r)
            hits = np.flatnonzero(d[k:] < 0.25)
            assert hits.size, f"robot {i} never reached cell {(r, c)}"
            k += int(hits[0])
    # driving is not teleporting: the driven metric stays near the planned one
    planned = sampled_exposure(res, tiny).metric
    assert a.exposure.metric == pytest.approx(planned, rel=0.35)


def test_gif(tiny, tmp_path):
    res = sraf.plan(tiny, "column", robots=2, start=(2, 2), goal=(0, 2))
    out = tmp_path / "sub" / "replay.gif"
    rep = replay(res, tiny, gif=out, frames_per_step=2)
    assert rep.gif == str(out) and out.is_file()
    from PIL import Image

    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames >= res.steps * 2
    assert [p.name for p in out.parent.iterdir()] == ["replay.gif"]  # no temporary leftovers


def test_bad_settings(tiny):
    res = sraf.plan(tiny, "column", robots=2)
    with pytest.raises(SettingsError, match="kinematics"):
        replay(res, tiny, kinematics="acker")
    with pytest.raises(SettingsError, match="speed"):
        replay(res, tiny, speed=0)
    with pytest.raises(SettingsError, match="leaves"):
        replay([[(0, 0)], [(0, 9)]], tiny)


def test_cli_simulate(tiny, tmp_path, capsys):
    path = tmp_path / "tiny.csv"
    save_map(tiny, path)
    world = tmp_path / "world.yaml"
    rc = main(["simulate", "--map", str(path), "--robots", "2", "--model", "continuous", "--json",
               "--world", str(world)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["arrived"] is True and out["kinematics"] == "omni"
    assert out["simulated_metric"] > 0 and out["planned_metric"] > 0
    assert yaml.safe_load(world.read_text())["robot"][0]["behavior"]["name"] == "dash"
    rc = main(["simulate", "--map", str(path), "--n-points", "5"])
    assert rc == 2 and "perfect square" in capsys.readouterr().err
