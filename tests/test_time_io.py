"""Plans over time through files, the CLI, sweeps and the evaluators (the planner itself: test_time.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import sraf
from sraf.cli import main
from sraf.evaluate.exposure import sampled_exposure
from sraf.evaluate.montecarlo import montecarlo_survival
from sraf.experiments.config import parse_config
from sraf.experiments.runs import execute_run
from sraf.formats.mapfiles import load_map
from sraf.formats.scenario import Scenario, load_scenario, save_scenario
from sraf.model.timeline import MapStack, Patrol, patrol_stack
from sraf.search.ranking import solve_scenario
from test_time import EXAMPLES, corridor_patrol


@pytest.fixture
def stack_npy(tmp_path):
    stack = np.random.default_rng(3).uniform(0.0, 0.6, (3, 6, 5))
    path = tmp_path / "stack.npy"
    np.save(path, stack)
    return path, stack


def test_npy_stack_loads_as_a_map_stack_and_plans_from_the_cli(stack_npy, capsys):
    path, stack = stack_npy
    m = load_map(path)
    assert isinstance(m, MapStack) and m.steps == 3 and np.array_equal(m.harm, stack)
    argv = ["plan", "--map", str(path), "--formation", "column", "--robots", "2", "--after", "cycle",
            "--horizon", "9", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    res = sraf.plan(stack, "column", robots=2, after="cycle", horizon=9)
    assert out["poses"] == [list(p) for p in res.poses]
    assert out["settings"]["horizon"] == 9 and out["settings"]["after"] == "cycle" and out["settings"]["wait"]
    assert out["map_steps"] == [n % 3 for n in range(len(res.poses))]
    assert main(argv[:-1] + ["--no-wait", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["wait"] is False
    assert not any(a == b for a, b in zip(out["poses"], out["poses"][1:]))


def test_2d_plan_json_has_no_time_keys(tmp_path, capsys):
    path = tmp_path / "m.csv"
    np.savetxt(path, sraf.paper_environment(1).harm[:8, :8], delimiter=",")
    assert main(["plan", "--map", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert not {"horizon", "after", "wait"} & set(out["settings"]) and "map_steps" not in out


def test_front_cli_json_and_pictures(tmp_path, capsys):
    argv = ["front", str(EXAMPLES / "patrol.toml"), "--horizon", "24", "--plot", str(tmp_path / "f.png"),
            "--plot-point", "16", str(tmp_path / "p.png"), "--html", str(tmp_path / "f.html"), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    pts = out["points"]
    assert all(list(p) == ["steps", "objective", "log_objective", "poses", "cells", "step_log_survival"] for p in pts)
    assert [p["steps"] for p in pts] == sorted({p["steps"] for p in pts})
    assert all(b["objective"] > a["objective"] for a, b in zip(pts, pts[1:]))
    assert all(len(p["poses"]) == p["steps"] + 1 for p in pts)
    assert (tmp_path / "f.png").stat().st_size > 0 and (tmp_path / "p.png").stat().st_size > 0
    sc = load_scenario(EXAMPLES / "patrol.toml")
    f = sraf.search.timed.run_front(sc.threat_map(), sc.plan_settings().replace(horizon=24))
    assert [p.steps for p in f] == [p["steps"] for p in pts]
    # the viewer holds the front's chart and every point's plan
    page = (tmp_path / "f.html").read_text(encoding="utf-8")
    data = json.loads(page.split('id="sraf-data" type="application/json">', 1)[1].split("</script>", 1)[0])
    assert data["front"] == [{"steps": p["steps"], "log_objective": p["log_objective"]} for p in pts]
    assert len(data["plans"]) == len(pts)


@pytest.mark.parametrize("argv, fragment", [
    (["plan", "--horizon", "-1"], "--horizon must be at least 0, got -1"),
    (["plan", "--horizon", "x"], "--horizon must be an integer, got 'x'"),
    (["plan", "--after", "cylce"], "--after: after 'cylce' is unknown; choose one of hold, cycle"),
    (["plan", "--horizon", "3"], "no path within 3 steps: the shortest possible path from the start to the goal "
                                 "takes 11 steps"),
    (["front", "--path", "pmm"], "fronts are defined for pts only"),
])
def test_bad_time_input_is_one_line_exit_2(argv, fragment, capsys):
    code = main(argv[:1] + [str(EXAMPLES / "patrol.toml")] + argv[1:])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("sraf: error: ") and fragment in err, err


def test_stack_of_map_files_of_different_shapes_in_a_scenario(tmp_path, capsys):
    np.savetxt(tmp_path / "a.csv", np.zeros((4, 4)), delimiter=",")
    np.savetxt(tmp_path / "b.csv", np.zeros((3, 4)), delimiter=",")
    (tmp_path / "s.toml").write_text('[map]\nfiles = ["a.csv", "b.csv"]\n')
    assert main(["plan", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "map 1 of the stack has shape (3, 4), map 0 has (4, 4)" in err


def test_patrol_waypoint_off_the_map_in_a_scenario(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[map]\nshape = [4, 4]\n[[threats]]\npatrol = [[0, 0], [9, 1]]\nspeed = 1.0\n'
                                     'range = 1.0\n')
    assert main(["plan", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "waypoint (9, 1) is off the 4x4 map" in err, err


def test_patrol_without_speed(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[map]\nshape = [4, 4]\n[[threats]]\npatrol = [[0, 0], [3, 1]]\nrange = 1.0\n')
    assert main(["plan", str(tmp_path / "s.toml")]) == 2
    assert "threats[0] has a patrol but no 'speed'" in capsys.readouterr().err


def test_scenario_round_trip_with_time(tmp_path):
    sc = load_scenario(EXAMPLES / "patrol.toml").updated(horizon=30, wait=True)
    save_scenario(sc, tmp_path / "again.toml")
    again = load_scenario(tmp_path / "again.toml")
    assert again.threats == sc.threats and again.horizon == 30 and again.after == "cycle" and again.wait is True
    a, b = sc.threat_map(), again.threat_map()
    assert np.array_equal(a.harm, b.harm)
    # map files, one per step, relative to the scenario file
    for i in range(2):
        np.savetxt(tmp_path / f"m{i}.csv", np.full((5, 4), 0.1 * (i + 1)), delimiter=",")
    sc = Scenario.from_dict({"map": {"files": ["m0.csv", "m1.csv"]}, "plan": {"after": "cycle"}}, base_dir=tmp_path)
    stack = sc.threat_map()
    assert isinstance(stack, MapStack) and stack.steps == 2 and float(stack.at(3, "cycle").harm[0, 0]) == 0.2
    save_scenario(sc, tmp_path / "files.toml")
    assert load_scenario(tmp_path / "files.toml").map_files == sc.map_files


def test_patrol_positions_make_the_maps():
    guard = Patrol(sraf.Threat((0, 0), 0.5, "step", 1.0, 0.5), ((0, 0), (0, 3)), 1.5)
    stack = patrol_stack((2, 4), [guard], steps=5)
    # positions: 0, 1.5, 3, 1.5, 0 along row 0 (the loop is 6 cells at 1.5 a step); range 0.5 reaches its own cell
    # on a cell centre, and both cells 1 and 2 (0.5 away, the range itself) from 1.5; nothing on row 1
    assert [p for p in (guard.position(n) for n in range(5))] == [(0, 0), (0, 1.5), (0, 3), (0, 1.5), (0, 0)]
    assert [float(m.harm[0].sum()) for m in stack.maps] == [0.5, 1.0, 0.5, 1.0, 0.5]
    assert [np.flatnonzero(m.harm[0]).tolist() for m in stack.maps] == [[0], [1, 2], [3], [1, 2], [0]]
    assert all(not m.harm[1].any() for m in stack.maps)


@pytest.mark.parametrize("model", ["discrete", "continuous"])
def test_montecarlo_uses_the_map_of_each_step(model):
    stack, _ = corridor_patrol()
    res = sraf.plan(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle", wait=False, model=model)
    est = montecarlo_survival(res, stack, trials=40_000, seed=2)
    assert math.isclose(est.predicted_team, res.team_survival, rel_tol=1e-12)
    assert est.team.contains(res.team_survival)
    # the same cells read on map 0 alone (no threat on the path) would predict survival 1
    assert montecarlo_survival(res, stack.first, trials=100, model=model).predicted_team == 1.0
    assert res.team_survival < 0.9


def test_sampled_exposure_over_a_stack_converges_to_the_continuous_model():
    stack, _ = corridor_patrol()
    for wait in (True, False):
        res = sraf.plan(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle", wait=wait, model="continuous")
        e = sampled_exposure(res, stack, n_time=400, n_points=400)
        assert e.time_integral == pytest.approx(-res.log_team_survival, rel=2e-2, abs=1e-9)


def test_sweep_axes_horizons_afters_waits():
    base = {"maps": [{"generator": "paper", "size": 8}], "formations": ["column"], "robots": 2}
    plain = parse_config(base).runs
    sw = parse_config(base | {"horizons": [7, "none"], "afters": ["hold"], "waits": [True]}).runs
    assert len(sw) == 2 and [r.settings.get("horizon") for r in sw] == [7, None]
    assert all(r.settings["wait"] is True and "after" not in r.settings for r in sw)
    assert "horizon" not in plain[0].settings and plain[0].key == parse_config(base | {"afters": "hold"}).runs[0].key
    row = execute_run(sw[0])
    want = sraf.plan(sraf.paper_environment(0, size=8), "column", robots=2, horizon=7, wait=True)
    assert row["error"] is None and row["objective"] == pytest.approx(want.objective, rel=1e-12)
    with pytest.raises(sraf.SrafError, match="afters: after 'cylce' is unknown"):
        parse_config(base | {"afters": ["cylce"]})


def test_irsim_replay_over_a_stack_waits_and_reads_each_steps_map():
    pytest.importorskip("irsim")
    from sraf.evaluate.replay import replay

    stack, _ = corridor_patrol()
    res = sraf.plan(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle")
    assert res.poses[1] == res.poses[0]  # it waits first
    rp = replay(res, stack)
    assert rp.arrived
    tr = rp.trajectories[0]
    # during the wait (the first time unit) the robot stays on its start cell (x = col 1, y = row 2)
    still = tr[tr[:, 0] <= 0.9]
    assert len(still) > 1 and np.allclose(still[:, 1:3], [1.0, 2.0], atol=0.05)
    # what it drove, read map by map, is close to the grid plan's own sampled exposure over the stack
    grid = sampled_exposure(res, stack, n_time=rp.exposure.n_time, n_points=rp.exposure.n_points)
    assert rp.exposure.time_integral == pytest.approx(grid.time_integral, rel=0.15)
    assert grid.time_integral > 0  # the move after the wait crosses (1, 1) while the guard is on it


def test_exact_exposure_over_a_stack_is_the_sampled_metrics_limit():
    from sraf.evaluate.exposure import exact_exposure

    stack, _ = corridor_patrol()
    for wait in (True, False):
        res = sraf.plan(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle", wait=wait)
        exact = exact_exposure(res, stack)
        sampled = sampled_exposure(res, stack, n_time=400, n_points=400)
        assert sampled.time_integral == pytest.approx(exact.time_integral, rel=2e-2, abs=1e-9)
    # waiting at (2, 1) [harmless] then crossing (1, 1) while the guard stands on it (map 1): half of the move
    # is on (1, 1) at harm 0.9, so the time integral is 0.5 * -ln 0.1; the move after it (map 2) is harmless
    assert exact_exposure(sraf.plan(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle"),
                          stack).time_integral == pytest.approx(0.5 * -math.log(0.1), rel=1e-12)


def test_compare_over_a_stack():
    sc = load_scenario(EXAMPLES / "patrol.toml").updated(candidates=["column", "line"], formation=None)
    best, choice = solve_scenario(sc)
    assert choice is not None and best.map_steps and len(choice.table) == 2


def test_sweep_over_an_npy_stack(tmp_path):
    stack = np.random.default_rng(1).uniform(0.0, 0.5, (4, 8, 8))
    np.save(tmp_path / "st.npy", stack)
    runs = parse_config({"maps": [{"file": "st.npy"}], "afters": ["hold", "cycle"], "horizons": [12]},
                        base=tmp_path).runs
    assert [r.settings.get("after") for r in runs] == [None, "cycle"]
    for r, after in zip(runs, ("hold", "cycle")):
        row = execute_run(r)
        want = sraf.plan(stack, after=after, horizon=12)
        assert row["error"] is None and row["objective"] == pytest.approx(want.objective, rel=1e-12)
        assert row["metric"] == pytest.approx(sampled_exposure(want, as_stack(stack)).metric, rel=1e-12)


def as_stack(a):
    return sraf.MapStack(tuple(sraf.ThreatMap(m) for m in a))


def test_a_stack_reads_like_a_map_where_pictures_need_it():
    stack, obst = corridor_patrol()
    assert stack.harm.shape == (4, 4, 3) and np.array_equal(stack.obstacles, obst)
    assert stack.resolution == 1.0 and stack.origin == (0.0, 0.0) and np.array_equal(stack.free, ~obst)


def test_sweep_whose_time_dimension_cannot_fit_is_refused_up_front(tmp_path, monkeypatch):
    """The time states multiply the poses: a sweep is refused when read, not run by run hours later."""
    from sraf import memory

    base = {"maps": [{"generator": "paper", "size": 60}], "formations": ["column"], "robots": 2}
    parse_config(base | {"horizons": [50]})  # fits
    monkeypatch.setattr(memory, "available_memory", lambda: 16 * 2**20)  # a 16 MB machine
    parse_config(base)  # a 2-D plan still fits
    # a horizon of 20 000 counts as the 3600 (state, pose) nodes it can bind over (budget.binding_states):
    # 26 MB of moves for the pass by step
    with pytest.raises(sraf.SrafError, match=r"horizons|x 3600 time states"):
        parse_config(base | {"horizons": [20_000]})
    monkeypatch.setattr(memory, "available_memory", lambda: 64 * 2**20)  # the stack loads, its plan cannot fit
    np.save(tmp_path / "st.npy", np.random.default_rng(1).uniform(0.0, 0.5, (600, 60, 60)))
    with pytest.raises(sraf.SrafError, match="600 maps"):
        parse_config({"maps": [{"file": "st.npy"}], "formations": ["column"], "robots": 2}, base=tmp_path)
