"""Figures of experiments: the paper's Figs. 5-7 (``sraf reproduce``) and a sweep's summary chart, readable at 100 %.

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
from matplotlib.lines import Line2D

from .plans import plot_plans, save_figure

__all__ = ["MODEL_COLORS", "save_paths_figure", "save_model_bars", "save_sweep_figure", "mission_points",
           "save_mission_figure"]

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


def _interval(values) -> tuple[float, float] | None:
    """Mean and the half-width of its 95 % interval (normal approximation, 1.96 standard errors).

    ``None`` without a value; a half-width of 0 from a single value.  A value of
    ``-inf`` (a run with survival 0) makes the mean ``-inf`` and the interval undefined (0).
    """
    vals = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)
    if not len(vals):
        return None
    if not np.isfinite(vals).all():
        return float(np.mean(vals)), 0.0
    half = 1.96 * float(np.std(vals, ddof=1)) / math.sqrt(len(vals)) if len(vals) > 1 else 0.0
    return float(np.mean(vals)), half


def _offsets(n: int, width: float = 0.7) -> np.ndarray:
    return (np.arange(n) - (n - 1) / 2) * (width / max(n, 1))


def _point_panel(ax, x: np.ndarray, series, *, top_label: str = "inf") -> None:
    """Points with error bars; ``series`` = ``(label, color, marker, means, halves)``; infinite means at the edge.

    An infinite mean (a robot on a cell of survivability 0) is drawn as a hollow
    marker on the panel's edge with the word ``inf`` (or ``-inf``), not as a
    bar of made-up height.
    """
    # the scale holds every point with its interval
    finite = [v + sign * h for *_, means, halves in series for v, h in zip(means, halves)
              if v is not None and math.isfinite(v) for sign in (-1, 1)]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    span = (hi - lo) or max(abs(hi), 1.0) * 0.1
    edge_lo, edge_hi = lo - 0.12 * span, hi + 0.12 * span
    offs = _offsets(len(series))
    for off, (label, color, marker, means, halves) in zip(offs, series):
        xs = x + off
        ok = [i for i, v in enumerate(means) if v is not None and math.isfinite(v)]
        ax.errorbar(xs[ok], [means[i] for i in ok], yerr=[halves[i] for i in ok], fmt=marker, color=color,
                    markersize=7, capsize=3, linewidth=1.4, label=label, markeredgecolor="black", markeredgewidth=0.6)
        for i, v in enumerate(means):
            if v is not None and not math.isfinite(v):
                y = edge_hi if v > 0 else edge_lo
                ax.plot(xs[i], y, marker, markerfacecolor="none", markeredgecolor=color, markersize=8, markeredgewidth=1.6)
                ax.annotate("inf" if v > 0 else "-inf", (xs[i], y), xytext=(0, 6 if v > 0 else -12),
                            textcoords="offset points", ha="center", fontsize=8, color=color)
    ax.set_ylim(edge_lo - 0.08 * span, edge_hi + 0.08 * span)
    ax.grid(axis="y", alpha=0.3)


def save_model_bars(path, groups, panels, *, title: str) -> Figure:
    """Fig. 7: one panel per measure, a point per group and model with its spread, the group's p-value above.

    ``panels`` is a list of ``(means, p_values, ylabel)`` or ``(means, p_values,
    ylabel, sds)`` with ``means[model][group]`` (and standard deviations
    ``sds[model][group]``: drawn as error bars, mean +- 1 sd over the runs);
    each panel has its own scale.  Points, not bars: the measures are compared
    between models, and a bar's length from 0 means nothing for them.
    """
    panels = list(panels)
    fig = _new_figure((min(13.0, 3.9 * len(panels) + 0.8), 4.0))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    x = np.arange(len(groups))
    for ax, panel in zip(axes, panels):
        means, p_values, ylabel = panel[:3]
        sds = panel[3] if len(panel) > 3 else {m: [0.0] * len(groups) for m in means}
        series = [(f"{m} model", MODEL_COLORS.get(m, OTHER_COLOR), "o" if n == 0 else "s", list(vals),
                   [0.0 if s is None or not math.isfinite(s) else s for s in sds[m]])
                  for n, (m, vals) in enumerate(means.items())]
        _point_panel(ax, x, series)
        y_top = ax.get_ylim()[1]
        for xi, p in zip(x, p_values):
            ax.text(xi, y_top, "p n/a" if p is None else f"p = {p:.2g}", ha="center", va="bottom", fontsize=9)
        ax.set_xticks(x, [str(g).replace("Environment ", "Env. ") for g in groups], fontsize=9)
        ax.set_xlim(-0.6, len(groups) - 0.4)
        ax.set_ylabel(ylabel, fontsize=9)
    axes[0].legend(loc="lower left", fontsize=8, frameon=True, framealpha=0.9)
    fig.suptitle(title + ("\npoints: mean over the runs; bars: +- 1 standard deviation" if any(len(p) > 3 for p in panels)
                          else ""), fontsize=10)
    save_figure(fig, Path(path), dpi=100)
    return fig


#: a rotation step's marker in a sweep figure (rigid: circle, 90: square, 45: triangle, ...)
ROTATION_MARKERS = ("o", "s", "^", "D", "v", "P")


def save_sweep_figure(path, rows, title: str, runs=None) -> Figure:
    """A sweep's summary, readable at 100 %: one panel per team/path criterion and measure, formations along x.

    ``rows`` are the groups of :func:`sraf.experiments.report.summarise`; with
    ``runs`` (the database's runs) each point gets its 95 % interval over the
    runs.  Within a formation one point per rotation step (marker) and model
    (colour).  Survival spans orders of magnitude between settings, so it is
    shown as the mean ``ln`` of the team's survival (a geometric mean), as
    points, never as bars hanging from 0.
    """
    rows = list(rows)
    measures = [("log_team_survival", "mean_log_team_survival", "ln(team survival)\n(higher is better)"),
                ("metric", "mean_metric", "sampled exposure\n(lower is better)")]
    measures = [m for m in measures if any(r[m[1]] is not None for r in rows)] or measures[:1]
    crits = list(dict.fromkeys((r["team"], r["path"]) for r in rows))
    forms = list(dict.fromkeys(r["formation"] for r in rows))
    rots = sorted({r["rotation_step"] for r in rows})
    models = list(dict.fromkeys(r["model"] for r in rows))
    by_run: dict[tuple, list[dict]] = {}
    for r in runs or ():
        if r.get("error") is None:
            by_run.setdefault(tuple(r[g] for g in ("formation", "rotation_step", "model", "team", "path")), []).append(r)
    ncols, nrows = len(crits), len(measures)
    width = min(13.6, 1.4 + ncols * max(3.4, 0.75 * len(forms) * max(1, len(rots) * len(models)) / 2))
    fig = _new_figure((width, 0.9 + 2.7 * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    x = np.arange(len(forms))
    combos = [(rot, m) for rot in rots for m in models]
    for j, (team, path_c) in enumerate(crits):
        for i, (run_key, row_key, ylabel) in enumerate(measures):
            ax = axes[i, j]
            series = []
            for rot, m in combos:
                means, halves = [], []
                for f in forms:
                    key = (f, rot, m, team, path_c)
                    row = next((r for r in rows if tuple(r[g] for g in ("formation", "rotation_step", "model", "team",
                                                                         "path")) == key), None)
                    iv = _interval(r[run_key] for r in by_run.get(key, ())) if runs is not None else None
                    mean = None if row is None else row[row_key]
                    means.append(mean)
                    halves.append(iv[1] if iv is not None else 0.0)
                series.append((f"{m}, rotation {rot}", MODEL_COLORS.get(m, OTHER_COLOR),
                               ROTATION_MARKERS[rots.index(rot) % len(ROTATION_MARKERS)], means, halves))
            _point_panel(ax, x, series)
            if j == 0:
                ax.set_ylabel(ylabel, fontsize=9)
            if i == 0:
                ax.set_title(f"team {team}, path {path_c}", fontsize=10)
            ax.set_xticks(x, forms, fontsize=9)
            ax.set_xlim(-0.6, len(forms) - 0.4)
            ax.tick_params(axis="y", labelsize=8)
    handles = [Line2D([], [], linestyle="none", marker="o", color=MODEL_COLORS.get(m, OTHER_COLOR),
                      markeredgecolor="black", markersize=7, label=f"{m} model") for m in models]
    handles += [Line2D([], [], linestyle="none", marker=ROTATION_MARKERS[n % len(ROTATION_MARKERS)], color="#bbbbbb",
                       markeredgecolor="black", markersize=7, label=f"rotation {rot}") for n, rot in enumerate(rots)]
    note = "; bars: 95 % interval of the mean over the runs" if runs is not None else ""
    fig.legend(handles=handles, loc="outside lower center", ncol=min(6, len(handles)), fontsize=9, frameon=False)
    fig.suptitle(f"{title}\npoints: mean over the runs of each setting{note}", fontsize=10)
    save_figure(fig, Path(path), dpi=100)
    return fig


#: a mission sweep's lines: each replanning policy, and the two references every mission scores (docs/mission.md)
MISSION_POLICY_COLORS = {"on_change": "#0072B2", "every_step": "#009E73", "never": "#E69F00"}


def mission_points(runs) -> dict:
    """A mission sweep's runs (those with a ``mission`` column) as ``{line: {radius: [survivals]}}``.

    Lines: ``"executed, replan P"`` per policy, ``"omniscient"`` (the plan on the truth) and
    ``"never replan"`` (the step-0 plan executed unrevised; ``replan = "never"`` runs are this line), each
    against the sensing radius; a reference counts each mission once.
    """
    import json

    out: dict = {}
    seen: set = set()  # a reference line counts each mission once, whatever the policies swept beside it
    for r in runs:
        if r.get("error") is not None or not r.get("mission"):
            continue
        m = json.loads(r["mission"])
        radius = float(m["sensing_radius"])
        lines = [] if m["replan"] == "never" else [(f"executed, replan {m['replan']}", r["team_survival"])]
        same = (r["map"], r["map_seed"], r["seed"], r["formation"], r["rotation_step"], r["model"], r["team"],
                r["path"], r["start_cell"], r["goal_cell"], radius)
        if same not in seen:
            seen.add(same)
            lines += [("omniscient", m["omniscient_survival"]), ("never replan", m["first_plan_survival"])]
        for line, value in lines:
            out.setdefault(line, {}).setdefault(radius, []).append(float(value))
    return out


def save_mission_figure(path, runs, title: str) -> Figure:
    """Executed survival against the sensing radius, with the omniscient and never-replan lines (means, 95 % bars).

    An infinite radius (sees all it can) stands at the right end, labelled ``inf``.
    """
    points = mission_points(runs)
    radii = sorted({x for line in points.values() for x in line})
    finite = [x for x in radii if math.isfinite(x)]
    far = (max(finite) * 1.25 + 1.0) if finite else 1.0
    where = {x: (x if math.isfinite(x) else far) for x in radii}
    fig = _new_figure((6.4, 4.2))
    ax = fig.subplots()
    styles = {"omniscient": ("#303030", "--", "s"), "never replan": ("#D55E00", ":", "v")}
    for line in sorted(points, key=lambda s: (s in styles, s)):
        color, ls, marker = styles.get(line, (MISSION_POLICY_COLORS.get(line.rsplit(" ", 1)[-1], OTHER_COLOR),
                                              "-", "o"))
        xs = [x for x in radii if x in points[line]]
        stats = [_interval(points[line][x]) for x in xs]
        ax.errorbar([where[x] for x in xs], [s[0] for s in stats], yerr=[s[1] for s in stats], color=color,
                    linestyle=ls, marker=marker, markeredgecolor="black", capsize=3, linewidth=1.8, label=line,
                    elinewidth=0.9, ecolor=color + "80")
    ax.set_xticks([where[x] for x in radii], [f"{x:g}" for x in radii], fontsize=9)
    ax.set_xlabel("sensing radius (cells)", fontsize=9)
    ax.set_ylabel("team survival on the truth\n(mean over the runs)", fontsize=9)
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8.5, frameon=False)
    ax.set_title(f"{title}\nbars: 95 % interval of the mean", fontsize=10)
    save_figure(fig, Path(path), dpi=100)
    return fig
