"""Writing output files: atomically, so that no partial file is ever left behind."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import SrafError

__all__ = ["atomic_write"]


def atomic_write(path, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``: no partial file is ever left.

    The temporary file sits in the same directory (so the rename is atomic)
    and has the same extension (so writers that look at it pick the format).
    It is removed whatever ends the write (an error, Ctrl-C, or the CLI's
    SIGTERM exception).  A missing directory is a :class:`sraf.SrafError`
    naming it; an ``OSError`` of the write names ``path``, never the temporary file.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise SrafError(f"{path}: directory {str(parent)!r} does not exist")
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=parent)
        os.close(fd)
        write(Path(tmp))
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        if exc.filename is not None and str(exc.filename) != str(tmp):
            raise  # about another file (the user's path, or something the writer read)
        # the user named ``path``; the temporary file is ours
        raise type(exc)(exc.errno, exc.strerror or str(exc), str(path)) from None
    except BaseException:
        _remove(tmp)
        raise


def _remove(tmp) -> None:
    if tmp is not None:
        Path(tmp).unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
