"""Terrain line of sight (docs/model.md section 6.2), against an exact rational reference.

``tests/reference_terrain.py`` is written from the rule alone (fractions, one cell at a time);
``sraf.visibility`` and the planner (through ``tests/reference_sight.py``'s explicit lattice, its
line of sight replaced by the terrain reference) must agree with it exactly.  Elevations on a few
bits (integers, quarters) and half-integer positions make every float comparison exact, and make
ties (a column top grazed where the segment enters or leaves, a segment through a corner) common.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import sraf
from sraf import Threat, ThreatMap
from sraf.cli import main
from sraf.errors import MapError, SettingsError
from sraf.model.harm import Harm
from sraf.model.sight import visibility as flat_visibility
from sraf.model.timeline import MapStack

sys.path.insert(0, str(Path(__file__).parent))
import reference as R  # noqa: E402
import reference_sight as RS  # noqa: E402
import reference_terrain as RT  # noqa: E402


def _reference(E, obs, threat, th):
    z0 = RT.eye(E.tolist(), *threat.position, threat.height, threat.eye_elevation)
    return np.array(RT.viewshed(E.tolist(), None if obs is None else obs.tolist(), *threat.position, z0, th))


def _random_dem(rng):
    h, w = (int(x) for x in rng.integers(2, 9, size=2))
    E = rng.integers(0, 6, size=(h, w)).astype(float) * float(rng.choice([1.0, 0.5, 0.25]))
    if rng.random() < 0.3:  # a ridge across the map
        E[int(rng.integers(0, h)), :] += float(rng.integers(2, 6))
    obs = rng.random((h, w)) < 0.1
    pos = (float(rng.integers(-6, 2 * h + 6)) / 2, float(rng.integers(-6, 2 * w + 6)) / 2)
    on_map = -0.5 <= pos[0] <= h - 0.5 and -0.5 <= pos[1] <= w - 0.5
    if on_map and rng.random() < 0.7:
        t = Threat(pos, 40.0, line_of_sight=True, height=float(rng.choice([0.0, 0.5, 1.0, 2.0, 3.0])))
    else:
        t = Threat(pos, 40.0, line_of_sight=True, eye_elevation=float(rng.integers(-1, 10)) / 2)
    return E, (obs if obs.any() else None), t, float(rng.choice([0.0, 0.25, 0.5, 1.0, 2.0]))


@pytest.mark.parametrize("seed", range(40))
def test_viewshed_matches_the_exact_reference_on_random_dems(seed):
    E, obs, t, th = _random_dem(np.random.default_rng(seed))
    got = sraf.visibility(E, t, th, obs)
    want = _reference(E, obs, t, th)
    assert got.dtype == bool and got.shape == E.shape
    assert np.array_equal(got, want), (seed, np.argwhere(got != want).tolist())


# ----------------------------------------------------------------------------- hand cases


def test_a_ridge_hides_the_valley_behind_it_and_not_its_own_top():
    E = np.zeros((1, 7))
    E[0, 3] = 5.0  # the eye at 2 m on cell 0, the ridge on cell 3
    seen = sraf.visibility(E, Threat((0, 0), 9.0))
    assert seen.tolist() == [[True, True, True, True, False, False, False]]
    assert np.array_equal(seen, _reference(E, None, Threat((0, 0), 9.0), 0.5))


def test_a_column_top_grazed_exactly_where_the_segment_leaves_it_does_not_block():
    # eye at 4 m over cell 0, target cell 4 at 0 m (target height 0): the segment is at 1.5 m where it
    # leaves cell 2 (col 2.5) and at 0.5 m where it leaves cell 3
    E = np.array([[0.0, 0.0, 1.5, 0.5, 0.0]])
    t = Threat((0, 0), 9.0, eye_elevation=4.0)
    assert sraf.visibility(E, t, 0.0)[0, 4]
    for c, raised in ((2, 1.5 + 2**-20), (3, 0.5 + 2**-20)):
        E2 = E.copy()
        E2[0, c] = raised
        assert not sraf.visibility(E2, t, 0.0)[0, 4], c
    # rising the other way: grazed exactly where it enters, again not blocked
    E3 = np.array([[0.0, 0.5, 1.5, 0.0, 0.0]])
    assert sraf.visibility(E3, Threat((0, 4), 9.0, eye_elevation=4.0), 0.0)[0, 0]


def test_a_level_segment_at_exactly_a_column_top_is_blocked():
    E = np.array([[1.0, 1.0, 1.0, 1.0]])
    t = Threat((0, 0), 9.0, eye_elevation=1.0)
    assert sraf.visibility(E, t, 0.0).tolist() == [[True, True, False, False]]
    assert sraf.visibility(E - 2**-20 * np.array([[0, 1, 1, 0]]), t, 0.0).tolist() == [[True, True, True, True]]


def test_a_segment_through_corners_is_blocked_by_no_corner_cell():
    E = np.zeros((3, 3))
    E[0, 1] = E[1, 0] = E[1, 2] = E[2, 1] = 100.0  # touched only at corners by the diagonal
    t = Threat((0, 0), 9.0, height=1.0)
    seen = sraf.visibility(E, t, 0.0)
    assert seen[1, 1] and seen[2, 2]  # the segment to (2, 2) leaves cell (1, 1) at 0.25 m
    E[1, 1] = 0.25
    assert sraf.visibility(E, t, 0.0)[2, 2]  # grazed where it leaves
    E[1, 1] = 0.25 + 2**-20
    assert not sraf.visibility(E, t, 0.0)[2, 2]


def test_cells_holding_the_eye_never_block():
    E = np.zeros((1, 5))
    E[0, 0] = E[0, 1] = 50.0  # the eye stands on the edge between two high cells
    t = Threat((0, 0.5), 9.0, eye_elevation=1.0)
    assert sraf.visibility(E, t).all()
    obs = np.zeros((1, 5), bool)
    obs[0, 1] = True  # an obstacle holding the eye does not block it either
    assert sraf.visibility(E, t, obstacles=obs).tolist() == [[True, False, True, True, True]]


def test_an_eye_on_a_tower_sees_over_the_ridge():
    E = np.zeros((1, 8))
    E[0, 3] = 10.0
    low, tower = Threat((0, 0), 20.0), Threat((0, 0), 20.0, height=30.0)
    assert not sraf.visibility(E, low)[0, 7]
    assert sraf.visibility(E, tower)[0, 7]
    E[0, 0] = 30.0  # the tower is its cell's ground: 2 m above it
    assert sraf.visibility(E, low)[0, 7]
    for t in (low, tower):
        assert np.array_equal(sraf.visibility(E, t), _reference(E, None, t, 0.5))


def test_an_observer_off_the_map_needs_its_eye_elevation():
    E = np.zeros((6, 3))
    E[2, :] = 4.0
    with pytest.raises(MapError, match="off the 6x3 elevation map: give its eye_elevation"):
        sraf.visibility(E, Threat((-3, 1), 20.0))
    t = Threat((-3, 1), 20.0, eye_elevation=3.0)
    seen = sraf.visibility(E, t)
    assert seen[:3].all() and not seen[3:].any()
    assert np.array_equal(seen, _reference(E, None, t, 0.5))
    assert sraf.visibility(E, Threat((-3, 1), 20.0, eye_elevation=100.0)).all()


def test_a_target_height_lifts_a_robot_into_view():
    E = np.zeros((1, 6))
    E[0, 3] = 1.0
    t = Threat((0, 0), 9.0, height=1.0)
    assert not sraf.visibility(E, t, 0.0)[0, 5]
    assert sraf.visibility(E, t, 2.0)[0, 5]
    for th in (0.0, 0.5, 1.0, 2.0):
        assert np.array_equal(sraf.visibility(E, t, th), _reference(E, None, t, th))


def test_obstacles_are_infinite_columns_and_never_seen():
    E = np.zeros((5, 5))
    obs = np.zeros((5, 5), bool)
    obs[2, 2] = True
    seen = sraf.visibility(E, Threat((0, 2), 9.0, eye_elevation=1e6), obstacles=obs)
    assert not seen[2, 2] and not seen[4, 2] and seen[4, 0]


@pytest.mark.parametrize("seed", range(8))
def test_without_elevation_it_is_section_5_1(seed):
    rng = np.random.default_rng(50 + seed)
    obs = rng.random((9, 8)) < 0.2
    t = Threat((float(rng.integers(-4, 22)) / 2, float(rng.integers(-4, 20)) / 2), 100.0, line_of_sight=True)
    _, want = flat_visibility(t, obs, obs.shape)
    assert np.array_equal(sraf.visibility(None, t, obstacles=obs), want & ~obs)
    # flat ground under an eye above the target height: only the obstacles block
    high = Threat(t.position, t.range, line_of_sight=True, eye_elevation=2.0)
    assert np.array_equal(sraf.visibility(np.zeros(obs.shape), high, obstacles=obs), want & ~obs)


def test_a_large_dem_matches_the_reference_on_sampled_cells():
    rng = np.random.default_rng(3)
    n = 120
    y, x = np.mgrid[0:n, 0:n] / n
    E = np.round(40 * np.sin(5 * x) * np.cos(4 * y) + rng.normal(0, 2, (n, n))) / 4  # quarters: exact
    t = Threat((60.5, 30.0), 500.0, height=3.0)
    seen = sraf.visibility(E, t, 0.5)
    z0 = RT.eye(E.tolist(), *t.position, t.height)
    cells = rng.integers(0, n, size=(40, 2))
    for r, c in cells.tolist():
        assert seen[r, c] == RT.sees(E.tolist(), None, *t.position, z0, r, c, 0.5), (r, c)
    assert 0.05 < seen.mean() < 0.95  # a real mix of seen and hidden


# ----------------------------------------------------------------------------- the planner


def _terrain_sees(E, th):
    def sees(t, cell, obstacles):
        if not t.line_of_sight:
            return True
        z0 = RT.eye(E.tolist(), *t.position, t.height, t.eye_elevation)
        return RT.sees(E.tolist(), None if obstacles is None else obstacles.tolist(), *t.position, z0, *cell, th)
    return sees


def _terrain_case(rng, h, w):
    obs = rng.random((h, w)) < 0.1
    obs[-1, :] = False
    bg = np.where(rng.random((h, w)) < 0.4, rng.uniform(0, 0.2, (h, w)), 0.0)
    E = rng.integers(0, 4, size=(h, w)).astype(float)
    E[int(rng.integers(1, h - 1)), :] += 3.0  # a ridge
    threats = []
    for _ in range(int(rng.integers(1, 3))):
        pos = (float(rng.integers(-4, 2 * h)) / 2, float(rng.integers(0, 2 * w)) / 2)
        on = pos[0] >= -0.5
        threats.append(Threat(pos, float(rng.uniform(3.0, 8.0)), str(rng.choice(["step", "linear"])), 1.0,
                              float(rng.uniform(0.3, 0.9)), line_of_sight=True,
                              height=float(rng.choice([1.0, 2.0])) if on else None,
                              eye_elevation=None if on else float(rng.integers(2, 9))))
    return bg, obs, E, threats


@pytest.mark.parametrize("seed", range(10))
def test_optimum_matches_the_reference_lattice(seed, monkeypatch):
    rng = np.random.default_rng(300 + seed)
    h, w = 7, 5
    bg, obs, E, threats = _terrain_case(rng, h, w)
    th = float(rng.choice([0.0, 0.5, 2.0]))
    monkeypatch.setattr(RS, "sees", _terrain_sees(E, th))
    name, k, step = [("column", 2, 0), ("line", 2, 90), ("wedge", 3, 0)][seed % 3]
    offsets = R.builtin_offsets(name, k)
    for model in ("discrete", "continuous"):
        for team in ("tspr", "tsvi"):
            sigma = 0.0 if model == "continuous" else float(rng.choice([0.0, 1.0]))
            v = None if rng.random() < 0.5 else [float(x) for x in rng.choice([0.5, 1.0, 2.0], k)]
            lat, G = RS.graph(bg, obs, threats, offsets, start="bottom", goal="top", team=team, model=model,
                              rotation_step=step, connectivity=8, sigma=sigma, v=v)
            want = RS.best(G, "pts")
            kw = dict(robots=k, rotation_step=step, obstacles=obs, threats=threats, shielding=sigma, vulnerability=v,
                      team=team, model=model, elevation=E, target_height=th)
            if want is None:
                with pytest.raises(sraf.NoPathError):
                    sraf.plan(bg, name, **kw)
                continue
            res = sraf.plan(bg, name, **kw)
            case = (seed, model, team, sigma, v, th)
            assert res.log_objective == pytest.approx(want[0], rel=1e-9, abs=1e-9), case
            got = RS.path_value(bg, obs, threats, lat, res.poses, team=team, path="pts", model=model, sigma=sigma, v=v)
            assert got == pytest.approx(res.log_objective, rel=1e-9, abs=1e-9), case


def test_the_terrain_changes_the_plan_and_flat_ground_does_not():
    bg = np.zeros((9, 5))
    E = np.zeros((9, 5))
    E[4, 1:] = 6.0  # a wall with a gap on the left
    t = Threat((-3, 2), 40.0, "step", p_harm=0.5, line_of_sight=True, eye_elevation=4.0)
    flat = sraf.plan(bg, "column", robots=2, threats=[t], start=(7, 2), goal=(2, 2))
    hilly = sraf.plan(bg, "column", robots=2, threats=[t], start=(7, 2), goal=(2, 2), elevation=E)
    assert hilly.objective > flat.objective
    same = sraf.plan(bg, "column", robots=2, threats=[t], start=(7, 2), goal=(2, 2), elevation=np.zeros((9, 5)))
    assert same.poses == flat.poses and same.log_objective == flat.log_objective


@pytest.mark.parametrize("kw", [
    dict(model="discrete", shielding=1.0),
    dict(model="continuous", vulnerability=[1.0, 2.0, 0.5]),
    dict(reshape=["line"], rotation_step=90),
    dict(model="discrete", path="pmm", team="tsvi", shielding=0.5),
])
def test_flat_ground_is_section_5_1_for_every_feature(kw):
    """Flat ground under eyes above the target height blocks nothing: every feature plans as without it."""
    rng = np.random.default_rng(11)
    bg = rng.uniform(0, 0.2, (8, 7))
    obs = np.zeros((8, 7), bool)
    obs[3, 3:5] = True
    threats = [Threat((-2, 3), 12.0, "linear", 1.0, 0.6, line_of_sight=True, eye_elevation=5.0),
               Threat((5, 6), 5.0, "step", 1.0, 0.4, line_of_sight=True)]
    base = dict(robots=3, obstacles=obs, threats=threats) | kw
    want = sraf.plan(bg, "wedge", **base)
    got = sraf.plan(bg, "wedge", elevation=np.full((8, 7), 3.0), **base)
    assert got.poses == want.poses and got.log_objective == want.log_objective


def test_a_stack_of_maps_sees_over_the_terrain_at_every_step():
    E = np.zeros((7, 3))
    E[3, :] = 5.0
    t = Threat((-2, 1), 30.0, "step", p_harm=0.5, line_of_sight=True, eye_elevation=3.0)
    stack = [np.zeros((7, 3)), np.full((7, 3), 0.01)]
    res = sraf.plan(stack, "column", robots=1, threats=[t], start=(6, 1), goal=(5, 1), elevation=E)
    assert isinstance(res.threat_map, MapStack)
    assert all(m.elevation is not None for m in res.threat_map.maps)
    assert res.robot_survival[0] == pytest.approx(0.99)  # hidden behind the ridge: only the background harms


def test_harm_fields_read_the_viewshed():
    E = np.zeros((6, 4))
    E[2, :] = 3.0
    t = Threat((-1, 1.5), 20.0, "step", p_harm=0.5, line_of_sight=True, eye_elevation=2.5)
    hm = Harm.of(ThreatMap(np.zeros((6, 4)), threats=(t,), elevation=E), target_height=0.25)
    field = hm.fields(1)[0]
    seen = sraf.visibility(E, t, 0.25)
    assert np.array_equal(field < 0, seen)
    assert Harm.of(hm, target_height=4.0).fields(1)[0].min() < 0  # a taller target is seen behind the ridge


def test_target_height_in_the_json_settings_only_when_set():
    bg = np.zeros((4, 3))
    res = sraf.plan(bg, "column", robots=1)
    assert "target_height" not in res.settings.to_dict()
    res = sraf.plan(bg, "column", robots=1, target_height=1.25)
    assert res.settings.to_dict()["target_height"] == 1.25


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("make, msg", [
    (lambda: ThreatMap(np.zeros((3, 3)), elevation=np.array([[0, 1, np.nan]] * 3)), r"elevation\[0, 2\] is nan"),
    (lambda: ThreatMap(np.zeros((3, 3)), elevation=np.zeros((3, 4))), r"shape \(3, 4\), the map has \(3, 3\)"),
    (lambda: ThreatMap(np.zeros((3, 3)), threats=(Threat((-5, 1), 9.0, line_of_sight=True),),
                       elevation=np.zeros((3, 3))), "give its eye_elevation"),
    (lambda: Threat((0, 0), 1.0, height=-1.0), "height must be >= 0"),
    (lambda: Threat((0, 0), 1.0, height=1.0, eye_elevation=3.0), "both height and eye_elevation"),
    (lambda: Threat((0, 0), 1.0, eye_elevation=float("nan")), "eye_elevation must be a finite number"),
    (lambda: sraf.visibility(np.zeros((2, 2)), Threat((0, 0), 1.0), -0.5), "target_height must be >= 0"),
])
def test_bad_values_are_one_line_map_errors(make, msg):
    with pytest.raises(MapError, match=msg) as exc:
        make()
    assert "\n" not in str(exc.value)


def test_a_negative_target_height_is_a_settings_error():
    with pytest.raises(SettingsError, match="target_height must be at least 0"):
        sraf.plan(np.zeros((3, 3)), "column", robots=1, target_height=-0.1)


@pytest.fixture()
def files(tmp_path):
    E = np.zeros((8, 5))
    E[4, :] = 4.0
    np.save(tmp_path / "dem.npy", E)
    np.savetxt(tmp_path / "dem.csv", E, delimiter=",")
    np.savetxt(tmp_path / "h.csv", np.full((8, 5), 0.01), delimiter=",")
    np.save(tmp_path / "nan.npy", np.where(E > 0, np.nan, 0.0))
    np.save(tmp_path / "small.npy", np.zeros((3, 3)))
    return tmp_path


def _plan(capsys, *args):
    code = main(["plan", *map(str, args), "--robots", "2", "--json", "--quiet"])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_elevation_and_threat_keys(files, capsys):
    threat = "--threat=-2,2,30,step,p_harm=0.5,los,eye_elevation=3"
    code, out, _ = _plan(capsys, "--map", files / "h.csv", threat)
    assert code == 0
    flat = json.loads(out)
    for dem in ("dem.npy", "dem.csv"):
        code, out, _ = _plan(capsys, "--map", files / "h.csv", "--elevation", files / dem, threat)
        assert code == 0
        hilly = json.loads(out)
        assert hilly["objective"] > flat["objective"]
        assert hilly["threats"][0]["eye_elevation"] == 3.0 and "target_height" not in hilly["settings"]
    code, out, _ = _plan(capsys, "--map", files / "h.csv", "--elevation", files / "dem.npy", threat,
                         "--target-height", "5")
    assert code == 0 and json.loads(out)["settings"]["target_height"] == 5.0


def test_scenario_elevation_target_height_and_threat_keys_round_trip(files, capsys):
    from sraf.formats.scenario import load_scenario, save_scenario

    (files / "s.toml").write_text('target_height = 0.75\n[map]\nfile = "h.csv"\nelevation_file = "dem.npy"\n'
                                  '[formation]\nname = "column"\nrobots = 2\n'
                                  '[[threats]]\nposition = [-2, 2]\nrange = 30.0\nprofile = "step"\np_harm = 0.5\n'
                                  'line_of_sight = true\neye_elevation = 3.0\n'
                                  '[[threats]]\nposition = [1, 1]\nrange = 3.0\nline_of_sight = true\nheight = 4.0\n')
    sc = load_scenario(files / "s.toml")
    assert sc.target_height == 0.75 and sc.plan_settings().target_height == 0.75
    tmap = sc.threat_map()
    assert tmap.elevation is not None and [t.height for t in tmap.threats] == [None, 4.0]
    (files / "sub").mkdir()
    save_scenario(sc, files / "sub" / "again.toml")
    again = load_scenario(files / "sub" / "again.toml")
    assert again == sc and np.array_equal(again.threat_map().elevation, tmap.elevation)
    assert main(["plan", str(files / "s.toml"), "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["target_height"] == 0.75


@pytest.mark.parametrize("args, msg", [
    (["--elevation", "nan.npy", "--threat=-2,2,30,los,eye_elevation=3"], r"nan\.npy: elevation\[4, 0\] is NaN"),
    (["--elevation", "small.npy", "--threat=-2,2,30,los,eye_elevation=3"], r"small\.npy is 3x3 cells and .*h\.csv is 8x5"),
    (["--elevation", "dem.npy", "--threat=-2,2,30,los"], "give its eye_elevation"),
    (["--elevation", "dem.npy", "--threat=2,2,30,los,height=-1"], "height must be >= 0"),
    (["--elevation", "dem.npy", "--threat=2,2,30,los", "--target-height=-1"], "--target-height must be at least 0"),
    (["--elevation", "dem.npy", "--threat=2,2,30,los,height=x"], "height must be a number"),
    (["--elevation", "missing.npy", "--threat=2,2,30,los"], "no such elevation file"),
])
def test_cli_bad_input_is_one_line_exit_2(files, capsys, args, msg):
    args = [str(files / a) if a.endswith(".npy") else a for a in args]
    out_file = files / "out.json"
    code = main(["plan", "--map", str(files / "h.csv"), *args, "--robots", "2", "--json", "--quiet",
                 "--save-scenario", str(files / "saved.toml")])
    out, err = capsys.readouterr()
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and pytest.importorskip("re").search(msg, lines[0]), err
    assert out == "" and not out_file.exists() and not (files / "saved.toml").exists()


def test_evaluators_read_the_plans_target_height():
    from sraf.model.harm import harm_of_plan
    from sraf.model.survival import stack_step_log_survival

    E = np.zeros((7, 3))
    E[3, :] = 5.0
    t = Threat((-2, 1), 30.0, "step", p_harm=0.5, line_of_sight=True, eye_elevation=3.0)
    res = sraf.plan(np.zeros((7, 3)), "column", robots=1, threats=[t], start=(6, 1), goal=(2, 1), elevation=E,
                    target_height=6.0)
    again = ThreatMap(np.zeros((7, 3)), threats=(t,), elevation=E)  # not the plan's own map: rebuilt from settings
    hm = harm_of_plan(res, again)
    assert hm.target_height == 6.0
    assert np.allclose(hm.pose_log_survival(np.array(res.cells)).ravel(), res.step_log_survival.ravel())
    stack = MapStack((again, again))
    rows = stack_step_log_survival(stack, "hold", np.array(res.cells), "discrete", target_height=6.0)
    assert np.allclose(rows, res.step_log_survival)
    assert not np.allclose(stack_step_log_survival(stack, "hold", np.array(res.cells), "discrete"), rows)


def test_the_front_sees_over_the_terrain_too():
    E = np.zeros((7, 3))
    E[3, :] = 5.0
    t = Threat((-2, 1), 30.0, "step", p_harm=0.5, line_of_sight=True, eye_elevation=3.0)
    kw = dict(robots=1, threats=[t], start=(6, 1), goal=(4, 1), horizon=4)
    assert sraf.front(np.zeros((7, 3)), "column", elevation=E, **kw)[-1].objective == 1.0
    assert sraf.front(np.zeros((7, 3)), "column", **kw)[-1].objective < 1.0


@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_shortcuts_change_no_answer(seed):
    """Block skips, bundles of targets and blocker hints only save time: every cell as the plain walk says."""
    from sraf.model import terrain as T

    rng = np.random.default_rng(900 + seed)
    n = 260
    y, x = np.mgrid[0:n, 0:n] / n
    E = np.round(4 * (60 * np.sin(7 * x + seed) * np.cos(5 * y) + rng.normal(0, 1.5, (n, n)))) / 4
    if seed == 1:
        E = np.round(((x - 0.5) ** 2 + (y - 0.5) ** 2) * 400 * 4) / 4  # a bowl: long near-misses
    obs = rng.random((n, n)) < 0.002
    pos = [(130.0, 130.0), (-20.5, 60.0), (200.0, 17.5)][seed]
    t = Threat(pos, 1e4, height=2.0) if seed != 1 else Threat(pos, 1e4, eye_elevation=120.0)
    seen = sraf.visibility(E, t, 0.5, obs)
    cols = np.where(obs, np.inf, E)
    z0 = T.eye_elevation(t, E)
    big, small = T._block_max(cols, T.BIG), T._block_max(cols, T.BLOCK)
    none = np.zeros((n + T.BIG - 1) // T.BIG, np.bool_)
    for r, c in rng.integers(0, n, size=(3000, 2)).tolist():
        plain = (not obs[r, c]) and T._clear(*t.position, z0, float(r), float(c), E[r, c] + 0.5, r, c, cols, big,
                                             small, T.BIG, T.BLOCK, -1, none) < 0
        assert seen[r, c] == plain, (r, c)
    assert 0.02 < seen.mean() < 0.98
