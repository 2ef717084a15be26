"""The discrete search's legality bits on maps without obstacles (boxes) equal the general per-move test."""

import itertools

import numpy as np
import pytest

from sraf.model import moves as M
from sraf.model.lattice import build_lattice
from sraf.model.maps import ThreatMap
from sraf.settings import PlanSettings

CASES = [("single", 1, 0, ()), ("line", 3, 45, ()), ("wedge", 5, 45, ()), ("column", 2, 90, ()),
         ("line", 3, 0, ("column",)), ("wedge", 3, 90, ("line", "column"))]


@pytest.mark.parametrize("name,robots,step,reshape", CASES)
@pytest.mark.parametrize("connectivity", [4, 8, 16])
@pytest.mark.parametrize("shape", [(1, 1), (3, 5), (7, 4), (12, 13)])
def test_open_map_bits_equal_the_general_test(name, robots, step, reshape, connectivity, shape):
    tmap = ThreatMap(np.random.default_rng(0).uniform(0.0, 0.5, shape))
    formation = [(0, 0)] if name == "single" else name
    settings = PlanSettings.build(formation, robots=None if name == "single" else robots, rotation_step=step,
                                  connectivity=connectivity, reshape=list(reshape))
    lat = build_lattice(tmap, settings.formation, connectivity, settings.reshape)
    assert not lat.has_obstacles
    dtype = M._flags_dtype(lat.moves_per_layer)
    general = np.full((lat.n_layers,) + lat.shape, 12345, dtype)
    boxed = np.full_like(general, 6789)
    # the general test with the sweep check on: every cell is free, so it reads the same rule
    M._legal_bits(general, lat.layer_start, lat.pad, lat.valid_padded, lat.free_padded, True, lat.tables)
    M._open_legal_bits(boxed, lat.layer_start, lat.tables, M._valid_boxes(lat))
    np.testing.assert_array_equal(boxed, general)
    # and both are what Lattice.legal says, move by move
    for k, m in enumerate(lat.moves):
        q = k - int(lat.layer_start[m.src])
        np.testing.assert_array_equal((boxed[m.src] >> dtype.type(q)) & 1, lat.legal(k))


def test_boxes_are_the_valid_anchors():
    for shape, (name, robots, step, _) in itertools.product([(2, 9), (9, 2), (6, 6)], CASES[1:4]):
        tmap = ThreatMap(np.zeros(shape))
        lat = build_lattice(tmap, PlanSettings.build(name, robots=robots, rotation_step=step).formation, 8)
        for l, (r0, r1, c0, c1) in enumerate(M._valid_boxes(lat)):
            want = np.zeros(shape, bool)
            want[r0:r1 + 1, c0:c1 + 1] = r0 <= r1 and c0 <= c1
            np.testing.assert_array_equal(lat.valid[l], want)
