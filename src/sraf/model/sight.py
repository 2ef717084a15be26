"""Line of sight on the grid: which cells a threat sees past the obstacles, and who stands in between.

docs/model.md section 5.1 pins the rule.  Cell ``(r, c)`` is the unit square
``[r - 1/2, r + 1/2] x [c - 1/2, c + 1/2]``.  The segment from a threat's
position ``P`` to a cell centre ``Q`` is *blocked* by a cell when it runs
through the cell's open interior (a piece of positive length inside the open
square): touching an edge or a corner does not block, and a cell whose closed
square contains ``P`` never blocks (a sensor on a wall sees out of it).  The
same test says whether a teammate's cell shields a robot.

The test is a separating-axis test on the closed segment and the open square,
so it has no division: with integer or half-integer threat positions (any
position with a few fractional bits) every product is exact in float64 and
ties (a ray through a corner, along an edge) are decided exactly.

Everything that runs per cell is compiled: :func:`visibility` walks each ray
only through the cells near it (a DDA over the ray's major axis, every
candidate decided by the exact test).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import MapError

__all__ = ["blocks", "visible", "visibility", "threat_box", "SIGHT_LIMIT"]

#: how far (cells) from the map a line-of-sight threat may stand: the exact test multiplies two
#: coordinate differences, exact in float64 while each is below 2**24 with a few fractional bits;
#: past ~1e154 the products overflow to infinity and the test would answer nothing
SIGHT_LIMIT = 2**24


@njit(cache=True, nogil=True)
def blocks(pr, pc, qr, qc, r, c):
    """True when the segment ``(pr, pc) -> (qr, qc)`` runs through the open interior of cell ``(r, c)``.

    A cell whose closed square contains ``(pr, pc)`` never blocks.

    >>> bool(blocks(0.0, 0.0, 0.0, 4.0, 0, 2)), bool(blocks(0.0, 0.0, 2.0, 2.0, 1, 0))
    (True, False)
    """
    lo_r, hi_r, lo_c, hi_c = r - 0.5, r + 0.5, c - 0.5, c + 0.5
    if lo_r <= pr <= hi_r and lo_c <= pc <= hi_c:
        return False
    # the segment's bounding box against the open square's (separating axes of the square)
    if max(pr, qr) <= lo_r or min(pr, qr) >= hi_r or max(pc, qc) <= lo_c or min(pc, qc) >= hi_c:
        return False
    # the segment's own normal: the four corners all on one closed side of its line
    dr, dc = qr - pr, qc - pc
    neg = pos = False
    for yr, xc in ((lo_r, lo_c), (lo_r, hi_c), (hi_r, lo_c), (hi_r, hi_c)):
        s = dr * (xc - pc) - dc * (yr - pr)
        if s > 0.0:
            pos = True
        elif s < 0.0:
            neg = True
    return pos and neg


@njit(cache=True, nogil=True)
def visible(pr, pc, qr, qc, obstacles):
    """True when no obstacle cell of the map blocks the segment ``(pr, pc) -> (qr, qc)`` (see :func:`blocks`).

    Only cells near the segment are tested: along its major axis, each strip of one
    cell holds a stretch of the segment whose minor extent is known; the cells of that
    stretch, one more on each side, are decided by the exact test.
    """
    h, w = obstacles.shape
    dr, dc = qr - pr, qc - pc
    if dr == 0.0 and dc == 0.0:
        return True
    rows_major = abs(dr) >= abs(dc)
    if rows_major:
        a0, a1, b0, da, db, n_a, n_b = pr, qr, pc, dr, dc, h, w
    else:
        a0, a1, b0, da, db, n_a, n_b = pc, qc, pr, dc, dr, w, h
    lo, hi = min(a0, a1), max(a0, a1)
    k0 = max(0, int(math.floor(lo + 0.5)))
    k1 = min(n_a - 1, int(math.floor(hi + 0.5)))
    for k in range(k0, k1 + 1):
        s0, s1 = max(k - 0.5, lo), min(k + 0.5, hi)
        if s0 > s1:
            continue
        m0 = b0 + (s0 - a0) / da * db
        m1 = b0 + (s1 - a0) / da * db
        j0 = max(0, int(math.floor(min(m0, m1) + 0.5)) - 1)
        j1 = min(n_b - 1, int(math.floor(max(m0, m1) + 0.5)) + 1)
        for j in range(j0, j1 + 1):
            r, c = (k, j) if rows_major else (j, k)
            if obstacles[r, c] and blocks(pr, pc, qr, qc, r, c):
                return False
    return True


def _clamp(x: float, n: int) -> float:
    """``x`` within ``[-1, n]``: what rounds to the same box edge on a map of ``n`` cells."""
    return min(max(x, -1.0), float(n))


def threat_box(threat, shape) -> tuple[int, int, int, int]:
    """``(r0, r1, c0, c1)``: the cells of the map within ``threat``'s range lie in ``[r0, r1) x [c0, c1)``."""
    h, w = shape
    (pr, pc), rng = threat.position, threat.range
    # clamped to the map as floats before rounding: a position or range near 1e308 makes an edge
    # infinite, or an integer far past the map (no int of infinity, no slice of 10**308 cells)
    r0, r1 = math.ceil(_clamp(pr - rng, h)), math.floor(_clamp(pr + rng, h)) + 1
    c0, c1 = math.ceil(_clamp(pc - rng, w)), math.floor(_clamp(pc + rng, w)) + 1
    r0, r1, c0, c1 = max(0, r0), min(r1, h), max(0, c0), min(c1, w)
    return r0, max(r0, r1), c0, max(c0, c1)


@njit(cache=True, nogil=True)
def _visibility(pr, pc, r0, c0, obstacles, out):
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = visible(pr, pc, float(r0 + i), float(c0 + j), obstacles)


def visibility(threat, obstacles, shape) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """Which cells of ``threat``'s box (:func:`threat_box`) it sees: ``(box, mask)``.

    ``obstacles`` is the map's mask (``None``: nothing blocks, the mask is all True).
    """
    h, w = shape
    pr, pc = (float(x) for x in threat.position)
    if not (-SIGHT_LIMIT <= pr <= h + SIGHT_LIMIT and -SIGHT_LIMIT <= pc <= w + SIGHT_LIMIT):
        raise MapError(f"threat at ({pr:g}, {pc:g}) with line of sight: it stands more than {SIGHT_LIMIT} cells "
                       f"from the {h}x{w} map, too far for the exact sight test; place it nearer, or drop its "
                       "line of sight")
    box = threat_box(threat, shape)
    r0, r1, c0, c1 = box
    out = np.ones((r1 - r0, c1 - c0), dtype=np.bool_)
    if obstacles is not None and out.size and np.asarray(obstacles).any():
        _visibility(float(threat.position[0]), float(threat.position[1]), r0, c0,
                    np.ascontiguousarray(obstacles, dtype=np.bool_), out)
    return box, out
