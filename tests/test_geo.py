"""Georeferenced maps, world points and GeoJSON (docs/model.md §6.1, docs/geo.md)."""

from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys

import numpy as np
import pyogrio
import pyproj
import pytest
import rasterio
import shapely
from rasterio.transform import Affine

import sraf
from sraf.cli import main
from sraf.errors import MapError, SettingsError
from sraf.formats.mapfiles import cell_to_world, load_map, save_map, world_to_cell
from sraf.formats.raster import read_layer, warp_map, with_layers, write_plan_raster
from sraf.formats.scenario import Scenario, load_scenario, save_scenario
from sraf.model.maps import Transform

UTM = "EPSG:32616"
#: a north-up UTM grid of 10 m cells (x = 500000 + 10 col, y = 4000000 - 10 row at corners)
NORTH_UP = Affine(10.0, 0.0, 500000.0, 0.0, -10.0, 4000000.0)


def write_tif(path, values, *, crs=UTM, transform=NORTH_UP, nodata=None, count=1):
    values = np.asarray(values)
    bands = values if values.ndim == 3 else values[None]
    with rasterio.open(path, "w", driver="GTiff", height=bands.shape[1], width=bands.shape[2], count=count,
                       dtype=bands.dtype.name, crs=crs, transform=transform, nodata=nodata) as dst:
        dst.write(bands[:count])
    return str(path)


def harm_grid(h=12, w=16, seed=0):
    return np.random.default_rng(seed).uniform(0.0, 0.3, (h, w))


def one_error_line(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# ----------------------------------------------------------------------------- one transform


def test_ros_resolution_origin_is_the_north_up_transform_and_keeps_every_digit():
    m = sraf.ThreatMap(np.zeros((37, 5)), resolution=0.05, origin=(0.1, -2.3))
    assert m.resolution == 0.05 and m.origin == (0.1, -2.3)  # exact: kept at the corner ROS names
    a, b, c, d, e, f = m.transform
    assert (a, b, c, d, e) == (0.05, 0.0, 0.1, 0.0, -0.05) and math.isclose(f, -2.3 + 37 * 0.05)
    assert not m.georeferenced  # a ROS map keeps its --json
    # the cell centres are ROS's own formula, to the bit
    rr, cc = np.mgrid[0:37, 0:5]
    x, y = cell_to_world(m, rr, cc)
    assert np.array_equal(x, 0.1 + (cc + 0.5) * 0.05) and np.array_equal(y, -2.3 + (37 - rr - 0.5) * 0.05)
    # a copy keeps it (threats added, obstacles given)
    assert m.with_threats([]).origin == (0.1, -2.3) and sraf.ThreatMap(np.zeros((2, 2))).transform == (1, 0, 0, 0, -1, 2)


def test_a_transform_and_resolution_together_are_refused():
    with pytest.raises(MapError, match="transform or resolution/origin, not both"):
        sraf.ThreatMap(np.zeros((2, 2)), resolution=2.0, transform=(1, 0, 0, 0, -1, 0))
    with pytest.raises(MapError, match="singular"):
        sraf.ThreatMap(np.zeros((2, 2)), transform=(1, 2, 0, 2, 4, 0))


def test_a_rotated_map_names_the_cell_that_contains_each_point():
    rng = np.random.default_rng(3)
    theta = 0.4
    t = (3 * math.cos(theta), -2 * math.sin(theta), 100.0, 3 * math.sin(theta), 2 * math.cos(theta), -50.0)
    m = sraf.ThreatMap(np.zeros((7, 9)), transform=t)
    inv = np.linalg.inv(np.array([[t[0], t[1]], [t[3], t[4]]]))
    for _ in range(300):
        x, y = rng.uniform(-80, 200), rng.uniform(-80, 200)
        col, row = inv @ np.array([x - t[2], y - t[5]])
        if 0 <= row < 7 and 0 <= col < 9:
            assert m.cell_of(f"xy:{x},{y}") == (int(row), int(col))
        else:
            with pytest.raises(MapError, match="off the map"):
                m.cell_of(f"xy:{x},{y}")
    # a cell's centre maps back to it; resolution/origin do not apply to a rotated map
    assert m.cell_of("xy:{},{}".format(*m.world_cells([(4, 6)])[0])) == (4, 6)
    with pytest.raises(MapError, match="north-up"):
        _ = m.resolution


# ----------------------------------------------------------------------------- rasters


def test_a_geotiff_is_a_map_with_its_crs_transform_and_nodata_obstacles(tmp_path):
    harm = harm_grid()
    harm[3, 4] = -9.0
    m = load_map(write_tif(tmp_path / "h.tif", harm, nodata=-9.0))
    assert m.crs == UTM and tuple(m.transform) == tuple(NORTH_UP)[:6] and m.georeferenced
    assert m.obstacles[3, 4] and m.obstacles.sum() == 1 and m.harm[3, 4] == 0.0
    assert np.array_equal(m.harm[~m.obstacles], harm[~m.obstacles])
    # written back: the same CRS, transform, harm and obstacles
    save_map(m, tmp_path / "back.tif")
    back = load_map(tmp_path / "back.tif")
    assert back.crs == m.crs and tuple(back.transform) == tuple(m.transform)
    assert np.array_equal(back.harm, m.harm) and np.array_equal(back.obstacles, m.obstacles)


def test_a_plan_raster_keeps_the_maps_crs_and_transform(tmp_path):
    m = load_map(write_tif(tmp_path / "h.tif", harm_grid()))
    res = sraf.plan(m, "line", robots=2, start="xy:500055,3999885", goal="top")
    write_plan_raster(res, m, tmp_path / "plan.tif")
    with rasterio.open(tmp_path / "plan.tif") as src:
        grid = src.read(1)
        assert src.crs.to_epsg() == 32616 and tuple(src.transform)[:6] == tuple(m.transform)
    for n, step in enumerate(res.cells):
        for r, c in step:
            assert 1 <= grid[r, c] <= n + 1
    assert (grid > 0).sum() == len({c for step in res.cells for c in step})


def test_obstacle_and_elevation_rasters_join_the_map(tmp_path):
    harm = write_tif(tmp_path / "h.tif", harm_grid())
    obs = np.zeros((12, 16), np.uint8)
    obs[6, 2:10] = 3
    elev = np.random.default_rng(1).uniform(200, 900, (12, 16)).astype(np.float32)
    elev[0, 0] = -32768
    base = load_map(harm)
    m = with_layers(base, harm, obstacle_file=write_tif(tmp_path / "o.tif", obs),
                    elevation_file=write_tif(tmp_path / "e.tif", elev, nodata=-32768))
    assert np.array_equal(m.obstacles, (obs != 0) | (np.arange(12 * 16).reshape(12, 16) == 0))
    assert m.elevation.shape == (12, 16) and np.array_equal(m.elevation[1:], elev[1:].astype(np.float64))
    assert m.crs == UTM and tuple(m.transform) == tuple(base.transform)


@pytest.mark.parametrize("other, says", [
    ({"values": np.zeros((12, 15))}, "is 12x15 cells and"),
    ({"crs": "EPSG:32617"}, "has CRS EPSG:32617 and"),
    ({"transform": Affine(10.0, 0.0, 500010.0, 0.0, -10.0, 4000000.0)}, "has transform"),
])
def test_rasters_that_disagree_are_one_line_naming_both(tmp_path, capsys, other, says):
    harm = write_tif(tmp_path / "h.tif", harm_grid())
    kw = {"crs": other.get("crs", UTM), "transform": other.get("transform", NORTH_UP)}
    obs = write_tif(tmp_path / "o.tif", other.get("values", np.zeros((12, 16), np.uint8)), **kw)
    out = tmp_path / "plan.geojson"
    err = one_error_line(capsys, ["plan", "--map", harm, "--obstacles", obs, "--geojson", str(out)])
    assert says in err and "o.tif" in err and "h.tif" in err and not out.exists()


def test_nan_elevations_without_nodata_are_one_line(tmp_path, capsys):
    harm = write_tif(tmp_path / "h.tif", harm_grid())
    elev = np.full((12, 16), 300.0, np.float32)
    elev[2, 3] = np.nan
    err = one_error_line(capsys, ["plan", "--map", harm, "--elevation", write_tif(tmp_path / "e.tif", elev)])
    assert "e.tif: elevation[2, 3] is NaN" in err and "nodata" in err
    # declared as nodata, the same cell is an obstacle
    m = with_layers(load_map(harm), harm, elevation_file=write_tif(tmp_path / "e2.tif", elev, nodata=float("nan")))
    assert m.obstacles[2, 3] and m.obstacles.sum() == 1


def test_a_raster_that_is_not_single_band_is_one_line(tmp_path, capsys):
    harm = write_tif(tmp_path / "h.tif", np.stack([harm_grid()] * 3), count=3)
    err = one_error_line(capsys, ["plan", "--map", harm, "--geojson", str(tmp_path / "out.geojson")])
    assert "has 3 bands" in err and "single-band" in err and not (tmp_path / "out.geojson").exists()


def _huge_sparse_tif(path):
    """A 100000 x 10000 (10⁹-cell) GeoTIFF whose pixels were never written: a small file."""
    with rasterio.open(path, "w", driver="GTiff", height=10_000, width=100_000, count=1, dtype="uint8", crs=UTM,
                       transform=NORTH_UP, tiled=True, blockxsize=512, blockysize=512, sparse_ok=True) as dst:
        del dst
    assert os.path.getsize(path) < 20 * 2**20
    return str(path)


def test_a_raster_that_cannot_fit_is_refused_from_its_header(tmp_path, monkeypatch):
    from sraf import memory

    path = _huge_sparse_tif(tmp_path / "huge.tif")
    monkeypatch.setattr(memory, "available_memory", lambda: 4 << 30)

    def no_pixels(*args, **kwargs):
        raise AssertionError("pixels read before the size was checked")

    monkeypatch.setattr(rasterio.io.DatasetReader, "read", no_pixels)
    with pytest.raises(MapError, match=r"reading its 10000x100000 cells needs .* of memory is available"):
        read_layer(path)


def test_a_raster_that_cannot_fit_is_one_line_from_the_command_line(tmp_path):
    path = _huge_sparse_tif(tmp_path / "huge.tif")

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    out = tmp_path / "out.geojson"
    proc = subprocess.run([sys.executable, "-m", "sraf.cli", "plan", "--map", path, "--geojson", str(out)],
                          capture_output=True, text=True, preexec_fn=limit, timeout=120,
                          env=dict(os.environ, MPLBACKEND="Agg"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "huge.tif: reading its 10000x100000 cells needs" in proc.stderr and not out.exists()


def test_a_lonlat_raster_goes_into_metres_in_one_step(tmp_path):
    # 0.001 degree cells near 36.5 N: 89 m by 111 m on the ground
    t = Affine(0.001, 0.0, -84.4, 0.0, -0.001, 36.6)
    harm = np.tile(np.linspace(0.0, 0.5, 40), (30, 1))
    m = load_map(write_tif(tmp_path / "ll.tif", harm, crs="EPSG:4326", transform=t))
    assert m.crs == "EPSG:4326" and m.lonlat_crs
    with pytest.raises(MapError, match="CRS is geographic .degrees.; put it into a metric CRS first"):
        m.place(sraf.Threat("lonlat:-84.38,36.585", range_m=300.0))
    u = warp_map(m, UTM)
    w, h = u.cell_size
    assert u.crs == UTM and w == h and 85 < w < 112
    # the same places keep their harm: the source's cells hold it along columns (west to east)
    lon = np.array([-84.395, -84.38, -84.365])
    x, y = pyproj.Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(lon, [36.585] * 3)
    cells = [u.cell_of(f"xy:{a},{b}") for a, b in zip(x, y)]
    expect = np.interp(lon, -84.4 + 0.001 * (np.arange(40) + 0.5), harm[0])
    assert np.allclose([u.harm[c] for c in cells], expect, atol=0.02)
    # the grid's corners outside the source are obstacles
    assert u.obstacles is not None and u.obstacles[0, 0] | u.obstacles[0, -1] | u.obstacles[-1, 0] | u.obstacles[-1, -1]


# ----------------------------------------------------------------------------- world points


def geo_map(tmp_path):
    return load_map(write_tif(tmp_path / "h.tif", harm_grid()))


def test_world_points_name_the_cell_that_contains_them(tmp_path):
    m = geo_map(tmp_path)
    assert m.cell_of("xy:500000,4000000") == (0, 0)          # the top-left corner
    assert m.cell_of("xy:500159.999,3999880.001") == (11, 15)  # just inside the bottom-right one
    to = pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)
    lon, lat = to.transform(500075.0, 3999935.0)              # the centre of cell (6, 7)
    assert m.cell_of(f"lonlat:{lon},{lat}") == (6, 7)
    res = sraf.plan(m, "line", robots=2, start=f"lonlat:{lon},{lat}", goal="xy:500105,3999995")
    assert res.cells[0][0] == (6, 7) and res.cells[-1][0] == (0, 10)
    centres = np.array(res.world_cells)
    rows, cols = np.array(res.cells)[..., 0], np.array(res.cells)[..., 1]
    assert np.array_equal(centres[..., 0], 500000.0 + 10.0 * (cols + 0.5))
    assert np.array_equal(centres[..., 1], 4000000.0 - 10.0 * (rows + 0.5))
    d = res.to_dict()
    assert d["world_cells"] == centres.tolist() and d["crs"] == UTM
    assert d["settings"]["start"] == f"lonlat:{lon!r},{lat!r}"


def test_a_map_without_a_transform_keeps_its_json(tmp_path):
    res = sraf.plan(np.zeros((6, 6)), "line", robots=2)
    assert "world_cells" not in res.to_dict() and "crs" not in res.to_dict()
    assert res.world_cells[0][0] == (res.cells[0][0][1] + 0.5, 6 - res.cells[0][0][0] - 0.5)


def test_a_point_off_the_map_names_its_bounds(tmp_path, capsys):
    harm = write_tif(tmp_path / "h.tif", harm_grid())
    out = tmp_path / "plan.geojson"
    err = one_error_line(capsys, ["plan", "--map", harm, "--start", "xy:499990,3999950", "--geojson", str(out)])
    assert err.startswith("sraf: error: start ") and "off the map" in err
    assert "x in [500000, 500160], y in [3999880, 4000000]" in err
    assert not out.exists()


def test_lonlat_on_a_map_without_a_crs_is_one_line(tmp_path, capsys):
    np.savetxt(tmp_path / "m.csv", np.zeros((6, 6)), delimiter=",")
    err = one_error_line(capsys, ["plan", "--map", str(tmp_path / "m.csv"), "--start", "lonlat:-84.2,36.5"])
    assert "lon/lat and the map has no CRS" in err
    err = one_error_line(capsys, ["plan", "--map", str(tmp_path / "m.csv"), "--threat", "lonlat:-84.2,36.5,3"])
    assert "threats[0]" in err and "no CRS" in err


def test_range_m_is_metres_on_square_cells_and_refused_on_others(tmp_path, capsys):
    m = geo_map(tmp_path)
    t = m.place(sraf.Threat("xy:500080,3999940", range_m=45.0, profile="step"))
    assert t.position == (5.5, 7.5) and t.range == 4.5 and t.placed
    ros = sraf.ThreatMap(np.zeros((4, 4)), resolution=0.5)  # a ROS map: metres without a CRS
    assert ros.place(sraf.Threat((1, 1), range_m=2.0)).range == 4.0
    oblong = write_tif(tmp_path / "oblong.tif", harm_grid(), transform=Affine(10.0, 0, 500000.0, 0, -20.0, 4000000.0))
    err = one_error_line(capsys, ["plan", "--map", oblong, "--threat", "xy:500080,3999900,range_m=50"])
    assert "range_m = 50 needs square cells" in err and "10 x 20" in err


def test_world_points_in_a_scenario_file_round_trip(tmp_path):
    tif = write_tif(tmp_path / "h.tif", harm_grid())
    (tmp_path / "s.toml").write_text(
        '[map]\nfile = "h.tif"\n\n[[threats]]\nposition = "xy:500080,3999940"\nrange_m = 45.0\nline_of_sight = true\n\n'
        '[plan]\nstart = "xy:500055,3999885"\ngoal = "top"\n', encoding="utf-8")
    sc = load_scenario(tmp_path / "s.toml")
    tmap = sc.threat_map()
    assert tmap.threats[0].position == (5.5, 7.5) and tmap.threats[0].range == 4.5
    save_scenario(sc, tmp_path / "again.toml")
    back = load_scenario(tmp_path / "again.toml")
    assert back == sc and back.threats[0].position == "xy:500080.0,3999940.0" and back.map_file == tif
    with pytest.raises(SettingsError, match="gives both 'range' .cells. and 'range_m' .metres.; give one of them"):
        Scenario.from_dict({"map": {"shape": [4, 4]}, "threats": [{"position": [1, 1], "range": 2, "range_m": 3}]})


# ----------------------------------------------------------------------------- GeoJSON


@pytest.mark.parametrize("model", ["discrete", "continuous"])
def test_geojson_reads_back_in_a_gis_and_round_trips_to_the_map_crs(tmp_path, model):
    tif = write_tif(tmp_path / "h.tif", harm_grid(), crs=UTM)
    out = tmp_path / "plan.geojson"
    assert main(["plan", "--map", tif, "--formation", "wedge", "--robots", "3", "--model", model,
                 "--start", "xy:500085,3999905", "--goal", "top", "--threat", "xy:500040,3999950,range_m=40,step",
                 "--geojson", str(out), "-q"]) == 0
    m = load_map(tif)
    res = sraf.plan(m, "wedge", robots=3, model=model, start="xy:500085,3999905", goal="top",
                    threats=[sraf.Threat("xy:500040,3999950", range_m=40.0, profile="step")])
    doc = json.loads(out.read_text())
    api = json.loads(json.dumps(res.to_geojson()))
    for key in ("objective", "team_survival"):  # the scenario combines the threat into the grid: the same to 1e-12
        assert math.isclose(doc["sraf"][key], api["sraf"][key], rel_tol=1e-12)
    assert [f["geometry"] for f in doc["features"]] == [f["geometry"] for f in api["features"]]
    meta, _, wkb, values = pyogrio.raw.read(out)  # GDAL's GeoJSON driver, as QGIS reads it
    assert meta["crs"] == "EPSG:4326" and len(wkb) == 4
    rows = [dict(zip(meta["fields"], col)) for col in zip(*values)]
    shapes = shapely.from_wkb(wkb)
    back = pyproj.Transformer.from_crs("EPSG:4326", UTM, always_xy=True)
    centres = np.array(res.world_cells)
    lines = [(row, g) for row, g in zip(rows, shapes) if g.geom_type == "LineString"]
    assert sorted(int(row["robot"]) for row, _ in lines) == [0, 1, 2]
    for row, g in lines:
        i = int(row["robot"])
        lon, lat = np.array(g.coords).T
        x, y = back.transform(lon, lat)
        assert np.abs(x - centres[:, i, 0]).max() < 1e-6 and np.abs(y - centres[:, i, 1]).max() < 1e-6
        assert list(row["step"]) == list(range(len(res.cells)))
        so_far = np.exp(np.cumsum(res.step_log_survival[:, i]))
        expect = so_far if model == "discrete" else np.concatenate([[1.0], so_far])
        assert np.allclose(list(row["survival"]), expect, rtol=1e-12)
        assert math.isclose(row["survival"][-1], res.robot_survival[i], rel_tol=1e-12)
    (point_row, point), = [(row, g) for row, g in zip(rows, shapes) if g.geom_type == "Point"]
    x, y = back.transform(point.x, point.y)
    assert abs(x - 500040.0) < 1e-6 and abs(y - 3999950.0) < 1e-6
    assert point_row["range"] == 4.0 and point_row["range_m"] == 40.0 and point_row["profile"] == "step"
    assert api["sraf"]["team_survival"] == res.team_survival and api["sraf"]["objective"] == res.objective
    assert doc["sraf"]["settings"]["model"] == model


def test_geojson_without_a_crs_is_refused_before_planning(tmp_path, capsys):
    np.savetxt(tmp_path / "m.csv", np.zeros((6, 6)), delimiter=",")
    out, pic = tmp_path / "plan.geojson", tmp_path / "plan.png"
    err = one_error_line(capsys, ["plan", "--map", str(tmp_path / "m.csv"), "--geojson", str(out), "--plot", str(pic)])
    assert "--geojson" in err and "no CRS" in err and not out.exists() and not pic.exists()
    with pytest.raises(MapError, match="no CRS"):
        sraf.plan(np.zeros((6, 6)), "line", robots=2).to_geojson()


def test_the_geo_extra_is_named_when_missing(monkeypatch):
    from sraf.model import maps

    maps.normalise_crs.cache_clear()
    monkeypatch.setitem(sys.modules, "pyproj", None)  # what an install without the extra has: no pyproj
    with pytest.raises(sraf.SrafError) as info:
        sraf.ThreatMap(np.zeros((2, 2)), crs="EPSG:32616")
    assert str(info.value).endswith("pip install 'sraf[geo]'") and "\n" not in str(info.value)


def test_transform_pickles_with_its_anchor():
    import pickle

    t = Transform.north_up(0.05, (0.1, -2.3), 37)
    back = pickle.loads(pickle.dumps(t))
    assert back == t and back.anchor == t.anchor and back.explicit is False
    m = sraf.ThreatMap(np.zeros((37, 5)), resolution=0.05, origin=(0.1, -2.3))
    assert pickle.loads(pickle.dumps(m)).origin == (0.1, -2.3)
    assert world_to_cell(m, 0.1, -2.3) == (36, 0)
