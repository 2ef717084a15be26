"""Pictures of a mission (docs/model.md section 6.4): the belief beside the truth, step by step.

:func:`mission_steps` rebuilds, from a :class:`~sraf.missions.MissionResult`, the
truth and the prior, what the team knew at each step: the belief's harm (the prior, with every
cell observed so far read from the truth, and the threat sources sensed so far), the cells
observed so far and at that step, the threats that joined, the executed cells so far and the
robots' cells of the plan the team followed then.  :func:`animate_mission` draws them as a GIF
of two panels (belief | truth); the browser viewer (:func:`sraf.plot.viewer.mission_html`) reads
the same steps.
"""

from __future__ import annotations

import html
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from PIL import Image

from ..files import atomic_write
from ..model.harm import Harm
from ..model.maps import ThreatMap, as_threat_map
from ..search.pipeline import Pipeline
from .plans import (
    OUTLINE_COLOR,
    THREAT_COLOR,
    PlotError,
    _draw_map,
    _endpoint_markers,
    _figsize,
    _halo,
    _line_width,
    _marker_size,
    _robot_handles,
    check_animation_path,
)
from .style import ROBOT_COLORS, path_offsets, robot_color, robot_dashes
from .viewer import _map_png, _palette, _script_json

__all__ = ["MissionSteps", "mission_steps", "plan_cells", "combined_harm", "animate_mission", "mission_html"]

#: cells never observed are veiled (the belief there is the prior's); the cells observed at a step are outlined
FOG = (1.0, 1.0, 1.0, 0.55)
SENSED_NOW = (0.94, 0.89, 0.26, 0.45)  # Okabe-Ito yellow
JOINED_COLOR = "#D55E00"  # a threat sensed at this step: Okabe-Ito vermillion


@dataclass(frozen=True)
class MissionSteps:
    """What a mission's pictures show at each executed step ``t`` (arrays indexed by ``t``)."""

    truth: ThreatMap
    prior: ThreatMap
    cells: np.ndarray  # (T, k, 2) executed
    observed: np.ndarray  # (T, H, W) bool: observed at or before step t
    sensed_now: np.ndarray  # (T, H, W) bool: observed at step t
    known: list  # per step: indices of the truth's threats in the belief (sensed so far)
    joined: list  # per step: indices that joined at that step
    plan_index: list  # per step: the plan followed from step t (index into result.plans)
    plan_cells: list  # per plan: (n, k, 2) robots' cells from the pose it was made in to the goal
    prior_threats: tuple  # the prior's own threat sources (believed from the start)

    def belief(self, t: int) -> ThreatMap:
        """The belief after sensing at step ``t``."""
        harm = np.where(self.observed[t], self.truth.harm, self.prior.harm)
        threats = self.prior_threats + tuple(self.truth.threats[i] for i in self.known[t])
        return ThreatMap(harm, self.truth.obstacles, self.truth.resolution, self.truth.origin, name="belief",
                         threats=threats)


def _pose_layers(lat) -> dict:
    return {(lat.rotation[l], lat.shape_of[l]): l for l in range(lat.n_layers)}


def plan_cells(result, truth: ThreatMap) -> list[np.ndarray]:
    """The robots' cells ``(n, k, 2)`` of each of ``result.plans`` (the poses put on the team's lattice)."""
    lat = Pipeline(truth, result.settings).lattice
    layer_of = _pose_layers(lat)
    out = []
    for p in result.plans:
        shapes = p.shapes if p.shapes else (0,) * len(p.poses)
        internal = [(layer_of[(int(j), int(s))], int(r), int(c)) for (j, r, c), s in zip(p.poses, shapes)]
        out.append(np.asarray(lat.cells(internal)))
    return out


def mission_steps(result, truth, prior=None) -> MissionSteps:
    """Rebuild a mission's belief, sensing and plans step by step (see the module docstring).

    ``truth`` and ``prior`` are what the mission ran on (``prior=None``: harm 0, no threat sources).
    """
    truth = truth if isinstance(truth, ThreatMap) else as_threat_map(truth)
    if prior is None:
        prior_map = ThreatMap(np.zeros(truth.shape), truth.obstacles, truth.resolution, truth.origin, name="prior")
    else:
        prior_map = as_threat_map(prior)
        if prior_map.shape != truth.shape:
            raise PlotError(f"prior: its shape {prior_map.shape} differs from the truth's {truth.shape}")
    n = len(result.poses)
    if len(result.sensed) != n:
        raise PlotError(f"mission: {len(result.sensed)} sensing steps for {n} poses; not a mission of this map")
    observed = np.zeros((n,) + truth.shape, dtype=bool)
    now = np.zeros((n,) + truth.shape, dtype=bool)
    believed = set(i for i, th in enumerate(truth.threats) if th in prior_map.threats)
    known, joined = [], []
    seen = np.zeros(truth.shape, dtype=bool)
    for t, s in enumerate(result.sensed):
        if s.cells:
            rc = np.asarray(s.cells, dtype=int)
            now[t, rc[:, 0], rc[:, 1]] = True
        seen |= now[t]
        observed[t] = seen
        believed |= set(s.threats)
        known.append(sorted(believed))
        joined.append(list(s.threats))
    # the plan followed from step t: the last one made at or before t
    starts = [p.step for p in result.plans]
    plan_index = [max(i for i, s in enumerate(starts) if s <= t) for t in range(n)]
    prior_own = tuple(th for th in prior_map.threats if th not in truth.threats)
    return MissionSteps(truth, prior_map, np.asarray(result.cells), observed, now, known, joined, plan_index,
                        plan_cells(result, truth), prior_own)


def combined_harm(tmap: ThreatMap) -> np.ndarray:
    """The harm a robot of vulnerability 1 meets in each cell: the grid with every threat source combined."""
    if not tmap.threats:
        return np.asarray(tmap.harm, dtype=float)
    return -np.expm1(Harm.of(tmap).fields(1)[0])


def _remaining(steps: MissionSteps, result, t: int) -> np.ndarray:
    """The robots' cells of the plan the team follows after step ``t``, from where it stands."""
    i = steps.plan_index[t]
    cells = steps.plan_cells[i]
    return cells[max(0, t - result.plans[i].step):]


def _frames(result, n: int, max_frames: int) -> list[int]:
    """Evenly spaced steps, always with the start, the goal and every step a plan was made at."""
    even = set(np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int)).tolist())
    return sorted(even | {p.step for p in result.plans if p.step < n} | {n - 1})


def animate_mission(result, truth, path, *, prior=None, max_frames: int = 60, fps: float = 3.0, dpi: int = 80,
                    on_progress=None) -> int:
    """Write a GIF of a mission: the belief (left) beside the truth (right), one frame per step shown.

    Both panels show the executed path so far (solid, each robot in its colour), the plan the team
    follows from where it stands (dashed, changing at each replan), the robots now, and the cells the
    robots observe at that step (yellow).  The belief's panel veils the cells never observed (the
    prior stands there) and shows only the threat sources sensed so far (a threat that joins at that
    step in vermillion); the truth's shows every threat.  Long missions are subsampled to about
    ``max_frames`` frames, every step a plan was made at included.  Deterministic.

    Returns the number of frames written.
    """
    path = check_animation_path(path)
    if max_frames < 2:
        raise PlotError(f"max_frames must be at least 2, got {max_frames}")
    if not (fps > 0 and math.isfinite(fps)):
        raise PlotError(f"fps must be a positive number, got {fps}")
    steps = mission_steps(result, truth, prior)
    truth = steps.truth
    cells = steps.cells
    n, k = cells.shape[:2]
    shape = truth.shape
    h, w = shape
    frames = _frames(result, n, max_frames)
    lw = _line_width(shape)
    ms = _marker_size(shape)
    offsets = path_offsets(k)
    replans = {p.step: p for p in result.plans}

    fw, fh = _figsize(shape)
    fig = Figure(figsize=(2 * fw + 0.8, fh + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    panels = []
    for ax, which in zip(axes, ("belief", "truth")):
        im = _draw_map(ax, truth)
        im.set_data(combined_harm(steps.belief(0)) if which == "belief" else combined_harm(truth))
        extent = (-0.5, w - 0.5, h - 0.5, -0.5)
        veil = ax.imshow(np.zeros(shape + (4,)), origin="upper", extent=extent, interpolation="nearest", zorder=1.5)
        _endpoint_markers(ax, cells[-1], shape, marker="s", zorder=7)
        done = [ax.plot([], [], color=robot_color(i), linestyle=robot_dashes(i), linewidth=lw * 1.3, zorder=6,
                        solid_capstyle="round", path_effects=_halo(lw * 1.3 + 2.0))[0] for i in range(k)]
        ahead = [ax.plot([], [], color=robot_color(i), linestyle=(0, (2, 1.5)), linewidth=lw, zorder=5.5,
                         path_effects=_halo(lw + 1.5))[0] for i in range(k)]
        robots = ax.scatter(cells[0, :, 1], cells[0, :, 0], s=(ms * 1.2) ** 2, c=[robot_color(i) for i in range(k)],
                            edgecolors="black", linewidths=1.6, zorder=11)
        marks = []
        for th in truth.threats:
            r, c = th.position
            ring = Circle((c, r), th.range, fill=False, edgecolor=THREAT_COLOR, linewidth=1.2, linestyle=(0, (4, 3)),
                          zorder=2.5)
            ring.set_path_effects(_halo(2.6, OUTLINE_COLOR))
            ax.add_patch(ring)
            (centre,) = ax.plot(c, r, marker="X", color="black", markeredgecolor="white", markersize=ms,
                                linestyle="none", zorder=8, clip_on=False)
            marks.append((ring, centre))
        for th in steps.prior_threats:  # believed from the start, whatever the truth holds
            if ax is axes[0]:
                r, c = th.position
                ax.add_patch(Circle((c, r), th.range, fill=False, edgecolor="#777777", linewidth=1.0,
                                    linestyle=":", zorder=2.5))
        head = ax.set_title("", fontsize=10)
        panels.append((which, im, veil, done, ahead, robots, marks, head))
    fig.colorbar(panels[0][1], ax=list(axes), label="harm probability (threat sources included)", shrink=0.8)
    handles = _robot_handles(k) + [
        Line2D([], [], color="#555555", linewidth=2.0, label="executed so far"),
        Line2D([], [], color="#555555", linewidth=1.6, linestyle=(0, (2, 1.5)), label="current plan"),
        Patch(facecolor=SENSED_NOW[:3] + (0.8,), edgecolor="#999999", label="observed this step"),
        Patch(facecolor="#d8e9ef", edgecolor="#999999", label="never observed (belief: the prior)"),
    ]
    if truth.threats:
        handles += [Line2D([], [], marker="X", color="black", markeredgecolor="white", markersize=9,
                           linestyle="none", label="threat source"),
                    Line2D([], [], marker="X", color=JOINED_COLOR, markeredgecolor="white", markersize=9,
                           linestyle="none", label="threat sensed this step")]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)), fontsize="small",
               frameon=False)
    sup = fig.suptitle("", fontsize=10.5)
    s = result.settings
    name = (f"{s.formation.name}, {s.formation.robots} robots; sensing radius {result.sensing_radius:g}, "
            f"replan {result.replan}")
    final = (f"survival: executed {result.team_survival:.4g}, omniscient {result.omniscient_survival:.4g}, "
             f"first plan {result.first_plan_survival:.4g}")
    belief_cache: dict = {}

    def draw(t: int) -> None:
        rest = _remaining(steps, result, t)
        known = set(steps.known[t])
        joined = set(steps.joined[t])
        key = (tuple(steps.known[t]), int(steps.observed[t].sum()))
        if key not in belief_cache:
            belief_cache.clear()
            belief_cache[key] = combined_harm(steps.belief(t))
        plan = result.plans[steps.plan_index[t]]
        made = [p for p in result.plans if p.step == t]
        for which, im, veil, done, ahead, robots, marks, head in panels:
            rgba = np.zeros(shape + (4,))
            if which == "belief":
                im.set_data(belief_cache[key])
                rgba[~steps.observed[t]] = FOG
            rgba[steps.sensed_now[t]] = SENSED_NOW
            veil.set_data(rgba)
            for i in range(k):
                done[i].set_data(cells[: t + 1, i, 1] + offsets[i, 1], cells[: t + 1, i, 0] + offsets[i, 0])
                ahead[i].set_data(rest[:, i, 1] + offsets[i, 1], rest[:, i, 0] + offsets[i, 0])
            robots.set_offsets(np.column_stack([cells[t, :, 1], cells[t, :, 0]]))
            for j, (ring, centre) in enumerate(marks):
                show = which == "truth" or j in known
                ring.set_visible(show)
                centre.set_visible(show)
                hot = which == "belief" and j in joined
                centre.set_color(JOINED_COLOR if hot else "black")
                ring.set_edgecolor(JOINED_COLOR if hot else THREAT_COLOR)
            if which == "belief":
                what = (f"replanned at step {t}" + (" (kept the plan)" if made[-1].kept else "")
                        if made and t > 0 else f"plan of step {plan.step}")
                head.set_text(f"belief, step {t}/{n - 1}: {what}\n{len(known)} of {len(truth.threats)} "
                              f"threat(s) sensed; plan's value on the belief {plan.objective:.4g}")
            else:
                head.set_text(f"truth, step {t}/{n - 1}\n{final}")
        sup.set_text(name)

    fig.set_dpi(dpi)
    draw(frames[-1])
    fig.canvas.draw()
    fig.set_layout_engine("none")  # the layout of the last frame, kept: the panels do not jump

    def write(tmp: Path) -> None:
        images = []
        for i, t in enumerate(frames):
            draw(t)
            fig.canvas.draw()
            cw, ch = fig.canvas.get_width_height()
            rgba = Image.frombuffer("RGBA", (cw, ch), bytes(fig.canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
            # one adaptive palette per frame (median cut): the pale overlays keep their hue in the GIF
            images.append(rgba.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE))
            if on_progress is not None:
                on_progress(i + 1, len(frames))
        # a frame a plan was made at is held longer, so the change of plan can be seen
        durations = [int(1000 / fps) * (3 if t in replans and t > 0 else 1) for t in frames]
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)

    atomic_write(path, write)
    return len(frames)


# --------------------------------------------------------------------------- the browser viewer

def mission_html(result, truth, *, prior=None, title: str | None = None) -> str:
    """A self-contained HTML page of a mission: the belief beside the truth, with a step slider.

    As the animation: the sensed cells, threat sources appearing in the belief when sensed, the
    path executed so far and the plan followed from each step (it changes at each replan).  The
    page loads nothing from a network; the belief's picture is sent once per step it changed.
    """
    steps = mission_steps(result, truth, prior)
    t_map = steps.truth
    n = len(result.poses)
    obstacles = t_map.obstacles if t_map.obstacles is not None and t_map.obstacles.any() else None
    palette = _palette()
    beliefs, last = [], None
    for t in range(n):
        harm = combined_harm(steps.belief(t))
        if last is None or not np.array_equal(harm, last):
            beliefs.append({"step": t, "png": _map_png(harm, obstacles, palette)})
            last = harm
    first = np.where(steps.observed.any(axis=0), steps.observed.argmax(axis=0), -1)
    w = t_map.shape[1]
    known_at = {}
    for t, ks in enumerate(steps.known):
        for j in ks:
            known_at.setdefault(j, t)
    joined = {j for js in steps.joined for j in js}
    s = result.settings
    data = {
        "shape": list(t_map.shape),
        "title": title or "sraf mission",
        "subtitle": (f"{s.formation.name}, {s.formation.robots} robots; team {s.team}, path {s.path}, model {s.model}; "
                     f"sensing radius {result.sensing_radius:g}, replan {result.replan}; {len(result.plans)} plan(s), "
                     f"{result.replans} after step 0"),
        "survival": (f"survival on the truth: executed {result.team_survival:.4g}, omniscient "
                     f"{result.omniscient_survival:.4g}, first plan unrevised {result.first_plan_survival:.4g}"),
        "colors": list(ROBOT_COLORS),
        "truth": _map_png(combined_harm(t_map), obstacles, palette),
        "beliefs": beliefs,
        "observed_at": first.ravel().astype(int).tolist(),
        "sensed": [[int(r) * w + int(c) for r, c in x.cells] for x in result.sensed],
        "threats": [{"row": float(th.position[0]), "col": float(th.position[1]), "range": float(th.range),
                     "known": known_at.get(j), "joined": j in joined} for j, th in enumerate(t_map.threats)],
        "cells": np.asarray(steps.cells).astype(int).tolist(),
        "plan_index": list(steps.plan_index),
        "plans": [{"step": p.step, "kept": p.kept, "objective": float(p.objective),
                   "cells": c.astype(int).tolist()} for p, c in zip(result.plans, steps.plan_cells)],
    }
    page = resources.files("sraf.plot").joinpath("mission.html").read_text(encoding="utf-8")
    fill = {"__TITLE__": html.escape(data["title"]), "__DATA__": _script_json(data)}
    return re.sub("__TITLE__|__DATA__", lambda m: fill[m.group()], page)
