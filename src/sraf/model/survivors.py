"""How many robots come through: the Poisson binomial of their survivals (docs/model.md section 6.3).

``k_of_n``'s objective, P(at least ``k`` of the ``n`` robots survive) with the robots independent
given the map, from their log survivals; compiled, for the Pareto search's kernels and for Monte
Carlo's prediction alike.  Log space where anything would underflow: ``-inf`` for 0, never NaN.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["log_at_least"]

_NEG_INF = -np.inf


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _lae(x, y):
    """``ln(e^x + e^y)``, ``-inf`` when both are (never NaN)."""
    if x == _NEG_INF:
        return y
    if y == _NEG_INF:
        return x
    if x > y:
        return x + np.log1p(np.exp(y - x))
    return y + np.log1p(np.exp(x - y))


@njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _log1mexp(a):
    """``ln(1 - e^a)`` for ``a <= 0``: ``-inf`` at 0, ``0`` at ``-inf``, stable near both."""
    if a >= 0.0:
        return _NEG_INF
    if a > -0.6931471805599453:
        return np.log(-np.expm1(a))
    return np.log1p(-np.exp(a))


@njit(cache=True, nogil=True, error_model="numpy")
def log_at_least(ls, k, q):
    """``ln P(at least k of the robots survive)`` from their log survivals ``ls`` (Poisson binomial).

    ``q`` is a scratch array of ``len(ls) + 1``.  ``k = n``: the sum of ``ls`` in robot order.
    Linear arithmetic where nothing underflows (every term is positive: no cancellation),
    log space otherwise.
    """
    n = ls.shape[0]
    if k >= n:
        s = 0.0
        for i in range(n):
            s += ls[i]
        return s
    if k <= 0:
        return 0.0
    lo = 0.0
    for i in range(n):
        lo = min(lo, ls[i])
    if lo > -600.0:
        q[0] = 1.0
        for j in range(1, n + 1):
            q[j] = 0.0
        for i in range(n):
            s = np.exp(ls[i])
            f = -np.expm1(ls[i])
            for j in range(i + 1, 0, -1):
                q[j] = q[j] * f + q[j - 1] * s
            q[0] = q[0] * f
        tot = 0.0
        for j in range(k, n + 1):
            tot += q[j]
        if tot > 1e-290:
            return np.log(tot) if tot < 1.0 else 0.0
    q[0] = 0.0
    for j in range(1, n + 1):
        q[j] = _NEG_INF
    for i in range(n):
        a = ls[i]
        b = _log1mexp(a)
        for j in range(i + 1, 0, -1):
            q[j] = _lae(q[j] + b, q[j - 1] + a)
        q[0] = q[0] + b
    tot = _NEG_INF
    for j in range(k, n + 1):
        tot = _lae(tot, q[j])
    return min(tot, 0.0)
