"""The MovingAI grid benchmark's files: ``.map`` obstacle maps and ``.scen`` start/goal pairs.

The format of Sturtevant's benchmark collection (movingai.com/benchmarks, read by HOG2), see
``docs/maps.md`` ("MovingAI maps") and ``docs/experiments.md`` (a sweep over a ``.scen``):

``.map``
    ``type octile``, ``height H``, ``width W``, ``map``, then ``H`` lines of ``W`` cells.  ``.``,
    ``G`` (ground) and ``S`` (swamp) are passable with harm 0; ``@``, ``O`` (out of bounds), ``T``
    (trees) and ``W`` (water) are obstacles.  Letters are read case-blind, as HOG2 does.  A
    ``type octile-corner`` file (HOG2's Warcraft III maps) has ``H`` lines of corner heights
    (digits) before the ``H`` lines of cells; as HOG2 reads it, the map is ``(H - 1) x (W - 1)``
    tiles (the last row and column of cells stand on no tile) and the heights are checked, not used.
``.scen``
    ``version 1``, then one pair a line: ``bucket map width height start_x start_y goal_x goal_y
    optimal_length``.  x is the column, y the row (row 0 at the top, as in sraf).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..budget import MAX_RUNS, check_grid_fits
from ..errors import MapError, SrafError
from ..files import atomic_write
from ..model.maps import ThreatMap

__all__ = ["read_map", "write_map", "ScenPair", "read_scen", "write_scen", "PASSABLE", "OBSTACLES", "MAP_TYPES"]

#: cells a robot may enter (harm 0): ground, ground, swamp
PASSABLE = ".GS"
#: obstacle cells: out of bounds, out of bounds, trees, water (water is passable only from water in
#: HOG2's games; a robot on land cannot enter it, and sraf has no such rule: an obstacle)
OBSTACLES = "@OTW"
#: the header's ``type``: ``octile`` (H lines of cells) or HOG2's ``octile-corner`` (corner heights first)
MAP_TYPES = ("octile", "octile-corner")
#: bytes read of a header or ``.scen`` line at most: a longer one is not the format (and is not read on)
_LINE = 4096

#: byte -> 0 passable, 1 obstacle, 2 a corner height (a digit), -1 unknown
_CLASS = np.full(256, -1, dtype=np.int8)
for _ch in PASSABLE + PASSABLE.lower():
    _CLASS[ord(_ch)] = 0
for _ch in OBSTACLES + OBSTACLES.lower().replace("@", ""):
    _CLASS[ord(_ch)] = 1
for _ch in "0123456789":
    _CLASS[ord(_ch)] = 2


def _readline(f, path: Path, lineno: int, what: str) -> bytes | None:
    """One line without its end (``\\n`` or ``\\r\\n``), at most :data:`_LINE` bytes; None at the end of the file."""
    line = f.readline(_LINE + 1)
    if not line:
        return None
    if lineno == 1 and line.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark, as some editors write
        line = line[3:]
    if len(line) > _LINE and not line.endswith(b"\n"):
        raise MapError(f"{path}: line {lineno}: longer than {_LINE} bytes; not {what}")
    return line.rstrip(b"\r\n")


def _text(line: bytes) -> str:
    return line.decode("ascii", errors="replace").strip()


def _char(b: int) -> str:
    return repr(chr(b)) if 32 < b < 127 else f"byte 0x{b:02x}"


def _header(f, path: Path) -> tuple[str, int, int, int]:
    """``(type, height, width, lines read)`` of a ``.map`` header; what is wrong named by its line."""
    first = _readline(f, path, 1, "a MovingAI map")
    if first is None:
        raise MapError(f"{path}: the file is empty (a MovingAI map starts with 'type octile')")
    words = _text(first).split()
    if len(words) != 2 or words[0] != "type":
        raise MapError(f"{path}: line 1: expected 'type octile', got {_text(first)[:60]!r}; not a MovingAI map")
    if words[1] not in MAP_TYPES:
        raise MapError(f"{path}: line 1: map type {words[1][:40]!r} is unknown; sraf reads {' and '.join(MAP_TYPES)}")
    sizes: dict[str, int] = {}
    for lineno in (2, 3):
        line = _readline(f, path, lineno, "a MovingAI map")
        if line is None:
            raise MapError(f"{path}: the header ends at line {lineno - 1}; it needs 'height H' and 'width W', then 'map'")
        words = _text(line).split()
        if len(words) != 2 or words[0] not in ("height", "width") or words[0] in sizes:
            need = " or ".join(repr(k + (" H" if k == "height" else " W")) for k in ("height", "width") if k not in sizes)
            raise MapError(f"{path}: line {lineno}: expected {need}, got {_text(line)[:60]!r}")
        try:
            value = int(words[1])
        except ValueError:
            raise MapError(f"{path}: line {lineno}: {words[0]} {words[1][:40]!r} is not a whole number") from None
        if value < 1:
            raise MapError(f"{path}: line {lineno}: {words[0]} is {value}; a map has at least one row and column")
        sizes[words[0]] = value
    line = _readline(f, path, 4, "a MovingAI map")
    if line is None or _text(line) != "map":
        got = "the end of the file" if line is None else repr(_text(line)[:60])
        raise MapError(f"{path}: line 4: expected 'map' (the end of the header), got {got}")
    return _text(first).split()[1], sizes["height"], sizes["width"], 4


def read_map(path) -> ThreatMap:
    """A MovingAI ``.map`` as an obstacle map (harm 0 on every cell; :data:`PASSABLE` and :data:`OBSTACLES`).

    The header's size is checked against the file's size and the available memory before a
    cell is read, so a damaged header costs nothing.

    Raises
    ------
    MapError
        One line naming the file and what is wrong (and the line and column of a bad cell).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.map"
    >>> _ = p.write_text("type octile\\nheight 2\\nwidth 3\\nmap\\n..@\\nT.S\\n")
    >>> read_map(p).obstacles.tolist()
    [[False, False, True], [True, False, False]]
    """
    path = Path(path)
    with open(path, "rb") as f:
        kind, h, w, lineno = _header(f, path)
        blocks = 2 if kind == "octile-corner" else 1
        if blocks == 2 and (h < 2 or w < 2):
            raise MapError(f"{path}: an octile-corner map of {h}x{w} corners has no tile; it needs 2 rows and columns")
        rows_needed = blocks * h
        # the rows need W bytes each and a line end between them: a file shorter than that is not read
        left = os.fstat(f.fileno()).st_size - f.tell()
        if left < rows_needed * (w + 1) - 1:
            raise MapError(f"{path}: the header declares {h} rows of {w} cells"
                           f"{' (and as many rows of heights)' if blocks == 2 else ''}, but the file has only "
                           f"{left} bytes after it (truncated, or a wrong height or width)")
        check_grid_fits(str(path), (h, w))
        obstacles = np.empty((h, w), dtype=bool)
        for block in range(blocks):
            heights = blocks == 2 and block == 0
            for r in range(h):
                lineno += 1
                line = f.readline(w + 3)
                if not line:
                    raise MapError(f"{path}: line {lineno}: the file ends after {lineno - 5} of the "
                                   f"{rows_needed} rows the header's height {h} declares")
                row = line.rstrip(b"\r\n")
                if len(row) != w:
                    count = f"more than {w}" if len(row) > w else f"only {len(row)}"
                    raise MapError(f"{path}: line {lineno}: {'a row of heights' if heights else 'a row'} of {count} "
                                   f"cells; the header's width is {w}")
                codes = _CLASS[np.frombuffer(row, dtype=np.uint8)]
                bad = np.flatnonzero(codes != 2) if heights else np.flatnonzero((codes < 0) | (codes == 2))
                if bad.size:
                    c = int(bad[0])
                    if heights:
                        raise MapError(f"{path}: line {lineno}, column {c + 1}: {_char(row[c])} is not a corner "
                                       "height (an octile-corner map gives a digit per corner before its cells)")
                    raise MapError(f"{path}: line {lineno}, column {c + 1}: unknown character {_char(row[c])} "
                                   f"(a MovingAI cell is one of {' '.join(PASSABLE)} passable, "
                                   f"{' '.join(OBSTACLES)} obstacles)")
                if not heights:
                    obstacles[r] = codes == 1
        _check_rest(f, path, lineno, rows_needed, h)
    if blocks == 2:  # HOG2: tile (r, c) has corners (r..r+1, c..c+1); the last row and column are corners only
        obstacles = obstacles[:-1, :-1]
    meta = {"format": "movingai", "type": kind}
    return ThreatMap(np.zeros(obstacles.shape), obstacles if obstacles.any() else None, name=str(path), meta=meta)


def _check_rest(f, path: Path, lineno: int, rows: int, h: int) -> None:
    """After the last row only blank lines may follow (read in bounded chunks up to the first other byte)."""
    newlines = 0
    while chunk := f.read(1 << 20):
        text = chunk.lstrip()
        if text:
            newlines += chunk[:len(chunk) - len(text)].count(b"\n")
            raise MapError(f"{path}: line {lineno + 1 + newlines}: more rows than the {rows} the header's "
                           f"height {h} declares")
        newlines += chunk.count(b"\n")


def write_map(tmap: ThreatMap, path) -> None:
    """Save the obstacles of a harm-free map as a ``type octile`` ``.map`` (``.`` free, ``@`` obstacle), atomically.

    A ``.map`` holds obstacles only: a map with harm anywhere off its obstacles is refused.
    """
    path = Path(path)
    harm = np.asarray(tmap.harm, dtype=np.float64)
    obstacles = np.zeros(harm.shape, bool) if tmap.obstacles is None else np.asarray(tmap.obstacles, bool)
    if (harm[~obstacles] != 0).any():
        raise MapError(f"{path}: a MovingAI .map holds obstacles only and this map has harm > 0; save it as .yaml "
                       "or .npy")
    h, w = harm.shape
    cells = np.full((h, w + 1), ord("\n"), dtype=np.uint8)  # each row and its line end
    cells[:, :w] = np.where(obstacles, ord("@"), ord("."))
    data = f"type octile\nheight {h}\nwidth {w}\nmap\n".encode() + cells.tobytes()
    atomic_write(path, lambda p: p.write_bytes(data))


# ----------------------------------------------------------------------------- .scen


@dataclass(frozen=True)
class ScenPair:
    """One line of a ``.scen`` file: a start/goal pair on a named map, and its optimal length there."""

    #: 0-based index among the file's pairs (the first line after ``version 1`` is row 0)
    row: int
    #: the line of the file it is on (1-based, for messages)
    line: int
    bucket: int
    map: str
    width: int
    height: int
    start_x: int
    start_y: int
    goal_x: int
    goal_y: int
    #: the optimal length the file gives (under the rules of whoever wrote it)
    optimal: float

    @property
    def start(self) -> tuple[int, int]:
        """The start as sraf's cell ``(row, col)``: ``(y, x)``."""
        return self.start_y, self.start_x

    @property
    def goal(self) -> tuple[int, int]:
        """The goal as sraf's cell ``(row, col)``."""
        return self.goal_y, self.goal_x


#: at most this many pairs are read from one file (a sweep holds no more runs: sraf.budget.MAX_RUNS)
MAX_PAIRS = MAX_RUNS


def read_scen(path, error: type[SrafError] = MapError) -> tuple[ScenPair, ...]:
    """The start/goal pairs of a MovingAI ``.scen`` file (``version 1``), in file order.

    Fields are tab-separated (whitespace-separated if a line has no tab).  Each start and goal
    must lie on the ``width`` x ``height`` map the line names; the map itself is not read here
    (a sweep checks that its map file has that name and size).

    Raises
    ------
    ``error`` (MapError by default)
        One line naming the file, the line and what is wrong.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.map.scen"
    >>> _ = p.write_text("version 1\\n0\\tm.map\\t3\\t2\\t0\\t1\\t2\\t0\\t2.41421356\\n")
    >>> pair = read_scen(p)[0]
    >>> pair.start, pair.goal, pair.optimal
    ((1, 0), (0, 2), 2.41421356)
    """
    path = Path(path)

    def fail(lineno: int, what: str):
        return error(f"{path}: line {lineno}: {what}")

    pairs: list[ScenPair] = []
    with open(path, "rb") as f:
        try:
            first = _readline(f, path, 1, "a MovingAI .scen file")
        except MapError as exc:
            raise error(str(exc)) from None
        if first is None:
            raise error(f"{path}: the file is empty (a MovingAI .scen starts with 'version 1')")
        words = _text(first).split()
        if len(words) != 2 or words[0] != "version":
            raise fail(1, f"expected 'version 1', got {_text(first)[:60]!r}; not a MovingAI .scen file")
        if words[1] not in ("1", "1.0"):
            raise fail(1, f"scenario version {words[1][:20]!r} is unknown; sraf reads version 1")
        lineno = 1
        while True:
            lineno += 1
            try:
                raw = _readline(f, path, lineno, "a MovingAI .scen file")
            except MapError as exc:
                raise error(str(exc)) from None
            if raw is None:
                break
            text = raw.decode("utf-8", errors="replace")
            if not text.strip():
                continue
            fields = [v.strip() for v in text.split("\t")] if "\t" in text else text.split()
            if len(fields) != 9:
                raise fail(lineno, f"{len(fields)} fields; a pair has 9 (bucket, map, width, height, start x, "
                                   "start y, goal x, goal y, optimal length)")
            names = ("bucket", "width", "height", "start x", "start y", "goal x", "goal y")
            ints = {}
            for name, v in zip(names, fields[:1] + fields[2:8]):
                try:
                    ints[name] = int(v)
                except ValueError:
                    raise fail(lineno, f"{name} {v[:40]!r} is not a whole number") from None
            if ints["bucket"] < 0:
                raise fail(lineno, f"bucket {ints['bucket']} is negative")
            w, h = ints["width"], ints["height"]
            if w < 1 or h < 1:
                raise fail(lineno, f"the map is {w} wide and {h} high; both must be at least 1")
            for end in ("start", "goal"):
                x, y = ints[f"{end} x"], ints[f"{end} y"]
                if not (0 <= x < w and 0 <= y < h):
                    raise fail(lineno, f"{end} ({x}, {y}) is off the {w}x{h} map (x is the column in 0..{w - 1}, "
                                       f"y the row in 0..{h - 1})")
            try:
                optimal = float(fields[8])
            except ValueError:
                raise fail(lineno, f"optimal length {fields[8][:40]!r} is not a number") from None
            if not (math.isfinite(optimal) and optimal >= 0):
                raise fail(lineno, f"optimal length {fields[8][:40]} must be a finite number >= 0")
            if not fields[1]:
                raise fail(lineno, "the map name is empty")
            if len(pairs) == MAX_PAIRS:
                raise fail(lineno, f"more than {MAX_PAIRS} pairs; a sweep holds no more runs: split the file")
            pairs.append(ScenPair(len(pairs), lineno, ints["bucket"], fields[1], w, h, ints["start x"],
                                  ints["start y"], ints["goal x"], ints["goal y"], optimal))
    if not pairs:
        raise error(f"{path}: no start/goal pairs after the version line")
    return tuple(pairs)


def write_scen(path, map_name: str, shape: tuple[int, int], pairs) -> None:
    """Write ``pairs`` of ``((start row, col), (goal row, col), optimal length)`` on ``map_name`` as a ``.scen``.

    Each pair's bucket is ``floor(optimal / 4)``, as in the benchmark's files; the length is
    written with every digit (``repr``).  Atomic.
    """
    h, w = shape
    lines = ["version 1"]
    for (sr, sc), (gr, gc), length in pairs:
        lines.append("\t".join(str(v) for v in (int(length // 4), map_name, w, h, sc, sr, gc, gr, repr(float(length)))))
    text = "\n".join(lines) + "\n"
    atomic_write(Path(path), lambda p: p.write_text(text, encoding="utf-8"))
