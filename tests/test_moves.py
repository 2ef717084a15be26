"""Move models: the registry, and each model's per-step values against the reference (docs/model.md §1)."""

import math
import zlib

import numpy as np
import pytest

import reference as R
import sraf
from sraf import SettingsError, ThreatMap
from sraf.model.moves import MOVE_MODELS, cell_log_survival, move_model, team_log_value

MODELS = sorted(MOVE_MODELS)


def test_the_registry_holds_the_designs_two_models():
    assert MODELS == ["continuous", "discrete"]
    assert move_model("discrete").counts_start is True  # the path counts its start pose
    assert move_model("continuous").counts_start is False  # only its moves


@pytest.mark.parametrize("name", MODELS)
def test_move_model_by_name(name):
    m = move_model(name)
    assert m is MOVE_MODELS[name] and m.name == name


@pytest.mark.parametrize("name", ["fuzzy", "Discrete", "", None])
def test_unknown_model_is_a_settings_error(name):
    with pytest.raises(SettingsError) as info:
        move_model(name)
    assert str(info.value) == f"model {name!r} is unknown; choose one of discrete, continuous"


def random_walk(rng, shape, robots, poses, reach):
    """Cells (poses, robots, 2) on the map: each robot jumps up to ``reach`` cells per step (no legality)."""
    h, w = shape
    cells = np.empty((poses, robots, 2), dtype=np.int64)
    cells[0] = np.stack([rng.integers(0, h, robots), rng.integers(0, w, robots)], axis=1)
    for n in range(1, poses):
        step = rng.integers(-reach, reach + 1, size=(robots, 2))
        step[rng.random(robots) < 0.2] = 0  # some robots stay put (pivots)
        cells[n] = np.clip(cells[n - 1] + step, 0, [h - 1, w - 1])
    return cells


def random_harm(rng, shape):
    harm = rng.uniform(0.0, 0.95, size=shape)
    flat = rng.choice(harm.size, size=3, replace=False)
    harm.flat[flat[0]] = 0.0
    harm.flat[flat[1:]] = 1.0  # survivability 0: ln s = -inf
    return harm


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("seed", range(12))
def test_step_log_survival_equals_the_reference(name, seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(x) for x in rng.integers(3, 7, size=2))
    harm = random_harm(rng, shape)
    robots, poses = int(rng.integers(1, 4)), int(rng.integers(1, 7))
    cells = random_walk(rng, shape, robots, poses, reach=int(rng.integers(1, 3)))  # reach 2: knight and longer moves
    got = move_model(name).step_log_survival(ThreatMap(harm), cells)
    rows = poses if name == "discrete" else poses - 1  # docs/model.md §1: poses visited, or moves made
    assert got.shape == (rows, robots)
    R.assert_same_step_logs(got, R.step_log_survival(harm, cells, name), robots)


def test_continuous_rows_are_moves_and_discrete_rows_are_poses():
    harm = np.array([[0.2, 0.5, 0.0], [0.3, 0.4, 0.1]])
    cells = np.array([[[1, 0]], [[0, 1]], [[0, 2]]])  # one robot: a diagonal move, then a step right
    d = move_model("discrete").step_log_survival(ThreatMap(harm), cells)
    np.testing.assert_allclose(d, [[math.log(0.7)], [math.log(0.5)], [0.0]], rtol=1e-15)
    c = move_model("continuous").step_log_survival(ThreatMap(harm), cells)
    s = 1 - harm
    diag = math.sqrt(2) / 3 * (math.log(s[1, 0]) + math.log(s[0, 1])) + math.sqrt(2) / 6 * (
        math.log(s[0, 0]) + math.log(s[1, 1]))
    np.testing.assert_allclose(c, [[diag], [0.5 * math.log(0.5) + 0.5 * math.log(1.0)]], rtol=1e-14)
    # a path with no move: one pose row, no move rows
    assert move_model("discrete").step_log_survival(ThreatMap(harm), cells[:1]).shape == (1, 1)
    assert move_model("continuous").step_log_survival(ThreatMap(harm), cells[:1]).shape == (0, 1)


def test_harm_one_is_minus_inf_never_nan():
    harm = np.array([[1.0, 0.5], [0.0, 1.0]])
    tmap = ThreatMap(harm)
    # robot 0 stays on a harm-1 cell (a pivot: S = 1), robot 1 sweeps one, robot 2 walks harm-free
    cells = np.array([[[0, 0], [1, 0], [1, 0]], [[0, 0], [1, 1], [1, 0]]])
    d = move_model("discrete").step_log_survival(tmap, cells)
    np.testing.assert_array_equal(d, [[-np.inf, 0.0, 0.0], [-np.inf, -np.inf, 0.0]])
    c = move_model("continuous").step_log_survival(tmap, cells)
    np.testing.assert_array_equal(c, [[0.0, -np.inf, 0.0]])
    assert not np.isnan(d).any() and not np.isnan(c).any()


def test_helpers():
    tmap = ThreatMap([[0.0, 1.0], [0.25, 0.5]])
    got = cell_log_survival(tmap, [0, 0, 1, 1], [0, 1, 0, 1])
    np.testing.assert_array_equal(got, [0.0, -np.inf, math.log1p(-0.25), math.log1p(-0.5)])
    rows = np.array([[-1.0, -2.0], [-0.5, -np.inf]])
    np.testing.assert_array_equal(team_log_value(rows, "tspr"), [-3.0, -np.inf])
    np.testing.assert_array_equal(team_log_value(rows, "tsvi"), [-2.0, -np.inf])
    assert team_log_value(np.zeros((0, 2)), "tspr").shape == (0,)


PLAN_CASES = [
    ("column", 3, 90, 8, "tspr", "pts"),
    ("wedge", 3, 45, 8, "tsvi", "pmm"),
    ("line", 3, 0, 4, "tspr", "pmm"),
    ("diamond", 4, 90, 8, "tsvi", "pts"),
]


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("formation,robots,rot,conn,team,path", PLAN_CASES)
def test_a_plans_step_log_survival_is_its_models(name, formation, robots, rot, conn, team, path):
    rng = np.random.default_rng(zlib.crc32(f"{formation}-{rot}-{conn}".encode()))
    harm = rng.uniform(0.0, 0.8, size=(7, 8))
    harm[3, 2] = 0.0
    res = sraf.plan(harm, formation, robots=robots, rotation_step=rot, connectivity=conn, team=team, path=path,
                    model=name)
    rows = res.step_log_survival
    assert rows.shape == ((len(res.poses) if name == "discrete" else res.steps), robots)
    cells = np.array(res.cells)
    np.testing.assert_array_equal(rows, move_model(name).step_log_survival(ThreatMap(harm), cells))
    R.assert_same_step_logs(rows, R.step_log_survival(harm, cells, name), robots)
    # the result's numbers are these rows, combined as docs/model.md §1 says
    step = rows.sum(axis=1) if team == "tspr" else rows.min(axis=1)
    assert res.log_pts_value == pytest.approx(step.sum(), rel=1e-12, abs=1e-14)
    assert res.log_objective == pytest.approx(step.sum() if path == "pts" else step.min(), rel=1e-12, abs=1e-14)
    assert res.log_team_survival == pytest.approx(rows.sum(), rel=1e-12, abs=1e-14)
    np.testing.assert_allclose(np.log(res.robot_survival), rows.sum(axis=0), rtol=1e-12, atol=1e-14)


def test_plan_through_certain_harm_has_minus_inf_rows():
    harm = np.array([[0.1], [1.0], [0.1]])
    for name in MODELS:
        rows = sraf.plan(harm, [(0, 0)], start="bottom", goal="top", model=name).step_log_survival
        assert np.isneginf(rows).sum() == (1 if name == "discrete" else 2)  # entering it / both moves sweep it
        assert not np.isnan(rows).any()


def test_step_log_survival_of_a_result_is_read_only():
    res = sraf.plan(np.full((4, 3), 0.2), "column", robots=2, model="continuous")
    assert not res.step_log_survival.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        res.step_log_survival[0, 0] = 0.0
    with pytest.raises(AttributeError):
        res.step_log_survival = np.zeros((1, 2))  # type: ignore[misc]
