"""Ranking candidates: the order of compare's rows, failing candidates, Row's JSON, choose's table."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

import sraf
from sraf import Choice, Comparison, NoPathError, PlanResult, PlanSettings, Row, SettingsError, SrafError, make_formation
from sraf.search import ranking
from sraf.search.ranking import candidates, compare


def outcome(log_objective, log_pts, steps, log_team=None, survivors=1.0):
    """What the ranker reads of a plan."""
    log_team = log_objective if log_team is None else log_team
    return SimpleNamespace(objective=math.exp(log_objective), log_objective=log_objective, log_pts_value=log_pts,
                           team_survival=math.exp(log_team), log_team_survival=log_team,
                           expected_survivors=survivors, steps=steps)


@pytest.fixture
def fake_plans(monkeypatch):
    """Make compare's planner return the given outcomes (or raise the given errors), in candidate order."""
    def install(outcomes):
        it = iter(outcomes)

        def run_plan(tmap, settings):
            out = next(it)
            if isinstance(out, Exception):
                raise out
            return out
        monkeypatch.setattr(ranking, "run_plan", run_plan)
    return install


def settings_list(n, **kw):
    # distinct candidates that tell their order: robot 0 starts in column i
    return [PlanSettings.build("column", robots=2, start=(5, i), **kw) for i in range(n)]


HARM = np.full((6, 8), 0.1)


def test_rows_rank_by_sort_key_then_pts_then_steps_then_order(fake_plans):
    plans = [
        outcome(-1.0, -2.0, 5),                   # 0: worst pts among the -1.0 objectives
        outcome(-1.0, -1.5, 7),                   # 1: better pts than 0
        outcome(-1.0, -1.5, 4),                   # 2: same as 1, fewer steps
        outcome(-1.0, -1.5, 4),                   # 3: a full tie with 2: keeps its place after it
        outcome(-0.5, -9.0, 9),                   # 4: the best objective, however poor the rest
        NoPathError("no path: cut off"),          # 5: fails: last
        sraf.FormationError("does not fit"),      # 6: fails too, after 5
        outcome(-math.inf, -math.inf, 2),         # 7: a plan of value 0 still ranks above failures
    ]
    fake_plans(plans)
    cmp = compare(HARM, settings_list(8))
    want = [plans[i] for i in (4, 2, 3, 1, 0, 7)] + [None, None]
    assert len(cmp.results) == 8 and all(got is w for got, w in zip(cmp.results, want))
    assert [r.error for r in cmp.rows] == [None] * 6 + ["no path: cut off", "does not fit"]
    assert [r.steps for r in cmp.rows] == [9, 4, 4, 7, 5, 2, None, None]
    assert cmp.sort == "objective"


def test_the_tie_between_equal_rows_keeps_the_candidates_order(fake_plans):
    a, b = outcome(-1.0, -1.0, 3), outcome(-1.0, -1.0, 3)
    fake_plans([a, b])
    cmp = compare(HARM, settings_list(2))
    assert cmp.results == (a, b)
    fake_plans([b, a])
    assert compare(HARM, settings_list(2)).results == (b, a)


@pytest.mark.parametrize(
    "sort, want",
    [("objective", [0, 1, 2]), ("team_survival", [1, 2, 0]), ("expected_survivors", [2, 0, 1])],
)
def test_sort_keys(fake_plans, sort, want):
    plans = [outcome(-0.1, -0.1, 1, log_team=-3.0, survivors=1.5),
             outcome(-0.2, -0.2, 1, log_team=-1.0, survivors=1.0),
             outcome(-0.3, -0.3, 1, log_team=-2.0, survivors=1.9)]
    fake_plans(plans)
    cmp = compare(HARM, settings_list(3), sort=sort)
    assert cmp.results == tuple(plans[i] for i in want)


def test_default_sort_is_objective_only_when_the_criteria_agree(fake_plans):
    fake_plans([outcome(-0.1, -0.1, 1, log_team=-3.0), outcome(-0.2, -0.2, 1, log_team=-1.0)])
    mixed = [PlanSettings.build("line", team="tspr"), PlanSettings.build("line", team="tsvi")]
    cmp = compare(HARM, mixed)
    assert cmp.sort == "team_survival" and [r.team for r in cmp.rows] == ["tsvi", "tspr"]
    fake_plans([outcome(-0.1, -0.1, 1), outcome(-0.2, -0.2, 1)])
    assert compare(HARM, [PlanSettings.build("line", path="pmm"), PlanSettings.build("wedge", path="pmm")]).sort \
        == "objective"


def test_bad_sort_key_and_no_candidates():
    with pytest.raises(SettingsError, match="^sort key 'speed' is unknown; choose one of objective, team_survival"):
        compare(HARM, settings_list(1), sort="speed")
    with pytest.raises(SrafError, match="no candidates to compare"):
        compare(HARM, [])


def test_failing_candidates_are_rows_with_their_error():
    harm = np.full((4, 4), 0.1)
    obstacles = np.zeros((4, 4), bool)
    obstacles[2, :] = True  # a wall: nothing crosses bottom to top
    ok = PlanSettings.build([(0, 0)], start=(1, 0), goal="top")
    walled = PlanSettings.build([(0, 0)], start=(3, 0), goal="top")
    too_tall = PlanSettings.build("column", robots=5, start="bottom")
    calls = []
    cmp = compare(sraf.ThreatMap(harm, obstacles), [walled, too_tall, ok], on_progress=lambda: calls.append(1))
    assert len(calls) == 3
    assert [r.error is None for r in cmp.rows] == [True, False, False]
    assert cmp.results[0].poses == ((0, 1, 0), (0, 0, 0)) and cmp.results[1:] == (None, None)
    wall, tall = cmp.rows[1], cmp.rows[2]
    assert wall.error.startswith("no path: the goal (side 'top') is unreachable from the start (cell (3, 0))")
    assert tall.error.startswith("start side 'bottom': the formation (layer 0) fits nowhere")
    assert (tall.formation, tall.robots, tall.steps, tall.layers) == ("column", 5, None, None)
    assert (tall.objective, tall.log_objective, tall.team_survival, tall.expected_survivors) == (0.0, -math.inf, 0.0, 0.0)
    # with no plan at all, best says why
    only_bad = compare(sraf.ThreatMap(harm, obstacles), [walled, too_tall])
    with pytest.raises(NoPathError, match="^no candidate has a path: custom rot 0: no path: .*; column rot 0: start side"):
        _ = only_bad.best


def test_real_rows_are_the_plans_of_their_candidates():
    harm = sraf.paper_environment(3)
    cands = candidates(PlanSettings.build(model="continuous"), ["column", "wedge"], robots=3, rotation_steps=[0, 90])
    cmp = compare(harm, cands)
    assert isinstance(cmp, Comparison) and len(cmp.rows) == 4
    logs = [r.log_objective for r in cmp.rows]
    assert logs == sorted(logs, reverse=True)
    for row, res in zip(cmp.rows, cmp.results):
        direct = sraf.plan(harm, row.formation, robots=row.robots, rotation_step=row.rotation_step, model="continuous")
        assert (res.poses, res.log_objective) == (direct.poses, direct.log_objective)
        assert (row.objective, row.log_objective, row.team_survival, row.steps, row.layers) == (
            direct.objective, direct.log_objective, direct.team_survival, direct.steps, len(direct.layers))
        assert row.expected_survivors == pytest.approx(sum(direct.robot_survival), rel=1e-15)
        assert (row.team, row.path, row.model, row.error) == ("tspr", "pts", "continuous", None)


def test_candidates_are_every_combination():
    base = PlanSettings.build(start=(5, 2), goal=(0, 2), connectivity=4)
    f = make_formation("line", robots=5, spacing=2)
    cands = candidates(base, [f, "wedge"], robots=3, rotation_steps=[0, 90], teams=["tspr", "tsvi"],
                       models=["discrete", "continuous"])
    assert len(cands) == 2 * 2 * 2 * 2
    combos = {(s.formation.name, s.formation.robots, s.formation.spacing, s.formation.rotation_step, s.team, s.model)
              for s in cands}
    assert len(combos) == 16
    assert {(n, k, sp) for n, k, sp, *_ in combos} == {("line", 5, 2), ("wedge", 3, 1)}
    assert all((s.start, s.goal, s.connectivity, s.path) == ((5, 2), (0, 2), 4, "pts") for s in cands)
    assert [s.formation.name for s in candidates(base, "all", robots=4)] == ["column", "line", "wedge", "diamond"]
    assert candidates(base) == [base]


def test_row_to_dict_is_strict_json_with_minus_inf_logs():
    harm = np.array([[0.1, 0.1], [1.0, 1.0], [0.1, 0.1]])  # every crossing enters a harm-1 cell
    cmp = compare(harm, [PlanSettings.build([(0, 0)]), PlanSettings.build("column", robots=4)])
    good, failed = cmp.rows
    assert good.log_objective == -math.inf and good.error is None
    d = good.to_dict()
    assert (d["log_objective"], d["log_team_survival"], d["objective"]) == ("-inf", "-inf", 0.0)
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    f = failed.to_dict()
    assert (f["log_objective"], f["log_team_survival"], f["steps"]) == (None, None, None) and f["error"]
    json.dumps(f, allow_nan=False)
    assert set(d) == {"formation", "robots", "rotation_step", "team", "path", "model", "objective", "log_objective",
                      "team_survival", "log_team_survival", "expected_survivors", "steps", "layers", "error"}


def test_choose_table_is_the_comparisons_rows():
    harm = sraf.paper_environment(1)
    ch = sraf.choose(harm, ["column", "line", "wedge"], robots=3, rotation_steps=[0, 90], model="continuous")
    assert isinstance(ch, Choice) and isinstance(ch.best, PlanResult)
    assert isinstance(ch.table, tuple) and all(isinstance(r, Row) for r in ch.table)
    cmp = compare(harm, candidates(PlanSettings.build(model="continuous"), ["column", "line", "wedge"], robots=3,
                                   rotation_steps=[0, 90]))
    assert ch.table == cmp.rows
    assert (ch.best.formation.name, ch.best.formation.rotation_step) == (ch.table[0].formation, ch.table[0].rotation_step)
    assert ch.best.log_objective == ch.table[0].log_objective
    # candidates without a plan stay in the table, last, with their error
    ch = sraf.choose(harm, ["line", "column", "wedge"], robots=3, goal=(0, 0))
    assert [(r.formation, r.error is None) for r in ch.table] == [("column", True), ("line", False), ("wedge", False)]
    assert ch.table[1].error.startswith("goal (0, 0) is invalid in every layer: robot 1 would be at (0, -1)")
    assert ch.best.formation.name == "column"
