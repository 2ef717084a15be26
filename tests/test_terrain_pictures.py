"""Pictures and the viewer on terrain (docs/geo.md): hillshade, viewsheds, eyes, world axes, scale bar, world coordinates.

A small georeferenced map (UTM 16N, 50 m cells) with a ridge and a line-of-sight observer: the PNG's layers are
checked against :func:`sraf.visibility` and the map's transform; a map without elevation or CRS gets none of them;
the browser viewer (headless Chromium, as tests/test_viewer.py) shows the world coordinate of the cell under the
mouse, compared with :meth:`ThreatMap.cell_centres` and :meth:`ThreatMap.lonlat`.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import sraf
from sraf.plot.plans import plot_plan, terrain_viewsheds
from sraf.plot.viewer import plan_html, save_html
from test_viewer import Page, browser  # noqa: F401 (the fixture)

TRANSFORM = (50.0, 0.0, 740_000.0, 0.0, -50.0, 4_060_000.0)


@pytest.fixture(scope="module")
def terrain():
    h, w = 24, 30
    ground = np.zeros((h, w))
    ground[:, 14:16] = 40.0  # a ridge down the middle: the observer on the left cannot see the right half's floor
    eye = sraf.Threat((12.0, 6.0), 20.0, "linear", p_harm=0.3, line_of_sight=True, height=5.0)
    tmap = sraf.ThreatMap(np.zeros((h, w)), crs="EPSG:32616", transform=TRANSFORM, elevation=ground, threats=[eye])
    res = sraf.plan(tmap, "column", robots=2, start=(20, 4), goal=(2, 26))
    return tmap, res


def _gids(ax) -> set:
    return {a.get_gid() for a in ax.get_children() if a.get_gid()}


def test_png_terrain_layers(terrain):
    tmap, res = terrain
    ax = plot_plan(res, tmap)
    gids = _gids(ax)
    assert {"hillshade", "viewshed-0", "eye-0", "scale-bar"} <= gids
    # the visibility layer is sraf.visibility at the plan's target height
    (_, z, seen), = terrain_viewsheds(res, tmap)
    assert z == 5.0 and np.array_equal(seen, sraf.visibility(tmap.elevation, tmap.threats[0], 0.5))
    assert seen[12, 10] and not seen[12, 25]
    layer = next(a for a in ax.get_images() if a.get_gid() == "viewshed-0").get_array()
    assert np.array_equal(np.asarray(layer)[..., 3] > 0, seen)
    # world axes: each tick stands where the transform puts its label (km of easting / northing)
    assert ax.get_xlabel() == "easting (km, EPSG:32616)" and ax.get_ylabel() == "northing (km, EPSG:32616)"
    for pos, label in zip(ax.get_xticks(), ax.get_xticklabels()):
        x, _ = tmap.cell_centres(0, pos)
        assert float(x) / 1000 == pytest.approx(float(label.get_text()), abs=1e-9)
    for pos, label in zip(ax.get_yticks(), ax.get_yticklabels()):
        _, y = tmap.cell_centres(pos, 0)
        assert float(y) / 1000 == pytest.approx(float(label.get_text()), abs=1e-9)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("seen by threat 0 (eye 5 m") for t in labels)


def test_png_geographic_axes(terrain):
    tmap, res = terrain
    geo = sraf.ThreatMap(tmap.harm, crs="EPSG:4326", transform=(0.001, 0, -84.3, 0, -0.001, 36.6),
                         elevation=tmap.elevation, threats=tmap.threats)
    ax = plot_plan(res, geo)
    assert ax.get_xlabel() == "longitude (°)" and ax.get_ylabel() == "latitude (°)"
    assert all(t.get_text().endswith("°") for t in ax.get_xticklabels())


def test_plain_map_has_no_terrain_layers(terrain):
    tmap, res = terrain
    plain = sraf.ThreatMap(tmap.harm, threats=tmap.threats)  # no CRS, no elevation
    ax = plot_plan(sraf.plan(plain, "column", robots=2, start=(20, 4), goal=(2, 26)), plain)
    assert not {"hillshade", "viewshed-0", "eye-0", "scale-bar"} & _gids(ax)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("column", "row")
    page = plan_html(res, plain)
    assert '"terrain"' not in page


def test_viewer_world_coordinate_under_the_cursor(browser, terrain, tmp_path):  # noqa: F811
    tmap, res = terrain
    path = save_html(tmp_path / "terrain.html", plan_html(res, tmap))
    page = Page(browser, path)
    try:
        assert page.page.evaluate("terrain.hillshade !== null && terrain.viewsheds.length === 1")
        assert "seen by threat 0" in page.text("#terrain-key")
        for r, c in ((0, 0), (7, 19), (23, 29)):
            assert page.hover_cell(r, c).startswith(f"cell ({r}, {c})")
            m = re.fullmatch(r"cell centre: x (\S+), y (\S+) \(EPSG:32616\); lon (\S+), lat (\S+)", page.text("#world"))
            assert m, page.text("#world")
            x, y = tmap.cell_centres(r, c)
            lon, lat = tmap.lonlat(x, y)
            assert float(m[1]) == pytest.approx(float(x), abs=1e-3) and float(m[2]) == pytest.approx(float(y), abs=1e-3)
            # lon/lat interpolated between cell centres a few cells apart: well under a metre (1e-6 degrees)
            assert float(m[3]) == pytest.approx(float(lon), abs=2e-6) and float(m[4]) == pytest.approx(float(lat), abs=2e-6)
    finally:
        page.close()


def test_viewer_sight_lines_blocked_by_the_terrain(terrain):
    """The page's lines of sight over terrain: blocked exactly where the eye does not see the robot (as the PNG)."""
    tmap, res = terrain
    page = plan_html(res, tmap)
    bits = json.loads("[" + re.search(r'"sight":\[(.*?)\]', page)[1] + "]")
    seen = sraf.visibility(tmap.elevation, tmap.threats[0], 0.5)
    cells = np.asarray(res.cells)
    assert len(bits) == len(cells)
    assert bits == ["".join("0" if seen[r, c] else "1" for r, c in at) for at in cells]
    assert any("1" in b for b in bits) and any("0" in b for b in bits)
