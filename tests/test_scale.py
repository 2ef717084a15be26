"""Issue 21 item 7 and the rest of item 5: the scale benchmarks run small, and a sweep's report writes its paths as GeoJSON."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rasterio")
pyogrio = pytest.importorskip("pyogrio")

import rasterio  # noqa: E402
from rasterio.transform import Affine  # noqa: E402

from sraf.experiments import parse_config, report, run_sweep  # noqa: E402
from sraf.experiments.store import read_runs  # noqa: E402
from sraf.formats.mapfiles import load_map  # noqa: E402

spec = importlib.util.spec_from_file_location("bench_run", Path(__file__).parent.parent / "bench" / "run.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)


@pytest.mark.parametrize("case", ["B13", "B15", "B21"])
def test_scale_case_runs_small_and_agrees(case):
    row = bench.CASES[case](bench.QUICK[case], 1)
    assert row["case"] == case
    assert row["agree"], row["detail"]


def test_b21_raster_is_seeded_tiled_and_compressed(tmp_path):
    a, b = tmp_path / "a.tif", tmp_path / "b.tif"
    bench.write_harm_tif(a, 70, block=32)
    bench.write_harm_tif(b, 70, block=32)
    with rasterio.open(a) as src, rasterio.open(b) as other:
        assert src.profile["tiled"] and src.profile["compress"] == "deflate" and src.block_shapes == [(32, 32)]
        x, y = src.read(1), other.read(1)
    assert np.array_equal(x, y) and 0.0 <= x.min() and x.max() < 0.5 and len(np.unique(x)) > 4000


def _geo_tif(path: Path, harm: np.ndarray, crs: str | None = "EPSG:32633") -> None:
    h, w = harm.shape
    with rasterio.open(path, "w", driver="GTiff", height=h, width=w, count=1, dtype="float64", crs=crs,
                       transform=Affine(30.0, 0.0, 431000.0, 0.0, -30.0, 5410000.0)) as dst:
        dst.write(harm, 1)


def _sweep(tmp_path: Path, files: list[str]):
    cfg = {"name": "geo", "maps": [{"files": files}], "formations": ["column", "wedge"], "robots": 3,
           "models": ["discrete"], "seeds": [0], "start": "bottom", "goal": "top"}
    db = tmp_path / "runs.sqlite"
    run_sweep(parse_config(cfg, base=tmp_path), db, workers=1, show_progress=False)
    return db


def test_report_writes_paths_geojson_that_a_gis_reader_reads_back(tmp_path):
    harm = np.random.default_rng(5).uniform(0.0, 0.4, (14, 11))
    _geo_tif(tmp_path / "geo.tif", harm)
    _geo_tif(tmp_path / "plain.tif", harm, crs=None)  # no CRS: its runs have no lon/lat, left out
    db = _sweep(tmp_path, ["geo.tif", "plain.tif"])
    out = tmp_path / "rep"
    rep = report(db, out)
    path = out / "paths.geojson"
    assert str(path) in rep.files
    runs = {r["run_key"]: r for r in read_runs(db)}
    geo_runs = {k for k, r in runs.items() if r["map"] == "geo.tif"}
    doc = json.loads(path.read_text())
    assert {f["properties"]["run_key"] for f in doc["features"]} == geo_runs and len(geo_runs) == 2
    # read back with a real GIS reader (GDAL's GeoJSON driver, through pyogrio): WGS 84, one LineString per run
    meta, _, geometry, fields = pyogrio.raw.read(path)
    assert "4326" in meta["crs"] and meta["geometry_type"] == "LineString" and len(geometry) == 2
    keys = list(fields[list(meta["fields"]).index("run_key")])
    import pyproj  # noqa: PLC0415
    import shapely  # noqa: PLC0415  (pyogrio's geometries are WKB)

    to_utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32633", always_xy=True)
    tmap = load_map(tmp_path / "geo.tif")
    for key, wkb in zip(keys, geometry):
        lonlat = np.asarray(shapely.from_wkb(wkb).coords)
        x, y = to_utm.transform(lonlat[:, 0], lonlat[:, 1])
        poses = np.array(json.loads(runs[key]["poses"]), dtype=np.float64)
        cx, cy = tmap.cell_centres(poses[:, 1], poses[:, 2])
        assert len(poses) == runs[key]["steps"] + 1
        assert np.max(np.hypot(x - cx, y - cy)) <= 1e-6


def test_report_without_georeferenced_runs_writes_no_geojson(tmp_path):
    _geo_tif(tmp_path / "plain.tif", np.full((9, 7), 0.1), crs=None)
    out = tmp_path / "rep"
    rep = report(_sweep(tmp_path, ["plain.tif"]), out)
    assert not (out / "paths.geojson").exists() and all("geojson" not in f for f in rep.files)

