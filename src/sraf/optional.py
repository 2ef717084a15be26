"""Optional dependencies: features that need an extra say which one, in one line.

The core install (planning, maps, pictures) is light; the IR-SIM replay, ROS 2
bags and Dask clusters come with extras::

    pip install "sraf[sim]"    # IR-SIM replay (sraf simulate)
    pip install "sraf[ros]"    # ROS 2 bags (--bag)
    pip install "sraf[dask]"   # sweeps on a Dask cluster (--scheduler)
    pip install "sraf[geo]"    # GeoTIFF and other rasters, CRSs, world points, GeoJSON (docs/geo.md)
    pip install "sraf[all]"

>>> import math
>>> require("math", "sim", "nothing") is math
True
"""

from __future__ import annotations

import importlib

from .errors import SrafError

__all__ = ["require", "MissingDependencyError", "EXTRAS"]

#: extra -> the distributions it installs (kept in step with pyproject.toml)
EXTRAS = {"sim": ("ir-sim",), "ros": ("rosbags",), "dask": ("dask[distributed]",), "geo": ("rasterio", "pyproj")}


class MissingDependencyError(SrafError):
    """A feature needs an optional dependency that is not installed."""


def require(module: str, extra: str, feature: str):
    """Import ``module``, or raise :class:`MissingDependencyError` naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependencyError(
            f"{feature} needs the optional dependency {module.split('.')[0]!r}: pip install 'sraf[{extra}]'"
        ) from None
