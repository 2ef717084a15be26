"""Hostile numbers and unbounded work (issue 24, item 12): refused up front in one line, or planned correctly.

Each case gives the bad input to the CLI (or the library) and checks the one line on stderr,
exit code 2, no output file, the inputs unchanged, and -- for work that used to run for
minutes -- that none of it was done before the refusal (a count of calls, never a wall time).
"""

from __future__ import annotations

import hashlib
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import sraf
from sraf import budget, memory
from sraf.cli import main
from sraf.errors import SettingsError
from sraf.experiments.config import ConfigError, parse_config
from sraf.formats.mapfiles import load_map
from sraf.model import lattice, timeline
from sraf.model.formation import make_formation
from sraf.model.lattice import MAX_RESHAPE_CELLS, library_layers, move_table
from sraf.model.maps import Threat
from sraf.model.sight import SIGHT_LIMIT, threat_box
from sraf.model.timeline import MAX_MAPS, Patrol
from sraf.search import timed

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
FIELD = str(EXAMPLES / "field.csv")
PATROL = EXAMPLES / "patrol.toml"
BIG = "1" + "0" * 400  # a TOML integer past float range


def digest(*paths) -> dict:
    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def refused(capsys, argv, tmp_path, inputs=()) -> str:
    """``sraf argv --plot out.png``: exit 2, one line without a traceback, no out.png, inputs unchanged."""
    before = digest(*inputs)
    out = tmp_path / "out.png"
    code = main([*argv, "--plot", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err and err.startswith("sraf: error: "), err
    assert not out.exists()
    assert digest(*inputs) == before
    return err


def scenario(tmp_path, old: str, new: str, *, top: str = "") -> Path:
    text = PATROL.read_text()
    assert old in text
    p = tmp_path / "s.toml"
    p.write_text(top + text.replace(old, new, 1))
    return p


class Counter:
    """A spy: counts calls of ``fn`` and passes them on."""

    def __init__(self, fn):
        self.fn, self.calls = fn, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.fn(*args, **kwargs)


# ----------------------------------------------------------------------------- overflowing numbers


@pytest.mark.parametrize("threat", ["1e308,5,3,los", "-1e308,5,1e308,los", "1e308,1e308,1e308,los",
                                    f"5,{-2.0 * SIGHT_LIMIT},3,los"])
def test_a_line_of_sight_threat_past_float_range_is_one_line(capsys, tmp_path, threat):
    # it was an OverflowError traceback (np.mgrid over 10**308 cells, math.ceil of infinity)
    err = refused(capsys, ["plan", "--map", FIELD, f"--threat={threat}"], tmp_path, [FIELD])
    assert "line of sight" in err and f"more than {SIGHT_LIMIT} cells" in err


def test_a_range_near_1e308_is_planned_as_a_threat_over_the_whole_map():
    # legitimate: the threat reaches every cell; it plans as a range far beyond the map does
    tmap = load_map(FIELD)
    huge, far = (sraf.plan(tmap, "column", threats=[Threat((5, 5), rng, p_harm=0.2, line_of_sight=True)])
                 for rng in (1e308, 1e15))
    assert 0 < far.objective < 1
    assert math.isclose(huge.objective, far.objective, rel_tol=1e-9)


@pytest.mark.parametrize("position, rng", [((1e308, 5.0), 3.0), ((5.0, 5.0), 1e308), ((-1e308, 5.0), 1e308),
                                            ((1e308, 1e308), 1e308), ((-1e308, -1e308), 1.0)])
def test_threat_box_stays_on_the_map_for_any_finite_numbers(position, rng):
    r0, r1, c0, c1 = threat_box(Threat(position, rng), (10, 12))
    assert 0 <= r0 <= r1 <= 10 and 0 <= c0 <= c1 <= 12
    pr, pc, d = (Fraction(x) for x in (*position, rng))  # within range in exact arithmetic
    reach = [(r, c) for r in range(10) for c in range(12) if (r - pr) ** 2 + (c - pc) ** 2 <= d ** 2]
    assert all(r0 <= r < r1 and c0 <= c < c1 for r, c in reach)


@pytest.mark.parametrize("old, new, top, key", [
    ("[map]", "[map]", f"vulnerability = [{BIG}, 1, 1]\n", "vulnerability"),
    ("range = 2.0", f"range = {BIG}", "", "range"),
    ("position = [9, 8]", f"position = [{BIG}, 8]", "", "position"),
    ("p_harm = 0.1", f"p_harm = {BIG}", "", "p_harm"),
    ("speed = 1.0", f"speed = {BIG}", "", "speed"),
])
def test_integers_past_float_range_in_a_scenario_are_one_line(capsys, tmp_path, old, new, top, key):
    # each was "OverflowError: int too large to convert to float"
    path = scenario(tmp_path, old, new, top=top)
    err = refused(capsys, ["plan", str(path)], tmp_path, [path])
    assert key in err and "finite" in err


def test_a_map_shape_past_float_range_is_one_line(capsys, tmp_path):
    path = scenario(tmp_path, "shape = [14, 16]", f"shape = [14, {BIG}]")
    assert "map.shape" in refused(capsys, ["plan", str(path)], tmp_path, [path])


def test_format_bytes_of_a_count_past_float_range():
    assert budget.format_bytes(10**400) == ">1e+308 B"
    assert budget.format_bytes(float("inf")) == "inf PiB"
    assert budget.format_bytes(3 * 2**30) == "3.0 GiB"
    assert budget.format_bytes(1e30) == "8.88e+14 PiB"


@pytest.mark.parametrize("speed", ["1e-320", "5e-324"])
def test_a_subnormal_patrol_speed_is_one_line(capsys, tmp_path, speed):
    # the loop takes infinitely many steps: it was "cannot convert float infinity to integer"
    path = scenario(tmp_path, "speed = 1.0", f"speed = {speed}")
    err = refused(capsys, ["plan", str(path)], tmp_path, [path])
    assert "patrol 0 at speed" in err and "inf steps" in err and f"at most {MAX_MAPS} maps" in err


def test_a_patrol_speed_near_1e308_walks_where_the_loop_says():
    p = Patrol(Threat((0, 0), 1.0), ((0, 0), (0, 4)), 1e308)
    loop = 1e308 % 8.0  # n * speed overflows; its position on the loop of 8 cells does not
    for n in range(6):
        r, c = p.position(n)
        s = (n * loop) % 8.0
        assert (r, c) == (0.0, s if s <= 4 else 8.0 - s)


def _loop_position(p: Patrol, n: int):
    """The position walked segment by segment (the definition; the code bisects its cumulative lengths)."""
    pts = p.waypoints
    s = (n * p.speed) % p.length
    for a, b in zip(pts, pts[1:] + pts[:1]):
        seg = math.dist(a, b)
        if s <= seg and seg > 0:
            return (a[0] + s / seg * (b[0] - a[0]), a[1] + s / seg * (b[1] - a[1]))
        s -= seg
    return pts[0]


def test_a_patrol_of_5000_waypoints_finds_its_segment_by_bisection():
    rng = np.random.default_rng(4)
    pts = [tuple(map(float, x)) for x in rng.integers(0, 40, (5000, 2))]
    pts[7] = pts[6]  # a waypoint repeated: a segment of length 0
    p = Patrol(Threat((0, 0), 1.0), tuple(pts), 37.5)
    for n in range(0, 400, 7):
        assert np.allclose(p.position(n), _loop_position(p, n), rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- unbounded work, refused up front


@pytest.fixture
def count_maps(monkeypatch):
    """Counts every threat field a patrol stack computes (one per step) and every ThreatMap made."""
    fields = Counter(timeline.threat_field)
    monkeypatch.setattr(timeline, "threat_field", fields)
    made = Counter(sraf.ThreatMap.__post_init__)
    monkeypatch.setattr(sraf.ThreatMap, "__post_init__", lambda self: made(self))
    return lambda: (fields.calls, made.calls)


@pytest.mark.parametrize("speed, steps", [("1e-6", "2.6e+07"), ("1e-300", "2.6e+301")])
def test_a_slow_patrol_is_refused_before_its_maps_are_made(capsys, tmp_path, count_maps, speed, steps):
    # speed 1e-6 hung for minutes, then ran out of memory
    path = scenario(tmp_path, "speed = 1.0", f"speed = {speed}")
    err = refused(capsys, ["plan", str(path)], tmp_path, [path])
    assert f"patrol 0 at speed {float(speed):g} walks its loop of 26 cells in {steps} steps" in err
    assert f"a stack holds at most {MAX_MAPS} maps" in err and "higher speed" in err
    assert count_maps()[0] == 0


def test_a_billion_patrol_steps_are_refused_before_its_maps_are_made(capsys, tmp_path, count_maps):
    path = scenario(tmp_path, "shape = [14, 16]", "shape = [14, 16]\nsteps = 1000000000")
    err = refused(capsys, ["plan", str(path)], tmp_path, [path])
    assert "asks for 1e+09 steps" in err and "TiB of maps" in err and "[map] steps" in err
    assert count_maps()[0] == 0


def test_5000_waypoints_on_a_slow_loop_are_refused_before_its_maps_are_made(capsys, tmp_path, count_maps):
    # 53 s: a loop of 39 000 cells walked at one cell a step, each step walking the 5000 segments
    rng = np.random.default_rng(0)
    wp = np.column_stack([rng.integers(0, 14, 5000), rng.integers(0, 16, 5000)]).tolist()
    path = scenario(tmp_path, "patrol = [[5, 1], [5, 14]]", f"patrol = {wp}")
    err = refused(capsys, ["plan", str(path)], tmp_path, [path])
    assert "patrol 0 at speed 1 walks its loop of" in err and f"at most {MAX_MAPS} maps" in err
    assert count_maps()[0] == 0


@pytest.mark.parametrize("loop", ["[[5, 1], [5, 14]]", "[[0, 0], [0, 15], [13, 15], [13, 0]]"])
def test_1000_patrols_are_refused_before_their_maps_are_made(capsys, tmp_path, count_maps, loop):
    # 74 s: 1000 threats placed on every map of the loop (26 and 58 steps)
    guards = "".join(f"[[threats]]\npatrol = {loop}\nspeed = 1.0\nrange = 3.0\np_harm = 0.01\n\n" for _ in range(1000))
    path = scenario(tmp_path, "[[threats]]", guards + "[[threats]]")
    err = refused(capsys, ["plan", str(path)], tmp_path, [path])
    assert "placements of a threat on a map" in err and f"at most {budget.MAX_PLACEMENTS}" in err
    assert count_maps()[0] == 0


def test_a_patrol_stack_within_the_limits_is_made(count_maps):
    p = Patrol(Threat((0, 0), 2.0), ((0, 0), (0, 5)), 1.0)
    stack = timeline.patrol_stack((3, 6), [p] * (budget.MAX_PLACEMENTS // 10 - 1))
    assert stack.steps == 10 and count_maps()[0] == 10


@pytest.mark.parametrize("t", [10**6, 10**7])
def test_a_stack_of_millions_of_maps_is_refused_before_a_map_is_made(capsys, tmp_path, count_maps, t):
    # T = 10**6 of 1 x 1 took 76 s; T = 10**7 crashed the process (rc -11)
    path = tmp_path / "stack.npy"
    np.save(path, np.full((t, 1, 1), 0.1))
    err = refused(capsys, ["plan", "--map", str(path), "--robots", "1"], tmp_path, [path])
    assert f"the stack has maps for {t:.3g} steps" in err and f"at most {MAX_MAPS} maps" in err
    assert count_maps() == (0, 0)


def test_a_stack_at_the_limit_is_still_made():
    assert sraf.MapStack(tuple(sraf.ThreatMap(np.zeros((1, 1))) for _ in range(3))).steps == 3
    with pytest.raises(sraf.SrafError, match=f"at most {MAX_MAPS} maps"):
        timeline.as_map_stack(np.zeros((MAX_MAPS + 1, 1, 1)))
    with pytest.raises(sraf.SrafError, match=f"at most {MAX_MAPS} maps"):
        timeline.as_map_stack([np.zeros((1, 1))] * (MAX_MAPS + 1))


@pytest.fixture
def count_listing(monkeypatch):
    """Counts the moves the move table lists (their swept cells)."""
    spy = Counter(lattice.sweep_cells)
    monkeypatch.setattr(lattice, "sweep_cells", spy)
    move_table.cache_clear()
    lattice.lattice_size.cache_clear()
    return spy


@pytest.mark.parametrize("reach", ["100", "3000"])
def test_a_huge_reshape_reach_is_refused_before_a_move_is_listed(capsys, tmp_path, count_listing, reach):
    # reach 100 hung for over 120 s; 3000 on a large map ran 30 s and out of memory
    corridor = EXAMPLES / "corridor.toml"
    err = refused(capsys, ["plan", str(corridor), "--reshape-reach", reach], tmp_path,
                  [corridor, EXAMPLES / "corridor.csv"])
    assert f"reshape reach {reach}: the library's move table would list" in err
    assert f"at most {MAX_RESHAPE_CELLS} are listed: use a reshape reach of at most 6" in err
    assert count_listing.calls == 0


def test_the_reach_the_refusal_names_is_listed():
    f = make_formation("column", robots=3, rotation_step=90)
    lib = (make_formation("wedge", robots=3, rotation_step=90), make_formation("line", robots=3, rotation_step=90))
    layers, shapes, _ = library_layers(f, lib)
    for reach in (1, 3, 6):  # the largest reach it names fits, and lists what it counted
        table = move_table(layers, 8, shapes, reach)
        assert sum(m.reshape for m in table.moves) == lattice._reshape_count(layers, shapes, reach)
    with pytest.raises(SettingsError, match="at most 6"):
        move_table(layers, 8, shapes, 7)


def test_a_sweep_of_40_million_runs_is_refused_before_a_run_is_expanded(monkeypatch):
    # 118 s, then out of memory; more was killed at 120 s with a partial database
    from sraf.experiments import config

    keys = Counter(config.run_key)
    monkeypatch.setattr(config, "run_key", keys)
    cfg = {"maps": [{"generator": "paper", "size": 6}], "formations": ["column", "line", "wedge", "diamond"],
           "models": ["discrete", "continuous"], "teams": ["tspr", "tsvi"], "paths": ["pts", "pmm"],
           "rotation_steps": [0, 45, 90, 180], "seeds": list(range(62_500)), "shieldings": [0, 0.25, 0.5, 0.75, 1]}
    with pytest.raises(ConfigError) as info:
        parse_config(cfg)
    msg = str(info.value)
    assert msg.startswith("the sweep expands to 40000000 runs (4 formations x 4 rotation_steps x 2 teams x 2 paths")
    assert f"at most {budget.MAX_RUNS} runs" in msg
    assert keys.calls == 0


def test_a_refused_sweep_leaves_no_database(capsys, tmp_path):
    cfg = tmp_path / "big.toml"
    cfg.write_text('maps = [{generator = "paper", size = 6}]\nformations = ["column", "line"]\n'
                   f"seeds = {list(range(60_000))}\n")
    db = tmp_path / "runs.db"
    before = digest(cfg)
    assert main(["experiment", str(cfg), "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "expands to 120000 runs (2 formations x 60000 seeds)" in err
    assert not db.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["big.toml"]
    assert digest(cfg) == before


# ----------------------------------------------------------------------------- a horizon that does not bind


def test_a_horizon_of_10_to_the_12_on_the_patrol_plans_unbounded(capsys):
    # refused for 407.5 TiB, though the unbounded optimum arrives in 17 steps
    assert main(["plan", str(PATROL), "--json"]) == 0
    free = capsys.readouterr().out
    assert main(["plan", str(PATROL), "--json", "--horizon", "1000000000000"]) == 0
    bound = capsys.readouterr().out
    import json

    a, b = json.loads(free), json.loads(bound)
    assert a["poses"] == b["poses"] and a["objective"] == b["objective"] and len(a["poses"]) == 18


def _needs(monkeypatch):
    """The bytes each memory check of a plan over time asks for."""
    seen = []
    real = budget.check_memory

    def spy(label, what, need, advice, *rest):
        if label == "the plan over time":
            seen.append(need)
        return real(label, what, need, advice, *rest)

    monkeypatch.setattr(budget, "check_memory", spy)
    return seen


def test_a_front_whose_horizon_does_not_bind_is_computed_in_the_memory_of_the_unbounded(monkeypatch):
    # a front with horizon 5000 on a 1000 x 1000 map was refused for memory: its last point is the
    # unbounded optimum (no later arrival is safer), so the pass stops there.  Here on 80 x 80.
    harm = np.random.default_rng(1).uniform(0.01, 0.3, (80, 80))
    kw = dict(formation="column", robots=1, start=(79, 40), goal=(0, 40))
    free = sraf.front(harm, **kw)
    seen = _needs(monkeypatch)
    # what the check asked for before: the pass by step over all 5001 time states
    timed.check_time_budget((80, 80), 1, sraf.PlanSettings.build("column", robots=1, horizon=5000), 5001, True)
    full = seen.pop()
    monkeypatch.setattr(memory, "available_memory", lambda: full - 1)
    bound = sraf.front(harm, horizon=5000, **kw)
    assert seen and max(seen) < full
    assert [(p.steps, p.objective) for p in bound] == [(p.steps, p.objective) for p in free]
    assert bound.best.plan.poses == free.best.plan.poses


def test_binding_states_caps_the_horizon_at_the_states_of_the_time_expanded_search():
    assert budget.binding_states(10**12 + 1, 26, 224) == 26 * 224
    assert budget.binding_states(11, 26, 224) == 11


def test_a_horizon_that_binds_is_checked_at_its_own_time_states(monkeypatch):
    # the patrol's unbounded optimum waits for the guard and arrives in 17 steps; within 12 it must not
    # wait as long: the pass by step runs, and its 13 time states are checked before they are allocated
    from sraf.formats.scenario import load_scenario

    calls = []
    real = timed.check_time_budget
    monkeypatch.setattr(timed, "check_time_budget", lambda *a: calls.append(a[3:]) or real(*a))
    sc = load_scenario(PATROL)
    res = sraf.run_plan(sc.threat_map(), sc.plan_settings().replace(horizon=12))
    assert res.steps <= 12
    assert calls == [(26, False), (13, True)]
