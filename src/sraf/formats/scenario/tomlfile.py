"""Reading a TOML input file (a scenario or a sweep configuration): every failure is one line naming the file."""

from __future__ import annotations

import tomllib

from ...errors import SrafError
from ..mapfiles import check_input_file

__all__ = ["read_toml"]


def read_toml(path, what: str, error: type[SrafError]) -> dict:
    """The parsed TOML of ``path``, or ``error`` with one line naming the file and what is wrong.

    ``what`` names the file for messages (``"scenario file"``).  The file is
    checked with ``stat`` before it is opened (a named pipe would block the
    reader forever), and nesting too deep for the parser is an error like any
    other, not a recursion traceback.
    """
    path = check_input_file(path, what, error)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise error(f"{path}: not a text TOML file (not UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: invalid TOML ({str(exc).splitlines()[0]})") from None
    except RecursionError:
        raise error(f"{path}: invalid TOML (arrays or tables nested too deeply)") from None
