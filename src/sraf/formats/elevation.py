"""Elevation grids (docs/model.md section 6.2): the ground in metres, read from the 2-D array files sraf reads.

``.csv`` (numbers, one row of cells a line) and ``.npy`` (a 2-D real array).  Every value must be
finite (NaN or an infinity is an error naming the file and the cell); the grid must have the
map's shape, checked where it meets the map (:class:`~sraf.model.maps.ThreatMap`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MapError
from ..model.terrain import check_elevation
from .mapfiles import _read_csv, _read_npy, _reading, check_input_file

__all__ = ["load_elevation", "ELEVATION_SUFFIXES"]

#: the file types an elevation grid is read from
ELEVATION_SUFFIXES = (".csv", ".npy")


def load_elevation(path) -> np.ndarray:
    """The ``(H, W)`` float64 ground of ``path`` (``.csv`` or ``.npy``), metres, every value finite.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "dem.csv"
    >>> _ = p.write_text("0,2.5\\n10,3\\n")
    >>> load_elevation(p).tolist()
    [[0.0, 2.5], [10.0, 3.0]]
    """
    path = check_input_file(Path(path), "elevation file")
    suffix = path.suffix.lower()
    if suffix not in ELEVATION_SUFFIXES:
        raise MapError(f"{path}: an elevation file must be {' or '.join(ELEVATION_SUFFIXES)}, got {suffix or 'no suffix'}")
    grid = _reading(path, _read_csv if suffix == ".csv" else _read_npy)
    if np.ndim(grid) != 2:
        raise MapError(f"{path}: an elevation must be a 2-D grid, got {np.ndim(grid)} dimension(s)")
    return check_elevation(grid, name=str(path))
