"""Figures of experiments: the paper's Figs. 5-7 (``sraf reproduce``) and a sweep's summary chart.

Like :mod:`sraf.plot.plans`, headless (Agg) and free of pyplot state; maps are
drawn by :func:`sraf.plot.plans.plot_plans` in its harm colours.  PNGs carry no
software metadata, so the same inputs give the same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .plans import plot_plans, save_figure

__all__ = ["MODEL_COLORS", "save_paths_figure", "save_model_bars", "save_sweep_figure"]

#: A model's colour in every experiment figure: red = discrete, blue = continuous, as in the paper's Fig. 7.
MODEL_COLORS = {"discrete": "#d62728", "continuous": "#1f77b4"}
OTHER_COLOR = "#7f7f7f"


def _new_figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_paths_figure(path, tmap, plans, titles) -> Figure:
    """Figs. 5-6: the same map with each plan (e.g. one per model) side by side, written to ``path``."""
    plans = list(plans)
    return plot_plans(plans, tmap, path, titles=list(titles), ncols=len(plans))


def save_model_bars(path, groups, panels, *, title: str) -> Figure:
    """Fig. 7: one panel per measure, a bar per group and model, the group's p-value above its bars.

    ``panels`` is a list of ``(means, p_values, ylabel)`` with ``means[model][group]``;
    each panel has its own scale.  An infinite mean (a robot on a cell of
    survivability 0) is drawn as a full-height bar.
    """
    panels = list(panels)
    fig = _new_figure((4.2 * len(panels) + 0.6, 4.2))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    x = np.arange(len(groups))
    for ax, (means, p_values, ylabel) in zip(axes, panels):
        width = 0.76 / len(means)
        finite = [v for vals in means.values() for v in vals if math.isfinite(v)]
        top = max(finite + [0.0]) or 0.05
        clipped = {m: [min(v, top * 1.15) for v in vals] for m, vals in means.items()}
        for n, (m, vals) in enumerate(clipped.items()):
            ax.bar(x + (n - (len(means) - 1) / 2) * width, vals, width, color=MODEL_COLORS.get(m, OTHER_COLOR),
                   label=f"{m} model")
        for xi, p, *heights in zip(x, p_values, *clipped.values()):
            label = "p n/a" if p is None else f"p = {p:.2g}"
            ax.text(xi, max(heights) + 0.03 * top, label, ha="center", va="bottom", fontsize="small")
        ax.set_ylim(0, top * 1.35)
        ax.set_xticks(x, [str(g).replace("Environment ", "Env. ") for g in groups])
        ax.set_ylabel(ylabel)
        ax.legend(loc="upper center", ncol=len(means), fontsize="small", frameon=False)
    fig.suptitle(title, fontsize="medium")
    save_figure(fig, Path(path), dpi=100)
    return fig


def save_sweep_figure(path, rows, title: str) -> Figure:
    """A sweep's summary: mean ln team survival and mean metric per group of runs, coloured by model.

    ``rows`` are the groups of :func:`sraf.experiments.report.summarise`.
    """
    labels = [f"{r['formation']} r{r['rotation_step']}\n{r['model'][:4]} {r['team']}/{r['path']}" for r in rows]
    # Survival spans orders of magnitude between settings: the mean log (geometric mean) compares them.
    panels = [("mean_log_team_survival", "mean ln(team survival)\n(higher is better)"),
              ("mean_metric", "mean sampled exposure\n(lower is better)")]
    panels = [p for p in panels if any(r[p[0]] is not None for r in rows)] or panels[:1]
    fig = _new_figure((max(6.0, 0.9 * len(rows) + 2), 3.2 * len(panels)))
    axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    x = np.arange(len(rows))
    for ax, (fld, ylabel) in zip(axes, panels):
        vals = [np.nan if r[fld] is None or not math.isfinite(r[fld]) else r[fld] for r in rows]
        ax.bar(x, vals, color=[MODEL_COLORS.get(r["model"], OTHER_COLOR) for r in rows])
        ax.set_ylabel(ylabel, fontsize=8)
        ax.set_xticks(x, labels, fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_title(title)
    models = list(dict.fromkeys(r["model"] for r in rows))
    axes[0].legend(handles=[Patch(color=MODEL_COLORS.get(m, OTHER_COLOR), label=m) for m in models], fontsize=7,
                   loc="best")
    save_figure(fig, Path(path), dpi=110)
    return fig
