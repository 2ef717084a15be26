"""How numbers leave sraf: JSON-safe floats, and probabilities too small to print as decimals.

>>> json_float(float("-inf")), json_float(0.5)
('-inf', 0.5)
>>> fmt_prob(0.0, -1234.5), fmt_prob(0.25, -1.386)
('exp(-1234)', '0.25')
"""

from __future__ import annotations

import math

__all__ = ["json_float", "fmt_prob"]


def json_float(x):
    """A float as strict JSON can hold it: infinities as ``"inf"``/``"-inf"``, NaN as ``None``; other values unchanged."""
    if not isinstance(x, float) or math.isfinite(x):
        return x
    return None if math.isnan(x) else ("-inf" if x < 0 else "inf")


def fmt_prob(p: float, log_p=None) -> str:
    """A probability for people: ``exp(ln p)`` where it underflows to 0.0 but its log is finite."""
    if p == 0.0 and isinstance(log_p, float) and math.isfinite(log_p):
        return f"exp({log_p:.4g})"
    return f"{p:.6g}"
