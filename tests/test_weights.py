"""The continuous model's weights and the lattice's legality against whole-map formulas written out plainly.

The weights come from one compiled pass over bands of map rows and columns
(:func:`sraf.model.moves._gather`); here each move's weight is summed again per
robot over whole-map arrays in the same order, so the two agree to the bit, on maps
wider than a band and not a multiple of it, with obstacles, per-robot fields, the
``tsvi`` team, a library of shapes, and float32 weights.
"""

import numpy as np
import pytest

from sraf.model import moves
from sraf.model.geometry import segment_stencil, sweep_cells
from sraf.model.harm import Harm
from sraf.model.lattice import build_lattice
from sraf.model.maps import as_threat_map
from sraf.model.moves import ILLEGAL, MOVE_MODELS
from sraf.settings import PlanSettings


def legal_plainly(lat, k: int) -> np.ndarray:
    """Move ``k`` is legal from each anchor: both poses valid and every swept cell free (geometry's own cells)."""
    m = lat.moves[k]
    h, w = lat.shape
    p = lat.pad
    out = np.zeros(lat.shape, dtype=bool)
    swept = {cell for a, b in m.segments for cell in sweep_cells(a, b)}
    for r in range(h):
        for c in range(w):
            ok = lat.valid_padded[m.src, p + r, p + c] and lat.valid_padded[m.dst, p + r + m.dr, p + c + m.dc]
            out[r, c] = ok and all(lat.free_padded[p + r + rr, p + c + cc] for rr, cc in swept)
    return out


def weights_plainly(lat, harm: Harm, team: str, dtype) -> np.ndarray:
    """``cost[l, r, c, q]`` move by move over whole-map arrays, each robot's stencil summed from 0.0 in its order."""
    h, w = lat.shape
    k = lat.offsets.shape[1]
    fields, which = harm.fields(k), harm.robot_fields(k)
    p = lat.pad
    lns = np.pad(fields, ((0, 0), (p, p), (p, p)))  # only legal moves are read, and they stay on the map
    cost = np.full((lat.n_layers, h, w, lat.moves_per_layer), ILLEGAL, dtype=dtype)
    for kk, m in enumerate(lat.moves):
        team_value = np.zeros(lat.shape)
        for i, (a, b) in enumerate(m.segments):
            robot = np.zeros(lat.shape)
            for rr, cc, coef in segment_stencil((0, 0), (b[0] - a[0], b[1] - a[1])):
                r0, c0 = p + a[0] + rr, p + a[1] + cc
                robot += coef * lns[which[i], r0:r0 + h, c0:c0 + w]
            team_value = team_value + robot if team == "tspr" else np.minimum(team_value, robot)
        weight = (-team_value).astype(dtype)
        if lat.move_cost is not None:  # a move's own cost is added to its stored weight
            weight = (weight + lat.move_cost[kk]).astype(dtype)
        legal = legal_plainly(lat, kk)
        cost[m.src, :, :, kk - int(lat.layer_start[m.src])][legal] = weight[legal]
    return cost


def obstacles(rng, shape, fraction):
    return rng.random(shape) < fraction


CASES = {
    # (map shape, obstacle fraction, settings): wider than a band of _GATHER_COLUMNS, not a multiple of it
    "wedge wide": ((9, 300), 0.0, dict(formation="wedge", robots=5, rotation_step=45)),
    "wedge obstacles": ((11, 270), 0.03, dict(formation="wedge", robots=5, rotation_step=45)),
    "tsvi": ((10, 40), 0.02, dict(formation="wedge", robots=4, rotation_step=90, team="tsvi")),
    "fields": ((12, 263), 0.02, dict(formation="line", robots=4, rotation_step=45, vulnerability=(1.0, 0.5, 2.0, 0.0))),
    "knights": ((12, 14), 0.05, dict(formation="column", robots=3, rotation_step=90, connectivity=16)),
    # layers of 24 to 30 moves: the entries past a layer's last move are written ILLEGAL too
    "library": ((10, 13), 0.05, dict(formation="wedge", robots=3, rotation_step=45, reshape=("line",),
                                     reshape_cost=0.3)),
    "one robot": ((7, 520), 0.1, dict(formation="column", robots=1)),
}


@pytest.mark.parametrize("float32", [False, True])
@pytest.mark.parametrize("name", sorted(CASES))
def test_continuous_weights_equal_the_plain_whole_map_sum_to_the_bit(name, float32, monkeypatch):
    shape, fraction, kw = CASES[name]
    if float32:  # the large maps' storage, on a small map
        monkeypatch.setattr(moves, "FLOAT32_ABOVE", 0)
    rng = np.random.default_rng(sum(map(ord, name)))
    harm = rng.uniform(0.0, 0.9, shape)
    harm[rng.random(shape) < 0.05] = 0.0
    harm[rng.random(shape) < 0.01] = 1.0  # ln s = -inf: an infinite weight, never NaN
    kw = dict(kw)
    s = PlanSettings.build(kw.pop("formation"), model="continuous", **kw)
    tmap = as_threat_map(harm, obstacles(rng, shape, fraction))
    lat = build_lattice(tmap, s.formation, s.connectivity, s.reshape, s.reshape_reach, s.reshape_cost)
    h = Harm.of(tmap, s)
    want = weights_plainly(lat, h, s.team, np.float32 if float32 else np.float64)
    got = MOVE_MODELS["continuous"].weights(lat, h, s.team).cost  # compiles the kernels on a first run
    assert got.dtype == want.dtype and got.shape == want.shape
    np.testing.assert_array_equal(got, want)
    empty = np.empty

    def nan_empty(*args, **kwargs):  # uninitialised floats are NaN, so that an entry left unwritten shows
        out = empty(*args, **kwargs)
        if out.dtype.kind == "f":
            out.fill(np.nan)
        return out

    with monkeypatch.context() as patch:
        patch.setattr(np, "empty", nan_empty)  # after compiling: numba would read the patched global
        again = MOVE_MODELS["continuous"].weights(lat, h, s.team).cost
    np.testing.assert_array_equal(again, want)


@pytest.mark.parametrize("seed", range(4))
def test_legality_and_path_moves_follow_the_swept_cells(seed):
    rng = np.random.default_rng(seed)
    s = PlanSettings.build("wedge", robots=3, rotation_step=45, connectivity=16)
    tmap = as_threat_map(np.zeros((9, 10)), obstacles(rng, (9, 10), 0.12))
    lat = build_lattice(tmap, s.formation, s.connectivity)
    for k, m in enumerate(lat.moves):
        want = legal_plainly(lat, k)
        np.testing.assert_array_equal(lat.legal(k), want)
        for r, c in zip(*np.nonzero(lat.valid[m.src] & ~want)):
            r, c = int(r), int(c)
            p = lat.pad
            if lat.valid_padded[m.dst, p + r + m.dr, p + c + m.dc]:  # both poses valid: an obstacle swept forbids it
                with pytest.raises(ValueError, match="sweeps across obstacle"):
                    lat.path_moves([(m.src, r, c), (m.dst, r + m.dr, c + m.dc)])
        for r, c in list(zip(*np.nonzero(want)))[:5]:
            r, c = int(r), int(c)
            assert lat.path_moves([(m.src, r, c), (m.dst, r + m.dr, c + m.dc)]) == [m]


def test_path_moves_names_the_obstacle_a_diagonal_step_sweeps():
    blocked = np.zeros((2, 2), dtype=bool)
    blocked[0, 0] = True
    s = PlanSettings.build("column", robots=1)
    lat = build_lattice(as_threat_map(np.zeros((2, 2)), blocked), s.formation, s.connectivity)
    with pytest.raises(ValueError, match=r"sweeps across obstacle \(0, 0\)"):
        lat.path_moves([(0, 1, 0), (0, 0, 1)])
    open_lat = build_lattice(as_threat_map(np.zeros((2, 2))), s.formation, s.connectivity)
    assert len(open_lat.path_moves([(0, 1, 0), (0, 0, 1)])) == 1
