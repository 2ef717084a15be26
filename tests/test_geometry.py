import math

import numpy as np
import pytest

from sraf.model.geometry import segment_stencil, sweep_cells


def _numeric(a, b, n=20001):
    """Brute-force integral of the overlap areas along the segment (midpoint rule)."""
    a, b = np.array(a, float), np.array(b, float)
    length = float(np.hypot(*(b - a)))
    t = (np.arange(n) + 0.5) / n
    p = a[None] + t[:, None] * (b - a)[None]
    acc = {}
    for r in range(int(min(a[0], b[0])) - 1, int(max(a[0], b[0])) + 2):
        for c in range(int(min(a[1], b[1])) - 1, int(max(a[1], b[1])) + 2):
            ov = np.clip(1 - abs(p[:, 0] - r), 0, 1) * np.clip(1 - abs(p[:, 1] - c), 0, 1)
            v = ov.mean() * length
            if v > 1e-9:
                acc[(r, c)] = v
    return acc


def test_paper_constants():
    st = dict(((r, c), w) for r, c, w in segment_stencil((0, 0), (0, 1)))
    assert st == {(0, 0): 0.5, (0, 1): 0.5}
    st = dict(((r, c), w) for r, c, w in segment_stencil((0, 0), (1, 1)))
    assert st[(0, 0)] == pytest.approx(math.sqrt(2) / 3, abs=1e-15)
    assert st[(1, 1)] == pytest.approx(math.sqrt(2) / 3, abs=1e-15)
    assert st[(0, 1)] == pytest.approx(math.sqrt(2) / 6, abs=1e-15)
    assert st[(1, 0)] == pytest.approx(math.sqrt(2) / 6, abs=1e-15)
    assert round(st[(0, 0)], 4) == 0.4714 and round(st[(0, 1)], 4) == 0.2357


@pytest.mark.parametrize("b", [(0, 2), (2, 1), (-1, 3), (2, -2), (3, 1), (-2, -1)])
def test_stencil_matches_brute_force_integral(b):
    exact = {(r, c): w for r, c, w in segment_stencil((0, 0), b)}
    approx = _numeric((0, 0), b)
    assert set(exact) == set(approx)
    for k in exact:
        assert exact[k] == pytest.approx(approx[k], abs=1e-6)
    # total overlap is the robot's area (1) times the distance travelled
    assert sum(exact.values()) == pytest.approx(math.hypot(*b), rel=1e-12)


def test_stencil_is_translation_and_reversal_invariant():
    a = {(r, c): w for r, c, w in segment_stencil((0, 0), (2, 1))}
    b = {(r - 3, c + 5): w for r, c, w in segment_stencil((3, -5), (5, -4))}
    rev = {(r, c): w for r, c, w in segment_stencil((2, 1), (0, 0))}
    assert a.keys() == b.keys() == rev.keys()
    for k in a:
        assert a[k] == pytest.approx(b[k], abs=1e-14) and a[k] == pytest.approx(rev[k], abs=1e-14)


def test_standing_still_sweeps_only_its_cell():
    assert segment_stencil((2, 3), (2, 3)) == ()
    assert sweep_cells((2, 3), (2, 3)) == ((2, 3),)
    assert set(sweep_cells((0, 0), (1, 1))) == {(0, 0), (0, 1), (1, 0), (1, 1)}
