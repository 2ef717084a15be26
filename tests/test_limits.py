"""Work and memory are bounded before they are spent (issue 9, "Nothing bounds work before it starts").

Formations too large for any map are refused as they are built; every plan's memory is
estimated from its settings and the map's shape (sraf.budget) and refused up front when it
cannot fit; a MemoryError that happens anyway is the same one-line error.
"""

import itertools
import resource
import subprocess
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reference as R
import sraf
from sraf import FormationError, SettingsError, budget, memory
from sraf.cli import main
from sraf.errors import ResourceError
from sraf.model import formation
from sraf.model.formation import MAX_OFFSET, MAX_ROBOTS, _connected, _ring_step, make_formation
from sraf.model.lattice import build_lattice, lattice_size, move_table
from sraf.model.maps import as_threat_map
from sraf.model.moves import MOVE_MODELS, EdgeWeights
from sraf.search import pipeline
from sraf.settings import PlanSettings

FIELD = str(Path(__file__).resolve().parent.parent / "examples" / "field.csv")


def quiet_formation(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make_formation(*args, **kwargs)


#: a guard against the minutes these cases once took, far above what they take (timings: bench B12)
HANG = 10.0


def one_error_line(capsys, argv) -> str:
    t = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - t < HANG
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# ----------------------------------------------------------------------------- formations


def no_work(*args, **kwargs):
    raise AssertionError("the lattice was built")


def test_spacing_100000_is_refused_by_the_estimate_within_a_second(capsys, monkeypatch):
    monkeypatch.setattr(pipeline, "build_lattice", no_work)  # it was 37 GiB of padded masks
    err = one_error_line(capsys, ["plan", "--map", FIELD, "--spacing", "100000"])
    assert "needs" in err and "available" in err and "fits on the 10 x 12 map in no layer" in err


@pytest.mark.parametrize("flags, fragment", [
    (["--robots", "99999999999999999999"], f"more than the {MAX_ROBOTS}"),
    (["--robots", "100000"], f"more than the {MAX_ROBOTS}"),
    (["--spacing", str(2**63 - 1)], f"more than {MAX_OFFSET} cells"),
    (["--spacing", str(2**63)], f"more than {MAX_OFFSET} cells"),
    (["--formation", "0,0;0,99999999999999999999"], "99999999999999999999"),
])
def test_formations_larger_than_any_map_are_one_line_within_a_second(capsys, flags, fragment):
    assert fragment in one_error_line(capsys, ["plan", "--map", FIELD, *flags])


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(robots=MAX_ROBOTS + 1), "robots=10001"),
    (dict(robots=10**20), "robots=100000000000000000000"),
    (dict(spacing=MAX_OFFSET + 1), "spacing 1000001"),
    (dict(robots=3, spacing=MAX_OFFSET), "offset (2000000, 0)"),
])
def test_formation_limits_name_the_value(kwargs, fragment):
    with pytest.raises(FormationError, match=r"more than") as info:
        make_formation("column", **kwargs)
    assert fragment in str(info.value)
    with pytest.raises(FormationError, match="more than"):
        make_formation(f"0,0;0,{MAX_OFFSET + 1}")
    with pytest.raises(FormationError, match="more than"):
        sraf.Formation.from_dict({"offsets": [[0, 0], [0, MAX_OFFSET + 1]], "sensing_range": 2e6})


def test_45_degree_ring_walk_is_arithmetic_at_the_largest_spacing():
    t = time.perf_counter()
    f = make_formation("column", robots=2, spacing=MAX_OFFSET, rotation_step=45)
    assert time.perf_counter() - t < HANG  # the walk was 8 d steps: seconds here, hours near 2**63
    assert [f.layers[j][1] for j in range(3)] == [(MAX_OFFSET, 0), (MAX_OFFSET, -MAX_OFFSET), (0, -MAX_OFFSET)]


@given(st.integers(-9, 9), st.integers(-9, 9), st.integers(0, 200))
def test_ring_step_follows_the_ring_of_the_reference(dr, dc, j):
    d = max(abs(dr), abs(dc))
    want = (0, 0) if d == 0 else R.chebyshev_ring(d)[(R.chebyshev_ring(d).index((dr, dc)) + j) % (8 * d)]
    assert _ring_step(dr, dc, j) == want


@settings(max_examples=300, deadline=None)
@given(st.sets(st.tuples(st.integers(-12, 12), st.integers(-12, 12)), min_size=1, max_size=16),
       st.sampled_from([0.5, 1, 1.5, 2, 3, 4.5, 7, 30]))
def test_connectivity_agrees_with_the_reference(cells, sensing_range):
    offs = tuple(sorted(cells))
    assert _connected(offs, sensing_range) == R.formation_ok(offs, sensing_range)


@pytest.mark.parametrize("name", ["column", "line", "wedge"])
def test_thousands_of_robots_are_checked_in_linear_work(name, monkeypatch):
    # the pairwise check compared 3000 x 3000 robots (3 s); the bucket walk compares each bucket with
    # its 8 neighbours at most: the work is counted (its time is bench B12's)
    offsets = quiet_formation(name, robots=3000, rotation_step=45).layers[1]
    compared = []
    real = formation._buckets_see
    monkeypatch.setattr(formation, "_buckets_see", lambda a, b, *rest: compared.append(len(a) * len(b)) or real(a, b, *rest))
    assert _connected(offsets, 1)
    assert len(compared) <= 8 * len(offsets) and sum(compared) <= 8 * len(offsets)
    t = time.perf_counter()
    f = quiet_formation(name, robots=MAX_ROBOTS, rotation_step=45)
    assert time.perf_counter() - t < 60  # eight layers of the most robots: about 0.6 s, it was minutes
    assert f.robots == MAX_ROBOTS and 0 in f.layers


def test_a_dense_team_is_one_bucket_and_two_far_halves_are_not_connected():
    block = tuple((r, c) for r in range(60) for c in range(60))
    assert _connected(block, 1) and _connected(block, 10**6)
    halves = block + tuple((r, c + 61) for r, c in block)
    assert not _connected(halves, 1) and _connected(halves, 2)


# ----------------------------------------------------------------------------- the discrete model's limit


def test_discrete_move_limit_is_checked_before_any_work(monkeypatch):
    monkeypatch.setattr(pipeline, "build_lattice", no_work)  # refused before the lattice (its time: bench B12)
    with pytest.raises(SettingsError) as info:
        sraf.plan(np.zeros((3000, 3000)), "column", robots=28, rotation_step=90)
    msg = str(info.value)
    assert "62" in msg and "continuous model" in msg and "fewer robots" in msg
    # 27 robots with rotations is the largest team it takes
    assert budget.estimate((10, 10), PlanSettings.build("column", robots=27, rotation_step=90)).moves_per_layer == 62


# ----------------------------------------------------------------------------- the estimate


CASES = [
    dict(formation="column", robots=3),
    dict(formation="wedge", robots=5, rotation_step=45, model="continuous"),
    dict(formation="column", robots=4, rotation_step=90, path="pmm"),
    dict(formation="line", robots=3, rotation_step=30, model="continuous", connectivity=4),
    dict(formation="diamond", rotation_step=45),
    dict(formation="0,0;0,2", sensing_range=4, spacing=2, rotation_step=90, model="continuous"),
]


@pytest.mark.parametrize("kwargs", CASES)
def test_lattice_size_counts_what_the_move_table_builds(kwargs):
    s = PlanSettings.build(**kwargs)
    layers = tuple(s.formation.layers[j] for j in s.formation.order)
    table = move_table(layers, s.connectivity)
    size = lattice_size(layers, s.connectivity)
    assert (size.layers, size.robots, size.moves, size.pad) == (len(layers), s.formation.robots, len(table.moves),
                                                                 table.pad)
    assert size.moves_per_layer == int(np.diff(table.layer_start).max())


@pytest.mark.parametrize("kwargs", CASES)
@pytest.mark.parametrize("float32_above", [None, 10])
def test_the_estimate_knows_the_weights_and_lattice_the_plan_allocates(kwargs, float32_above, monkeypatch):
    if float32_above is not None:  # the continuous model's switch to float32, on a small map
        monkeypatch.setattr("sraf.model.moves.FLOAT32_ABOVE", float32_above)
    s = PlanSettings.build(**kwargs)
    tmap = as_threat_map(np.random.default_rng(0).uniform(0, 0.5, (14, 17)))
    est = budget.estimate(tmap.shape, s)
    lat = build_lattice(tmap, s.formation, s.connectivity)
    model = MOVE_MODELS[s.model]
    w = model.weights(lat, tmap, s.team)
    size = model.weights_size(lattice_size(tuple(s.formation.layers[j] for j in s.formation.order), s.connectivity),
                              tmap.shape)
    arrays = [w.cost] if isinstance(w, EdgeWeights) else [w.node_cost, w.legal]
    assert size.held == sum(a.nbytes for a in arrays)
    assert np.dtype(size.dtype) == w.dtype and size.kind is type(w)
    assert est.poses == lat.n_poses and est.moves_per_layer == lat.moves_per_layer
    assert est.parts["lattice"] >= lat.valid_padded.nbytes + lat.free_padded.nbytes
    assert est.weights in est.describe() and f"{lat.n_layers} layer" in est.describe()


def test_the_5000_map_of_the_issue_is_refused_with_what_it_needs_and_has(monkeypatch):
    monkeypatch.setattr(memory, "available_memory", lambda: int(9.9 * 2**30))
    s = PlanSettings.build("column", robots=9, rotation_step=45, model="continuous")
    tracemalloc.start()  # nothing of the map's size is allocated: the estimate is arithmetic (its time: bench B12)
    try:
        with pytest.raises(ResourceError) as info:
            budget.check((5000, 5000), s)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2**24  # the plan's peak is 12 GiB, a map of harm alone 200 MB
    msg = str(info.value)
    # the search computes the weights (stencil weights): 12.0 GiB, the stored ones would need 27.7 GiB
    assert "needs 12.0 GiB (8 layers x 5000 x 5000 poses, continuous, stencil weights float64" in msg
    assert "9.9 GiB of memory is available" in msg
    assert "smaller map" in msg and "fewer rotation layers" in msg and "discrete model" in msg


def test_run_plan_refuses_without_allocating(monkeypatch):
    monkeypatch.setattr(memory, "available_memory", lambda: 10 * 2**20)
    monkeypatch.setattr(pipeline, "build_lattice", no_work)
    with pytest.raises(ResourceError, match=r"needs .* MiB .* but 10.0 MiB of memory is available"):
        sraf.plan(np.full((600, 600), 0.1), "wedge", robots=5, rotation_step=45, model="continuous")


def test_plans_that_fit_are_planned_as_before(monkeypatch):
    harm = np.random.default_rng(3).uniform(0, 0.4, (12, 9))
    before = sraf.plan(harm, "column", robots=2, rotation_step=90)
    est = budget.estimate(harm.shape, PlanSettings.build("column", robots=2, rotation_step=90))
    monkeypatch.setattr(memory, "available_memory", lambda: est.bytes)  # exactly enough
    assert sraf.plan(harm, "column", robots=2, rotation_step=90) == before


def test_a_memory_error_while_planning_is_a_resource_error(monkeypatch):
    def no_memory(*args, **kwargs):
        raise MemoryError("Unable to allocate 19.4 GiB")

    monkeypatch.setattr(pipeline, "build_lattice", no_memory)
    with pytest.raises(ResourceError, match=r"ran out of memory: it needs about .* of memory is available; use"):
        sraf.plan(np.full((10, 10), 0.1), "column", robots=2)


def test_a_memory_error_while_planning_is_one_cli_line(monkeypatch, capsys):
    def no_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(pipeline, "build_lattice", no_memory)
    assert "ran out of memory" in one_error_line(capsys, ["plan", "--map", FIELD])


def test_the_estimate_is_exposed_for_scenarios_and_sweeps():
    settings_list = [PlanSettings.build(**kw) for kw in CASES]
    for shape, s in itertools.product([(20, 20), (2000, 3000)], settings_list):
        est = budget.estimate(shape, s)
        assert est.bytes > 0 and est.work > 0 and est.shape == shape


def _address_space(limit):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return set_limit


def test_a_map_that_does_not_fit_under_an_address_space_limit_is_one_line(tmp_path):
    # prlimit --as=2GiB sraf plan --map <1500x1500> --formation column --robots 9 --rotation-step 45 --model continuous:
    # 2.5 GiB, a MemoryError traceback before the estimate (with float64 weights the search computes them
    # at 1500x1500, in less: 3000x3000 does not fit)
    np.save(tmp_path / "big.npy", np.random.default_rng(0).uniform(0, 0.5, (3000, 3000)))
    proc = subprocess.run(
        [sys.executable, "-m", "sraf.cli", "plan", "--map", str(tmp_path / "big.npy"), "--formation", "column",
         "--robots", "9", "--rotation-step", "45", "--model", "continuous", "--plot", str(tmp_path / "plan.png")],
        capture_output=True, text=True, preexec_fn=_address_space(2 * 2**30), timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "the plan needs" in proc.stderr and "of memory is available" in proc.stderr
    assert proc.stdout == "" and sorted(p.name for p in tmp_path.iterdir()) == ["big.npy"]
