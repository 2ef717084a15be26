"""Georeferenced rasters: GeoTIFF first, and any single-band raster rasterio opens (docs/model.md §6.1).

A raster gives a harm map (values in ``[0, 1]``), an obstacle mask (non-zero = obstacle) or an
elevation (metres).  Nodata cells are obstacles.  The rasters of one plan must share shape, CRS and
transform (a mismatch is an error naming both files; nothing is resampled silently); a geographic
(lon/lat) raster is put into a metric CRS in one explicit step, :func:`warp_map` (``--to-crs
EPSG:N``).  Every reader checks the raster's header (bands, size, memory) before it reads a pixel.
Needs the ``geo`` extra (rasterio, pyproj): ``pip install 'sraf[geo]'``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..budget import check_memory
from ..errors import MapError
from ..files import atomic_write
from ..model.maps import ThreatMap, Transform, normalise_crs, same_crs
from ..optional import require

__all__ = ["RASTER_SUFFIXES", "Layer", "read_layer", "read_raster_map", "write_raster", "write_plan_raster",
           "check_same_grid", "with_layers", "warp_map", "LAYER_KINDS"]

#: file extensions read with rasterio (GDAL): GeoTIFF first, then other common single-band formats
RASTER_SUFFIXES = (".tif", ".tiff", ".vrt", ".asc", ".img", ".hgt", ".jp2", ".nc", ".grd", ".bil", ".dem")
#: what a layer is, by kind: its name in messages
LAYER_KINDS = {"harm": "harm map", "obstacles": "obstacle map", "elevation": "elevation"}
#: bytes per cell while a raster becomes a map, besides the pixels as stored: float64 values, the
#: validated float64 copy, the nodata mask and the obstacle mask
_BYTES_PER_CELL = 8 + 8 + 1 + 1


def _rasterio(feature: str = "reading rasters (GeoTIFF)"):
    return require("rasterio", "geo", feature)


@dataclass(frozen=True)
class Layer:
    """One single-band raster as read: float64 ``values``, its ``nodata`` mask, CRS and transform."""

    path: str
    values: np.ndarray
    nodata: np.ndarray
    crs: str | None
    transform: Transform | None

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape  # type: ignore[return-value]


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:160]


def read_layer(path, kind: str = "harm") -> Layer:
    """Read a single-band raster: refused from its header when it has another number of bands or cannot fit."""
    rasterio = _rasterio()
    from .mapfiles import check_input_file

    path = check_input_file(Path(path), f"{LAYER_KINDS[kind]} file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
            with rasterio.open(path) as src:
                if src.count != 1:
                    raise MapError(f"{path}: has {src.count} bands; a {LAYER_KINDS[kind]} must be a single-band "
                                   "raster (one value per cell)")
                h, w = src.height, src.width
                itemsize = np.dtype(src.dtypes[0]).itemsize
                check_memory(str(path), f"reading its {h}x{w} cells needs", h * w * (itemsize + _BYTES_PER_CELL),
                             "use a smaller raster (crop it, e.g. gdal_translate -srcwin)", MapError)
                crs = None if src.crs is None else normalise_crs(src.crs.to_wkt())
                coeffs = tuple(src.transform)[:6]
                band = src.read(1, masked=True)
    except MapError:
        raise
    except rasterio.errors.RasterioError as exc:
        raise MapError(f"{path}: not a raster rasterio can read ({_first_line(exc)})") from None
    values = np.asarray(band.data, dtype=np.float64)
    nodata = np.ma.getmaskarray(band).copy()
    if kind != "obstacles":
        nan = np.isnan(values) & ~nodata
        if nan.any():
            r, c = np.argwhere(nan)[0]
            raise MapError(f"{path}: {LAYER_KINDS[kind]}[{r}, {c}] is NaN and the raster declares no nodata for it; "
                           "set a nodata value (cells without data are obstacles)")
    values[nodata] = 0.0
    identity = coeffs == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # what rasterio says of a raster without a transform
    return Layer(str(path), values, nodata, crs, None if identity and crs is None else Transform(coeffs))


def _layer_map(layer: Layer, harm: np.ndarray | None, obstacles: np.ndarray | None, name: str) -> ThreatMap:
    h, w = layer.shape
    blocked = layer.nodata if obstacles is None else (layer.nodata | obstacles)
    geo = {"crs": layer.crs} | ({"transform": layer.transform} if layer.transform is not None else {})
    return ThreatMap(np.zeros((h, w)) if harm is None else harm, blocked if blocked.any() else None, name=name,
                     meta={"format": "raster", "raster": layer.path}, **geo)


def read_raster_map(path) -> ThreatMap:
    """A harm raster as a map: values in ``[0, 1]``, nodata cells obstacles (harm 0), its CRS and transform."""
    layer = read_layer(path, "harm")
    return _layer_map(layer, layer.values, None, str(path))


def _grid(m) -> tuple:
    return (m.shape, m.crs, getattr(m, "transform", None))


def check_same_grid(a_name: str, a, b_name: str, b) -> None:
    """Refuse two rasters (or a map and a raster) that differ in shape, CRS or transform, naming both."""
    if a.shape != b.shape:
        raise MapError(f"{b_name} is {b.shape[0]}x{b.shape[1]} cells and {a_name} is {a.shape[0]}x{a.shape[1]}; "
                       "the rasters of one plan must have one shape, CRS and transform")
    if not same_crs(a.crs, b.crs):
        raise MapError(f"{b_name} has CRS {_crs_text(b.crs)} and {a_name} has {_crs_text(a.crs)}; the rasters of "
                       "one plan must have one CRS (reproject one, e.g. gdalwarp -t_srs)")
    ta, tb = a.transform, b.transform
    if (ta is None) != (tb is None) or (ta is not None and not _same_transform(ta, tb, a.shape)):
        raise MapError(f"{b_name} has transform {_tf_text(tb)} and {a_name} has {_tf_text(ta)}; the rasters of one "
                       "plan must cover the same cells")


def _crs_text(crs) -> str:
    if crs is None:
        return "none"
    return crs if len(crs) < 60 else crs[:57] + "..."


def _tf_text(t) -> str:
    return "none" if t is None else "(" + ", ".join(f"{v:.10g}" for v in t) + ")"


def _same_transform(ta: Transform, tb: Transform, shape) -> bool:
    """Every corner of the grid within 1e-6 of a cell of the other's."""
    h, w = shape
    rows, cols = np.array([0, 0, h, h]), np.array([0, w, 0, w])
    xa, ya = ta.corner(rows, cols)
    xb, yb = tb.corner(rows, cols)
    cell = min(math.hypot(ta[0], ta[3]), math.hypot(ta[1], ta[4]))
    return bool(np.all(np.hypot(xa - xb, ya - yb) <= 1e-6 * cell))


def _read_array_layer(path: Path, kind: str) -> Layer:
    """A layer from a map file without georeference (``.npy``, ``.csv``, images): its values, no nodata."""
    from .mapfiles import _FORMATS, _reading, check_input_file

    check_input_file(path, f"{LAYER_KINDS[kind]} file")
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None or fmt.read_harm is None:
        raise MapError(f"{path}: a {LAYER_KINDS[kind]} must be a raster ({', '.join(RASTER_SUFFIXES[:3])}, ...) "
                       "or a .npy/.csv array")
    values = np.asarray(_reading(path, fmt.read_harm), dtype=np.float64)
    if values.ndim != 2:
        raise MapError(f"{path}: a {LAYER_KINDS[kind]} must be one 2-D grid, got {values.ndim} dimension(s)")
    if np.isnan(values).any():
        r, c = np.argwhere(np.isnan(values))[0]
        raise MapError(f"{path}: {LAYER_KINDS[kind]}[{r}, {c}] is NaN")
    return Layer(str(path), values, np.zeros(values.shape, bool), None, None)


def _any_layer(path, kind: str) -> Layer:
    path = Path(path)
    return read_layer(path, kind) if path.suffix.lower() in RASTER_SUFFIXES else _read_array_layer(path, kind)


def with_layers(base: ThreatMap | None, base_file: str | None, *, obstacle_file=None, elevation_file=None,
                to_crs=None, name: str | None = None) -> ThreatMap:
    """``base`` (or a harm-0 grid of the first layer's) with an obstacle raster and an elevation raster on it.

    The layers must share ``base``'s shape, CRS and transform (a one-line error names both files).
    ``to_crs``: then the map and its layers are put into that CRS together (:func:`warp_map`).
    """
    layers = {k: _any_layer(f, k) for k, f in (("obstacles", obstacle_file), ("elevation", elevation_file))
              if f is not None}
    if base is None:
        first = next(iter(layers.values()))
        base = _layer_map(first, None, None, name or first.path)
        base_file = first.path
    for layer in layers.values():
        check_same_grid(str(base_file or base.name), _Grid(base), layer.path, layer)
    obstacles = None if base.obstacles is None else np.array(base.obstacles)
    elevation = None
    if "obstacles" in layers:
        ob = layers["obstacles"]
        blocked = ob.nodata | (ob.values != 0)
        obstacles = blocked if obstacles is None else obstacles | blocked
    if "elevation" in layers:
        el = layers["elevation"]
        elevation = el.values
        if el.nodata.any():
            obstacles = el.nodata if obstacles is None else obstacles | el.nodata
    out = base.replace(obstacles=obstacles if obstacles is not None and obstacles.any() else None,
                       elevation=elevation if elevation is not None else base.elevation,
                       meta=dict(base.meta) | {k + "_layer": layers[k].path for k in layers})
    return out if to_crs is None else warp_map(out, to_crs)


@dataclass(frozen=True)
class _Grid:
    """A map's grid as a layer has it: shape, CRS and the transform (None when not georeferenced)."""

    m: ThreatMap

    @property
    def shape(self):
        return self.m.shape

    @property
    def crs(self):
        return self.m.crs

    @property
    def transform(self):
        return self.m.transform if self.m.transform.explicit else None


def warp_map(tmap: ThreatMap, crs, *, resolution: float | None = None) -> ThreatMap:
    """``tmap`` put into the CRS ``crs``: see :func:`_warp_map` (rasterio's own deprecation notices silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)  # affine's "use @", inside rasterio.warp
        return _warp_map(tmap, crs, resolution=resolution)


def _warp_map(tmap: ThreatMap, crs, *, resolution: float | None = None) -> ThreatMap:
    """``tmap`` put into the CRS ``crs`` (e.g. ``"EPSG:32616"``): north-up square cells (rasterio.warp).

    The cell size is rasterio's default (about the source's), or ``resolution`` units of ``crs``.
    Harm and elevation are resampled bilinearly, obstacles by nearest neighbour; cells of the new grid
    outside the source, or on its nodata, are obstacles.  Threat sources must be placed after this.
    """
    rasterio = _rasterio("--to-crs (reprojecting a map)")
    from rasterio.warp import Resampling, calculate_default_transform, reproject

    if tmap.crs is None:
        raise MapError(f"{tmap.name}: --to-crs needs a map with a CRS (a georeferenced raster); this one has none")
    dst = normalise_crs(crs)
    if tmap.threats or tmap.merged_threats:
        raise MapError(f"{tmap.name}: put the map into {dst} before threats are placed on it")
    h, w = tmap.shape
    src_t = rasterio.Affine(*tmap.transform)
    left, bottom, right, top = tmap.bounds
    kw = {} if resolution is None else {"resolution": resolution}
    dst_t, dw, dh = calculate_default_transform(tmap.crs, dst, w, h, left=left, bottom=bottom, right=right, top=top,
                                                **kw)
    a, e = dst_t.a, dst_t.e
    if abs(a) != abs(e):  # square cells, the smaller side
        side = min(abs(a), abs(e))
        dst_t, dw, dh = calculate_default_transform(tmap.crs, dst, w, h, left=left, bottom=bottom, right=right,
                                                    top=top, resolution=side)
    check_memory(tmap.name, f"putting it into {dst} ({dh}x{dw} cells) needs", dh * dw * 40, "use a smaller map",
                 MapError)

    def go(values, resampling, fill):
        out = np.full((dh, dw), fill, dtype=np.float64)
        reproject(np.ascontiguousarray(values, dtype=np.float64), out, src_transform=src_t, src_crs=tmap.crs,
                  dst_transform=dst_t, dst_crs=dst, resampling=resampling, src_nodata=None, dst_nodata=fill)
        return out

    inside = go(np.ones((h, w)), Resampling.nearest, 0.0) > 0.5
    blocked = ~inside
    if tmap.obstacles is not None:
        blocked |= go(tmap.obstacles.astype(np.float64), Resampling.nearest, 1.0) > 0.5
    harm = np.clip(go(tmap.harm, Resampling.bilinear, 0.0), 0.0, 1.0)
    harm[blocked] = 0.0
    elevation = None
    if tmap.elevation is not None:
        elevation = go(tmap.elevation, Resampling.bilinear, 0.0)
        elevation[blocked] = 0.0
    return ThreatMap(harm, blocked if blocked.any() else None, name=tmap.name, crs=dst,
                     transform=tuple(dst_t)[:6], elevation=elevation,
                     meta=dict(tmap.meta) | {"to_crs": dst, "from_crs": tmap.crs})


def write_raster(values: np.ndarray, tmap: ThreatMap, path, *, nodata=None) -> None:
    """Write one band of ``values`` (the map's shape) as a GeoTIFF with the map's CRS and transform (atomically)."""
    rasterio = _rasterio("writing GeoTIFF rasters")
    values = np.asarray(values)
    if values.shape != tmap.shape:
        raise MapError(f"{path}: values of shape {values.shape} for a {tmap.shape} map")
    profile = {"driver": "GTiff", "height": values.shape[0], "width": values.shape[1], "count": 1,
               "dtype": values.dtype.name, "transform": rasterio.Affine(*tmap.transform),
               "crs": tmap.crs, "nodata": nodata, "compress": "deflate"}

    def write(p: Path) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
            with rasterio.open(p, "w", **profile) as dst:
                dst.write(values, 1)

    atomic_write(Path(path), write)


#: the nodata value a harm GeoTIFF marks obstacles with (harm is in [0, 1])
HARM_NODATA = -1.0


def save_raster_map(tmap: ThreatMap, path) -> None:
    """A map's harm as a float64 GeoTIFF, obstacles as nodata (:data:`HARM_NODATA`): it reads back the same."""
    harm = np.array(tmap.harm, dtype=np.float64)
    if tmap.obstacles is not None:
        harm[tmap.obstacles] = HARM_NODATA
    write_raster(harm, tmap, path, nodata=HARM_NODATA if tmap.obstacles is not None else None)


def write_plan_raster(result, tmap: ThreatMap, path) -> None:
    """The plan as a raster on the map's grid: each cell the step (from 1) a robot first stands on it, else 0."""
    grid = np.zeros(tmap.shape, dtype=np.uint32)
    for n, step in enumerate(result.cells):
        for r, c in step:
            if grid[r, c] == 0:
                grid[r, c] = n + 1
    write_raster(grid, tmap, path, nodata=None)
