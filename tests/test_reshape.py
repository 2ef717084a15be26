"""Changing shape over a library of shapes (docs/model.md §5.4), against the independent reference.

``reference.LibraryLattice`` builds the union lattice from docs/model.md alone
(poses ``(shape, j, r, c)``, reshape targets found by trying every anchor near
a pose), so the planner's move tables are checked, not copied.  Every returned
path is re-evaluated move by move on that lattice.
"""

from __future__ import annotations

import math
import warnings
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reference as R
import sraf
from reference import assert_log_close
from sraf.errors import SettingsError
from sraf.search.ranking import solve_scenario

NEG_INF = float("-inf")



def ref_poses(res):
    return [(s, *p) for s, p in zip(res.shapes, res.poses)]


LINE2 = ((0, 0), (0, -1))
COL2 = ((0, 0), (1, 0))
DIAG2 = ((0, 0), (1, 1))
COL3 = R.builtin_offsets("column", 3)
LINE3 = R.builtin_offsets("line", 3)
WEDGE3 = R.builtin_offsets("wedge", 3)
L3 = ((0, 0), (1, 0), (1, 1))

#: (formation, library): offsets, the formation first
LIBRARIES = [
    (COL2, (LINE2,)),
    (LINE2, (COL2, DIAG2)),
    (LINE3, (COL3,)),
    (COL3, (LINE3, WEDGE3)),
    (L3, (COL3,)),
]


def wall_map(seed: int):
    """A small map with a wall across it and a gap (1 or 2 wide), random harm with exact zeros."""
    rng = np.random.default_rng(seed)
    shape = (5, 5) if seed % 2 else (5, 6)
    harm = rng.uniform(0.0, 0.6, size=shape)
    harm.flat[rng.choice(harm.size, size=3, replace=False)] = 0.0
    obst = np.zeros(shape, dtype=bool)
    wall = int(rng.integers(1, shape[0] - 1))
    obst[wall, :] = True
    gap = int(rng.integers(0, shape[1] - 1))
    obst[wall, gap : gap + 1 + seed % 2] = False
    return harm, obst


def plan_library(harm, obst, form, lib, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dropped rotation layers
        return sraf.plan(harm, [tuple(o) for o in form], obstacles=obst, reshape=[list(map(list, o)) for o in lib], **kw)


def check_against_reference(harm, obst, form, lib, *, start, goal, team, path, model, rotation_step, connectivity,
                            reach=1, cost=0.0):
    """Plan over the library, compare with value iteration on the reference lattice, re-evaluate the path."""
    lat = R.library_lattice(harm, obst, (form, *lib), model=model, rotation_step=rotation_step,
                            connectivity=connectivity, reach=reach, cost=cost)
    ref = R.brute_force_lattice(lat, start, goal, team, path)
    kw = dict(start=start, goal=goal, team=team, path=path, model=model, rotation_step=rotation_step,
              connectivity=connectivity, reshape_reach=reach, reshape_cost=cost)
    if ref is None:
        with pytest.raises((sraf.NoPathError, SettingsError)):
            plan_library(harm, obst, form, lib, **kw)
        return None, None
    res = plan_library(harm, obst, form, lib, **kw)
    assert_log_close(res.log_objective, ref.log_objective, "log_objective")
    if path == "pmm":
        got, lo, hi = res.log_pts_value, ref.log_tiebreak_pts, ref.log_tiebreak_pts_loose
        if hi == NEG_INF:
            assert got == NEG_INF
        else:
            assert got <= hi + 1e-9 * max(1.0, abs(hi))
            if lo > NEG_INF:
                assert got >= lo - 1e-9 * max(1.0, abs(lo))
    poses = ref_poses(res)
    assert poses[0] in lat.start_poses(start) and poses[-1] in lat.goal_poses(goal)
    ev = R.evaluate_library(lat, poses, team=team, path=path)
    assert_log_close(ev.log_objective, res.log_objective, "re-evaluated objective")
    assert_log_close(ev.log_pts, res.log_pts_value, "re-evaluated pts")
    assert math.isclose(ev.team_survival, res.team_survival, rel_tol=1e-9)
    R.assert_same_step_logs(res.step_log_survival, ev.step_logs, len(form), tol=1e-9)
    for p, cells in zip(poses, res.cells):
        assert [tuple(rc) for rc in cells] == lat.cells(p)
    return ref, res


# ---------------------------------------------------------------------------
# against the reference: random maps with walls and gaps
# ---------------------------------------------------------------------------

CASES = [(seed, lib) for seed in range(10) for lib in range(len(LIBRARIES)) if (seed + lib) % 2 == 0]


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("seed,lib", CASES)
def test_library_matches_reference(seed, lib, model):
    harm, obst = wall_map(seed)
    form, shapes = LIBRARIES[lib]
    rotation_step = (0, 90)[seed % 2]
    connectivity = (8, 16, 4)[seed % 3]
    cost = (0.0, 0.4)[(seed // 2) % 2]
    reached = 0
    for team in ("tspr", "tsvi"):
        for path in ("pts", "pmm"):
            ref, res = check_against_reference(harm, obst, form, shapes, start="bottom", goal="top", team=team,
                                               path=path, model=model, rotation_step=rotation_step,
                                               connectivity=connectivity, cost=cost)
            reached += ref is not None
    assert reached in (0, 4)


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("model", ["discrete", "continuous"])
def test_reach_and_cost_match_reference(reach, model):
    harm, obst = wall_map(3)
    for cost in (0.0, 0.25, 3.0):
        check_against_reference(harm, obst, COL3, (LINE3,), start="bottom", goal="top", team="tspr", path="pts",
                                model=model, rotation_step=0, connectivity=8, reach=reach, cost=cost)
        check_against_reference(harm, obst, COL3, (LINE3,), start="bottom", goal="top", team="tsvi", path="pmm",
                                model=model, rotation_step=0, connectivity=8, reach=reach, cost=cost)


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("path", ["pts", "pmm"])
def test_exhaustive_enumeration_on_tiny_maps(model, path):
    """Every simple path of a 3x4 lattice with two 2-robot shapes: the planner finds the best."""
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        harm = rng.uniform(0.05, 0.7, size=(3, 4))
        obst = np.zeros((3, 4), dtype=bool)
        obst[1, 1 + seed % 2] = True
        for cost in (0.0, 0.3):
            lat = R.library_lattice(harm, obst, (COL2, (LINE2)), model=model, rotation_step=0, connectivity=8,
                                    cost=cost)
            best = R.exhaustive_best(lat, "bottom", "top", "tspr", path)
            res = plan_library(harm, obst, COL2, (LINE2,), start="bottom", goal="top", path=path, model=model,
                               reshape_cost=cost)
            assert_log_close(res.log_objective, best, "exhaustive optimum")
            ev = R.evaluate_library(lat, ref_poses(res), team="tspr", path=path)
            assert_log_close(ev.log_objective, best, "re-evaluated")


# ---------------------------------------------------------------------------
# switched off: exactly today's planner
# ---------------------------------------------------------------------------

_TIMINGS = ("seconds_weights", "seconds_search", "seconds_total", "seconds_compile")


def _untimed(d):
    d = dict(d)
    d["stats"] = {k: v for k, v in d["stats"].items() if k not in _TIMINGS}
    return d


#: the keys of ``--json`` before libraries existed (docs/model.md section 3 and the fields of PlanResult)
_KEYS = ["objective", "log_objective", "pts_value", "log_pts_value", "team_survival", "log_team_survival",
         "robot_survival", "expected_survivors", "steps", "poses", "cells", "formation", "layers", "settings",
         "step_log_survival", "threats", "stats", "losses"]
_SETTINGS_KEYS = ["team", "path", "model", "rotation_step", "connectivity", "start", "goal", "formation", "robots",
                  "spacing", "sensing_range", "offsets", "map", "map_shape"]


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("path", ["pts", "pmm"])
def test_empty_library_is_the_fixed_formation(model, path):
    harm, obst = wall_map(4)
    kw = dict(robots=3, start="bottom", goal="top", model=model, path=path, rotation_step=90, obstacles=obst)
    plain = sraf.plan(harm, "column", **kw)
    empty = sraf.plan(harm, "column", reshape=[], reshape_reach=1, reshape_cost=0.0, **kw)
    assert empty == plain and empty.shapes == (0,) * len(plain.poses) and empty.reshape_steps == ()
    assert _untimed(empty.to_dict()) == _untimed(plain.to_dict())
    assert list(plain.to_dict()) == _KEYS and list(plain.to_dict()["settings"]) == _SETTINGS_KEYS
    np.testing.assert_array_equal(empty.step_log_survival, plain.step_log_survival)


def test_library_json_has_shapes_per_step():
    harm, obst = gap_map()
    res = sraf.plan(harm, "line", robots=3, obstacles=obst, start=(6, 4), goal="top", reshape=["column"])
    d = res.to_dict()
    assert d["shapes"] == list(res.shapes) and len(d["shapes"]) == len(d["poses"])
    assert [f["name"] for f in d["reshape"]] == ["column"] and d["reshape"][0]["layers"]["0"] == [[0, 0], [1, 0], [2, 0]]
    assert d["settings"]["reshape"] == [{"formation": "column", "offsets": [[0, 0], [1, 0], [2, 0]]}]
    again = sraf.PlanSettings.from_dict(d["settings"])
    assert again.reshape == res.library and again.reshape_cost == 0.0
    for n in range(len(res.poses)):  # each pose's cells are its shape's layer at the anchor
        r, c = res.poses[n][1:]
        assert [tuple(x) for x in res.cells[n]] == [(r + a, c + b) for a, b in res.shape_layers(n)]


# ---------------------------------------------------------------------------
# the gap: a line that cannot pass rigidly passes by reshaping into a column
# ---------------------------------------------------------------------------


def gap_map():
    """7 x 9, start region at the bottom, a wall in row 4 with a two-cell gap (columns 6-7) and one in row 1 with a
    one-cell gap (column 2), a two-row corridor between them (rows 2-3): too low for a column to travel along,
    gaps too narrow for a line (or a wedge).  Harm 0.1 everywhere.
    """
    harm = np.full((7, 9), 0.1)
    obst = np.zeros((7, 9), dtype=bool)
    obst[4, :] = True
    obst[4, 6:8] = False
    obst[1, :] = True
    obst[1, 2] = False
    return harm, obst


@pytest.mark.parametrize("model", ["discrete", "continuous"])
def test_gap_needs_a_change_of_shape(model):
    harm, obst = gap_map()
    kw = dict(robots=3, obstacles=obst, start="bottom", goal="top", model=model)
    # no fixed formation passes, rigid or turning in quarter turns (45-degree turns let a column wriggle along
    # the corridor diagonally: a library is only ever compared at one rotation step)
    for name in ("line", "column", "wedge"):
        for step in (0, 90):
            with pytest.raises((sraf.NoPathError, SettingsError)):  # a wedge cannot even stand on the top row
                sraf.plan(harm, name, rotation_step=step, **kw)
    res = sraf.plan(harm, "line", reshape=["column"], **kw)
    quarter = sraf.plan(harm, "line", reshape=["column"], rotation_step=90, **kw)
    assert quarter.log_objective >= res.log_objective - 1e-12  # more layers, never worse
    # a line cannot stand in a one-cell gap: the gap rows are crossed as a column
    crossing = [s for s, cells in zip(res.shapes, res.cells) if any(rc[0] in (1, 4) for rc in cells)]
    assert set(crossing) == {1}
    # line -> column (row-4 gap) -> line (along the corridor) -> column (row-1 gap): at least three reshapes
    assert len(res.reshape_steps) >= 3 and res.shapes[0] == 0
    # the reference agrees on the optimum and on every move of the path
    check_against_reference(harm, obst, LINE3, (COL3,), start="bottom", goal="top", team="tspr", path="pts",
                            model=model, rotation_step=0, connectivity=8)


def test_gap_by_hand():
    """Uniform harm 0.1, discrete model: every pose counts 0.9 per robot, so the best path has the fewest poses.

    Worked by hand (reach 1, robots keep their index; line = (0,0) (0,-1) (0,1), column = (0,0) (1,0) (2,0)):
    the line starts in row 6 (bottom edge) and must become a column standing in the row-4 gap (robots in rows
    4-6): from the line anchored (5, 6) into the column anchored (4, 6) (robot 2 slides (5,7) -> (6,6)): 1 step
    up, 1 reshape.  Back into a line in the corridor, robot 2 (last in the gap) can only reach row 3, so the
    column climbs to (2, 6) (2 steps) and reshapes into the line anchored (3, 6) (1; robot 2 slides
    (4,6) -> (3,7) across the gap's second cell).  The only line pose that reshapes into a column in the row-1
    gap is anchored (2, 2) (into the column anchored (1, 2)): 4 steps from (3, 6), 1 reshape, and 1 step up puts
    robot 0 on row 0.  11 steps, 12 poses of 3 robots: ln objective = 36 ln 0.9.
    """
    harm, obst = gap_map()
    res = sraf.plan(harm, "line", robots=3, obstacles=obst, start="bottom", goal="top", reshape=["column"])
    assert res.steps == 11 and len(res.reshape_steps) == 3
    assert res.log_objective == pytest.approx(36 * math.log(0.9), rel=1e-12)
    assert res.poses[2][1:] == (4, 6) and res.shapes[2] == 1 and res.poses[-2][1:] == (1, 2)
    # a reshape cost c is paid once per reshape move
    costly = sraf.plan(harm, "line", robots=3, obstacles=obst, start="bottom", goal="top", reshape=["column"],
                       reshape_cost=0.5)
    assert costly.log_objective == pytest.approx(36 * math.log(0.9) - 3 * 0.5, rel=1e-12)
    assert costly.log_team_survival == pytest.approx(36 * math.log(0.9), rel=1e-12)  # a cost is no harm


def test_reshape_cost_and_reach_refusals_are_one_line():
    harm = np.full((4, 4), 0.1)
    bad = [
        (dict(reshape=["line"], robots=2, formation="column"), None),
        (dict(reshape=[[(0, 0), (1, 0)]]), "has 2 robots"),
        (dict(reshape=[[(0, 0), (0, 2), (0, 4)]]), "disconnected"),
        (dict(reshape=["diamond"]), "diamond"),
        (dict(reshape=["line"], reshape_reach=0), "reshape_reach must be at least 1"),
        (dict(reshape=["line"], reshape_reach=1.5), "reshape_reach must be an integer"),
        (dict(reshape=["line"], reshape_cost=-0.1), "reshape_cost must be at least 0"),
        (dict(reshape=["line"], reshape_cost=float("nan")), "reshape_cost must be a finite number"),
        (dict(reshape=["line"], reshape_cost=float("inf")), "reshape_cost must be a finite number"),
        (dict(connectivity=12), "connectivity must be 4, 8 or 16, got 12"),
        (dict(reshape=["nonsense"]), "unknown"),
    ]
    for kw, msg in bad:
        kw = {"formation": "column", "robots": 3} | kw
        if msg is None:  # a valid library of two 2-robot shapes
            sraf.plan(harm, **kw)
            continue
        with pytest.raises(SettingsError) as exc:
            sraf.plan(harm, **kw)
        text = str(exc.value)
        assert msg in text and "\n" not in text, text


# ---------------------------------------------------------------------------
# property: a larger library is never worse
# ---------------------------------------------------------------------------

SHAPES3 = {"column": COL3, "line": LINE3, "wedge": WEDGE3, "L": L3, "J": ((0, 0), (1, 0), (1, -1))}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), names=st.lists(st.sampled_from(sorted(SHAPES3)), min_size=1, max_size=3,
                                                  unique=True),
       model=st.sampled_from(["discrete", "continuous"]), path=st.sampled_from(["pts", "pmm"]),
       team=st.sampled_from(["tspr", "tsvi"]), cost=st.sampled_from([0.0, 0.2]))
def test_adding_a_shape_never_lowers_the_optimum(seed, names, model, path, team, cost):
    rng = np.random.default_rng(seed)
    harm = rng.uniform(0.0, 0.8, size=(6, 6))
    obst = rng.random((6, 6)) < 0.15
    kw = dict(robots=3, obstacles=obst, start="bottom", goal="top", model=model, path=path, team=team,
              reshape_cost=cost)
    values = []
    for n in range(len(names) + 1):
        lib = [list(map(list, SHAPES3[x])) for x in names[1:n]] if n else []
        try:
            res = sraf.plan(harm, [tuple(o) for o in SHAPES3[names[0]]], reshape=lib, **kw)
        except (sraf.NoPathError, SettingsError):
            values.append(NEG_INF)
        else:
            ev = res.log_objective
            values.append(ev)
    for a, b in zip(values, values[1:]):
        assert b >= a - 1e-9 * max(1.0, abs(a)), values


def test_choose_counts_the_library_as_one_more_candidate():
    harm, obst = gap_map()
    ch = sraf.choose(harm, ["line", "column", "wedge"], robots=3, obstacles=obst, start="bottom", goal="top",
                     reshape=["column"], rotation_steps=[0])
    rows = {r.formation: r for r in ch.table}
    assert set(rows) == {"line", "column", "wedge", "line+column"}
    assert ch.best.library and ch.table[0].formation == "line+column" and ch.table[0].error is None
    assert all(rows[n].error for n in ("line", "column", "wedge"))


def seed_of(text):
    return zlib.crc32(text.encode())


def test_corridor_example_reshaping_wins():
    """examples/corridor.toml: the library beats every fixed formation of 3 robots at every rotation step."""
    from pathlib import Path

    from sraf.formats.scenario import load_scenario

    sc = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "corridor.toml")
    tmap = sc.threat_map()
    res, choice = solve_scenario(sc, tmap)
    assert choice is None and res.library and len(res.reshape_steps) >= 1
    assert set(res.shapes) >= {0, 1}  # it leaves the corridor as a column and crosses the field as a wedge
    best_fixed = -math.inf
    for name in ("column", "line", "wedge"):
        for step in (0, 90, 45):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    fixed = sraf.run_plan(tmap, sc.plan_settings().replace(
                        formation=sraf.make_formation(name, robots=3, rotation_step=step), reshape=()))
                except (sraf.NoPathError, SettingsError):
                    continue
            best_fixed = max(best_fixed, fixed.log_objective)
    assert math.isfinite(best_fixed) and res.log_objective > best_fixed + 0.1


def test_budget_counts_the_union_lattice():
    from sraf import budget

    one = sraf.PlanSettings.build("wedge", robots=5, rotation_step=45)
    lib = sraf.PlanSettings.build("wedge", robots=5, rotation_step=45, reshape=["line", "column"])
    layers = sum(len(f.layers) for f in (lib.formation, *lib.reshape))
    a, b = budget.estimate((500, 500), one), budget.estimate((500, 500), lib)
    assert b.layers == layers and b.poses == layers * 500 * 500 and b.bytes > a.bytes
    # a plan that cannot fit is refused before anything is built, naming the union's size
    with pytest.raises(sraf.ResourceError, match=f"^the plan needs .*{layers} layers x 5000 x 5000"):
        budget.check((5000, 5000), lib, available=10**9)


def test_more_moves_than_flag_bits_plans_move_by_move():
    """Twenty 3-robot shapes in a 3 x 3 box: 80 moves a layer, beyond the 62 bits of the discrete model's flags.

    The plan is searched move by move instead, and still matches the reference.
    """
    import itertools

    from sraf.model.lattice import lattice_size, library_layers

    ring = [(r, c) for r in (-1, 0, 1) for c in (-1, 0, 1) if (r, c) != (0, 0)]
    shapes = [((0, 0), a, b) for a, b in itertools.combinations(ring, 2)
              if R.formation_ok(((0, 0), a, b), 1)][:20]
    forms = [sraf.make_formation(list(o)) for o in shapes]
    offs, kinds, _ = library_layers(forms[0], tuple(forms[1:]))
    assert lattice_size(offs, 8, kinds, 1).moves_per_layer == 80
    harm, obst = wall_map(5)
    for team, path in (("tspr", "pts"), ("tsvi", "pmm")):
        check_against_reference(harm, obst, shapes[0], tuple(shapes[1:]), start="bottom", goal="top", team=team,
                                path=path, model="discrete", rotation_step=0, connectivity=8)


# ---------------------------------------------------------------------------
# the CLI, scenario files and sweeps
# ---------------------------------------------------------------------------


def test_cli_reshape_flags_json_and_scenario_round_trip(tmp_path, capsys):
    import json

    from sraf.cli import main
    from sraf.formats.scenario import load_scenario

    harm, obst = gap_map()
    np.savetxt(tmp_path / "gap.csv", harm, delimiter=",")
    rects = ", ".join(f"[{r}, {c}]" for r, c in zip(*np.nonzero(obst)))
    (tmp_path / "gap.toml").write_text(f'[map]\nfile = "gap.csv"\nobstacles = [{rects}]\n'
                                       '[formation]\nname = "line"\nrobots = 3\n')
    saved = tmp_path / "saved.toml"
    assert main(["plan", str(tmp_path / "gap.toml"), "--reshape", "column", "--reshape-cost", "0.5",
                 "--save-scenario", str(saved), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    want = sraf.plan(harm, "line", robots=3, obstacles=obst, reshape=["column"], reshape_cost=0.5)
    assert out["shapes"] == list(want.shapes) and out["poses"] == [list(p) for p in want.poses]
    assert out["log_objective"] == pytest.approx(want.log_objective, rel=1e-12)
    assert out["settings"]["reshape_cost"] == 0.5 and out["settings"]["reshape"][0]["formation"] == "column"
    sc = load_scenario(saved)
    assert sc.reshape == ("column",) and sc.reshape_cost == 0.5 and sc.reshape_reach == 1
    assert sraf.run_plan(sc.threat_map(), sc.plan_settings()).poses == want.poses
    for flags, msg in ((["--reshape", "diamond"], "--reshape[0] 'diamond'"),
                       (["--reshape", "0,0;1,0"], "has 2 robots"),
                       (["--reshape-reach", "0"], "--reshape-reach must be at least 1"),
                       (["--reshape-cost", "-1"], "--reshape-cost must be at least 0"),
                       (["--reshape-cost", "nan"], "--reshape-cost must be a finite number"),
                       (["--connectivity", "12"], "16")):
        try:
            code = main(["plan", str(tmp_path / "gap.toml"), "--reshape", "column", *flags])
        except SystemExit as exc:  # argparse's own refusals (a choice not listed)
            code = exc.code
        assert code == 2
        captured = capsys.readouterr()
        assert captured.out == "" and msg in captured.err and captured.err.count("\n") == 1, captured.err


def test_sweep_reshape_axes_keep_fixed_run_keys():
    from sraf.experiments.config import parse_config
    from sraf.experiments.runs import execute_run

    base = {"maps": [{"generator": "paper", "size": 8}], "formations": ["line"], "robots": 3}
    plain = parse_config(base)
    sweep = parse_config(base | {"reshapes": [[], ["column"], "column,wedge"], "reshape_cost": [0.0, 0.5]})
    assert len(sweep.runs) == 1 + 2 * 2 and sweep.runs[0].key == plain.runs[0].key
    rows = [execute_run(r) for r in sweep.runs]
    assert [r["formation"] for r in rows] == ["line"] + ["line+column"] * 2 + ["line+column+wedge"] * 2
    assert all(r["error"] is None for r in rows)
    # a larger library is never worse, a cost never better
    lib = {(tuple(s.settings["reshape"]), s.settings["reshape_cost"]): r["log_objective"]
           for s, r in zip(sweep.runs[1:], rows[1:])}
    assert lib[("column",), 0.0] >= rows[0]["log_objective"] - 1e-9
    assert lib[("column", "wedge"), 0.0] >= lib[("column",), 0.0] - 1e-9 >= lib[("column",), 0.5] - 2e-9
    with pytest.raises(sraf.SrafError, match=r"^formations\[0\] \(line\): reshapes\[0\]\[0\] 'diamond'"):
        parse_config(base | {"reshapes": [["diamond"]]})
    with pytest.raises(sraf.SrafError, match="^reshape_reach must be at least 1"):
        parse_config(base | {"reshapes": [["column"]], "reshape_reach": 0})


def test_reshape_moves_by_hand():
    """Line (0,0) (0,-1) (0,1) into column (0,0) (1,0) (2,0), robots keeping their index.

    Robot i goes from off_i to shift + off'_i; off_i - off'_i = (0,0), (-1,-1), (-2,1).  Reach 1 needs every
    |shift - (off_i - off'_i)| <= 1: rows -1 <= dr <= -1, columns 0 <= dc <= 0, one move, shift (-1, 0): robot 0
    one up, robot 1 one right (onto robot 0's cell), robot 2 one diagonal step from (0,1) to (1,0).
    Reach 2: dr in -2..0, dc in -1..1, nine moves.  Back from the column: the negated shifts.
    """
    from sraf.model.lattice import build_lattice
    from sraf.model.maps import as_threat_map

    tmap = as_threat_map(np.zeros((6, 6)))
    line, col = sraf.make_formation("line"), sraf.make_formation("column")
    lat = build_lattice(tmap, line, 8, (col,), 1)
    shifts = sorted((m.dr, m.dc) for m in lat.moves if m.reshape and m.src == 0)
    assert shifts == [(-1, 0)] and sorted((m.dr, m.dc) for m in lat.moves if m.reshape and m.src == 1) == [(1, 0)]
    m = next(m for m in lat.moves if m.reshape and m.src == 0)
    assert m.segments == (((0, 0), (-1, 0)), ((0, -1), (0, 0)), ((0, 1), (1, 0)))
    assert m.pivot is None and lat.travel[lat.moves.index(m)] == pytest.approx(2 + math.sqrt(2))
    wide = build_lattice(tmap, line, 8, (col,), 2)
    assert sorted((m.dr, m.dc) for m in wide.moves if m.reshape and m.src == 0) == [
        (dr, dc) for dr in (-2, -1, 0) for dc in (-1, 0, 1)]


def test_a_shape_listed_twice_never_stands_still_to_change_name():
    # harm-free map: every move is free, so only the travel tie-break ranks paths; changing into the very same
    # offsets is no change of shape (no move at all, or a translation under another name)
    harm = np.zeros((6, 5))
    res = sraf.plan(harm, "column", robots=3, reshape=["column", "column"], start="bottom", goal="top")
    fixed = sraf.plan(harm, "column", robots=3, start="bottom", goal="top")
    assert res.reshape_steps == () and res.poses == fixed.poses and res.log_objective == 0.0
