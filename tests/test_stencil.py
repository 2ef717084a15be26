"""The continuous model's weights computed in the search (StencilWeights) plan exactly as the stored ones.

The in-kernel path is what lattices too large for stored weights use (bench B7b: 4000 x 4000 x
8 layers); here it is forced on small maps through ``sraf.model.moves.STENCIL_ABOVE`` and must
give the same objective, poses and settled count as the stored-weights path, whatever the
settings, and agree with the networkx model of the lattice.
"""

from __future__ import annotations

import numpy as np
import pytest

import reference as R
import sraf
from reference import assert_log_close
from sraf import budget
from sraf.model.lattice import build_lattice, lattice_size
from sraf.model.moves import MOVE_MODELS, EdgeWeights, StencilWeights
from sraf.search._kernel import CHECK_EVERY
from sraf.search._stencilkernel import search_stencil
from sraf.settings import PlanSettings

STORED, STENCIL = 2**62, -1


def _plan(monkeypatch, above, harm, **kw):
    monkeypatch.setattr("sraf.model.moves.STENCIL_ABOVE", above)
    return sraf.plan(harm, **kw)


def _random_case(seed: int):
    """A small random map and settings: obstacles, harm-free cells, criteria, rotations, connectivity."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(9, 16)), int(rng.integers(9, 16))
    harm = rng.uniform(0, 0.6, (h, w))
    if rng.random() < 0.5:  # harm-free cells: ties, broken by travel
        harm[rng.random((h, w)) < 0.3] = 0.0
    if rng.random() < 0.3:  # a few cells nobody survives
        harm[rng.random((h, w)) < 0.05] = 1.0
    obstacles = rng.random((h, w)) < 0.08 if rng.random() < 0.6 else None
    if obstacles is not None:
        obstacles[-1, :] = obstacles[0, :] = False
    formation = str(rng.choice(["wedge", "line", "column", "diamond"]))
    robots = 4 if formation == "diamond" else int(rng.integers(1, 5))
    kw = dict(formation=formation, robots=robots,
              rotation_step=int(rng.choice([0, 45, 90])), connectivity=int(rng.choice([4, 8, 16])),
              team=str(rng.choice(["tspr", "tsvi"])), path=str(rng.choice(["pts", "pmm"])), model="continuous",
              obstacles=obstacles, start="bottom", goal="top")
    if rng.random() < 0.3:
        kw["vulnerability"] = [float(v) for v in rng.choice([0.0, 0.5, 1.0, 2.0], robots)]
    return harm, kw


def _same(a, b):
    assert a.log_objective == b.log_objective
    assert a.log_pts_value == b.log_pts_value
    assert a.poses == b.poses and a.shapes == b.shapes
    assert a.stats["settled"] == b.stats["settled"]
    assert a.stats["weights_dtype"] == b.stats["weights_dtype"]


@pytest.mark.parametrize("float32_above", [None, 10])
@pytest.mark.parametrize("seed", range(40))
def test_the_in_kernel_weights_plan_as_the_stored_ones(seed, float32_above, monkeypatch):
    if float32_above is not None:  # weights rounded to float32, as the stored ones are above FLOAT32_ABOVE
        monkeypatch.setattr("sraf.model.moves.FLOAT32_ABOVE", float32_above)
    harm, kw = _random_case(seed)
    try:
        stored = _plan(monkeypatch, STORED, harm, **kw)
    except (sraf.NoPathError, sraf.SettingsError) as exc:  # the random settings admit no plan: the same for both
        with pytest.raises(type(exc)):
            _plan(monkeypatch, STENCIL, harm, **kw)
        return
    _same(_plan(monkeypatch, STENCIL, harm, **kw), stored)


@pytest.mark.parametrize("cost", [0.0, 0.7])
@pytest.mark.parametrize("float32_above", [None, 10])
@pytest.mark.parametrize("seed", range(6))
def test_a_library_of_shapes_plans_alike_in_kernel(seed, cost, float32_above, monkeypatch):
    if float32_above is not None:
        monkeypatch.setattr("sraf.model.moves.FLOAT32_ABOVE", float32_above)
    rng = np.random.default_rng(100 + seed)
    harm = rng.uniform(0, 0.5, (12, 11))
    harm[rng.random(harm.shape) < 0.2] = 0.0
    kw = dict(formation="line", robots=3, reshape=["column", "wedge"], reshape_cost=cost, rotation_step=90,
              model="continuous", team=str(rng.choice(["tspr", "tsvi"])), path=str(rng.choice(["pts", "pmm"])),
              start="bottom", goal="top")
    _same(_plan(monkeypatch, STENCIL, harm, **kw), _plan(monkeypatch, STORED, harm, **kw))


def test_the_switch_picks_the_weights_kind(monkeypatch):
    tmap = sraf.ThreatMap(np.random.default_rng(0).uniform(0, 0.5, (10, 10)))
    lat = build_lattice(tmap, sraf.make_formation("wedge", robots=3, rotation_step=45))
    for above, kind in ((STORED, EdgeWeights), (STENCIL, StencilWeights)):
        monkeypatch.setattr("sraf.model.moves.STENCIL_ABOVE", above)
        assert type(MOVE_MODELS["continuous"].weights(lat, tmap, "tspr")) is kind


NX_CASES = [("wedge", 3, 45, 8, "tspr", "pts"), ("wedge", 3, 90, 16, "tsvi", "pmm"), ("line", 2, 45, 4, "tspr", "pmm"),
            ("diamond", 4, 90, 8, "tsvi", "pts")]


@pytest.mark.parametrize("name,k,rot,conn,team,path", NX_CASES)
def test_the_in_kernel_weights_agree_with_networkx(name, k, rot, conn, team, path, monkeypatch):
    rng = np.random.default_rng(len(name) * 7 + rot + conn)
    harm = rng.uniform(0, 0.9, size=(7, 8))
    harm[1, 2] = harm[4, 5] = 0.0
    obst = np.zeros(harm.shape, bool)
    obst[3, 0] = obst[2, 7] = True
    kw = dict(start="bottom", goal="top", team=team, path=path, model="continuous", rotation_step=rot,
              connectivity=conn)
    offs = R.builtin_offsets(name, k)
    want = R.networkx_best(harm, obst, offs, **kw)
    res = _plan(monkeypatch, STENCIL, harm, formation=name, robots=k, obstacles=obst, **kw)
    assert_log_close(res.log_objective, want[0], "objective vs networkx")
    if path == "pmm":
        assert_log_close(res.log_pts_value, want[1], "tie-break vs networkx", tol=1e-8)
    ev = R.evaluate(harm, obst, R.layers(offs, rot), res.poses, team=team, path=path, model="continuous",
                    connectivity=conn)
    assert_log_close(ev.log_objective, res.log_objective, "re-evaluated")


def test_the_4000_lattice_of_the_issue_fits_in_8_gb_with_in_kernel_weights():
    s = PlanSettings.build("wedge", robots=5, rotation_step=45, model="continuous")
    est = budget.estimate((4000, 4000), s)
    assert est.weights.startswith("stencil weights") and "stencil weights" in est.describe()
    assert est.bytes < 8 * 10**9
    size = lattice_size(tuple(s.formation.layers[j] for j in s.formation.order), s.connectivity)
    assert MOVE_MODELS["continuous"].weights_size(size, (4000, 4000)).kind is StencilWeights
    # float64 weights: the 1000 x 1000 lattice computes them in the search too (bench B3, B5: less
    # memory, about as fast), a 500 x 500 one keeps them stored
    assert budget.estimate((1000, 1000), s).weights.startswith("stencil weights")
    assert budget.estimate((500, 500), s).weights.startswith("edge weights")


@pytest.mark.parametrize("vulnerability", [None, [1.0, 0.5, 2.0]])
@pytest.mark.parametrize("float32_above", [None, 10])
def test_the_estimate_knows_the_in_kernel_weights(vulnerability, float32_above, monkeypatch):
    monkeypatch.setattr("sraf.model.moves.STENCIL_ABOVE", STENCIL)
    if float32_above is not None:
        monkeypatch.setattr("sraf.model.moves.FLOAT32_ABOVE", float32_above)
    s = PlanSettings.build("wedge", robots=3, rotation_step=45, model="continuous", vulnerability=vulnerability)
    tmap = sraf.ThreatMap(np.random.default_rng(0).uniform(0, 0.5, (14, 17)))
    lat = build_lattice(tmap, s.formation, s.connectivity)
    w = MOVE_MODELS["continuous"].weights(lat, sraf.model.harm.Harm.of(tmap, s), s.team)
    fields = 1 if vulnerability is None else len(set(vulnerability))
    size = lattice_size(tuple(s.formation.layers[j] for j in s.formation.order), s.connectivity)
    ws = MOVE_MODELS["continuous"].weights_size(size, tmap.shape, fields)
    assert ws.kind is StencilWeights is type(w)
    assert ws.held == w.base.nbytes + w.terms.nbytes
    assert np.dtype(ws.dtype) == w.dtype
    assert budget.estimate(tmap.shape, s).weights == ws.describe()


@pytest.mark.parametrize("stop_value", [0, 1])
def test_the_in_kernel_search_stops_at_its_first_check_when_the_flag_is_up(stop_value, monkeypatch):
    monkeypatch.setattr("sraf.model.moves.STENCIL_ABOVE", STENCIL)
    tmap = sraf.ThreatMap(np.random.default_rng(0).uniform(0.01, 0.5, (60, 60)))
    lat = build_lattice(tmap, sraf.make_formation("wedge", robots=3, rotation_step=45))
    w = MOVE_MODELS["continuous"].weights(lat, tmap, "tspr")
    h, width = lat.shape
    pred = np.empty(lat.n_poses, dtype=np.int32)
    src = np.array([(h - 5) * width + width // 2])
    goal = np.zeros(lat.n_poses, dtype=bool)
    goal[3 * width + width // 2] = True
    node, _, settled = search_stencil(w.base, w.terms, w.use_min, False, None, lat.pad, lat.valid_padded,
                                      lat.free_padded, lat.has_obstacles, lat.tables, lat.layer_start, src,
                                      np.zeros(1), goal, False, np.inf, pred, lat.travel, None,
                                      np.array([stop_value], dtype=np.uint8))
    if stop_value:
        assert (node, settled) == (-2, CHECK_EVERY + 1)
    else:
        assert node >= 0 and settled > CHECK_EVERY + 1


def test_plans_over_time_keep_stored_weights_above_the_threshold(monkeypatch):
    """The time-expanded search reads stored weights: a stack plans the same with every lattice over the threshold."""
    rng = np.random.default_rng(5)
    stack = rng.uniform(0.0, 0.6, (4, 9, 9))
    kw = dict(formation="wedge", robots=3, rotation_step=90, model="continuous", start="bottom", goal="top")
    want = sraf.plan(stack, **kw)
    monkeypatch.setattr("sraf.model.moves.STENCIL_ABOVE", -1)
    assert budget.estimate((9, 9), PlanSettings.build(**kw)).weights.startswith("stencil")
    assert not budget.estimate((9, 9), PlanSettings.build(**kw), stored=True).weights.startswith("stencil")
    got = sraf.plan(stack, **kw)
    assert got.poses == want.poses
    assert_log_close(got.log_objective, want.log_objective, "objective", tol=1e-12)
