"""Exact geometry of a unit-square robot sliding between two cell centres.

The continuous model (paper section IV-D, generalised) gives a robot going
from centre ``a`` to centre ``b``

    ln S = integral_0^|b-a| sum_cells overlap_area(x) * ln s_cell dx.

Between the points where the centre crosses an integer row or column, each
cell's overlap is a product of two linear functions of ``x``, so Simpson's rule
on those pieces is exact.  The result is a fixed *stencil*: a coefficient per
cell offset, the same wherever the move happens.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["segment_stencil", "stencil_table", "sweep_cells"]


def _crossings(a: float, b: float) -> list[float]:
    """Parameters t in (0, 1) where a + t (b - a) is an integer."""
    if a == b:
        return []
    lo, hi = sorted((a, b))
    return [(k - a) / (b - a) for k in range(math.floor(lo) + 1, math.ceil(hi)) if lo < k < hi]


@lru_cache(maxsize=4096)
def segment_stencil(a: tuple[int, int], b: tuple[int, int]) -> tuple[tuple[int, int, float], ...]:
    """Cells swept going from centre ``a`` to centre ``b``, with their ``ln s`` weights.

    Returns ``((row, col, coefficient), ...)`` with positive coefficients only,
    so that ``ln S = sum(coefficient * ln s[row, col])``.  A robot that does not
    move sweeps nothing (``S = 1``).

    Examples
    --------
    >>> segment_stencil((0, 0), (0, 1))
    ((0, 0, 0.5), (0, 1, 0.5))
    >>> [round(w, 4) for _, _, w in segment_stencil((0, 0), (1, 1))]
    [0.4714, 0.2357, 0.2357, 0.4714]
    """
    (ar, ac), (br, bc) = a, b
    if a == b:
        return ()
    length = math.hypot(br - ar, bc - ac)
    ts = sorted({0.0, 1.0, *_crossings(ar, br), *_crossings(ac, bc)})
    acc: dict[tuple[int, int], float] = {}

    def overlap(t: float, row: int, col: int) -> float:
        pr = ar + t * (br - ar)
        pc = ac + t * (bc - ac)
        return max(0.0, 1.0 - abs(pr - row)) * max(0.0, 1.0 - abs(pc - col))

    for t0, t1 in zip(ts[:-1], ts[1:]):
        tm = 0.5 * (t0 + t1)
        pr = ar + tm * (br - ar)
        pc = ac + tm * (bc - ac)
        rows = {math.floor(pr), math.ceil(pr)}
        cols = {math.floor(pc), math.ceil(pc)}
        for row in rows:
            for col in cols:
                f0, fm, f1 = overlap(t0, row, col), overlap(tm, row, col), overlap(t1, row, col)
                val = (t1 - t0) * length * (f0 + 4.0 * fm + f1) / 6.0
                if val > 0.0:
                    acc[(row, col)] = acc.get((row, col), 0.0) + val
    # exact values for the paper's constants, free of rounding noise
    return tuple((r, c, w) for (r, c), w in sorted(acc.items()) if w > 1e-15)


@lru_cache(maxsize=64)
def stencil_table(displacements: tuple[tuple[int, int], ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stencils of ``displacements`` (from the origin) as arrays, for compiled code.

    Returns ``(start, cells, coef)``: displacement ``d``'s stencil is ``cells[start[d]:start[d + 1]]``
    (``(row, col)`` each) with ``coef`` of the same entries, in :func:`segment_stencil`'s order.

    >>> start, cells, coef = stencil_table(((0, 0), (0, 1)))
    >>> start.tolist(), cells.tolist(), coef.tolist()
    ([0, 0, 2], [[0, 0], [0, 1]], [0.5, 0.5])
    """
    entries = [segment_stencil((0, 0), v) for v in displacements]
    start = np.cumsum([0] + [len(e) for e in entries]).astype(np.int64)
    cells = np.array([(r, c) for e in entries for r, c, _ in e], dtype=np.int64).reshape(-1, 2)
    coef = np.array([x for e in entries for _, _, x in e], dtype=np.float64)
    for a in (start, cells, coef):
        a.setflags(write=False)
    return start, cells, coef


def sweep_cells(a: tuple[int, int], b: tuple[int, int]) -> tuple[tuple[int, int], ...]:
    """Every cell the robot's body overlaps with positive area on the way (ends included)."""
    cells = {a, b} | {(r, c) for r, c, _ in segment_stencil(a, b)}
    return tuple(sorted(cells))
