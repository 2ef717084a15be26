"""An independent, exact reference for terrain line of sight (docs/model.md section 6.2), in rational arithmetic.

Written from the rule alone, one cell at a time, sharing no code with :mod:`sraf.model.terrain`
or :mod:`sraf.model.sight`: cell ``(r, c)`` is the open square ``(r - 1/2, r + 1/2) x (c - 1/2, c + 1/2)``;
the eye at ``(P, z0)`` sees cell ``c`` iff no point of the segment ``(P, z0) -> (centre of c, E[c] + th)``
lies strictly inside the open square of a cell ``q`` at a height ``<= E[q]`` (obstacles: any height),
for every ``q`` other than ``c`` and the cells whose closed square holds ``P``.

The points of the segment ``S(t) = P + t (Q - P)``, ``t`` in ``[0, 1]``, inside an open square are
an open interval of ``t`` (the intersection of the two open slabs); height ``z(t)`` is linear, so a
point at or below ``E`` exists in it iff ``z`` is below ``E`` somewhere on its closure's ends, or
``z`` is constant and at or below ``E``.
"""

from __future__ import annotations

from fractions import Fraction as F


def _slab(p: F, d: F, lo: F, hi: F):
    """The open interval of ``t`` in ``[0, 1]`` with ``lo < p + t d < hi``, or ``None``."""
    if d == 0:
        return (F(0), F(1)) if lo < p < hi else None
    a, b = (lo - p) / d, (hi - p) / d
    return (min(a, b), max(a, b))


def _interval(pr, pc, qr, qc, r, c):
    """The open ``t``-interval of the segment inside the open square of cell ``(r, c)``, or ``None``."""
    half = F(1, 2)
    ir = _slab(pr, qr - pr, r - half, r + half)
    ic = _slab(pc, qc - pc, c - half, c + half)
    if ir is None or ic is None:
        return None
    t0, t1 = max(ir[0], ic[0], F(0)), min(ir[1], ic[1], F(1))
    return (t0, t1) if t0 < t1 else None


def holds_eye(pr, pc, r, c) -> bool:
    """True when the closed square of cell ``(r, c)`` contains ``(pr, pc)``."""
    half = F(1, 2)
    return abs(F(pr) - r) <= half and abs(F(pc) - c) <= half


def sees(elev, obstacles, pr, pc, z0, tr, tc, target_height) -> bool:
    """True when the eye at ``(pr, pc, z0)`` sees cell ``(tr, tc)`` (``elev``, ``obstacles``: lists of rows)."""
    if obstacles is not None and obstacles[tr][tc]:
        return False
    pr, pc, z0 = F(pr), F(pc), F(z0)
    qr, qc = F(tr), F(tc)
    z1 = F(elev[tr][tc]) + F(target_height)
    for r in range(len(elev)):
        for c in range(len(elev[0])):
            if (r, c) == (tr, tc) or holds_eye(pr, pc, r, c):
                continue
            iv = _interval(pr, pc, qr, qc, r, c)
            if iv is None:
                continue
            if obstacles is not None and obstacles[r][c]:
                return False
            e = F(elev[r][c])
            za, zb = z0 + iv[0] * (z1 - z0), z0 + iv[1] * (z1 - z0)
            if za < e or zb < e or (za == zb and za <= e):
                return False
    return True


def eye(elev, pr, pc, height=None, eye_elevation=None):
    """The eye's absolute height: ``eye_elevation``, or ``height`` (2) above the highest ground its position touches."""
    if eye_elevation is not None:
        return F(eye_elevation)
    touched = [F(elev[r][c]) for r in range(len(elev)) for c in range(len(elev[0])) if holds_eye(pr, pc, r, c)]
    if not touched:
        raise ValueError("off the map: give eye_elevation")
    return max(touched) + F(2 if height is None else height)


def viewshed(elev, obstacles, pr, pc, z0, target_height):
    """Every cell's :func:`sees`, as a list of rows of bools."""
    return [[sees(elev, obstacles, pr, pc, z0, r, c, target_height) for c in range(len(elev[0]))]
            for r in range(len(elev))]
