"""``res.losses``: where survival was lost, split into the background, each threat and the reshape cost (docs/model.md §6.3).

The sums are checked on many seeded plans (both models, tspr/tsvi, pts/pmm, line-of-sight threats,
shielding, vulnerability, a library with a reshape cost, stacks with patrols), and each source's
part against an independent reading of the harm: :func:`sraf.model.harm.pose_exposure` (a Python
loop over one pose's robots and threats) for the discrete model.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import sraf
from sraf.errors import SrafError
from sraf.formats.result_schema import ResultError, check_result
from sraf.model.harm import Harm, pose_exposure
from sraf.model.maps import Threat, ThreatMap
from sraf.model.survival import SourceRows, path_losses, source_step_log_survival
from sraf.model.timeline import MapStack, Patrol, patrol_stack

REL = 1e-12
#: below this a loss is a rounding of 0 (sums of a few values of order 1: a few ulps)
ABS = 1e-14
PROFILES = ("step", "linear", "gaussian", "exponential")


def close(a: float, b: float) -> bool:
    a, b = float(a), float(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=REL, abs_tol=ABS)


def _threats(rng, h, w, n):
    out = []
    for _ in range(n):
        pos = (float(rng.uniform(-2, h + 1)), float(rng.uniform(-2, w + 1)))
        out.append(Threat(pos, float(rng.uniform(2.0, 6.0)), PROFILES[int(rng.integers(4))],
                          float(rng.uniform(0.5, 1.0)), float(rng.uniform(0.2, 0.9)),
                          line_of_sight=bool(rng.random() < 0.5)))
    return out


def _random_plan(seed: int):
    """A seeded plan over the space of settings; ``None`` when that combination has no plan."""
    rng = np.random.default_rng(seed)
    h, w = (int(x) for x in rng.integers(7, 11, size=2))
    bg = rng.uniform(0.0, 0.3, (h, w)) * (rng.random((h, w)) < 0.6)
    obstacles = rng.random((h, w)) < 0.08
    obstacles[:3] = obstacles[-3:] = False
    robots = int(rng.integers(1, 4))
    formation = ("line", "column", "wedge")[int(rng.integers(3))] if robots > 1 else "line"
    model = ("discrete", "continuous")[int(rng.integers(2))]
    kw = dict(robots=robots, model=model, team=("tspr", "tsvi")[int(rng.integers(2))],
              path=("pts", "pmm")[int(rng.integers(2))], rotation_step=(0, 90)[int(rng.integers(2))],
              connectivity=(8, 16)[int(rng.integers(2))], start="bottom", goal="top", obstacles=obstacles,
              threats=_threats(rng, h, w, int(rng.integers(0, 4))))
    if model == "discrete" and rng.random() < 0.5:
        kw["shielding"] = float(rng.choice([0.5, 1.0]))
    if rng.random() < 0.5:
        kw["vulnerability"] = [float(x) for x in rng.choice([0.5, 1.0, 2.0], robots)]
    if robots == 3 and rng.random() < 0.4:
        kw["reshape"] = ["column" if formation != "column" else "line"]
        kw["reshape_cost"] = float(rng.choice([0.0, 0.3]))
    try:
        return sraf.plan(ThreatMap(bg, name=f"case {seed}"), formation, **kw)
    except SrafError:
        return None


def _random_stack_plan(seed: int):
    """A seeded plan over a patrol stack (the patrol a source or combined into the grids) or a stack of arrays."""
    rng = np.random.default_rng(10_000 + seed)
    h, w = (int(x) for x in rng.integers(7, 10, size=2))
    robots = int(rng.integers(1, 4))
    model = ("discrete", "continuous")[int(rng.integers(2))]
    kw = dict(robots=robots, model=model, team=("tspr", "tsvi")[int(rng.integers(2))],
              path=("pts", "pmm")[int(rng.integers(2))], start="bottom", goal="top",
              after=("hold", "cycle")[int(rng.integers(2))])
    if rng.random() < 0.5:
        guard = Threat((0, 0), float(rng.uniform(2, 4)), "linear", 1.0, float(rng.uniform(0.3, 0.9)),
                       line_of_sight=bool(rng.random() < 0.5))
        walk = Patrol(guard, ((float(h // 2), 0.0), (float(h // 2), float(w - 1))), 1.0)
        stack = patrol_stack((h, w), [walk], threats=_threats(rng, h, w, int(rng.integers(0, 3))),
                             background=rng.uniform(0, 0.2, (h, w)), separate=bool(rng.random() < 0.5))
        if model == "discrete" and rng.random() < 0.5:
            kw["shielding"] = 1.0
    else:
        stack = MapStack(tuple(ThreatMap(rng.uniform(0, 0.3, (h, w))) for _ in range(int(rng.integers(2, 5)))))
    if rng.random() < 0.5:
        kw["vulnerability"] = [float(x) for x in rng.choice([0.5, 1.0, 2.0], robots)]
    try:
        return stack, sraf.plan(stack, "column" if robots > 1 else "line", **kw)
    except SrafError:
        return None


def check_sums(res) -> None:
    """The sums of docs/model.md §6.3, to 1e-12 relative."""
    lo = res.losses
    rows = np.asarray(res.step_log_survival)
    S = len(lo["sources"])
    assert lo["sources"][0] == "background" and lo["sources"][-1] == "reshape"
    n_t = len(res.threats)
    patrols = [n for n in lo["sources"][1 + n_t:-1]]
    assert list(lo["sources"][1:1 + n_t]) == [f"threat {t}" for t in range(n_t)]
    # a stack's source that is neither in the plan's list nor a patrol (its sources move, its static ones are not
    # listed in res.threats): "other threats"
    assert all(n.startswith("patrol ") for n in patrols[:-1]), lo["sources"]
    assert not patrols or patrols[-1].startswith("patrol ") or patrols[-1] == "other threats"
    assert lo["by_robot"].shape == (len(res.robot_survival), S)
    assert lo["by_step"].shape == (len(rows), S) and lo["total"].shape == (S,)
    for a in (lo["by_robot"], lo["by_step"], lo["total"]):
        assert (a >= 0).all() and not np.isnan(a).any()
    # each robot: its -ln survival (the reshape column 0: a cost is no harm)
    for i in range(rows.shape[1]):
        assert close(lo["by_robot"][i].sum(), -rows[:, i].sum()), (i, lo["by_robot"][i], rows[:, i].sum())
    assert (lo["by_robot"][:, -1] == 0).all()
    # the reshape cost, on the steps that change shape
    cost = res.settings.reshape_cost
    assert close(lo["total"][-1], cost * len(res.reshape_steps))
    # every column: the path's pts value under its team criterion
    assert close(lo["total"].sum(), -res.log_pts_value), (lo["total"], res.log_pts_value)
    assert np.array_equal(lo["total"], lo["by_step"].sum(axis=0) + 0.0)
    if res.settings.team == "tspr":
        assert close(lo["total"][:-1].sum(), -res.log_team_survival)
        for n in range(len(rows)):  # the team, step by step
            assert close(lo["by_step"][n, :-1].sum(), -rows[n].sum())
        for s in range(S - 1):
            assert close(lo["total"][s], lo["by_robot"][:, s].sum())
    else:  # tsvi: each step's weakest robot
        for n in range(len(rows)):
            assert close(lo["by_step"][n, :-1].sum(), -rows[n].min())


def check_against_pose_exposure(res) -> None:
    """Discrete, one map: each robot's loss to each source, pose by pose from pose_exposure (an independent loop)."""
    tmap = res.threat_map  # the background grid and the obstacles, its threats listed apart
    harm = Harm.of(ThreatMap(tmap.harm, tmap.obstacles, threats=res.threats), shielding=res.settings.shielding,
                   vulnerability=res.settings.vulnerability)
    k = len(res.robot_survival)
    want = np.zeros((k, 1 + len(res.threats)))
    for cells in res.cells:
        e = pose_exposure(harm, cells)
        with np.errstate(divide="ignore"):
            want[:, 0] -= np.log1p(-e.background)
            want[:, 1:] -= np.log1p(-e.threat_harm)
    got = res.losses["by_robot"][:, :-1]
    for i in range(k):
        for s in range(want.shape[1]):
            assert close(got[i, s], want[i, s]), (i, s, got[i, s], want[i, s])


@pytest.mark.parametrize("block", range(4))
def test_losses_sum_on_many_seeded_plans(block):
    seen = {"discrete": 0, "continuous": 0, "tsvi": 0, "pmm": 0, "los": 0, "shielding": 0, "vulnerability": 0,
            "reshape": 0}
    done = 0
    for seed in range(block * 40, block * 40 + 40):
        case = _random_plan(seed)
        if case is None:
            continue
        res = case
        check_sums(res)
        if res.settings.model == "discrete":
            check_against_pose_exposure(res)
        s = res.settings
        seen[s.model] += 1
        seen["tsvi"] += s.team == "tsvi"
        seen["pmm"] += s.path == "pmm"
        seen["los"] += any(t.line_of_sight for t in res.threats)
        seen["shielding"] += s.shielding > 0
        seen["vulnerability"] += s.vulnerability is not None
        seen["reshape"] += bool(res.reshape_steps) and s.reshape_cost > 0
        done += 1
    assert done >= 25, done
    assert all(v > 0 for k, v in seen.items() if k != "reshape"), seen  # reshapes: test_reshape_costs below


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("team", ["tspr", "tsvi"])
def test_reshape_costs(model, team):
    """A line that must change into a column to pass a corridor, at a reshape cost: it lands on the steps that change shape."""
    obstacles = np.zeros((12, 7), bool)
    obstacles[4:8, :3] = obstacles[4:8, 4:] = True
    res = sraf.plan(np.full((12, 7), 0.02), "line", robots=3, obstacles=obstacles, reshape=["column"],
                    reshape_cost=0.3, model=model, team=team, start="bottom", goal="top",
                    threats=[Threat((2.0, 3.0), 3.0, "linear", 1.0, 0.4, line_of_sight=True)])
    assert res.reshape_steps
    check_sums(res)
    off = 0 if res.settings.move.counts_start else 1
    assert np.flatnonzero(res.losses["by_step"][:, -1]).tolist() == [n - off for n in res.reshape_steps]


@pytest.mark.parametrize("block", range(2))
def test_losses_sum_over_stacks_and_patrols(block):
    done = models = 0
    for seed in range(block * 15, block * 15 + 15):
        case = _random_stack_plan(seed)
        if case is None:
            continue
        _, res = case
        check_sums(res)
        done += 1
        models |= 1 << (res.settings.model == "continuous")
    assert done >= 8 and models == 3


def test_a_patrol_source_is_a_threat_of_its_own_step_by_step():
    """A line-of-sight guard on patrol, a source of every step's map: "patrol 0", what it alone costs on each map."""
    guard = Threat((0, 0), 6.0, "linear", 1.0, 0.8, line_of_sight=True)
    stack = patrol_stack((9, 9), [Patrol(guard, ((4.0, 0.0), (4.0, 8.0)), 1.0)], background=np.full((9, 9), 0.01))
    res = sraf.plan(stack, "column", robots=2, start="bottom", goal="top", after="cycle")
    check_sums(res)
    lo = res.losses
    assert lo["sources"] == ("background", "patrol 0", "reshape")
    want = 0.0
    for n, cells in enumerate(res.cells):  # discrete: pose n under map n
        m = stack.maps[res.map_steps[n]]
        e = pose_exposure(ThreatMap(np.zeros(m.shape), threats=m.threats), cells)
        want -= np.log1p(-e.threat_harm).sum()
    assert lo["total"][1] > 0 and close(lo["total"][1], want)


def test_a_patrol_combined_into_the_grids_is_split_out_of_them():
    """examples/patrol.toml: the guard (no line of sight) is combined into each step's grid, and still has its own loss."""
    from pathlib import Path

    from sraf.formats.scenario import load_scenario
    from sraf.search.ranking import solve_scenario

    sc = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "patrol.toml")
    stack = sc.threat_map()
    assert stack.patrols and not any(m.threats for m in stack.maps)  # the case under test
    res = solve_scenario(sc, stack)[0]
    check_sums(res)
    lo = res.losses
    assert lo["sources"] == ("background", "threat 0", "patrol 0", "reshape")
    assert lo["total"][0] == 0.0  # the grids hold nothing but the combined threats: no rounding left to it
    # the same stack with every threat a source of its maps
    apart = patrol_stack(stack.shape, stack.patrols, threats=res.threats, obstacles=stack.obstacles,
                         steps=stack.steps, separate=True)
    kw = dict(threats=res.threats, after=res.settings.after)
    a = source_step_log_survival(apart, np.asarray(res.cells), "discrete", **kw)
    b = source_step_log_survival(stack, np.asarray(res.cells), "discrete", **kw)
    assert a.names == b.names == lo["sources"][:-1]
    assert np.allclose(a.rows, b.rows, rtol=0, atol=1e-12)
    # the plan waits for the guard to pass; a team walking straight up column 8 meets it
    walk = np.array([[(r, 8), (r + 1, 8), (r + 2, 8)] for r in range(11, -1, -1) if r + 2 < stack.shape[0]])
    a = source_step_log_survival(apart, walk, "discrete", **kw)
    b = source_step_log_survival(stack, walk, "discrete", **kw)
    assert b.rows[2].sum() < -0.1 and np.allclose(a.rows, b.rows, rtol=0, atol=1e-12)


def test_threats_combined_into_the_grid_are_split_out_of_it():
    """examples/shield.toml combines its guard posts into the grid: each gets its own loss, as if it were a source."""
    from pathlib import Path

    from sraf.formats.scenario import load_scenario
    from sraf.search.ranking import solve_scenario

    sc = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "shield.toml")
    tmap = sc.threat_map()
    assert tmap.merged_threats  # the case under test
    res = solve_scenario(sc, tmap)[0]
    check_sums(res)
    # the same cells on the map whose every threat is a source (its grid the background alone, 0 here)
    sources = ThreatMap(np.zeros(tmap.shape), tmap.obstacles, threats=tmap.threats + tmap.merged_threats)
    kw = dict(threats=res.threats, shielding=res.settings.shielding)
    apart = source_step_log_survival(sources, np.asarray(res.cells), "discrete", **kw)
    merged = source_step_log_survival(tmap, np.asarray(res.cells), "discrete", **kw)
    assert merged.names == apart.names
    assert np.allclose(merged.rows, apart.rows, rtol=0, atol=1e-12)
    lo = res.losses
    assert lo["total"][0] == 0.0  # no background harm: nothing is left to it
    assert sum(lo["total"][1 + t] > 0 for t in range(len(res.threats))) >= 2


def test_survival_zero_is_an_infinite_loss_of_the_source_that_took_it():
    """Vulnerability 2 makes a threat of harm 0.6 certain death (capped at 1): that threat's loss is inf, the rest finite."""
    harm = np.zeros((6, 5))
    wall = Threat((2.5, -10.0), 30.0, "step", 1.0, 0.6)  # covers the whole map
    res = sraf.plan(harm, "line", robots=2, start="bottom", goal="top", threats=[wall], vulnerability=[1.0, 2.0])
    assert res.robot_survival[1] == 0.0
    lo = res.losses
    assert lo["by_robot"][1, 1] == math.inf and lo["by_robot"][1, 0] == 0.0
    assert math.isfinite(lo["by_robot"][0, 1]) and close(lo["by_robot"][0, 1], -math.log(res.robot_survival[0]))
    assert lo["total"][1] == math.inf
    d = res.to_dict()["losses"]
    assert d["by_robot"][1][1] == "inf" and d["total"][1] == "inf"
    json.dumps(d, allow_nan=False)
    check_result(json.loads(json.dumps(res.to_dict(), allow_nan=False)), "r.json")


def test_a_hand_case():
    """One robot, three steps through a step threat of harm 0.5 and a background of 0.1 on the middle row."""
    harm = np.zeros((3, 1))
    harm[1, 0] = 0.1
    t = Threat((1.0, 0.0), 0.5, "step", 1.0, 0.5)
    res = sraf.plan(harm, "line", robots=1, start=(2, 0), goal=(0, 0), threats=[t])
    lo = res.losses
    assert lo["sources"] == ("background", "threat 0", "reshape")
    assert np.allclose(lo["by_robot"], [[-math.log(0.9), -math.log(0.5), 0.0]], rtol=1e-15, atol=0)
    assert np.allclose(lo["by_step"], [[0, 0, 0], [-math.log(0.9), -math.log(0.5), 0], [0, 0, 0]], rtol=1e-15, atol=0)
    # continuous: the middle cell swept in two halves, each step half of it
    cont = sraf.plan(harm, "line", robots=1, start=(2, 0), goal=(0, 0), threats=[t], model="continuous")
    assert np.allclose(cont.losses["by_step"][:, :2], [[-math.log(0.9) / 2, -math.log(0.5) / 2]] * 2, rtol=1e-12)


def test_per_threat_entries_and_sums():
    """existence="per_threat": threat t's entry is -ln[(1 - p) + p S_t]; the team's survival bg * prod_t of them."""
    rng = np.random.default_rng(7)
    steps, k, n_t = 6, 3, 3
    parts = np.log1p(-rng.uniform(0, 0.3, (1 + n_t, steps, k)) * (rng.random((1 + n_t, steps, k)) < 0.7))
    rows = parts.sum(axis=0)
    p = [0.3, None, 0.9]  # threat 1: combined into a grid, per cell
    names = ("background", "threat 0", "threat 1", "threat 2")
    lo = path_losses(SourceRows(names, parts, (None, *p)), rows, "tspr")
    S_t = np.exp(parts[1:].sum(axis=(1, 2)))  # the team's survival of each threat, given it exists
    team = np.exp(parts[0].sum()) * ((1 - p[0]) + p[0] * S_t[0]) * S_t[1] * ((1 - p[2]) + p[2] * S_t[2])
    assert close(lo["total"].sum(), -math.log(team))
    assert close(lo["total"][1], -math.log((1 - p[0]) + p[0] * S_t[0]))
    assert close(lo["total"][2], -parts[2].sum())
    for i in range(k):
        s_it = np.exp(parts[1:, :, i].sum(axis=1))
        want = [-parts[0, :, i].sum(), -math.log((1 - p[0]) + p[0] * s_it[0]), -parts[2, :, i].sum(),
                -math.log((1 - p[2]) + p[2] * s_it[2]), 0.0]
        assert all(close(a, b) for a, b in zip(lo["by_robot"][i], want))
    # spread over the steps in proportion to what each lost given that the threat exists
    share = parts[1].sum(axis=1) / parts[1].sum()
    assert np.allclose(lo["by_step"][:, 1], share * lo["total"][1], rtol=1e-12)
    # every p_exist 1: per cell exactly
    assert np.array_equal(path_losses(SourceRows(names, parts, (None, 1.0, 1.0, 1.0)), rows, "tspr")["by_robot"],
                          path_losses(SourceRows(names, parts, (None,) * 4), rows, "tspr")["by_robot"])


def test_per_threat_from_the_plan_settings():
    """With the setting existence="per_threat" (sraf.plan's, when it exists), losses read each source's p_exist."""
    if "existence" not in {f.name for f in __import__("dataclasses").fields(sraf.PlanSettings)}:
        pytest.skip("existence is not a setting yet (issue 22, item 2)")
    harm = np.zeros((8, 6))
    t = Threat((4.0, 2.5), 4.0, "step", 0.4, 0.5, line_of_sight=True)
    res = sraf.plan(harm, "line", robots=2, start="bottom", goal="top", threats=[t], existence="per_threat")
    lo = res.losses
    assert close(lo["total"].sum(), -res.log_team_survival)


def test_json_schema_and_to_dict():
    tmap = sraf.paper_environment(1)
    res = sraf.plan(tmap, "wedge", robots=3, rotation_step=90, threats=[Threat((5, 5), 4.0, line_of_sight=True)])
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    lo = d["losses"]
    assert set(lo) == {"sources", "by_robot", "by_step", "total"}
    assert lo["sources"] == list(res.losses["sources"])
    assert np.array_equal(np.array(lo["by_step"]), res.losses["by_step"])
    assert check_result(d, "r.json") == "plan"
    bad = [("by_step", lambda x: x[:-1], "by_step: expected a row per row of step_log_survival"),
           ("by_robot", lambda x: x[:1], "by_robot: expected 3 rows (one per robot)"),
           ("total", lambda x: [-1.0] + x[1:], "losses.total[0]: expected a loss"),
           ("sources", lambda x: x[:-1], "expected one entry per source (2), got 3")]
    for key, change, needle in bad:
        broken = json.loads(json.dumps(d))
        broken["losses"][key] = change(broken["losses"][key])
        with pytest.raises(ResultError) as exc:
            check_result(broken, "r.json")
        msg = str(exc.value)
        assert "\n" not in msg and msg.startswith("r.json: ") and needle in msg, msg
    # a result without its map has none, and its JSON no such key
    bare = sraf.results.PlanResult(**{f: getattr(res, f) for f in ("objective", "log_objective", "pts_value",
                                                                   "log_pts_value", "poses", "cells", "team_survival",
                                                                   "log_team_survival", "robot_survival", "formation",
                                                                   "settings")})
    assert bare.losses is None and "losses" not in bare.to_dict()


def test_the_picture_draws_each_sources_loss_along_the_path_and_per_robot(tmp_path):
    from sraf.plot.plans import loss_colors, plan_figure, plot_losses, save_plan_figure

    obstacles = np.zeros((12, 7), bool)
    obstacles[4:8, :3] = obstacles[4:8, 4:] = True
    res = sraf.plan(np.full((12, 7), 0.02), "line", robots=3, obstacles=obstacles, reshape=["column"],
                    reshape_cost=0.3, start="bottom", goal="top",
                    threats=[Threat((2.0, 3.0), 3.0, "linear", 1.0, 0.4, line_of_sight=True)])
    lo = res.losses
    ax = plot_losses(res)
    colors = dict(zip(lo["sources"], loss_colors(lo["sources"])))
    shown = [s for s in range(len(lo["sources"])) if lo["total"][s] > 0]
    assert [lo["sources"][s] for s in shown] == ["background", "threat 0", "reshape"]
    for s in shown:  # one bar per step, stacked in the order of the sources, each as high as its loss
        name = lo["sources"][s]
        bars = [p for p in ax.patches if p.get_gid() == f"loss-{name.replace(' ', '-')}"]
        assert len(bars) == len(lo["by_step"])
        assert np.allclose([b.get_height() for b in bars], lo["by_step"][:, s], rtol=1e-12, atol=0)
        assert matplotlib_color(bars[0].get_facecolor()) == colors[name]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[1].startswith("threat 0 at (2, 3), line of sight: ")
    robot_ax = ax.figure.axes[1]
    assert [t.get_text() for t in robot_ax.get_yticklabels()] == ["robot 0", "robot 1", "robot 2"]
    # with the plan: the map above, the losses under it; without, the map alone (as before)
    assert len(plan_figure(res, res.threat_map).axes) == 1  # the map (its colourbar an inset of it)
    fig = plan_figure(res, res.threat_map, losses=True)
    assert len(fig.axes) == 3
    out = save_plan_figure(res, res.threat_map, tmp_path / "l.png", losses=True)
    assert (tmp_path / "l.png").stat().st_size > 10_000 and out is not None


def test_the_picture_marks_a_loss_of_inf():
    from sraf.plot.plans import plot_losses

    harm = np.zeros((6, 5))
    wall = Threat((2.5, -10.0), 30.0, "step", 1.0, 0.6)
    res = sraf.plan(harm, "line", robots=2, start="bottom", goal="top", threats=[wall], vulnerability=[1.0, 2.0])
    ax = plot_losses(res)
    assert "inf" in [t.get_text() for t in ax.texts]
    assert any(t.get_text().strip() == "inf" for t in ax.figure.axes[1].texts)


def matplotlib_color(rgba) -> str:
    from matplotlib.colors import to_hex
    return to_hex(rgba)
