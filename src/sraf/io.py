"""Reading and writing threat maps.  Every loader returns a validated ThreatMap.

Errors are :class:`sraf.MapError` naming the file and what is wrong.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import MapError
from .maps import ThreatMap

__all__ = ["load_map", "save_map", "atomic_write"]


def _read_csv(path: Path) -> np.ndarray:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MapError(f"{path}: not a text CSV file") from None
    rows = []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rows.append([float(v) for v in line.split(",")])
        except ValueError:
            bad = next(v for v in line.split(",") if not _is_float(v))
            raise MapError(f"{path}: line {i}: {bad.strip()!r} is not a number") from None
        if len(rows[-1]) != len(rows[0]):
            raise MapError(f"{path}: line {i} has {len(rows[-1])} values, line 1 has {len(rows[0])} (ragged rows)")
    if not rows:
        raise MapError(f"{path}: the file is empty")
    return np.array(rows, dtype=np.float64)


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


def load_map(path) -> ThreatMap:
    """Load a harm map from ``.csv`` (comma-separated, first line = row 0) or ``.npy``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.csv"
    >>> _ = p.write_text("0,0.5\\n0.25,1\\n")
    >>> load_map(p).harm.tolist()
    [[0.0, 0.5], [0.25, 1.0]]
    """
    path = Path(path)
    if not path.is_file():
        raise MapError(f"{path}: no such map file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            harm = _read_csv(path)
        elif suffix == ".npy":
            try:
                harm = np.load(path, allow_pickle=False)
            except ValueError as exc:
                raise MapError(f"{path}: not a readable .npy array ({exc})") from None
            if not np.issubdtype(harm.dtype, np.number) or np.issubdtype(harm.dtype, np.complexfloating):
                raise MapError(f"{path}: array dtype {harm.dtype} is not real numbers")
        else:
            raise MapError(f"{path}: unknown map format {suffix or '(no extension)'!r}; use .csv or .npy")
    except OSError as exc:
        raise MapError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return ThreatMap(harm, name=str(path))


def atomic_write(path, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``: no partial file is ever left."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent or ".")
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_map(tmap: ThreatMap, path) -> None:
    """Save the harm grid as ``.csv`` or ``.npy`` (atomically)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        atomic_write(path, lambda p: np.savetxt(p, tmap.harm, delimiter=",", fmt="%.17g"))
    elif suffix == ".npy":
        atomic_write(path, lambda p: np.save(p, tmap.harm, allow_pickle=False))
    else:
        raise MapError(f"{path}: unknown map format {suffix!r}; use .csv or .npy")
