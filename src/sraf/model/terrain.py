"""Terrain line of sight (docs/model.md section 6.2): which cells a threat's eye sees over an elevation grid.

The terrain is piecewise constant: cell ``q`` is a column of height ``E[q]`` over its
unit square (cell ``(r, c)`` is ``[r - 1/2, r + 1/2] x [c - 1/2, c + 1/2]``, as in
:mod:`.sight`); obstacle cells are columns of infinite height.  A threat whose eye is
at ``(P, z0)`` sees robot cell ``c`` iff the 3-D segment from its eye to
``(centre of c, E[c] + target_height)`` has no point strictly inside the open square
of a cell ``q`` at a height at or below ``E[q]``, for every ``q`` other than ``c`` and
the cells whose closed square contains ``P``.

Which squares the segment runs through is §5.1's exact test (:func:`.sight.blocks`: a
piece of positive length inside the open square; through a corner or along an edge is
not through).  Height is linear along the segment, so inside a square it is above its
smaller value at the square's entry or exit: the segment clears column ``q`` iff that
smaller value is at or above ``E[q]`` (strictly above when the segment is level).  So a
column top grazed exactly at the point where the segment enters or leaves the square
does not block, and a level segment at exactly the top does.

Every comparison is made without division (``t = num / den`` is compared as
``num * dz`` against ``(E - z0) * den``), so with positions on a few fractional bits and
elevations on a few bits (integers, centimetres times a power of two) the test is exact
in float64 and ties are decided as the rule says.

:func:`visibility` is the viewshed: every cell at once, compiled, by a sweep outward from the eye
(:func:`_sweep`).  Distances are Chebyshev cells from the eye: along a segment whose major axis is
the rows its height is ``z0 + sigma * a`` at row distance ``a``, so a column ``q`` can block it only
when ``sigma <= U[q]``, the highest ``(E[q] - z0) / a`` over the points of ``q``'s square
(:func:`_reach`).  The cells are taken line by line (rows beyond the eye on either side, columns
likewise, nearest first), and each cell gets ``H``, an upper bound of ``U`` over every column its
segment touches: the segment meets the line before at ``x``, between the cells there that
bracket ``x``, whose segments (a gap of less than a cell between them at every nearer line) touch
every square it touches nearer the eye; so ``H`` is their ``H`` and the ``U`` of the cells it
touches on those two lines.  A cell is seen when ``H`` lies below its ``sigma`` by a margin far above
rounding; when the far part alone clears it, the few near columns are decided by the exact test;
else the columns that hid the cells it came from are tried, then the exact walk: each cell's
segment strip by strip along its major axis, groups of ``BLOCK`` and ``BIG`` strips skipped when
their highest column lies clearly below it (:func:`_clear`).  Every answer is the exact rule's:
the bounds only decide cells they clear by the margin.  :func:`_viewshed` is the walk alone for
every cell (the tests hold the sweep to it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import MapError
from .sight import SIGHT_LIMIT, blocks, threat_box
from .sight import _visibility as _flat_visibility

__all__ = ["visibility", "box_visibility", "eye_elevation", "check_elevation", "check_target_height",
           "TARGET_HEIGHT", "EYE_HEIGHT", "BLOCK"]

#: a robot's target height above its cell's ground (m), docs/model.md section 6.2
TARGET_HEIGHT = 0.5
#: a threat's eye above its cell's ground (m), unless it gives ``height`` or ``eye_elevation``
EYE_HEIGHT = 2.0
#: strips (and cells across) per block of the walk's skip test
BLOCK = 8
#: strips per block of the walk's coarser skip test (a multiple of BLOCK)
BIG = 64
#: the sweep's longest step back toward the eye (lines)
STRIDE = 1


# ----------------------------------------------------------------------------- the exact test of one column


@njit(cache=True, nogil=True)
def column_blocks(pr, pc, z0, qr, qc, z1, r, c, e):
    """True when the segment ``(pr, pc, z0) -> (qr, qc, z1)`` has a point inside the open square of cell
    ``(r, c)`` at a height at or below ``e`` (``inf``: an obstacle).  Cells whose closed square holds
    ``(pr, pc)`` never block.

    >>> bool(column_blocks(0.0, 0.0, 10.0, 0.0, 4.0, 0.0, 0, 2, 5.0))  # the height is 5 at the middle
    True
    >>> bool(column_blocks(0.0, 0.0, 10.0, 0.0, 4.0, 0.0, 0, 2, 3.75))  # it leaves the square at 3.75
    False
    """
    if not blocks(pr, pc, qr, qc, r, c):
        return False
    if e == np.inf:
        return True
    dz = z1 - z0
    if dz == 0.0:
        return z0 <= e
    # the segment is lowest inside the square where it enters (rising) or leaves it (falling):
    # that parameter t = num / den, the latest entry (or earliest exit) over the two axes
    entry = dz > 0.0
    have = False
    num, den = 0.0, 1.0
    for axis in range(2):
        if axis == 0:
            p, d, lo, hi = pr, qr - pr, r - 0.5, r + 0.5
        else:
            p, d, lo, hi = pc, qc - pc, c - 0.5, c + 0.5
        if d == 0.0:
            continue  # the segment runs inside this slab all along (blocks() said it crosses the square)
        if d > 0.0:
            n = (lo - p) if entry else (hi - p)
            dd = d
        else:
            n = (p - hi) if entry else (p - lo)
            dd = -d
        if not have:
            num, den, have = n, dd, True
        elif (n * den > num * dd) if entry else (n * den < num * dd):
            num, den = n, dd
    # z(t) = z0 + t dz < e  <=>  num dz < (e - z0) den  (den > 0)
    return num * dz < (e - z0) * den


@njit(cache=True, nogil=True, inline="always")
def _span(ks, ke, lo, hi, a0, inv, b0, db, z0, dz, n_b):
    """Strips ``ks..ke`` of the walk: ``(any, lowest height, first and last cell across that it may cross)``.

    Bounds only (``inv`` is ``1 / da``, a rounding off the quotient): the skip tests keep a margin,
    the cells across one more on each side, and every cell that may block is decided exactly.
    """
    s0, s1 = max(ks - 0.5, lo), min(ke + 0.5, hi)
    if s0 > s1:
        return False, 0.0, 0, -1
    f0, f1 = (s0 - a0) * inv, (s1 - a0) * inv
    zl = min(z0 + f0 * dz, z0 + f1 * dz)
    m0, m1 = b0 + f0 * db, b0 + f1 * db
    j0 = max(0, int(math.floor(min(m0, m1) + 0.5)) - 1)
    j1 = min(n_b - 1, int(math.floor(max(m0, m1) + 0.5)) + 1)
    return True, zl, j0, j1


@njit(cache=True, nogil=True, inline="always")
def _highest(bmax, g, jb0, jb1, rows_major):
    mx = -np.inf
    for jb in range(jb0, jb1 + 1):
        v = bmax[g, jb] if rows_major else bmax[jb, g]
        if v > mx:
            mx = v
    return mx


@njit(cache=True, nogil=True, inline="always")
def _strip_blocker(k, lo, hi, a0, inv, b0, db, z0, dz, n_b, rows_major, pr, pc, qr, qc, z1, tr, tc, elev, tol):
    """The cell of strip ``k`` (along the walk's major axis) whose column blocks the segment, as ``r * W + c``, or -1.

    The cells across that the strip's stretch may cross: those whose open interval meets its minor
    extent widened by ``eps``, far above the rounding of the extent (the exact test decides each).
    """
    s0, s1 = max(k - 0.5, lo), min(k + 0.5, hi)
    if s0 > s1:
        return -1
    f0, f1 = (s0 - a0) * inv, (s1 - a0) * inv
    zs = min(z0 + f0 * dz, z0 + f1 * dz)
    m0, m1 = b0 + f0 * db, b0 + f1 * db
    eps = 1e-9 * (1.0 + abs(b0) + abs(db))
    j0 = max(0, int(math.floor(min(m0, m1) + 0.5 - eps)))
    j1 = min(n_b - 1, int(math.floor(max(m0, m1) + 0.5 + eps)))
    for j in range(j0, j1 + 1):
        r, c = (k, j) if rows_major else (j, k)
        if r == tr and c == tc:
            continue
        e = elev[r, c]
        if e < zs - tol:
            continue
        if column_blocks(pr, pc, z0, qr, qc, z1, r, c, e):
            return r * elev.shape[1] + c
    return -1


@njit(cache=True, nogil=True)
def _clear(pr, pc, z0, qr, qc, z1, tr, tc, elev, big, small, bb, bs, hint, skip):
    """The cell whose column blocks the segment to cell ``(tr, tc)``'s centre ``(qr, qc)`` (at ``z1``), as
    ``r * W + c``, or -1 when none does.

    ``big`` and ``small`` are the highest columns of blocks of ``bb`` and ``bs`` cells (``bb`` a multiple
    of ``bs``): a stretch of the walk is skipped when they lie clearly below it.  ``hint`` (a cell, or -1)
    is where a neighbouring segment was blocked: its strip and the two beside it are tried first (only
    a cell that blocks is ever reported, so the hint changes the time, never the answer).  ``skip[G]``
    says that group ``G`` of ``bb`` strips was cleared for a whole bundle of segments (:func:`_bundle_skips`).
    """
    h, w = elev.shape
    dr, dc = qr - pr, qc - pc
    if dr == 0.0 and dc == 0.0:
        return -1
    dz = z1 - z0
    tol = 1e-7 * (1.0 + abs(z0) + abs(z1))
    rows_major = abs(dr) >= abs(dc)
    if rows_major:
        a0, a1, b0, da, db, n_a, n_b = pr, qr, pc, dr, dc, h, w
    else:
        a0, a1, b0, da, db, n_a, n_b = pc, qc, pr, dc, dr, w, h
    lo, hi = min(a0, a1), max(a0, a1)
    k0 = max(0, int(math.floor(lo + 0.5)))
    k1 = min(n_a - 1, int(math.floor(hi + 0.5)))
    if k0 > k1:
        return -1
    inv = 1.0 / da
    if hint >= 0:
        kh = hint // w if rows_major else hint % w
        for k in range(max(k0, kh - 1), min(k1, kh + 1) + 1):
            q = _strip_blocker(k, lo, hi, a0, inv, b0, db, z0, dz, n_b, rows_major, pr, pc, qr, qc, z1, tr, tc,
                               elev, tol)
            if q >= 0:
                return q
    for G in range(k0 // bb, k1 // bb + 1):
        if skip[G]:
            continue
        Ks, Ke = max(k0, G * bb), min(k1, G * bb + bb - 1)
        ok, zl, j0, j1 = _span(Ks, Ke, lo, hi, a0, inv, b0, db, z0, dz, n_b)
        if not ok or _highest(big, G, j0 // bb, j1 // bb, rows_major) < zl - tol:
            continue  # every column this stretch can cross lies clearly below it
        for g in range(Ks // bs, Ke // bs + 1):
            ks, ke = max(Ks, g * bs), min(Ke, g * bs + bs - 1)
            ok, zl, j0, j1 = _span(ks, ke, lo, hi, a0, inv, b0, db, z0, dz, n_b)
            if not ok or _highest(small, g, j0 // bs, j1 // bs, rows_major) < zl - tol:
                continue
            for k in range(ks, ke + 1):
                q = _strip_blocker(k, lo, hi, a0, inv, b0, db, z0, dz, n_b, rows_major, pr, pc, qr, qc, z1, tr,
                                   tc, elev, tol)
                if q >= 0:
                    return q
    return -1


@njit(cache=True, nogil=True)
def _block_max(elev, bs):
    h, w = elev.shape
    out = np.full(((h + bs - 1) // bs, (w + bs - 1) // bs), -np.inf)
    for r in range(h):
        for c in range(w):
            v = elev[r, c]
            if v > out[r // bs, c // bs]:
                out[r // bs, c // bs] = v
    return out


@njit(cache=True, nogil=True)
def _bundle_skips(pr, pc, z0, R0, R1, C0, C1, zmin, zmax, big, bb, n_groups, skip):
    """Which groups of ``bb`` strips every segment from the eye to the targets ``[R0, R1] x [C0, C1]`` clears.

    The targets' heights lie in ``[zmin, zmax]``.  Only when the eye sees the whole block along one
    major axis, one way (``rows_major`` and the direction alike for every target), and only for the
    groups that lie wholly between the eye and the block: there every segment's stretch is the same
    interval ``[s0, s1]`` of the major axis, its parameter ``t`` lies in ``[|s0 - a0| / far,
    |s1 - a0| / near]`` and its height and minor coordinate are bilinear in ``t`` and the target's
    height or minor coordinate, so their extremes are at the corners.  Returns False when no group
    can be skipped this way.
    """
    skip[:] = False
    # the block in one closed cone of the eye: rows major (|dr| >= |dc|) or columns major (|dc| > |dr|)
    rows = True
    cols = True
    sign_r = 0
    sign_c = 0
    for qr in (float(R0), float(R1)):
        for qc in (float(C0), float(C1)):
            dr, dc = qr - pr, qc - pc
            if not abs(dr) >= abs(dc):
                rows = False
            if not abs(dc) > abs(dr):
                cols = False
            sr = 1 if dr > 0 else (-1 if dr < 0 else 0)
            sc = 1 if dc > 0 else (-1 if dc < 0 else 0)
            if sign_r == 0:
                sign_r = sr
            elif sr != sign_r:
                rows = False
            if sign_c == 0:
                sign_c = sc
            elif sc != sign_c:
                cols = False
    if rows and sign_r != 0:
        a0, b0, A0, A1, B0, B1, sign = pr, pc, float(R0), float(R1), float(C0), float(C1), sign_r
    elif cols and sign_c != 0:
        a0, b0, A0, A1, B0, B1, sign = pc, pr, float(C0), float(C1), float(R0), float(R1), sign_c
    else:
        return False
    near, far = (A0 - a0, A1 - a0) if sign > 0 else (a0 - A1, a0 - A0)
    if not near > 1.0:
        return False
    nb_b = big.shape[1] if rows else big.shape[0]
    tol = 1e-7 * (1.0 + abs(z0) + abs(zmax))
    any_skip = False
    for G in range(n_groups):
        s0, s1 = G * bb - 0.5, G * bb + bb - 0.5
        if sign > 0:
            if not (s1 <= A0 - 0.5 and s1 > a0):
                continue
            d0, d1 = max(s0, a0) - a0, s1 - a0
        else:
            if not (s0 >= A1 + 0.5 and s0 < a0):
                continue
            d0, d1 = a0 - min(s1, a0), a0 - s0
        t0, t1 = d0 / far, d1 / near
        zl = min(min(z0 + t0 * (zmin - z0), z0 + t0 * (zmax - z0)), min(z0 + t1 * (zmin - z0), z0 + t1 * (zmax - z0)))
        m_lo = min(min(b0 + t0 * (B0 - b0), b0 + t0 * (B1 - b0)), min(b0 + t1 * (B0 - b0), b0 + t1 * (B1 - b0)))
        m_hi = max(max(b0 + t0 * (B0 - b0), b0 + t0 * (B1 - b0)), max(b0 + t1 * (B0 - b0), b0 + t1 * (B1 - b0)))
        j0 = max(0, int(math.floor(m_lo + 0.5)) - 1)
        j1 = min(nb_b * bb - 1, int(math.floor(m_hi + 0.5)) + 1)
        if j0 > j1:
            skip[G] = True
            any_skip = True
            continue
        mx = _highest(big, G, j0 // bb, min(j1 // bb, nb_b - 1), rows)
        if mx < zl - tol:
            skip[G] = True
            any_skip = True
    return any_skip


@njit(cache=True, nogil=True)
def _viewshed(pr, pc, z0, target_height, r0, c0, elev, ground, big, small, bb, bs, out):
    h, w = elev.shape
    nr, nc = out.shape
    above = np.full(nc, -1, np.int64)  # the blocker of the cell above, per column: a hint
    n_groups = (max(h, w) + bb - 1) // bb
    skip = np.zeros(n_groups, np.bool_)
    none = np.zeros(n_groups, np.bool_)
    tb = bs  # targets per bundle, each way
    for bi in range(0, nr, tb):
        for bj in range(0, nc, tb):
            i1, j1 = min(nr, bi + tb), min(nc, bj + tb)
            zmin, zmax = np.inf, -np.inf
            for i in range(bi, i1):
                for j in range(bj, j1):
                    v = ground[r0 + i, c0 + j] + target_height
                    zmin = min(zmin, v)
                    zmax = max(zmax, v)
            bundled = _bundle_skips(pr, pc, z0, r0 + bi, r0 + i1 - 1, c0 + bj, c0 + j1 - 1, zmin, zmax, big, bb,
                                    n_groups, skip)
            groups = skip if bundled else none
            for i in range(bi, i1):
                left = -1
                for j in range(bj, j1):
                    r, c = r0 + i, c0 + j
                    if elev[r, c] == np.inf:
                        out[i, j] = False
                        continue
                    q = _clear(pr, pc, z0, float(r), float(c), ground[r, c] + target_height, r, c, elev, big, small,
                               bb, bs, left if left >= 0 else above[j], groups)
                    out[i, j] = q < 0
                    above[j] = q
                    left = q


# ----------------------------------------------------------------------------- the sweep


@njit(cache=True, nogil=True)
def _reach(pr, pc, elev, z0, R0, R1, C0, C1):
    """Per cell of the window ``[R0, R1) x [C0, C1)``: the highest slope (metres per cell of Chebyshev distance
    from the eye) at which any segment from the eye meets its column (``-inf``: a cell holding the eye)."""
    U = np.empty((R1 - R0, C1 - C0))
    for r in range(R0, R1):
        gr = abs(r - pr) - 0.5
        for c in range(C0, C1):
            gc = abs(c - pc) - 0.5
            g = max(gr, gc)
            e = elev[r, c]
            if g <= 0.0:
                U[r - R0, c - C0] = -np.inf
            elif e > z0:
                U[r - R0, c - C0] = (e - z0) / g
            else:
                U[r - R0, c - C0] = (e - z0) / (g + 1.0)
    return U


@njit(cache=True, nogil=True, inline="always")
def _at(A, rows_major, k, j, R0, C0):
    return A[k - R0, j - C0] if rows_major else A[j - R0, k - C0]


@njit(cache=True, nogil=True)
def _scan(U, rows_major, a0, b0, da, db, ka, kb, k_t, j_t, na0, na1, nb0, nb1, R0, C0):
    """The highest ``U`` of the cells (other than the target ``(k_t, j_t)``) whose closed square the segment's
    stretch over the strips ``ka..kb`` may touch (widened by a margin far above rounding)."""
    mx = -np.inf
    lo, hi = min(a0, a0 + da), max(a0, a0 + da)
    eps = 1e-9 * (1.0 + abs(b0) + abs(db))
    for k in range(max(ka, na0), min(kb, na1 - 1) + 1):
        s0, s1 = max(k - 0.5, lo), min(k + 0.5, hi)
        if s0 > s1:
            continue
        m0 = b0 + (s0 - a0) / da * db
        m1 = b0 + (s1 - a0) / da * db
        j0 = max(nb0, int(math.ceil(min(m0, m1) - 0.5 - eps)))
        j1 = min(nb1 - 1, int(math.floor(max(m0, m1) + 0.5 + eps)))
        for j in range(j0, j1 + 1):
            if k == k_t and j == j_t:
                continue
            v = _at(U, rows_major, k, j, R0, C0)
            if v > mx:
                mx = v
    return mx


@njit(cache=True, nogil=True)
def _sweep(pr, pc, z0, target_height, elev, ground, big, small, bb, bs, R0, R1, C0, C1, out_r0, out_c0, out):
    """The viewshed over the window ``[R0, R1) x [C0, C1)`` (every segment from the eye to a cell of ``out``,
    whose top-left cell is ``(out_r0, out_c0)``, lies in it), by the module's sweep."""
    U = _reach(pr, pc, elev, z0, R0, R1, C0, C1)
    H = np.full((R1 - R0, C1 - C0), np.inf)  # an upper bound of U over the cells the segment to a cell touches
    blk = np.full((R1 - R0, C1 - C0), -1, np.int64)  # the cell whose column hid it, or -1
    h, w = elev.shape
    none = np.zeros((max(h, w) + bb - 1) // bb, np.bool_)
    done = np.zeros(out.shape, np.bool_)
    gs0, gs1 = np.empty(STRIDE + 1), np.empty(STRIDE + 1)
    nlo, nhi = np.zeros(STRIDE + 1, np.int64), np.full(STRIDE + 1, -1, np.int64)
    # four sides: rows beyond the eye downward / upward, columns rightward / leftward
    first = np.empty(4, np.int64)
    sgn = np.array([1, -1, 1, -1], np.int64)
    frac = np.empty(4)
    first[0] = int(math.floor(pr)) + 1
    first[1] = int(math.ceil(pr)) - 1
    first[2] = int(math.floor(pc)) + 1
    first[3] = int(math.ceil(pc)) - 1
    frac[0], frac[1], frac[2], frac[3] = first[0] - pr, pr - first[1], first[2] - pc, pc - first[3]
    lo_l = np.zeros(4, np.int64)
    hi_l = np.zeros(4, np.int64)
    L_lo, L_hi = 1 << 62, -1
    for s in range(4):
        n0, n1 = (R0, R1) if s < 2 else (C0, C1)
        if sgn[s] > 0:
            a, b = max(1, n0 - first[s] + 1), n1 - 1 - first[s] + 1
        else:
            a, b = max(1, first[s] - (n1 - 1) + 1), first[s] - n0 + 1
        lo_l[s], hi_l[s] = a, b
        if a <= b:
            L_lo, L_hi = min(L_lo, a), max(L_hi, b)
    # within a layer, the sides nearer the eye first; on a tie the columns' (a diagonal cell's neighbours
    # that bracket its segment may lie on them, at the same distance)
    order = np.argsort(np.array([2.0 * frac[0] + 1.0, 2.0 * frac[1] + 1.0, 2.0 * frac[2], 2.0 * frac[3]]),
                       kind="mergesort")
    # the eye's own cell centre, when the eye stands on one: seen (a segment of no length)
    if pr == math.floor(pr) and pc == math.floor(pc):
        r, c = int(pr), int(pc)
        if R0 <= r < R1 and C0 <= c < C1:
            if 0 <= r - out_r0 < out.shape[0] and 0 <= c - out_c0 < out.shape[1]:
                out[r - out_r0, c - out_c0] = elev[r, c] != np.inf
                done[r - out_r0, c - out_c0] = True
            H[r - R0, c - C0] = -np.inf
    for L in range(L_lo, L_hi + 1):
        for oi in range(4):
            s = order[oi]
            if not lo_l[s] <= L <= hi_l[s]:
                continue
            rows_major = s < 2
            k = first[s] + (L - 1) * sgn[s]
            a0, b0 = (pr, pc) if rows_major else (pc, pr)
            na0, na1, nb0, nb1 = (R0, R1, C0, C1) if rows_major else (C0, C1, R0, R1)
            da = k - a0
            ad = abs(da)
            inv_ad = 1.0 / ad
            if rows_major:
                j_lo, j_hi = int(math.ceil(b0 - ad)), int(math.floor(b0 + ad))
            else:
                j_lo, j_hi = int(math.floor(b0 - ad)) + 1, int(math.ceil(b0 + ad)) - 1
            j_lo, j_hi = max(j_lo, nb0), min(j_hi, nb1 - 1)
            ell = L - lo_l[s] + 1
            if ell == 1:
                step = 0
            else:
                step = ell & -ell
                if step == ell:
                    step = ell // 2
                step = min(step, STRIDE)
            kp = k - step * sgn[s]
            lo, hi = min(a0, float(k)), max(a0, float(k))
            # per line: where the segments cross the line kp and their stretches over the strips kp..k
            fp = (kp - a0) / da
            for t in range(step + 1):
                kk = kp + t * sgn[s]
                gs0[t] = (max(kk - 0.5, lo) - a0) / da
                gs1[t] = (min(kk + 0.5, hi) - a0) / da
            for j in range(j_lo, j_hi + 1):
                r, c = (k, j) if rows_major else (j, k)
                db = j - b0
                hb = -np.inf
                have = False
                ja, jb = 0, -1
                hfar = -np.inf
                eps = 1e-9 * (1.0 + abs(b0) + abs(db))
                if step == 0:
                    ka, kb = (int(math.floor(a0 + 0.5)), k) if sgn[s] > 0 else (k, int(math.ceil(a0 - 0.5)))
                    hb = _scan(U, rows_major, a0, b0, da, db, ka, kb, k, j, na0, na1, nb0, nb1, R0, C0)
                else:
                    x = b0 + db * fp
                    ja, jb = int(math.floor(x - eps)), int(math.floor(x + eps)) + 1
                    if ja < nb0 or jb > nb1 - 1:
                        hb = np.inf
                    else:
                        have = True
                        for jj in range(ja, jb + 1):
                            hfar = max(hfar, _at(H, rows_major, kp, jj, R0, C0))
                            hb = max(hb, _at(U, rows_major, kp, jj, R0, C0))
                        if hfar < np.inf:
                            for t in range(step + 1):
                                kk = kp + t * sgn[s]
                                m0, m1 = b0 + gs0[t] * db, b0 + gs1[t] * db
                                n0 = max(nb0, int(math.ceil(min(m0, m1) - 0.5 - eps)))
                                n1 = min(nb1 - 1, int(math.floor(max(m0, m1) + 0.5 + eps)))
                                nlo[t], nhi[t] = n0, n1
                                for jj in range(n0, n1 + 1):
                                    if kk != k or jj != j:
                                        hb = max(hb, _at(U, rows_major, kk, jj, R0, C0))
                        hb = max(hb, hfar)
                H[r - R0, c - C0] = hb
                i_o, j_o = r - out_r0, c - out_c0
                if not (0 <= i_o < out.shape[0] and 0 <= j_o < out.shape[1]):
                    continue
                done[i_o, j_o] = True
                if elev[r, c] == np.inf:
                    out[i_o, j_o] = False
                    continue
                z1 = ground[r, c] + target_height
                sigma = (z1 - z0) * inv_ad
                if hb == -np.inf:
                    out[i_o, j_o] = True
                    continue
                if hb < np.inf and hb < sigma - 1e-9 * (1.0 + abs(sigma) + abs(hb) + abs(z0) + abs(z1)):
                    out[i_o, j_o] = True  # every column the segment may touch lies clearly below it
                    continue
                q = -1
                hint = -1
                tol = 1e-9 * (1.0 + abs(sigma) + abs(z0) + abs(z1))
                if have and hfar < sigma - tol - 1e-9 * abs(hfar):
                    # the far columns clear it: the near ones (the two lines it crosses last) decide, exactly
                    near = True
                    for t in range(step + 1):
                        kk = kp + t * sgn[s]
                        for jj in range(nlo[t], nhi[t] + 1):
                            if (kk == k and jj == j) or _at(U, rows_major, kk, jj, R0, C0) < sigma - tol:
                                continue
                            rr, cc = (kk, jj) if rows_major else (jj, kk)
                            if column_blocks(pr, pc, z0, float(r), float(c), z1, rr, cc, elev[rr, cc]):
                                q = rr * w + cc
                                near = False
                                break
                        if not near:
                            break
                    out[i_o, j_o] = near
                    blk[r - R0, c - C0] = q
                    continue
                # hidden or too close to call: the columns that hid the cells it came from, then the exact walk
                if have:
                    for jj in range(ja, jb + 1):
                        cand = _at(blk, rows_major, kp, jj, R0, C0)
                        if cand >= 0 and cand != r * w + c:
                            if hint < 0:
                                hint = cand
                            if column_blocks(pr, pc, z0, float(r), float(c), z1, cand // w, cand % w,
                                             elev[cand // w, cand % w]):
                                q = cand
                                break
                if q < 0:
                    q = _clear(pr, pc, z0, float(r), float(c), z1, r, c, elev, big, small, bb, bs, hint, none)
                out[i_o, j_o] = q < 0
                blk[r - R0, c - C0] = q
    # a cell no side took (a rounding of a position off the few-bit grid): the exact walk
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            if not done[i, j]:
                r, c = out_r0 + i, out_c0 + j
                out[i, j] = elev[r, c] != np.inf and _clear(pr, pc, z0, float(r), float(c), ground[r, c] + target_height,
                                                           r, c, elev, big, small, bb, bs, -1, none) < 0


# ----------------------------------------------------------------------------- checks


def check_elevation(elevation, shape=None, name: str = "elevation") -> np.ndarray:
    """``elevation`` as a read-only float64 ``(H, W)`` array; NaN, infinities or another shape are a MapError."""
    try:
        e = np.array(elevation, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MapError(f"{name} is not a numeric grid ({exc})") from None
    if e.ndim != 2 or e.size == 0:
        raise MapError(f"{name} must be a non-empty 2-D grid of metres, got shape {e.shape}")
    if shape is not None and e.shape != tuple(shape):
        raise MapError(f"{name} has shape {e.shape}, the map has {tuple(shape)}; they must agree")
    bad = ~np.isfinite(e)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise MapError(f"{name}[{r}, {c}] is {e[r, c]}; every elevation must be a finite number of metres "
                       "(mark cells without ground as obstacles)")
    e.setflags(write=False)
    return e


def check_target_height(v, label: str = "target_height") -> float:
    """A target height: a finite number >= 0 (metres)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise MapError(f"{label} must be a finite number of metres >= 0, got {v!r}")
    if v < 0:
        raise MapError(f"{label} must be >= 0 (metres above the cell's ground), got {v!r}")
    return float(v) + 0.0


def _eye_cells(position, shape):
    """The cells of the map whose closed square holds ``position``: ``(r0, r1, c0, c1)``, empty when off the map."""
    h, w = shape
    pr, pc = position
    r0, r1 = max(0, math.ceil(pr - 0.5)), min(h - 1, math.floor(pr + 0.5))
    c0, c1 = max(0, math.ceil(pc - 0.5)), min(w - 1, math.floor(pc + 0.5))
    return r0, r1, c0, c1


def eye_elevation(threat, elevation) -> float:
    """The absolute height of ``threat``'s eye over ``elevation``: its ``eye_elevation``, or ``height`` (default
    :data:`EYE_HEIGHT`) above the highest ground of the cells its position touches.

    A threat off the map (no cell's closed square holds its position) must give ``eye_elevation``.
    """
    if threat.eye_elevation is not None:
        return float(threat.eye_elevation)
    r0, r1, c0, c1 = _eye_cells(threat.position, elevation.shape)
    if r0 > r1 or c0 > c1:
        h, w = elevation.shape
        raise MapError(f"threat at ({threat.position[0]:g}, {threat.position[1]:g}) stands off the {h}x{w} "
                       "elevation map: give its eye_elevation (metres, absolute)")
    height = EYE_HEIGHT if threat.height is None else threat.height
    return float(np.max(elevation[r0:r1 + 1, c0:c1 + 1])) + height


def _check_far(threat, shape) -> tuple[float, float]:
    h, w = shape
    pr, pc = (float(x) for x in threat.position)
    if not (-SIGHT_LIMIT <= pr <= h + SIGHT_LIMIT and -SIGHT_LIMIT <= pc <= w + SIGHT_LIMIT):
        raise MapError(f"threat at ({pr:g}, {pc:g}) with line of sight: it stands more than {SIGHT_LIMIT} cells "
                       f"from the {h}x{w} map, too far for the exact sight test; place it nearer, or drop its "
                       "line of sight")
    return pr, pc


def _columns(elevation, obstacles) -> np.ndarray:
    cols = np.array(elevation, dtype=np.float64)
    if obstacles is not None:
        cols[np.asarray(obstacles, dtype=bool)] = np.inf
    return cols


def box_visibility(threat, obstacles, elevation, target_height, shape, box=None):
    """Which cells of ``threat``'s box (:func:`.sight.threat_box`) its eye sees over ``elevation``: ``(box, mask)``.

    What the harm of a line-of-sight threat reads when the map has an elevation (the
    counterpart of :func:`.sight.visibility`); ``box`` defaults to the threat's range box.
    """
    pr, pc = _check_far(threat, shape)
    z0 = eye_elevation(threat, elevation)
    if box is None:
        box = threat_box(threat, shape)
    r0, r1, c0, c1 = box
    out = np.ones((r1 - r0, c1 - c0), dtype=np.bool_)
    if out.size:
        cols = _columns(elevation, obstacles)
        h, w = shape
        # every segment from the eye to a cell of the box lies in the box and the eye's cells, widened by one
        R0 = max(0, min(r0, math.floor(pr) - 1))
        R1 = min(h, max(r1, math.ceil(pr) + 2))
        C0 = max(0, min(c0, math.floor(pc) - 1))
        C1 = min(w, max(c1, math.ceil(pc) + 2))
        _sweep(pr, pc, z0, float(target_height), cols, np.ascontiguousarray(elevation, np.float64),
               _block_max(cols, BIG), _block_max(cols, BLOCK), BIG, BLOCK, R0, R1, C0, C1, r0, c0, out)
    return box, out


def visibility(elevation, threat, target_height: float = TARGET_HEIGHT, obstacles=None) -> np.ndarray:
    """The viewshed: the ``(H, W)`` boolean array of the cell centres ``threat``'s eye sees (obstacle cells False).

    Every cell of the map, whatever the threat's range (its range bounds its harm, not its
    sight).  ``elevation`` is the ``(H, W)`` ground in metres; ``obstacles`` an optional mask
    of columns of infinite height.  The eye is the threat's ``eye_elevation``, or its
    ``height`` (default 2 m) above its cell's ground; each cell is seen at ``target_height``
    above its own ground (docs/model.md section 6.2).  ``elevation=None`` is section 5.1's
    line of sight past the obstacles alone (``obstacles`` then gives the shape).

    Examples
    --------
    >>> import numpy as np
    >>> from sraf.model.maps import Threat
    >>> ground = np.zeros((1, 5)); ground[0, 2] = 3.0           # a wall of 3 m between the eye and the far end
    >>> visibility(ground, Threat((0, 0), 10.0)).astype(int).tolist()
    [[1, 1, 1, 0, 0]]
    >>> visibility(ground, Threat((0, 0), 10.0, height=10.0)).astype(int).tolist()
    [[1, 1, 1, 0, 1]]
    """
    from .maps import Threat  # maps imports this module

    if not isinstance(threat, Threat):
        raise MapError(f"threat must be a Threat, got {threat!r}")
    th = check_target_height(target_height)
    if elevation is None:
        if obstacles is None:
            raise MapError("visibility needs an elevation grid, or obstacles (then section 5.1's line of sight)")
        obs = np.asarray(obstacles, dtype=bool)
        pr, pc = _check_far(threat, obs.shape)
        out = np.ones(obs.shape, dtype=np.bool_)
        if obs.any():
            _flat_visibility(pr, pc, 0, 0, np.ascontiguousarray(obs), out)
        return out & ~obs
    e = check_elevation(elevation)
    obs = None
    if obstacles is not None:
        obs = np.asarray(obstacles, dtype=bool)
        if obs.shape != e.shape:
            raise MapError(f"obstacles have shape {obs.shape}, the elevation {e.shape}; they must agree")
    _, seen = box_visibility(threat, obs, e, th, e.shape, box=(0, e.shape[0], 0, e.shape[1]))
    return seen

