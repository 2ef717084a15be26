"""IR-SIM replay: waypoints in world coordinates, recorded trajectories, exposure, GIF, CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

import sraf
from sraf.cli import main
from sraf.errors import SettingsError
from sraf.evaluate.exposure import exact_exposure, sampled_exposure
from sraf.evaluate.replay import replay, world_yaml
from sraf.formats.mapfiles import load_map, save_map
from sraf.optional import MissingDependencyError


@pytest.fixture(scope="module")
def irsim():
    return pytest.importorskip("irsim")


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
    # 5 x 4 map, 0.5 m cells, lower-left corner at (2, -1): cell (r, c) is at x = 2.25 + 0.5 c, y = 1.25 - 0.5 r
    cells = [[(4, 0), (3, 0)], [(3, 1), (2, 1)], [(2, 1), (1, 1)]]
    world = yaml.safe_load(world_yaml(cells, tiny, kinematics="diff", speed=0.5))
    assert world["world"]["width"] == 2.0 and world["world"]["height"] == 2.5
    assert world["world"]["offset"] == [2.0, -1.0]
    assert [r["name"] for r in world["robot"]] == ["robot_0", "robot_1"]
    starts = [(2.25, -0.75), (2.25, -0.25)]
    for robot, (x, y) in zip(world["robot"], starts):
        # facing the first move: up and to the right, 45 degrees
        assert robot["state"] == pytest.approx([x, y, math.pi / 4])
        assert robot["goal"] == robot["state"]
        assert robot["kinematics"]["name"] == "diff"
        assert robot["vel_max"][0] == 0.5
        assert robot["goal_threshold"] == pytest.approx(0.6 * 0.5 * 0.1)
        assert robot["shape"] == {"name": "rectangle", "length": 0.4, "width": 0.4}


def test_straight_replay_matches_the_plan(irsim):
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
    # in the world (1 m cells from the origin, 6 rows): cells (0, 1) and (1, 1) are at (1.5, 5.5) and (1.5, 4.5)
    assert res.cells[-1] == ((0, 1), (1, 1))
    assert rep.world_trajectories[0][-1, 1:3] == pytest.approx([1.5, 5.5], abs=0.07)
    assert rep.world_trajectories[1][-1, 1:3] == pytest.approx([1.5, 4.5], abs=0.07)
    assert rep.world_trajectories[0][0, 1:3].tolist() == [1.5, 1.5]  # start cell (4, 1)
    assert rep.world_trajectories[0][-1, 0] == pytest.approx(rep.sim_time)


@pytest.mark.parametrize("kinematics", ["omni", "diff"])
def test_replay_rotating_plan_is_deterministic(irsim, tiny, kinematics):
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


def test_gif(irsim, tiny, tmp_path):
    res = sraf.plan(tiny, "column", robots=2, start=(2, 2), goal=(0, 2))
    out = tmp_path / "sub" / "replay.gif"
    rep = replay(res, tiny, gif=out, frames_per_step=2)
    assert rep.gif == str(out) and out.is_file()
    from PIL import Image

    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames >= res.steps * 2
    assert [p.name for p in out.parent.iterdir()] == ["replay.gif"]  # no temporary leftovers


def test_replay_that_fails_partway_closes_the_environment(irsim, tiny, tmp_path, monkeypatch):
    """The known bug: an exception in the middle of a replay left IR-SIM's figure, logger and objects open."""
    import matplotlib.pyplot as plt
    from irsim.env.env_base import EnvBase

    ended = []
    real_end, steps = EnvBase.end, []

    def end(self, *args, **kwargs):
        ended.append((self.save_ani, self._env_param.objects))
        return real_end(self, *args, **kwargs)

    def step(self, *args, **kwargs):
        steps.append(1)
        if len(steps) == 5:
            raise RuntimeError("simulator failed")

    monkeypatch.setattr(EnvBase, "end", end)
    monkeypatch.setattr(EnvBase, "step", step)
    res = sraf.plan(tiny, "column", robots=2, start=(2, 2), goal=(0, 2))
    figures = set(plt.get_fignums())
    out = tmp_path / "replay.gif"
    for gif in (None, out):
        ended.clear()
        steps.clear()
        with pytest.raises(RuntimeError, match="simulator failed"):
            replay(res, tiny, gif=gif)
        assert len(ended) == 1 and ended[0][0] is False  # closed once, without saving an animation
        assert set(plt.get_fignums()) == figures
    assert list(tmp_path.iterdir()) == []


def test_missing_irsim_names_the_extra(tiny, monkeypatch):
    monkeypatch.setitem(sys.modules, "irsim", None)  # what an uninstalled module looks like to import
    with pytest.raises(MissingDependencyError, match=r"IR-SIM replay.*pip install 'sraf\[sim\]'"):
        replay([[(0, 0)], [(1, 0)]], tiny)


def test_bad_settings(tiny):
    res = sraf.plan(tiny, "column", robots=2)
    with pytest.raises(SettingsError, match="kinematics 'acker' is unknown; choose one of omni, diff"):
        replay(res, tiny, kinematics="acker")
    with pytest.raises(SettingsError, match="speed must be a positive number"):
        replay(res, tiny, speed=0)
    with pytest.raises(SettingsError, match=r"the plan leaves the 5x4 map: robot 0 at step 1 is on cell \(0, 9\)"):
        replay([[(0, 0)], [(0, 9)]], tiny)
    with pytest.raises(SettingsError, match="the plan leaves the 5x4 map"):
        world_yaml([[(5, 0)]], tiny)


def test_cli_simulate(irsim, tiny, tmp_path, capsys):
    path = tmp_path / "tiny.csv"
    save_map(tiny, path)
    world = tmp_path / "world.yaml"
    rc = main(["simulate", "--map", str(path), "--robots", "2", "--model", "continuous", "--json",
               "--world", str(world)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["arrived"] is True and out["kinematics"] == "omni"
    # the CLI plans, replays and measures exactly as the library does on the same map
    tmap = load_map(path)
    res = sraf.plan(tmap, "column", robots=2, model="continuous")
    assert out["poses"] == [list(p) for p in res.poses] and out["objective"] == res.objective
    assert out["settings"] == res.to_dict()["settings"]
    assert out["planned_metric"] == sampled_exposure(res, tmap).metric
    assert out["exact_metric"] == exact_exposure(res, tmap).metric
    rep = replay(res, tmap)
    assert out["simulated_metric"] == rep.exposure.metric and out["sim_steps"] == rep.sim_steps
    assert world.read_text() == rep.world
    rc = main(["simulate", "--map", str(path), "--n-points", "5"])
    assert rc == 2 and "perfect square" in capsys.readouterr().err


def test_cli_simulate_any_map_format_and_errors(irsim, tiny, tmp_path, capsys):
    # a ROS map keeps its resolution and origin: the world file is in metres
    path = tmp_path / "tiny.yaml"
    save_map(tiny, path)
    world = tmp_path / "world.yaml"
    assert main(["simulate", "--map", str(path), "--robots", "2", "--world", str(world), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["arrived"] is True
    w = yaml.safe_load(world.read_text())["world"]
    assert (w["offset"], w["width"], w["height"]) == ([2.0, -1.0], 2.0, 2.5)
    # a replay drives one formation: a choice among several is refused (exit 2), not silently narrowed
    assert main(["simulate", "--map", str(path), "--formation", "all"]) == 2
    assert "sraf simulate replays one formation" in capsys.readouterr().err
    assert main(["simulate", "--map", str(path), "--model", "fuzzy"]) == 2
    assert "--model: model 'fuzzy' is unknown" in capsys.readouterr().err


def test_cli_json_is_the_only_output(irsim, tmp_path):
    """In a fresh process, IR-SIM's import chatter stays off stdout and the evaluators load without matplotlib."""
    path = tmp_path / "m.csv"
    save_map(sraf.ThreatMap(np.full((4, 3), 0.1)), path)
    code = ("import sys, sraf.evaluate, sraf.evaluate.replay, sraf.cli.simulate\n"
            "assert 'matplotlib' not in sys.modules and 'irsim' not in sys.modules\n"
            "from sraf.cli import main\n"
            f"sys.exit(main(['simulate', '--map', {str(path)!r}, '--robots', '2', '--json']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1 and json.loads(proc.stdout)["arrived"] is True


def test_cli_simulate_runs_a_scenario_file_like_plan(irsim, tiny, tmp_path, capsys):
    save_map(tiny, tmp_path / "tiny.csv")
    sc = tmp_path / "s.toml"
    sc.write_text('[map]\nfile = "tiny.csv"\n[formation]\nname = "column"\nrobots = 2\n'
                  '[criteria]\nmodel = "continuous"\n')
    assert main(["simulate", str(sc), "--json"]) == 0
    from_file = json.loads(capsys.readouterr().out)
    assert main(["simulate", "--map", str(tmp_path / "tiny.csv"), "--robots", "2", "--model", "continuous",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["poses"] == from_file["poses"]
    assert main(["simulate", str(sc), "--rotation-step", "0,90"]) == 2
    assert "replays one formation" in capsys.readouterr().err


def test_cli_simulate_gif_must_be_a_gif_and_is_written_like_every_output(irsim, tiny, tmp_path, capsys):
    save_map(tiny, tmp_path / "tiny.csv")
    assert main(["simulate", "--map", str(tmp_path / "tiny.csv"), "--gif", str(tmp_path / "g.png")]) == 2
    err = capsys.readouterr().err
    assert "g.png" in err and "use .gif" in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.csv"]
    gif = tmp_path / "g.gif"
    assert main(["simulate", "--map", str(tmp_path / "tiny.csv"), "--robots", "2", "--gif", str(gif), "-q"]) == 0
    capsys.readouterr()
    mask = os.umask(0)
    os.umask(mask)
    assert gif.stat().st_mode & 0o777 == 0o666 & ~mask


def test_gif_over_a_map_stack_draws_the_map_of_each_step(irsim, tmp_path):
    """A stack whose first map is harmless and the others dark: the first frame is light, the last dark."""
    from PIL import Image, ImageStat

    stack = np.zeros((3, 6, 4))
    stack[1:] = 0.85
    res = sraf.plan(stack, "column", robots=2, start=(4, 1), goal=(0, 1), wait=False)
    out = tmp_path / "stack.gif"
    rep = replay(res, sraf.model.timeline.as_map_stack(stack), gif=out, frames_per_step=2)
    assert rep.arrived
    with Image.open(out) as im:
        im.seek(0)
        first = ImageStat.Stat(im.convert("L")).mean[0]
        im.seek(im.n_frames - 1)
        last = ImageStat.Stat(im.convert("L")).mean[0]
    assert first - last > 10, (first, last)  # the map area turned from light blue (harm 0) to dark
