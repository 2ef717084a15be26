"""The terrain viewshed's sweep (docs/model.md section 6.2) against the plain exact walk, cell for cell.

``sraf.visibility`` decides a cell from a bound carried outward from the eye (the highest slope of the
columns its segment may touch) when the bound clears it by a margin, and by the exact walk otherwise;
the old viewshed (``_viewshed``: the exact walk for every cell) must give the same array, bit for bit.
Heights on integers and half-integers and positions on half cells make exact ties common: plateaus
(segments grazing tops), bowls (long near-misses), ridges, towers, obstacles, eyes on and off the map.
"""

from __future__ import annotations

import numpy as np
import pytest

import sraf
from sraf import Threat
from sraf.model import terrain as T


def _walk(E, obs, threat, th):
    """Every cell by the exact walk (the viewshed before the sweep)."""
    cols = np.where(obs, np.inf, E) if obs is not None else np.array(E, dtype=float)
    z0 = T.eye_elevation(threat, E)
    out = np.ones(E.shape, np.bool_)
    T._viewshed(float(threat.position[0]), float(threat.position[1]), z0, float(th), 0, 0, cols,
                np.ascontiguousarray(E, np.float64), T._block_max(cols, T.BIG), T._block_max(cols, T.BLOCK),
                T.BIG, T.BLOCK, out)
    return out


def _dem(rng, h, w):
    y, x = np.mgrid[0:h, 0:w]
    kind = int(rng.integers(0, 6))
    if kind == 0:  # a bowl around a random centre
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        E = np.round(((y - cy) ** 2 + (x - cx) ** 2) * float(rng.uniform(0.01, 0.5)))
    elif kind == 1:  # plateaus: few levels, wide flats (segments graze their tops exactly)
        E = np.floor(rng.integers(0, 3) + (np.sin(x / 3.0 + rng.uniform(0, 6)) + np.cos(y / 4.0)) * 1.5)
    elif kind == 2:  # ridges across the map
        E = rng.integers(0, 3, (h, w)).astype(float)
        for _ in range(int(rng.integers(1, 4))):
            E[int(rng.integers(0, h)), :] += float(rng.integers(2, 8))
            E[:, int(rng.integers(0, w))] += float(rng.integers(0, 4))
    elif kind == 3:  # hills on half metres
        E = np.round(2 * (6 * np.sin(x / 5.0 + rng.uniform(0, 6)) * np.cos(y / 4.0) + rng.normal(0, 1, (h, w)))) / 2
    elif kind == 4:  # random integers
        E = rng.integers(0, 6, (h, w)).astype(float)
    else:  # flat
        E = np.zeros((h, w))
    return E * float(rng.choice([1.0, 0.5, 2.0]))


def _case(seed):
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(3, 48, size=2))
    E = _dem(rng, h, w)
    obs = rng.random((h, w)) < float(rng.choice([0.0, 0.01, 0.05]))
    pos = (float(rng.integers(-8, 2 * h + 8)) / 2, float(rng.integers(-8, 2 * w + 8)) / 2)
    on_map = -0.5 <= pos[0] <= h - 0.5 and -0.5 <= pos[1] <= w - 0.5
    if on_map and rng.random() < 0.7:
        t = Threat(pos, 1e4, line_of_sight=True, height=float(rng.choice([0.0, 0.5, 1.0, 2.0, 5.0])))
    else:
        t = Threat(pos, 1e4, line_of_sight=True, eye_elevation=float(rng.integers(-2, 30)) / 2)
    return E, (obs if obs.any() else None), t, float(rng.choice([0.0, 0.5, 1.0, 2.0]))


@pytest.mark.parametrize("seed", range(240))
def test_the_sweep_is_the_exact_walk_on_small_dems(seed):
    E, obs, t, th = _case(seed)
    got = sraf.visibility(E, t, th, obs)
    want = _walk(E, obs, t, th)
    if obs is not None:
        want &= ~obs
    assert np.array_equal(got, want), (seed, np.argwhere(got != want).tolist()[:10])


def _big(kind, n=1000):
    y, x = np.mgrid[0:n, 0:n] / n
    rng = np.random.default_rng(7)
    if kind == "hills":
        return np.round(4 * (200 * np.sin(6 * x) * np.cos(5 * y) + 50 * np.sin(23 * x + 3 * y)
                             + rng.normal(0, 1, (n, n)))) / 4
    if kind == "bowl":
        return np.round(((x - 0.5) ** 2 + (y - 0.5) ** 2) * 400 * 4) / 4
    return np.floor(3 * np.sin(9 * x) * np.cos(7 * y)) * 2.0  # plateaus: flats at even heights


@pytest.mark.parametrize("kind, pos", [("hills", (500.0, 500.0)), ("bowl", (499.5, 500.0)),
                                       ("plateaus", (250.0, 730.5))])
def test_the_sweep_is_the_exact_walk_on_1000_by_1000_samples(kind, pos):
    E = _big(kind)
    rng = np.random.default_rng(11)
    obs = rng.random(E.shape) < 0.0005
    t = Threat(pos, 1e5, line_of_sight=True, height=2.0)
    got = sraf.visibility(E, t, 0.5, obs)
    cols = np.where(obs, np.inf, E)
    z0 = T.eye_elevation(t, E)
    big, small = T._block_max(cols, T.BIG), T._block_max(cols, T.BLOCK)
    none = np.zeros((E.shape[0] + T.BIG - 1) // T.BIG, np.bool_)
    for r, c in rng.integers(0, E.shape[0], size=(4000, 2)).tolist():
        want = (not obs[r, c]) and T._clear(*t.position, z0, float(r), float(c), E[r, c] + 0.5, r, c, cols, big,
                                            small, T.BIG, T.BLOCK, -1, none) < 0
        assert got[r, c] == want, (kind, r, c)
    assert 0.01 < got.mean()


def test_the_sweep_is_the_exact_walk_on_a_whole_1000_by_1000_map():
    E = _big("hills")
    t = Threat((600.0, 400.5), 1e5, line_of_sight=True, height=3.0)
    assert np.array_equal(sraf.visibility(E, t, 0.5), _walk(E, None, t, 0.5))


def test_a_box_smaller_than_the_map_is_the_whole_viewshed_cut():
    rng = np.random.default_rng(5)
    E = np.round(rng.normal(0, 2, (80, 90)))
    t = Threat((20.5, 70.0), 15.0, line_of_sight=True, height=2.0)
    box, seen = T.box_visibility(t, None, E, 0.5, E.shape)
    r0, r1, c0, c1 = box
    assert (r1 - r0, c1 - c0) != E.shape
    assert np.array_equal(seen, sraf.visibility(E, t, 0.5)[r0:r1, c0:c1])
