"""Writing output files: atomically, so that no partial file is ever left behind."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import SrafError

__all__ = ["atomic_write"]


def atomic_write(path, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``: no partial file is ever left.

    The temporary file sits in the same directory (so the rename is atomic)
    and has the same extension (so writers that look at it pick the format).
    A missing directory is a :class:`sraf.SrafError` naming it.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise SrafError(f"{path}: directory {str(parent)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=parent)
    os.close(fd)
    try:
        write(Path(tmp))
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
