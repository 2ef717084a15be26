"""What Jupyter shows for a result: renderers registered by :mod:`sraf.plot`, looked up by the results.

The results (:class:`~sraf.search.planner.PlanResult`, :class:`~sraf.search.timed.Front`, a
comparison) live in the search layer, which never imports plotting, not even lazily; their
``_repr_png_`` / ``_repr_html_`` ask this registry, which :mod:`sraf.plot.notebook` fills when
``sraf`` is imported (registering imports no matplotlib: each renderer imports its figure code
when a notebook first asks).  With nothing registered a result has no picture (``None``).
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["register", "render"]

_RENDERERS: dict[tuple[str, str], Callable] = {}


def register(kind: str, fmt: str, renderer: Callable) -> None:
    """Draw results of ``kind`` (``"plan"``, ``"front"``, ``"ranked"``) in ``fmt`` (``"png"`` bytes, ``"html"``)."""
    _RENDERERS[kind, fmt] = renderer


def render(kind: str, fmt: str, obj):
    """``obj`` drawn by its registered renderer, or ``None`` when there is none."""
    fn = _RENDERERS.get((kind, fmt))
    return None if fn is None else fn(obj)
