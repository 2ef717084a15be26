"""Pictures of the survival / arrival-time front (:func:`sraf.front`): survival against steps, each point labelled."""

from __future__ import annotations

from pathlib import Path

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..numbers import fmt_prob
from ..results import Front
from .plans import check_figure_path, save_figure

__all__ = ["front_figure", "save_front_figure"]

matplotlib.use("Agg", force=False)


def front_figure(front: Front, *, title: str | None = None) -> Figure:
    """A figure of the front: each point's objective against its arrival step, labelled with both.

    The points are joined as a staircase (arriving later than a point's step, no
    plan is worse than that point's), on a linear survival axis from 0 to 1.
    """
    fig = Figure(figsize=(6.4, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    steps = [p.steps for p in front]
    objs = [p.objective for p in front]
    ax.step(steps + [front.horizon], objs + objs[-1:], where="post", color="0.6", lw=1, zorder=1)
    ax.plot(steps, objs, "o", color="tab:blue", zorder=2)
    for p in front:  # slanted one-line labels: points a step apart with close values stay readable
        value = f"{p.objective:.3g}" if p.objective > 0 else fmt_prob(p.objective, p.log_objective)
        ax.annotate(f"{p.steps}: {value}", (p.steps, p.objective), textcoords="offset points",
                    xytext=(3, 5), fontsize=8, rotation=40, rotation_mode="anchor")
    ax.set_xlabel("arrival within (steps)")
    ax.set_ylabel("objective (survival)")
    ax.set_ylim(0.0, 1.15)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    s = front.settings
    ax.set_title(title or f"survival / arrival-time front: {front.map_info.get('map', 'map')}, {s.formation.name}, "
                          f"{s.team} {s.model}", fontsize=9)
    fig.tight_layout()
    return fig


def save_front_figure(front: Front, path, *, dpi: int = 100, **kwargs) -> Figure:
    """Write :func:`front_figure` to ``path`` (.png, .svg or .pdf), atomically, and return it."""
    path: Path = check_figure_path(path)
    fig = front_figure(front, **kwargs)
    save_figure(fig, path, dpi)
    return fig
