"""The tie rule: when two path values are "equally safe", in every search, the front and ``pmm``'s threshold.

The same cells summed in another order (robots in another order, the same harms entered in
another order along the path) give values that are equal in exact arithmetic and differ in
their last bits in floating point.  sraf calls two ``-ln`` values ``a <= b`` **tied** when

    ``b - a <= slack(b)``,  ``slack(x) = ULPS * eps * max(1, |x|)``  (``ULPS`` = 64, ``eps`` of float64
    unless the values are float32 weights),

64 ulps of the larger value, and of 1 below 1 (an absolute ``1.4e-14`` for small values).
Bound: reordering a sum of ``n`` non-negative terms changes it by at most ``(n - 1) * eps`` of
its magnitude, and by a few ulps in practice (rounding errors of random sign), so equal sums
of paths of hundreds of steps tie.  Values that differ in exact arithmetic differ by far more
in practice (one cell of another harm level on a 256-level grid: ``1e-3`` and more in ``-ln``);
two that differ by less than the slack are taken as equally safe, which costs at most the slack.

What a tie does, in every search (:mod:`sraf.search._kernel`, :mod:`sraf.search._stencilkernel`,
:mod:`sraf.search._timekernel`):

- the **queue** settles, of the labels whose cost is within ``slack(m)`` of the least one ``m``
  (a *level*, anchored at its least cost), the one of least travel first (then of least cost,
  and over time of fewest steps): equally safe paths are ranked by the robots' travel;
- a node's label is **replaced** by one of less cost beyond the slack, or by a tied one of less
  travel (then of fewer steps, then less cost).

The returned path is optimal in cost to within the slack of each tie it decided (a tie decided
costs at most ``slack``; they do not compound in practice, since a level holds values equal in
exact arithmetic, a few ulps apart), and among those paths it travels least.  The same rule
makes ``pmm``'s second pass keep to the bottleneck (:func:`threshold`) and a front point an
improvement (:func:`improves`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["ULPS", "EPS", "slack", "tied", "improves", "threshold"]

#: ulps of the larger value by which two tied values may differ
ULPS = 64
#: float64's machine epsilon
EPS = float(np.finfo(np.float64).eps)
#: the slack per unit of magnitude, for the compiled searches (float64)
_REL = ULPS * EPS


def slack(x: float, dtype=np.float64) -> float:
    """The largest difference to ``x`` that still ties with it (``0`` for an infinite ``x``)."""
    if not math.isfinite(x):
        return 0.0
    return ULPS * float(np.finfo(dtype).eps) * max(1.0, abs(float(x)))


def tied(a: float, b: float, dtype=np.float64) -> bool:
    """``a`` and ``b`` are equally safe: they differ by at most the slack of the larger."""
    if a == b:
        return True
    return abs(a - b) <= slack(max(a, b), dtype)


def improves(new: float, best: float, dtype=np.float64) -> bool:
    """``new`` is less than ``best`` beyond the slack (a strict improvement, not a tie)."""
    return new < best and not tied(new, best, dtype)


def threshold(bottleneck: float, dtype=np.float64) -> float:
    """``pmm``'s second pass: the largest weight that keeps to ``bottleneck`` (tied with it)."""
    return bottleneck + slack(bottleneck, dtype)


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def level_top(m):
    """The largest cost of the level whose least cost is ``m`` (finite ``m >= 0``): ``m + slack(m)``."""
    return m + _REL * (m if m > 1.0 else 1.0)


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def k_tied(a, b):
    """:func:`tied` in compiled code (float64, finite or not)."""
    if a == b:
        return True
    hi = a if a > b else b
    return hi < np.inf and abs(a - b) <= _REL * (hi if hi > 1.0 else 1.0)
