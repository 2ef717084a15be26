"""Plans over time (docs/model.md §5.2) and the survival / arrival-time front (§5.3), against an independent reference.

``tests/reference_time.py`` builds the time-expanded graph explicitly from
docs/model.md (networkx without a horizon, a plain DP over all walks with one).
Every returned path is re-evaluated there from its poses and the maps of its
steps; small cases are checked against brute force over every walk; a
hand-built patrol shows waiting strictly beating every path that does not wait.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import reference as R
import reference_time as RT
import sraf
from reference import assert_log_close
from sraf.model.timeline import MapStack, Patrol, as_map_stack, map_steps, patrol_stack
from sraf.search.ranking import solve_scenario

NEG_INF = float("-inf")
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"



def ln(x):
    return math.log(x) if x > 0 else NEG_INF


FORMATIONS = {
    "single": (((0, 0),), {"formation": [(0, 0)]}, 0),
    "column2": (R.builtin_offsets("column", 2), {"formation": "column", "robots": 2}, 0),
    "column2-90": (R.builtin_offsets("column", 2), {"formation": "column", "robots": 2}, 90),
}


def tiny_stack(seed, t, shape=(4, 4), zeros=True):
    rng = np.random.default_rng(seed)
    stack = rng.uniform(0.0, 0.9, size=(t,) + shape)
    if zeros:  # exact zeros: ties to break
        stack[:, rng.integers(0, shape[0]), :] *= rng.integers(0, 2)
    return stack


def check_against_reference(stack, obst, fid, *, start, goal, team, path, model, after, wait, horizon):
    offs, fkw, step = FORMATIONS[fid]
    lats = RT.lattices(stack, obst, offs, model=model, rotation_step=step, connectivity=8)
    starts, goals = lats[0].start_poses(start), lats[0].goal_poses(goal)
    t = len(stack)
    if horizon is None:
        ref = RT.unbounded_best(lats, t, after, starts, goals, team, path, wait)
    else:
        ref = RT.horizon_best(lats, t, after, starts, goals, team, path, wait, horizon)
    kw = dict(fkw, start=start, goal=goal, team=team, path=path, model=model, rotation_step=step, after=after,
              wait=wait, horizon=horizon, obstacles=obst)
    if ref is None:
        with pytest.raises(sraf.NoPathError):
            sraf.plan(stack, **kw)
        return None
    res = sraf.plan(stack, **kw)
    assert_log_close(res.log_objective, ref[0], "objective")
    if path == "pmm":
        assert_log_close(ln(res.pts_value), ref[1], "pmm tie-break pts", tol=1e-7)
    poses = [tuple(int(x) for x in p) for p in res.poses]
    assert poses[0] in starts and poses[-1] in goals
    assert not any(p in goals for p in poses[:-1]), "goal poses are terminal"
    if horizon is not None:
        assert res.steps <= horizon
    if not wait:
        assert all(a != b for a, b in zip(poses, poses[1:]))
    layers = {int(j): tuple(map(tuple, o)) for j, o in res.layers.items()}
    obj, pts, rows = RT.evaluate(stack, obst, layers, poses, team=team, path=path, model=model, connectivity=8,
                                 after=after, wait=wait)
    assert_log_close(obj, res.log_objective, "re-evaluated objective")
    assert_log_close(pts, res.log_pts_value, "re-evaluated pts")
    R.assert_same_step_logs(res.step_log_survival, rows, len(offs), tol=1e-9)
    assert res.map_steps == tuple(RT.map_of(n, t, after) for n in range(len(poses)))
    return res


CASES = list(itertools.product(("discrete", "continuous"), ("tspr", "tsvi"), ("pts", "pmm"), ("hold", "cycle"),
                               (True, False), (None, 3, 7)))


@pytest.mark.parametrize("fid", ["single", "column2-90"])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_against_time_expanded_reference(case, fid):
    model, team, path, after, wait, horizon = CASES[case]
    seed = case * 7 + len(fid)
    t = 1 + seed % 3
    stack = tiny_stack(seed, t)
    obst = None
    if seed % 4 == 1:
        obst = np.zeros(stack.shape[1:], dtype=bool)
        obst[1, seed % 4] = True
    check_against_reference(stack, obst, fid, start="bottom", goal="top", team=team, path=path, model=model,
                            after=after, wait=wait, horizon=horizon)


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("after", ["hold", "cycle"])
def test_cell_to_cell_with_rotation(model, after):
    stack = tiny_stack(11, 3)
    check_against_reference(stack, None, "column2", start=(2, 1), goal=(0, 2), team="tspr", path="pts", model=model,
                            after=after, wait=True, horizon=None)


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("wait", [True, False])
def test_brute_force_over_all_walks(model, wait):
    # every walk of at most 5 steps on a 2x3 map of 3 maps: the plan and every front point
    stack = tiny_stack(5, 3, shape=(2, 3), zeros=False)
    offs = ((0, 0),)
    lats = RT.lattices(stack, None, offs, model=model, rotation_step=0, connectivity=8)
    starts, goals = lats[0].start_poses((1, 0)), lats[0].goal_poses((0, 2))
    horizon = 5
    walks = RT.all_walks(lats, 3, "cycle", starts, goals, "tspr", wait, horizon)
    best = max(v for _, v in walks)
    kw = dict(formation=[(0, 0)], start=(1, 0), goal=(0, 2), model=model, after="cycle", wait=wait)
    res = sraf.plan(stack, horizon=horizon, **kw)
    assert_log_close(res.log_objective, best, "plan vs all walks")
    assert tuple(tuple(int(x) for x in p) for p in res.poses) in {w for w, v in walks if abs(v - best) < 1e-12}
    f = sraf.front(stack, horizon=horizon, **kw)
    want, so_far = [], NEG_INF
    for n in range(horizon + 1):
        here = max((v for w, v in walks if len(w) - 1 <= n), default=None)
        if here is not None and here > so_far + 1e-12:
            want.append((n, here))
            so_far = here
    assert [p.steps for p in f] == [n for n, _ in want]
    for p, (_, v) in zip(f, want):
        assert_log_close(p.log_objective, v, f"front point at {p.steps}")
        assert p.plan.steps == p.steps
        assert_log_close(p.plan.log_objective, p.log_objective)


def test_2d_map_with_waits_off_is_todays_planner():
    harm = R_map(3)
    a = sraf.plan(harm, "wedge", robots=3, rotation_step=90)
    b = sraf.plan(harm, "wedge", robots=3, rotation_step=90, wait=False, after="hold")
    assert a.poses == b.poses and a.log_objective == b.log_objective
    assert np.array_equal(a.step_log_survival, b.step_log_survival)
    assert "wait" not in a.to_dict()["settings"] and "horizon" not in a.to_dict()["settings"] and not a.map_steps
    assert set(a.to_dict()) == set(sraf.plan(harm, "wedge", robots=3, rotation_step=90).to_dict())
    # the time-expanded search on the same map (a horizon long enough) finds the same optimum
    c = sraf.plan(harm, "wedge", robots=3, rotation_step=90, horizon=60)
    assert_log_close(c.log_objective, a.log_objective, "2-D through the time kernel", tol=1e-12)
    for model in ("discrete", "continuous"):
        a = sraf.plan(harm, "column", robots=2, model=model)
        d = sraf.plan(as_map_stack(harm), "column", robots=2, model=model, wait=False)
        assert_log_close(d.log_objective, a.log_objective, "one-map stack, no waits", tol=1e-12)


def R_map(seed, shape=(12, 10)):
    return sraf.paper_environment(seed, size=max(shape)).harm[: shape[0], : shape[1]]


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("path", ["pts", "pmm"])
@pytest.mark.parametrize("team", ["tspr", "tsvi"])
def test_one_map_stack_with_waits_has_the_same_optimum(model, path, team):
    harm = R_map(1)
    a = sraf.plan(harm, "column", robots=2, rotation_step=90, model=model, path=path, team=team)
    b = sraf.plan(harm[None], "column", robots=2, rotation_step=90, model=model, path=path, team=team)
    assert b.wait is True and b.map_steps == (0,) * len(b.poses)
    assert_log_close(b.log_objective, a.log_objective, "one-map stack with waits", tol=1e-12)


def corridor_patrol():
    """A 4x3 map whose only free column is 1; a threat crosses row 1 to and fro, on (1, 1) at odd steps."""
    obst = np.zeros((4, 3), dtype=bool)
    obst[:, [0, 2]] = True
    guard = Patrol(sraf.Threat((1, 0), 0.5, "step", 1.0, 0.9), ((1, 0), (1, 2)), 1.0)
    return patrol_stack((4, 3), [guard], obstacles=obst), obst


def test_hand_built_patrol_waiting_strictly_beats_every_path_that_does_not_wait():
    stack, _ = corridor_patrol()
    assert stack.steps == 4  # the loop (1,0) -> (1,2) -> (1,0) is 4 cells at 1 cell a step
    # harm at (1, 1) by step: the threat stands on it at steps 1 and 3 (range 0.5: its own cell only)
    assert [float(stack.at(n, "cycle").harm[1, 1]) for n in range(6)] == [0.0, 0.9, 0.0, 0.9, 0.0, 0.9]
    kw = dict(formation=[(0, 0)], start=(2, 1), goal=(0, 1), after="cycle")
    res = sraf.plan(stack, **kw)
    # wait one step at (2, 1), pass (1, 1) at step 2 when the threat is away: nothing harms the robot
    assert res.poses == ((0, 2, 1), (0, 2, 1), (0, 1, 1), (0, 0, 1))
    assert res.objective == 1.0
    # without waits the robot's row changes every step, so it is on row 1 at an odd step: harm 0.9
    no = sraf.plan(stack, wait=False, **kw)
    assert no.poses == ((0, 2, 1), (0, 1, 1), (0, 0, 1))
    assert math.isclose(no.objective, 1 - 0.9, rel_tol=1e-12)
    # and so is every walk without a wait, of any length up to 9 steps (brute force)
    lats = RT.lattices(stack.harm, stack.first.obstacles, ((0, 0),), model="discrete", rotation_step=0,
                       connectivity=8)
    walks = RT.all_walks(lats, 4, "cycle", [(0, 2, 1)], [(0, 0, 1)], "tspr", False, 9)
    assert walks and max(v for _, v in walks) <= math.log(0.1) + 1e-12


def test_example_patrol_scenario_waits():
    from sraf.formats.scenario import load_scenario

    sc = load_scenario(EXAMPLES / "patrol.toml")
    stack = sc.threat_map()
    assert isinstance(stack, MapStack) and stack.steps == 26 and sc.after == "cycle"
    res, _ = solve_scenario(sc, stack)
    assert any(a == b for a, b in zip(res.poses, res.poses[1:])), "the best plan waits"
    no = sraf.run_plan(stack, sc.plan_settings().replace(wait=False))
    assert not any(a == b for a, b in zip(no.poses, no.poses[1:]))
    assert res.log_objective > no.log_objective + 0.1
    # among equally safe plans the earliest: waiting longer than needed is free here, and not chosen
    f = sraf.search.timed.run_front(stack, sc.plan_settings().replace(horizon=res.steps + 10))
    assert f.best.steps == res.steps and math.isclose(f.best.log_objective, res.log_objective, rel_tol=1e-12)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("model", ["discrete", "continuous"])
def test_front_on_a_2d_map_ends_at_the_plan_and_strictly_increases(seed, model):
    harm = R_map(seed, (9, 7))
    p = sraf.plan(harm, "column", robots=2, rotation_step=90, model=model)
    f = sraf.front(harm, "column", robots=2, rotation_step=90, model=model)
    assert f.horizon == p.steps
    assert_log_close(f.best.log_objective, p.log_objective, "last point = plan", tol=1e-12)
    steps = [x.steps for x in f]
    objs = [x.log_objective for x in f]
    assert steps == sorted(set(steps)) and all(b > a for a, b in zip(objs, objs[1:]))
    for x in f:  # each point's plan has at most its steps, no waits on a 2-D map, re-evaluated
        assert x.plan.steps == x.steps and all(a != b for a, b in zip(x.plan.poses, x.plan.poses[1:]))
    # against the reference DP: the best pts within n moves, for every n
    lats = RT.lattices([harm], None, R.builtin_offsets("column", 2), model=model, rotation_step=90, connectivity=8)
    ref = RT.horizon_best(lats, 1, "hold", lats[0].start_poses("bottom"), lats[0].goal_poses("top"), "tspr", "pts",
                          False, p.steps)
    so_far, want = NEG_INF, []
    for n, v in enumerate(ref[2]):
        if v is not None and v > so_far + 1e-12:
            want.append(n)
            so_far = v
    assert steps == want


def test_front_on_a_stack_with_a_horizon():
    stack, obst = corridor_patrol()
    f = sraf.front(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle", horizon=6)
    # two steps (through the threat at step 1): 0.1; three (waiting once): 1.0
    assert [(p.steps, round(p.objective, 12)) for p in f] == [(2, 0.1), (3, 1.0)]
    d = f.to_dict()
    assert list(d["points"][0]) == ["steps", "objective", "log_objective", "poses", "cells", "step_log_survival"]


def test_horizon_changes_the_best_plan():
    stack, _ = corridor_patrol()
    res = sraf.plan(stack, [(0, 0)], start=(2, 1), goal=(0, 1), after="cycle", horizon=2)
    assert res.steps == 2 and math.isclose(res.objective, 0.1)


# ----------------------------------------------------------------------------- bad input


def test_stack_of_maps_of_different_shapes():
    with pytest.raises(sraf.MapError, match=r"map 1 of the stack has shape \(3, 4\), map 0 has \(4, 4\)"):
        sraf.plan([np.zeros((4, 4)), np.zeros((3, 4))])


def test_negative_horizon():
    with pytest.raises(sraf.SettingsError, match="^horizon must be at least 0, got -1$"):
        sraf.plan(np.zeros((4, 4)), horizon=-1)


def test_horizon_too_short_names_the_fewest_steps():
    with pytest.raises(sraf.NoPathError, match=r"^no path within 2 steps: .* takes 3 steps"):
        sraf.plan(np.zeros((4, 4)), [(0, 0)], start=(3, 0), goal=(0, 0), horizon=2)


def test_after_misspelled():
    with pytest.raises(sraf.SettingsError, match="after 'cylce' is unknown; choose one of hold, cycle"):
        sraf.plan(np.zeros((2, 4, 4)), after="cylce")


def test_patrol_waypoint_off_the_map():
    guard = Patrol(sraf.Threat((0, 0), 1.0), ((0, 0), (5, 1)), 1.0)
    with pytest.raises(sraf.MapError, match=r"patrol 0: waypoint \(5, 1\) is off the 4x4 map"):
        patrol_stack((4, 4), [guard])


def test_pmm_front_refused():
    with pytest.raises(sraf.SettingsError, match="pmm"):
        sraf.front(np.zeros((4, 4)), path="pmm", horizon=5)


def test_map_steps_and_stack_basics():
    assert list(map_steps(5, 2, "cycle")) == [0, 1, 0, 1, 0]
    assert list(map_steps(5, 2, "hold")) == [0, 1, 1, 1, 1]
    s = as_map_stack(np.zeros((2, 3, 3)))
    assert isinstance(s, MapStack) and s.steps == 2


def test_a_plan_over_time_that_cannot_fit_is_refused_up_front(monkeypatch):
    import sraf.budget

    monkeypatch.setattr(sraf.memory, "available_memory", lambda: 10_000_000)
    stack = np.zeros((20, 100, 100))
    # the unbounded search over the stack's 20 time states runs first (it is the plan when it arrives
    # within the horizon, as here in 99 steps): it is what cannot fit
    with pytest.raises(sraf.ResourceError, match=r"^the plan over time: \(1 layers x 100 x 100 poses x 20 time "
                                                 r"states, 20 maps\) needs .* use a shorter horizon"):
        sraf.plan(stack, [(0, 0)], horizon=400)
    monkeypatch.setattr(sraf.memory, "available_memory", lambda: 400_000_000)
    assert sraf.plan(stack, [(0, 0)]).steps == 99
    assert sraf.plan(stack, [(0, 0)], horizon=400).steps == 99


def test_hand_worked_wait_in_both_models():
    # one robot, start (1, 0), goal (0, 0); map 0: harm 0.5 below, 0.9 above; map 1: 0.5 below, 0 above
    stack = np.array([[[0.9], [0.5]], [[0.0], [0.5]]])
    kw = dict(formation=[(0, 0)], start=(1, 0), goal=(0, 0))
    # continuous: going at once sweeps half of each cell under map 0: 0.5 ln 0.5 + 0.5 ln 0.1 (= ln 0.2236);
    # waiting costs 1 ln 0.5 under map 0, then the move under map 1 is 0.5 ln 0.5 + 0.5 ln 1: 1.5 ln 0.5 (= ln 0.3536)
    c = sraf.plan(stack, model="continuous", **kw)
    assert c.poses == ((0, 1, 0), (0, 1, 0), (0, 0, 0))
    assert math.isclose(c.objective, 0.5 ** 1.5, rel_tol=1e-12)
    assert np.allclose(c.step_log_survival, [[math.log(0.5)], [0.5 * math.log(0.5)]], rtol=1e-12, atol=0)
    no = sraf.plan(stack, model="continuous", wait=False, **kw)
    assert math.isclose(no.objective, math.sqrt(0.5 * 0.1), rel_tol=1e-12)
    # discrete: the start counts under map 0 (0.5); entering (0, 0) at step 1 under map 1 is harmless: 0.5.
    # waiting would count (1, 0) again under map 1: 0.25; so the discrete plan goes at once
    d = sraf.plan(stack, model="discrete", **kw)
    assert d.poses == ((0, 1, 0), (0, 0, 0)) and d.objective == 0.5


@pytest.mark.parametrize("stop_value", [0, 1])
def test_time_kernels_stop_on_the_flag(stop_value):
    from sraf.search import timed
    from sraf.search._timekernel import CHECK_EVERY, search_time, sweep_time
    from sraf.settings import PlanSettings

    stack = as_map_stack(np.random.default_rng(0).uniform(0.3, 0.5, (3, 200, 200)))  # even: a wide search
    pb = timed._Problem(stack, PlanSettings.build([(0, 0)], start=(199, 100), goal=(0, 100), horizon=210), True, 211,
                        True)
    stop = np.array([stop_value], dtype=np.uint8)
    nxt, mp = timed._time_states(3, "hold")
    pred = np.empty(3 * pb.lat.n_poses, dtype=np.int64)
    node, _, settled = search_time(*pb.kernel_args(), nxt, mp, True, pb.src, pb.src_cost, False, np.inf, pred,
                                   pb.lat.travel, pb.tw.move_cost, pb.ties, stop)
    choice = np.empty((211, pb.lat.n_poses), dtype=np.int16)
    best = [np.full(211, np.inf), np.full(211, np.inf), np.full(211, -1, dtype=np.int64)]
    _, stopped = sweep_time(*pb.kernel_args(), map_steps(211, 3, "hold"), True, pb.src, pb.src_cost, False, np.inf,
                            choice, pb.lat.travel, pb.tw.move_cost, *best, pb.togo(), stop)
    if stop_value:
        assert (node, settled) == (-2, CHECK_EVERY + 1) and stopped
    else:
        assert node >= 0 and settled > CHECK_EVERY + 1 and not stopped and (best[2] >= 0).any()


@pytest.mark.parametrize("horizon", [None, 8])
def test_move_costs_of_their_own_count_in_both_time_kernels(horizon, monkeypatch):
    # a library's reshape cost is a cost per move type added to the pose entered (node weights): give every
    # diagonal move a cost of 10 and the best walk from corner to corner takes 6 orthogonal steps, not 3 diagonals
    from sraf.search import timed

    real = timed.time_weights

    def costed(lat, stack, settings, pipe=None):
        tw = real(lat, stack, settings, pipe)
        diagonal = np.array([abs(m.dr) + abs(m.dc) == 2 for m in lat.moves], dtype=float) * 10.0
        return timed.TimeWeights(tw.node_cost, tw.edge_cost, tw.edges, tw.flags, diagonal)

    monkeypatch.setattr(timed, "time_weights", costed)
    stack = np.full((2, 4, 4), 0.1)
    res = sraf.plan(stack, [(0, 0)], start=(3, 0), goal=(0, 3), wait=False, horizon=horizon)
    assert res.steps == 6 and all(abs(a[1] - b[1]) + abs(a[2] - b[2]) == 1 for a, b in zip(res.poses, res.poses[1:]))
    assert math.isclose(res.log_objective, 7 * math.log(0.9), rel_tol=1e-12)  # 7 poses at 0.9, no move costs
    # within 5 steps (the pass by step: the unbounded optimum takes 6) one diagonal is needed, and one is best:
    # d diagonals take 6 - d steps and cost 10 d, so d = 1 (without the costs: 3 diagonals in 3 steps)
    res = sraf.plan(stack, [(0, 0)], start=(3, 0), goal=(0, 3), wait=False, horizon=5)
    diagonals = sum(abs(a[1] - b[1]) + abs(a[2] - b[2]) == 2 for a, b in zip(res.poses, res.poses[1:]))
    assert res.steps == 5 and diagonals == 1
