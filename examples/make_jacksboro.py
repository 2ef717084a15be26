"""Write matplotlib's sample DEM of the Jacksboro fault (Tennessee, USGS) as a GeoTIFF: examples/jacksboro.tif.

The elevation model ships with matplotlib (``matplotlib.cbook.get_sample_data``): 344 x 403 cells of
3 arc-seconds, 236-1076 m, with its lon/lat bounds in the file.  This script writes it with its CRS
(EPSG:4326, lon/lat on WGS 84) and its transform, so that a fresh clone can plan over real terrain
(docs/geo.md)::

    python examples/make_jacksboro.py            # writes examples/jacksboro.tif
    python examples/make_jacksboro.py OUT.tif
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import rasterio
from matplotlib.cbook import get_sample_data


def jacksboro() -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The elevation (metres, row 0 north) and its ``(west, south, east, north)`` bounds in degrees."""
    dem = get_sample_data("jacksboro_fault_dem.npz")
    z = np.asarray(dem["elevation"], dtype=np.float32)
    # the file's "ymin" is the northern edge and "ymax" the southern one (row 0 is the north)
    lats = sorted((float(dem["ymin"]), float(dem["ymax"])))
    west, east = float(dem["xmin"]), float(dem["xmax"])
    h, w = z.shape
    assert np.isclose((east - west) / w, float(dem["dx"])) and np.isclose((lats[1] - lats[0]) / h, float(dem["dy"]))
    return z, (west, lats[0], east, lats[1])


def write(out: Path) -> None:
    z, (west, south, east, north) = jacksboro()
    h, w = z.shape
    transform = rasterio.Affine((east - west) / w, 0.0, west, 0.0, -(north - south) / h, north)  # GDAL order
    profile = {"driver": "GTiff", "height": h, "width": w, "count": 1, "dtype": "float32", "crs": "EPSG:4326",
               "transform": transform, "compress": "deflate"}
    tmp = out.with_name(out.name + ".part")
    with rasterio.open(tmp, "w", **profile) as dst:
        dst.write(z, 1)
    tmp.replace(out)  # never a partial file
    print(f"wrote {out} ({h}x{w} cells, {z.min():.0f}-{z.max():.0f} m, EPSG:4326)", file=sys.stderr)


if __name__ == "__main__":
    write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("jacksboro.tif"))
