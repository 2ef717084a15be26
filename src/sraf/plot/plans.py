"""Pictures of plans: the harm map with each robot's path, side-by-side comparisons, and GIF animations.

Headless and free of pyplot state: every figure is a
:class:`matplotlib.figure.Figure` drawn with the Agg renderer, so this module
works on servers and in threads.  The map is drawn as in the paper's Figs. 5-6,
from light blue (harm 0) to black (harm 1); axes are ``x = column`` and
``y = row`` with row 0 at the top (the direction of travel).  Each robot has
its own colour from a colour-blind-safe palette (:data:`sraf.plot.style.ROBOT_COLORS`),
its line a little apart from the others' (robots filing through the same cells
stay separate lines), and its index in a ring at its start and a filled square
at its goal; step numbers stand beside robot 0's path, off the footprints;
rotation (about its pivot robot), reshape and wait steps are marked; threats
(:func:`sraf.plot.style.plan_threats`, as the viewer reads them) show their
centre, range, a patrol's walk, and (``line_of_sight``) lines of sight.
"""

from __future__ import annotations

import io
import math
import re
import textwrap
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib import patheffects
from matplotlib.animation import AbstractMovieWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LinearSegmentedColormap, ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, PathPatch, Rectangle
from matplotlib.path import Path as MplPath
from matplotlib.ticker import MaxNLocator
from PIL import Image

from ..errors import SrafError
from ..files import atomic_write
from ..model.criteria import team_criterion
from ..model.harm import harm_of_plan, pose_exposure
from ..model.maps import ThreatMap, as_threat_map
from ..model.survival import step_log_survival as path_step_log_survival
from ..numbers import fmt_prob
from ..results import PlanResult
from ..settings import settings_of
from .style import (
    harm_stack,
    label_steps,
    map_index,
    path_offsets,
    plan_threats,
    robot_color,
    robot_dashes,
    sight_blocked,
    sight_offsets,
    step_marks,
)

__all__ = [
    "PlotError",
    "HARM_CMAP",
    "FIGURE_FORMATS",
    "ANIMATION_FORMATS",
    "check_figure_path",
    "check_animation_path",
    "step_log_survival",
    "survival_so_far",
    "plot_plan",
    "plan_figure",
    "LOSS_COLORS",
    "loss_colors",
    "plot_losses",
    "losses_figure",
    "save_plan_figure",
    "plot_plans",
    "plan_png",
    "robot_survival_so_far",
    "animate_plan",
    "draw_terrain",
    "terrain_viewsheds",
    "hillshade_rgb",
]

#: Harm 0 is light blue, harm 1 black (the paper's Figs. 5-6).
HARM_CMAP = LinearSegmentedColormap.from_list("sraf_harm", ["#add8e6", "#000000"])
#: Figure formats by file extension.
FIGURE_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
#: Animation formats by file extension.
ANIMATION_FORMATS = {".gif": "gif"}

#: footprints and threat ranges: white with a dark edge, visible on light and dark cells alike
FOOTPRINT_COLOR = "#ffffff"
OUTLINE_COLOR = "#303030"
OBSTACLE_COLOR = "#8c8c8c"
THREAT_COLOR = "#ffffff"
#: lines of sight (docs/model.md §5.1): Okabe-Ito yellow when clear, grey and dotted when an obstacle blocks them
SIGHT_COLOR = "#F0E442"
BLOCKED_COLOR = "#bdbdbd"
#: where survival was lost (docs/model.md §6.3): the background grey, each threat a colour of its own (repeating
#: after nine), the reshape cost near black; the viewer uses the same (:func:`loss_colors`)
LOSS_COLORS = {"background": "#8f8f8f", "reshape": "#2b2b2b",
               "threats": ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
                           "#17becf")}
#: the smallest figure side (inches) that keeps a legend and a two-line title readable
MIN_FIGURE_WIDTH = 5.0
#: Obstacles are hatched as one path with a rectangle per horizontal run of obstacle cells;
#: beyond this many runs the grey fill alone marks them (hatching would dominate drawing time).
MAX_HATCHED = 20000


class PlotError(SrafError):
    """A picture cannot be made as asked (e.g. an unknown file extension)."""


def check_figure_path(path) -> Path:
    """``path`` as a Path if it names a figure format (.png, .svg, .pdf) in an existing directory."""
    return _check_path(path, FIGURE_FORMATS, "figure")


def check_animation_path(path) -> Path:
    """``path`` as a Path if it names an animation format (.gif) in an existing directory."""
    return _check_path(path, ANIMATION_FORMATS, "animation")


def _check_path(path, formats: dict, what: str) -> Path:
    path = Path(path)
    if path.suffix.lower() not in formats:
        raise PlotError(f"{path}: unknown {what} format {path.suffix or '(no extension)'!r}; "
                        f"use {', '.join(formats)}")
    if not (path.parent if str(path.parent) else Path(".")).is_dir():
        raise PlotError(f"{path}: directory {path.parent} does not exist")
    if path.is_dir():
        raise PlotError(f"{path}: is a directory")
    return path


# --------------------------------------------------------------------------- survival along the path

def step_log_survival(result: PlanResult, tmap=None) -> np.ndarray:
    """Each robot's ``ln`` survivability at each step of the plan: the plan's own values, or on another map.

    Returns an array of shape ``(T, k)``, as the plan's move model counts steps:
    in the discrete model one row per pose visited (``T = steps + 1``, ``ln s``
    of each robot's cell); in the continuous model one row per move
    (``T = steps``, ``ln S`` of each robot's swept square).  Without ``tmap``
    these are the planner's own numbers (:attr:`PlanResult.step_log_survival`);
    with ``tmap`` the plan's cells are re-evaluated on that map by the same
    move model.  Rows sum to the plan's ``log_team_survival`` on its own map.
    """
    if tmap is None:
        return result.step_log_survival
    # the plan's own harm model on that map: its threats, shielding and vulnerability
    return path_step_log_survival(harm_of_plan(result, tmap), np.asarray(result.cells), result.settings.model)


def survival_so_far(result: PlanResult, tmap=None) -> np.ndarray:
    """Team survival probability of the path up to and including each pose (one value per pose).

    The team survives the prefix when every robot survives every step so far
    (robots' harms independent).  The last value is the plan's
    ``team_survival``; when the model counts only moves (continuous) the first
    is 1 (no move yet).  ``tmap`` as for :func:`step_log_survival`.
    """
    rows = step_log_survival(result, tmap)
    cum = np.cumsum(rows.sum(axis=1))  # ln s <= 0, so sums of -inf stay -inf, never NaN
    if not result.settings.move.counts_start:
        cum = np.concatenate([[0.0], cum])
    return np.exp(cum)


# --------------------------------------------------------------------------- drawing

def _survival_line(result: PlanResult) -> str:
    """The plan's objective and team survival, both under its own model, named once."""
    return (f"{result.settings.model} model: objective {fmt_prob(result.objective, result.log_objective)}, "
            f"team survival {fmt_prob(result.team_survival, result.log_team_survival)}")


def _title(result: PlanResult, map_note: str = "") -> str:
    s, f = result.settings, result.formation
    rot = "rigid" if f.rotation_step == 0 else f"rotating {f.rotation_step}\N{DEGREE SIGN}"
    library = getattr(result, "library", ())
    if library:  # docs/model.md §5.4: the shapes it may change into
        rot += f", reshaping into {'/'.join(g.name for g in library)} ({len(result.reshape_steps)}x)"
    # both numbers come from the plan's own model, named once, so they are never read as two models' values
    return f"{f.name}, {f.robots} robots, {rot}; team {s.team}, path {s.path}{map_note}\n" + _survival_line(result)


def _panel_title(result: PlanResult, title: str | None, map_note: str) -> str:
    """The title drawn: the default one, or a given one, followed by the survival line when it gives none."""
    if title is None:
        return _title(result, map_note)
    if not title or "survival" in title:  # "" asks for no title; a title with the survival keeps its own
        return title
    return f"{title}\n{_survival_line(result)}"


#: points of width per character of the title's font, a generous average (DejaVu Sans: about 0.55 em)
TITLE_EM = 0.6


def _wrap_title(ax, text: str, fontsize: float) -> str:
    """``text`` with each line broken (at spaces) to fit the width of the axes' panel in the figure."""
    spec = ax.get_subplotspec()
    panels = spec.get_gridspec().ncols if spec is not None else 1
    width = ax.figure.get_figwidth() / panels * 72.0 - 24.0  # points, a margin either side
    most = max(20, int(width / (fontsize * TITLE_EM)))
    out = []
    for line in text.splitlines() or [""]:
        out += _pack(line, most, ("; ", ", "))
    return "\n".join(out)


def _pack(line: str, most: int, seps) -> list[str]:
    """``line`` in lines of at most ``most`` characters, broken after a ``seps[0]`` where one fits, else further in."""
    if len(line) <= most:
        return [line]
    if not seps:
        return textwrap.wrap(line, most, break_long_words=False, break_on_hyphens=False) or [""]
    sep = seps[0]
    parts = line.split(sep)
    chunks = [p + sep for p in parts[:-1]] + [parts[-1]]
    out: list[str] = []
    for chunk in chunks:
        if out and len(out[-1]) + len(chunk.rstrip()) <= most:  # the separator ending a line loses its space
            out[-1] += chunk
        elif len(chunk.rstrip()) <= most:
            out.append(chunk)
        else:
            sub = _pack(chunk, most, seps[1:])
            if chunk.endswith(sep):  # the recursion strips the separator's space: keep it for what follows
                sub[-1] += sep[len(sep.rstrip()):]
            out += sub
    return [x.rstrip() for x in out]


def _footprint_steps(n_poses: int, footprints: int) -> list[int]:
    """Steps whose footprint is drawn: start, goal and ``footprints`` evenly spaced in between."""
    if n_poses <= 0:
        return []
    inner = np.linspace(0, n_poses - 1, footprints + 2).round().astype(int)[1:-1] if footprints > 0 else []
    return sorted({0, n_poses - 1, *map(int, inner)})


def _obstacle_path(obstacles: np.ndarray) -> MplPath | None:
    """One compound path of the obstacle cells, a rectangle per horizontal run (hatched in one go, fast)."""
    padded = np.zeros((obstacles.shape[0], obstacles.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = obstacles
    edges = np.diff(padded, axis=1)
    rows, starts = np.nonzero(edges == 1)
    _, ends = np.nonzero(edges == -1)  # same row-major order as the starts: runs pair up
    if len(rows) == 0 or len(rows) > MAX_HATCHED:
        return None
    x0, x1 = starts - 0.5, ends - 0.5
    y0, y1 = rows - 0.5, rows + 0.5
    verts = np.stack([np.stack([x0, y0], 1), np.stack([x1, y0], 1), np.stack([x1, y1], 1),
                      np.stack([x0, y1], 1), np.stack([x0, y0], 1)], axis=1).reshape(-1, 2)
    codes = np.tile([MplPath.MOVETO, MplPath.LINETO, MplPath.LINETO, MplPath.LINETO, MplPath.CLOSEPOLY], len(rows))
    return MplPath(verts, codes)


def _pad(shape) -> float:
    """Cells of margin around the map, so that a path along an edge and its markers are not cut off."""
    return max(0.6, 0.03 * max(shape))


def _draw_map(ax, tmap: ThreatMap):
    h, w = tmap.shape
    extent = (-0.5, w - 0.5, h - 0.5, -0.5)  # cell (r, c) centred on x = c, y = r; row 0 at the top
    im = ax.imshow(tmap.harm, cmap=HARM_CMAP, norm=Normalize(0.0, 1.0), origin="upper", extent=extent,
                   interpolation="nearest")
    if tmap.obstacles is not None and tmap.obstacles.any():
        ax.imshow(np.ma.masked_where(~tmap.obstacles, np.ones(tmap.shape)), cmap=ListedColormap([OBSTACLE_COLOR]),
                  origin="upper", extent=extent, interpolation="nearest", vmin=0, vmax=1)
        hatch = _obstacle_path(tmap.obstacles)
        if hatch is not None:
            ax.add_patch(PathPatch(hatch, facecolor="none", edgecolor="#3c3c3c", hatch="///", linewidth=0))
    pad = _pad(tmap.shape)
    ax.set_xlim(-0.5 - pad, w - 0.5 + pad)
    ax.set_ylim(h - 0.5 + pad, -0.5 - pad)
    ax.add_patch(Rectangle((-0.5, -0.5), w, h, fill=False, edgecolor=OUTLINE_COLOR, linewidth=0.8, zorder=2))
    ax.set_facecolor("#f4f4f4")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.set_aspect("equal")
    return im


def _halo(width: float, color: str = "white"):
    return [patheffects.withStroke(linewidth=width, foreground=color)]


def _footprint_patches(cells, color=FOOTPRINT_COLOR, *, linestyle="-", lw=1.6):
    patches = []
    for r, c in cells:
        p = Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor=color, linewidth=lw, linestyle=linestyle,
                      zorder=3)
        p.set_path_effects(_halo(lw + 1.2, OUTLINE_COLOR))
        patches.append(p)
    return patches


def _line_width(shape) -> float:
    return float(np.clip(40.0 / max(shape), 1.2, 2.5))


def _marker_size(shape) -> float:
    return float(np.clip(200.0 / max(shape), 7, 13))


def _ink(color: str) -> str:
    """Black or white, whichever reads on ``color`` (its relative luminance)."""
    r, g, b = (int(color[i:i + 2], 16) / 255 for i in (1, 3, 5))
    return "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.4 else "white"


def _robot_handles(k: int) -> list:
    shown = min(k, 8)
    handles = [Line2D([], [], color=robot_color(i), linewidth=2.5, linestyle=robot_dashes(i), label=f"robot {i}")
               for i in range(shown)]
    if k > shown:
        handles.append(Line2D([], [], color="black", linewidth=2.5, linestyle="--",
                              label=f"robots 8-{k - 1}: colours repeat, dashed"))
    return handles


def _sight_step(result: PlanResult, n: int) -> int:
    """The pose whose lines of sight are drawn: the one entered by the plan's riskiest step."""
    rows = np.asarray(result.step_log_survival, dtype=float)
    if rows.ndim != 2 or not len(rows):
        return n - 1
    worst = int(np.argmin(rows.sum(axis=1)))  # sums of -inf stay -inf: argmin is defined
    counts_start = len(rows) == n  # discrete: a row per pose; continuous: a row per move, entering pose m + 1
    return min(n - 1, worst if counts_start else worst + 1)


def _shields_at(result: PlanResult, tmap, cells) -> dict:
    """``{(threat row, threat col, robot): [shielding robots]}`` at one pose of the plan (empty without shielding)."""
    if not result.settings.shielding:
        return {}
    try:
        harm = harm_of_plan(result, tmap)
        exposure = pose_exposure(harm, cells)
    except (TypeError, ValueError):  # a picture never fails on a decoration
        return {}
    threats = harm.threats
    out: dict = {}
    for t, i, j in exposure.shields:
        pr, pc = threats[t].position
        out.setdefault((float(pr), float(pc), int(i)), []).append(int(j))
    return out


def _draw_threats(ax, tracks, step, cells_at, obstacles, shape, *, shields=None, viewsheds=None):
    """Threat centres and ranges at pose ``step``; for threats with ``line_of_sight``, the lines to each robot.

    ``tracks`` are :func:`sraf.plot.style.plan_threats`; a patrolling threat is drawn where it stands
    at ``step``, its walk along the plan dotted.  The lines of sight from one threat are drawn parallel,
    each shifted by its own amount (:func:`sraf.plot.style.sight_offsets`), so they never merge into one
    line; a line a teammate shields (docs/model.md §5.1) is dashed, in the shielding robot's colour.
    """
    shields = shields or {}
    handles = []
    if not tracks:
        return handles
    step = 0 if step is None else int(step)
    threats = [tr.at(step) for tr in tracks]
    ms = _marker_size(shape)
    # a threat may stand off the map (it reaches in): widen the view to show its centre
    x0, x1 = ax.get_xlim()
    y1, y0 = ax.get_ylim()  # row 0 at the top: the y axis is inverted
    m = _pad(shape) + 0.5
    every = [p for tr in tracks for p in tr.positions]
    ax.set_xlim(min(x0, *(c - m for _, c in every)), max(x1, *(c + m for _, c in every)))
    ax.set_ylim(max(y1, *(r + m for r, _ in every)), min(y0, *(r - m for r, _ in every)))
    moving = False
    for j, (tr, th) in enumerate(zip(tracks, threats)):
        if tr.moves:
            moving = True
            walk = np.asarray(tr.positions)
            ax.plot(walk[:, 1], walk[:, 0], color=THREAT_COLOR, linestyle=":", linewidth=1.4, zorder=2.6,
                    path_effects=_halo(2.8, OUTLINE_COLOR), gid=f"threat-walk-{j}")
        ring = Circle((th.col, th.row), th.range, fill=False, edgecolor=THREAT_COLOR, linewidth=1.2,
                      linestyle=(0, (4, 3)), zorder=2.5, gid=f"threat-range-{j}")
        ring.set_path_effects(_halo(2.6, OUTLINE_COLOR))
        ax.add_patch(ring)
        ax.plot(th.col, th.row, marker="X", color="black", markeredgecolor="white", markersize=ms, linestyle="none",
                zorder=8, clip_on=False, gid=f"threat-{j}")
    handles.append(Line2D([], [], marker="X", color="black", markeredgecolor="white", markersize=9, linestyle="none",
                          label="threat centre" + (f", step {step}" if moving else "")))
    handles.append(Patch(fill=False, edgecolor=THREAT_COLOR, linestyle=(0, (4, 3)), linewidth=1.2,
                         path_effects=_halo(2.6, OUTLINE_COLOR), label="threat range"))
    if moving:
        handles.append(Line2D([], [], color=THREAT_COLOR, linestyle=":", linewidth=1.4,
                              path_effects=_halo(2.8, OUTLINE_COLOR), label="patrol's walk"))
    sighted = [th for th in threats if th.line_of_sight]
    if sighted and len(cells_at):
        targets = np.asarray(cells_at, dtype=float)
        any_blocked = any_shielded = False
        for th in sighted:
            blocked = sight_blocked(obstacles, (th.row, th.col), targets)
            seen = (viewsheds or {}).get((th.row, th.col))
            if seen is not None:  # over terrain (docs/model.md §6.2): what the eye does not see is blocked too
                blocked = blocked | ~seen[targets[:, 0].astype(int), targets[:, 1].astype(int)]
            shift = sight_offsets((th.row, th.col), targets)
            any_blocked = any_blocked or bool(blocked.any())
            for i, ((r, c), b) in enumerate(zip(targets, blocked)):
                by = shields.get((th.row, th.col, i), []) if not b else []
                any_shielded = any_shielded or bool(by)
                color = BLOCKED_COLOR if b else robot_color(by[0]) if by else SIGHT_COLOR
                style = ":" if b else "--" if by else "-"
                dr, dc = shift[i]
                ax.plot([th.col + dc, c + dc], [th.row + dr, r + dr], color=color, linestyle=style, linewidth=1.3,
                        zorder=4.5, path_effects=_halo(2.4, OUTLINE_COLOR),
                        gid=f"sight-{i}" + (f"-shielded-by-{by[0]}" if by else ""))
        handles.append(Line2D([], [], color=SIGHT_COLOR, linewidth=1.3, path_effects=_halo(2.4, OUTLINE_COLOR),
                              label=f"line of sight, step {step}"))
        if any_blocked:
            handles.append(Line2D([], [], color=BLOCKED_COLOR, linestyle=":", linewidth=1.3,
                                  path_effects=_halo(2.4, OUTLINE_COLOR),
                                  label="sight blocked by the terrain" if viewsheds else "sight blocked by an obstacle"))
        if any_shielded:
            handles.append(Line2D([], [], color="black", linestyle="--", linewidth=1.3,
                                  path_effects=_halo(2.4, OUTLINE_COLOR), label="shielded (colour: the shielding robot)"))
    return handles


#: how a marked step is drawn: marker, face colour, label in the legend
MARK_STYLES = {
    "rotation": dict(marker="o", markerfacecolor="none", markeredgecolor="black", label="rotation (ring: pivot robot)"),
    "wait": dict(marker="D", markerfacecolor="white", markeredgecolor="black", label="wait (robot 0)"),
    "reshape": dict(marker="P", markerfacecolor="white", markeredgecolor="black", label="reshape (robot 0)"),
}


def _draw_marks(ax, result, shape) -> list:
    marks = step_marks(result)
    ms = _marker_size(shape) * 1.6
    handles = []
    for kind, style in MARK_STYLES.items():
        pts = [m for m in marks if m.kind == kind]
        if not pts:
            continue
        opts = {k: v for k, v in style.items() if k != "label"}
        # above the start and goal markers: a hollow ring around a robot's index stays readable
        ax.plot([m.cell[1] for m in pts], [m.cell[0] for m in pts], linestyle="none", markersize=ms,
                markeredgewidth=2.0, zorder=9.5 if kind == "rotation" else 7, clip_on=False, path_effects=_halo(3.5), **opts)
        handles.append(Line2D([], [], linestyle="none", markersize=10, markeredgewidth=2.0, label=style["label"],
                              **opts))
    return handles


def _endpoint_markers(ax, cells, shape, *, marker: str, zorder: float = 9):
    """Each robot's marker with its index inside: a ring in its colour at the start, a filled square at the goal.

    The start is hollow (white inside), so that it never reads as a robot standing there: an
    animation's and the viewer's robots are filled discs.
    """
    ms = _marker_size(shape) * 1.5
    fs = ms * 0.55
    for i, (r, c) in enumerate(cells):
        col = robot_color(i)
        if marker == "o":
            ax.plot(c, r, marker=marker, color="white", markeredgecolor=col, markeredgewidth=max(2.0, ms * 0.16),
                    markersize=ms, linestyle="none", zorder=zorder, clip_on=False, gid=f"start-{i}")
            ink = "black"
        else:
            ax.plot(c, r, marker=marker, color=col, markeredgecolor=OUTLINE_COLOR, markersize=ms, linestyle="none",
                    zorder=zorder, clip_on=False, gid=f"goal-{i}")
            ink = _ink(col)
        ax.text(c, r, str(i), color=ink, fontsize=fs, ha="center", va="center", zorder=zorder + 0.1,
                fontweight="bold", clip_on=False)


#: where a step label may go, in cells from robot 0's cell (row, col): beside it first, then further out
_LABEL_SPOTS = [(dr * d, dc * d) for d in (1, 2, 3) for dr, dc in
                ((0, 1), (0, -1), (-1, 0), (1, 0), (-1, 1), (1, 1), (-1, -1), (1, -1))]


def _label_spot(cell, taken: set) -> tuple[float, float]:
    """The nearest cell beside ``cell`` that no footprint drawn and no robot at that step stands on."""
    r, c = int(cell[0]), int(cell[1])
    for dr, dc in _LABEL_SPOTS:
        if (r + dr, c + dc) not in taken:
            return float(r + dr), float(c + dc)
    return float(r), float(c) + 0.5  # pragma: no cover - 24 spots all covered: a formation of more than 24 robots


def _draw_step_labels(ax, cells, shape, footprints=()):
    """Step numbers at a round interval (:func:`sraf.plot.style.label_steps`), each beside robot 0's cell.

    A label stands on the nearest cell next to robot 0 that neither a drawn footprint nor a robot of
    that step covers, joined to robot 0 by a thin leader, so it never hides the formation.
    """
    covered = {(int(r), int(c)) for f in footprints for r, c in f}
    for t in label_steps(cells):
        r, c = cells[t, 0]
        taken = covered | {(int(a), int(b)) for a, b in cells[t]}
        lr, lc = _label_spot((r, c), taken)
        ax.annotate(str(t), (c, r), xytext=(lc, lr), textcoords="data", fontsize=8.5, zorder=10, ha="center",
                    va="center", color="black",
                    bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.85),
                    arrowprops=dict(arrowstyle="-", color="black", linewidth=0.6, shrinkA=0, shrinkB=3),
                    gid=f"step-label-{t}", annotation_clip=False)


def _as_drawn_map(tmap, result, step: int) -> tuple[ThreatMap, str, int]:
    """The 2-D map to draw for step ``step`` of a plan, a note for the title, and the number of maps."""
    harm, obstacles = harm_stack(tmap)
    name = getattr(tmap, "name", "map")
    if len(harm) == 1:
        return (tmap if isinstance(tmap, ThreatMap) else as_threat_map(harm[0], obstacles)), "", 1
    idx = map_index(step, len(harm), settings_of(result).after)
    return ThreatMap(harm[idx], obstacles, name=str(name)), f"; map {idx} of {len(harm)} (step {step})", len(harm)


def plot_plan(result: PlanResult, tmap, ax=None, *, footprints: int = 3, title: str | None = None,
              colorbar: bool = True, legend: bool = True, threats=None, step: int = 0,
              sight_step: int | None = None, labels: bool = True):
    """Draw a plan on its map and return the matplotlib Axes.

    Each robot's path is drawn in its own colour, a little apart from the
    others' (:func:`sraf.plot.style.path_offsets`), with its index at the start
    (a ring) and the goal (a filled square); step numbers stand beside robot 0's
    cells, off the footprints; rotations (a ring on the pivot robot), reshapes and
    waits are marked; threats show centre and range (a patrol where it stands at
    the step drawn, its walk dotted), and lines of sight where they need one,
    side by side.  The title is broken into lines that fit the figure.

    Parameters
    ----------
    result : PlanResult
        The plan (from :func:`sraf.plan`).
    tmap : ThreatMap or array_like
        The map it was planned on: ``(H, W)``, or a stack ``(T, H, W)`` of maps
        over time (docs/model.md §5.2; the map of ``step`` is drawn).
    ax : matplotlib Axes, optional
        Where to draw; default a new Agg :class:`~matplotlib.figure.Figure`.
    footprints : int
        Footprints (the formation's cells) drawn between the start and the goal
        footprints, evenly spaced along the path.
    title : str, optional
        Default: formation, criteria, and the objective and team survival under the plan's model.
    colorbar, legend : bool
        Draw the harm colorbar and the legend.
    threats : list, optional
        Threat sources (``Threat`` values or dicts with ``position``, ``range``,
        ``line_of_sight``); default a stack's threats step by step (patrols walking), else
        the plan's, else the map's (:func:`sraf.plot.style.plan_threats`).
    step : int
        Which map of a stack is drawn (ignored for one map).
    sight_step : int, optional
        The pose whose threats and lines of sight are drawn (default: for a stack of maps the
        step drawn, else the pose the riskiest step enters).
    labels : bool
        Step numbers along robot 0's path.
    """
    drawn, map_note, n_maps = _as_drawn_map(tmap, result, step)
    shape = drawn.shape
    if ax is None:
        fig = Figure(figsize=_figsize(shape), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    im = _draw_map(ax, drawn)
    views = terrain_viewsheds(result, drawn, threats) if n_maps == 1 else []
    terrain_handles = draw_terrain(ax, result, drawn, views=views) if n_maps == 1 else []
    lw = _line_width(shape)
    cells = np.array(result.cells)  # (T, k, 2)
    k = cells.shape[1]
    steps = _footprint_steps(len(cells), footprints)
    for t in steps:
        for p in _footprint_patches(cells[t], linestyle="-" if t in (0, len(cells) - 1) else "--", lw=lw * 0.7):
            ax.add_patch(p)
    # each robot's line shifted by its own small amount: robots filing through the same cells stay apart
    offsets = path_offsets(k)
    for i in range(k):
        ax.plot(cells[:, i, 1] + offsets[i, 1], cells[:, i, 0] + offsets[i, 0], color=robot_color(i),
                linestyle=robot_dashes(i), linewidth=lw, solid_capstyle="round", zorder=5, clip_on=False,
                path_effects=_halo(lw + 2.0), gid=f"robot-{i}")
    mark_handles = _draw_marks(ax, result, shape)
    tracks = plan_threats(threats, tmap, result)
    n = len(cells)
    if not tracks:
        s_step = None
    elif sight_step is not None:
        s_step = max(0, min(n - 1, int(sight_step)))
    else:  # a stack: the step whose map is drawn; one map: the riskiest step
        s_step = min(n - 1, step) if n_maps > 1 else _sight_step(result, n)
    threat_handles = _draw_threats(ax, tracks, s_step, cells[s_step] if s_step is not None else [],
                                   drawn.obstacles, shape,
                                   shields=_shields_at(result, tmap, cells[s_step]) if s_step is not None else None,
                                   viewsheds={tuple(t.position): seen for t, _, seen in views} or None)
    _endpoint_markers(ax, cells[0], shape, marker="o")
    _endpoint_markers(ax, cells[-1], shape, marker="s")
    if labels:
        _draw_step_labels(ax, cells, shape, [cells[t] for t in steps])
    ax.set_title(_wrap_title(ax, _panel_title(result, title, map_note), 10.0), fontsize=10.0)
    if colorbar:
        # a colorbar as tall as the map itself, not as the map plus its legend
        cax = ax.inset_axes([1.04, 0.0, 0.045, 1.0])
        ax.figure.colorbar(im, cax=cax, label="harm probability" + (f" ({map_note.lstrip('; ')})" if map_note else ""))
    if legend:
        handles = _robot_handles(k) + [
            Line2D([], [], marker="o", linestyle="none", color="white", markeredgecolor=OUTLINE_COLOR, markersize=9,
                   markeredgewidth=2.0, label="start (ring, robot index)"),
            Line2D([], [], marker="s", linestyle="none", color="#bbbbbb", markeredgecolor=OUTLINE_COLOR, markersize=9,
                   label="goal (filled, robot index)"),
            Patch(fill=False, edgecolor=FOOTPRINT_COLOR, linestyle="--", path_effects=_halo(2.2, OUTLINE_COLOR),
                  label="formation en route"),
        ]
        if labels and n > 1:
            handles.append(Line2D([], [], marker="$7$", linestyle="none", color="black", markersize=8,
                                  label="step (beside robot 0)"))
        handles += mark_handles + threat_handles + terrain_handles
        if drawn.obstacles is not None and drawn.obstacles.any():
            handles.append(Patch(facecolor=OBSTACLE_COLOR, edgecolor="#3c3c3c", hatch="///", label="obstacle"))
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=_legend_columns(ax, len(handles)),
                  fontsize="small", frameon=False, handlelength=2.2, columnspacing=1.2)
        ax._sraf_handles = handles  # what plot_plans gathers into one legend for the figure
    return ax


# --------------------------------------------------------------------------- terrain (docs/geo.md, docs/model.md §6.2)

#: the visibility layers' colours, one per line-of-sight threat (vermillion, purple, ...: apart from the harm's blues)
VIEWSHED_COLORS = ("#D55E00", "#7B3294", "#E69F00", "#1B7837", "#CC79A7", "#555555")
#: how opaque a threat's visibility layer is over the hillshade
VIEWSHED_ALPHA = 0.32


def _terrain(tmap):
    """The map's elevation, or None (then no terrain layer is drawn and the picture is as before)."""
    e = getattr(tmap, "elevation", None)
    return None if e is None else np.asarray(e, dtype=np.float64)


def _world_frame(tmap):
    """``(crs, transform, geographic)`` when the map is georeferenced north-up, else None (axes stay column/row)."""
    crs, tr = getattr(tmap, "crs", None), getattr(tmap, "transform", None)
    if crs is None or tr is None:
        return None
    a, b, _, d, e, _ = tr
    if b != 0.0 or d != 0.0 or a <= 0 or e >= 0:
        return None
    try:
        geographic = bool(tmap.lonlat_crs)
    except SrafError:
        return None
    return crs, tr, geographic


def _cell_metres(tmap, frame) -> float:
    """Metres across one cell (east-west), for the scale bar; a geographic cell at the map's middle latitude."""
    _, tr, geographic = frame
    if geographic:
        h, _ = tmap.shape
        _, lat = tr.corner(h / 2.0, 0.0)
        return abs(tr[0]) * 111_320.0 * math.cos(math.radians(float(lat)))
    return abs(tr[0]) * tmap.metres_per_unit("a scale bar")


def hillshade_rgb(tmap, elevation: np.ndarray) -> np.ndarray:
    """The harm's colours shaded by the ground (matplotlib's LightSource, light from the north-west)."""
    from matplotlib.colors import LightSource  # noqa: PLC0415 (terrain pictures only)

    frame = _world_frame(tmap)
    cell = _cell_metres(tmap, frame) if frame is not None else 1.0
    rgb = np.asarray(HARM_CMAP(np.clip(np.asarray(tmap.harm, dtype=np.float64), 0.0, 1.0)))[..., :3]
    if tmap.obstacles is not None:
        rgb[tmap.obstacles] = matplotlib.colors.to_rgb(OBSTACLE_COLOR)
    relief = float(np.ptp(elevation))
    # the relief as seen from the air, exaggerated so that a flat map still shows its hills
    exag = 1.0 if relief == 0 else max(1.0, 0.05 * cell * max(elevation.shape) / relief)
    ls = LightSource(azdeg=315, altdeg=45)
    return ls.shade_rgb(rgb, elevation, blend_mode="soft", vert_exag=exag, dx=cell, dy=cell, fraction=1.0)


def _draw_hillshade(ax, tmap, elevation, extent, zorder) -> None:
    ax.imshow(hillshade_rgb(tmap, elevation), origin="upper", extent=extent, interpolation="nearest", zorder=zorder,
              gid="hillshade")


def _sight_threats(threats, tmap, result):
    """The line-of-sight threats as :class:`~sraf.model.maps.Threat` values (eye heights kept), picked as plan_threats does."""
    from ..model.maps import Threat  # noqa: PLC0415

    def items(src):
        if src is None:
            return ()
        if isinstance(src, list | tuple):
            return tuple(src)
        g = (lambda n: src.get(n)) if isinstance(src, dict) else (lambda n: getattr(src, n, None))
        return tuple(g("threats") or ()) + tuple(g("merged_threats") or ())

    for src in (threats, result, tmap):
        got = items(src)
        if not got:
            continue
        out = []
        for t in got:
            g = (lambda n, t=t: t.get(n)) if isinstance(t, dict) else (lambda n, t=t: getattr(t, n, None))
            if not g("line_of_sight"):
                continue
            pos = g("position")
            try:
                out.append(Threat((float(pos[0]), float(pos[1])), float(g("range") or 0.0), line_of_sight=True,
                                  height=g("height"), eye_elevation=g("eye_elevation")))
            except (TypeError, ValueError, IndexError, SrafError):
                continue  # a picture never fails on a decoration
        return out
    return []


def terrain_viewsheds(result, tmap, threats=None) -> list[tuple]:
    """Per line-of-sight threat of the picture, ``(threat, eye elevation in metres, seen)`` on the map's terrain.

    ``seen`` is :func:`sraf.visibility` at the plan's ``target_height`` (the cells the threat's eye sees,
    docs/model.md §6.2); empty when the map has no elevation.
    """
    from ..model.terrain import eye_elevation, visibility  # noqa: PLC0415

    elevation = _terrain(tmap)
    if elevation is None:
        return []
    s = result.get("settings") if isinstance(result, dict) else getattr(result, "settings", None)
    th = getattr(s, "target_height", None) if s is not None and not isinstance(s, dict) else (s or {}).get("target_height")
    th = 0.5 if th is None else float(th)
    obstacles = getattr(tmap, "obstacles", None)
    out = []
    for t in _sight_threats(threats, tmap, result):
        try:
            out.append((t, float(eye_elevation(t, elevation)), visibility(elevation, t, th, obstacles)))
        except SrafError:
            continue
    return out


def _draw_viewsheds(ax, views, extent, shape) -> list:
    """Each threat's visibility as a translucent layer in its own colour, its eye marked; the legend's entries."""
    handles = []
    ms = _marker_size(shape)
    for j, (t, z, seen) in enumerate(views):
        color = VIEWSHED_COLORS[j % len(VIEWSHED_COLORS)]
        layer = np.zeros(seen.shape + (4,))
        layer[seen] = (*matplotlib.colors.to_rgb(color), VIEWSHED_ALPHA)
        ax.imshow(layer, origin="upper", extent=extent, interpolation="nearest", zorder=1.5, gid=f"viewshed-{j}")
        r, c = t.position
        ax.plot(c, r, marker="o", markersize=ms * 2.0, color=color, markeredgecolor="white", markeredgewidth=1.5,
                linestyle="none", zorder=7.5, clip_on=False, gid=f"eye-{j}")
        share = 100.0 * float(seen.mean())
        handles.append(Patch(facecolor=matplotlib.colors.to_rgba(color, 0.55), edgecolor=color,
                             label=f"seen by threat {j} (eye {z:.0f} m, {share:.0f}% of the map)"))
    return handles


def _nice(x: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``x``."""
    p = 10.0 ** math.floor(math.log10(x))
    return max(m * p for m in (1.0, 2.0, 5.0) if m * p <= x)


def _draw_world_axes(ax, tmap, frame) -> None:
    """Ticks in world coordinates: easting/northing in the map's CRS (km when in metres), or lon/lat in degrees."""
    crs, tr, geographic = frame
    h, w = tmap.shape
    a, _, _, _, e, _ = tr
    x_left, y_top = tr.corner(0.0, 0.0)
    x_right, y_bottom = tr.corner(float(h), float(w))
    unit = 1.0 if geographic else 1000.0 * (1.0 / tmap.metres_per_unit("world axes"))

    def ticks(lo, hi):
        loc = MaxNLocator(nbins=5, steps=[1, 2, 2.5, 5, 10])
        return [v for v in loc.tick_values(lo / unit, hi / unit) if lo / unit <= v <= hi / unit]

    def fmt(v, step):  # as many decimals as the step needs (0.25 km: two), the same for every tick
        digits = 0
        while digits < 6 and abs(round(step, digits) - step) > 1e-9 * max(1.0, abs(step)):
            digits += 1
        return f"{v:.{digits}f}"

    xs = ticks(float(x_left), float(x_right))
    ys = ticks(float(y_bottom), float(y_top))
    if len(xs) >= 2:
        ax.set_xticks([(v * unit - float(x_left)) / a - 0.5 for v in xs],
                      [fmt(v, xs[1] - xs[0]) + ("°" if geographic else "") for v in xs])
    if len(ys) >= 2:
        ax.set_yticks([(v * unit - float(y_top)) / e - 0.5 for v in ys],
                      [fmt(v, ys[1] - ys[0]) + ("°" if geographic else "") for v in ys])
    if geographic:
        ax.set_xlabel("longitude (°)")
        ax.set_ylabel("latitude (°)")
    else:
        label = crs if len(crs) < 30 else "map CRS"
        ax.set_xlabel(f"easting (km, {label})")
        ax.set_ylabel(f"northing (km, {label})")


def _draw_scale_bar(ax, tmap, frame) -> None:
    """A scale bar in the lower left corner: a round number of metres or kilometres, about a fifth of the map."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # noqa: PLC0415

    cell = _cell_metres(tmap, frame)
    if not (cell > 0 and math.isfinite(cell)):
        return
    metres = _nice(0.2 * tmap.shape[1] * cell)
    text = f"{metres / 1000:g} km" if metres >= 1000 else f"{metres:g} m"
    bar = AnchoredSizeBar(ax.transData, metres / cell, text, "lower left", pad=0.4, borderpad=0.6, sep=3,
                          color="black", frameon=True, size_vertical=max(0.5, 0.008 * tmap.shape[0]),
                          fontproperties={"size": "small"})
    bar.patch.set_alpha(0.8)
    bar.set_zorder(9)
    bar.set_gid("scale-bar")
    ax.add_artist(bar)


def draw_terrain(ax, result, tmap, *, threats=None, views=None) -> list:
    """The terrain layers of a plan's picture (docs/geo.md): hillshade, what each threat's eye sees, world axes, scale.

    Nothing is drawn for a map without elevation or CRS: the picture stays as it was.  Returns the
    legend's entries.
    """
    h, w = tmap.shape
    extent = (-0.5, w - 0.5, h - 0.5, -0.5)
    handles = []
    elevation = _terrain(tmap)
    if elevation is not None:
        _draw_hillshade(ax, tmap, elevation, extent, zorder=0.5)
        views = terrain_viewsheds(result, tmap, threats) if views is None else views
        handles += _draw_viewsheds(ax, views, extent, tmap.shape)
    frame = _world_frame(tmap)
    if frame is not None:
        _draw_world_axes(ax, tmap, frame)
        _draw_scale_bar(ax, tmap, frame)
    return handles


def _legend_columns(ax, n: int) -> int:
    """As many legend columns as fit under the map's panel (about 2 inches each), at most 3."""
    spec = ax.get_subplotspec()
    panels = spec.get_gridspec().ncols if spec is not None else 1
    width = ax.figure.get_figwidth() / panels - 1.0
    return max(1, min(3, n, int(width // 2.0)))


def _figsize(shape, ncols: int = 1, nrows: int = 1) -> tuple[float, float]:
    h, w = shape
    side = 5.0 / max(h, w)
    # the legend (three columns) and the two-line title need some width even for a narrow map
    return (ncols * max(MIN_FIGURE_WIDTH, w * side + 1.8), nrows * (h * side + 2.6))


def plan_figure(result: PlanResult, tmap, *, losses: bool = False, **kwargs) -> Figure:
    """A new Figure showing one plan (keywords as for :func:`plot_plan`).

    ``losses=True`` adds, under the map, where survival was lost (:func:`plot_losses`): by source
    along the path, and per robot.  Off by default: the map alone stays as it was.
    """
    if not losses:
        return plot_plan(result, tmap, **kwargs).figure
    if result.losses is None:
        raise PlotError("this plan has no losses (a result without its map); plan it with sraf.plan")
    shape = harm_stack(tmap)[0].shape[1:]
    w, h = _figsize(shape)
    fig = Figure(figsize=(max(w, 7.0), h + 2.9), layout="constrained")
    FigureCanvasAgg(fig)
    outer = fig.add_gridspec(2, 1, height_ratios=[h, 2.9])
    plot_plan(result, tmap, fig.add_subplot(outer[0]), **kwargs)
    below = outer[1].subgridspec(1, 2, width_ratios=[3, 1])
    plot_losses(result, fig.add_subplot(below[0]), fig.add_subplot(below[1]))
    return fig


def loss_colors(sources) -> list[str]:
    """The colour of each source of :attr:`PlanResult.losses` (``"background"``, ``"threat t"``, ``"patrol j"``, ...).

    Threats take the palette in order, the patrols after them; the background is grey, the reshape
    cost near black, anything else light grey.
    """
    sources = list(sources)
    palette = LOSS_COLORS["threats"]
    n_threats = sum(1 for n in sources if n.startswith("threat "))
    out = []
    for name in sources:
        kind, _, index = name.partition(" ")
        if kind in ("threat", "patrol") and index.isdigit():
            out.append(palette[(int(index) + (n_threats if kind == "patrol" else 0)) % len(palette)])
        else:
            out.append(LOSS_COLORS.get(name, "#bbbbbb"))
    return out


def team_weakest(team) -> bool:
    return team_criterion(team).weakest


def _source_label(result: PlanResult, name: str) -> str:
    """A source's name, a threat's with where it stands (when the plan lists it)."""
    if not name.startswith("threat "):
        return name
    t = int(name.split()[1])
    if t >= len(result.threats):
        return name
    th = result.threats[t]
    r, c = th.position
    return f"{name} at ({r:g}, {c:g})" + (", line of sight" if th.line_of_sight else "")


def _loss(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.3g}"


def plot_losses(result: PlanResult, ax=None, robot_ax=None):
    """Where survival was lost (docs/model.md §6.3): ``-ln`` survival by source, along the path and per robot.

    ``ax`` gets a bar per step of :attr:`PlanResult.step_log_survival` (the pose entered, or the move
    made), stacked by source: the team's loss at that step (``tspr``; ``tsvi``: that step's weakest
    robot), the reshape cost included; the legend gives each source's total.  ``robot_ax``
    (optional) gets a bar per robot: its own ``-ln`` survival by source.  Only the sources that cost
    something are drawn; a loss of ``inf`` (survival 0) is drawn to the top of the axes, marked ``inf``.
    Default: a new Figure with both.  Returns ``ax``.
    """
    lo = result.losses
    if lo is None:
        raise PlotError("this plan has no losses (a result without its map); plan it with sraf.plan")
    if ax is None:
        fig = Figure(figsize=(8.0, 3.2), layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.add_gridspec(1, 2, width_ratios=[3, 1])
        ax, robot_ax = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    names, by_step, by_robot, total = lo["sources"], lo["by_step"], lo["by_robot"], lo["total"]
    colors = loss_colors(names)
    shown = [s for s in range(len(names)) if total[s] > 0] or [0]
    counts_start = result.settings.move.counts_start
    x = np.arange(len(by_step)) + (0 if counts_start else 1)
    finite = np.where(np.isinf(by_step), 0.0, by_step)
    top = float(finite.sum(axis=1).max()) if len(finite) else 0.0
    top = top * 1.15 if top > 0 else 1.0
    bottom = np.zeros(len(x))
    for s in shown:
        v = np.where(np.isinf(by_step[:, s]), top - bottom, finite[:, s])
        ax.bar(x, v, bottom=bottom, width=0.8, color=colors[s], edgecolor="none",
               label=f"{_source_label(result, names[s])}: {_loss(total[s])}",
               gid=f"loss-{names[s].replace(' ', '-')}")
        bottom += v
    for n in np.flatnonzero(np.isinf(by_step).any(axis=1)):
        ax.text(x[n], top, "inf", ha="center", va="bottom", fontsize=8)
    ax.set_ylim(0, top)
    ax.set_xlim(-0.7, len(result.poses) - 0.3)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("step (the pose entered)" if counts_start else "step (the move into that pose)")
    ax.set_ylabel("-ln survival lost")
    whom = "each step's weakest robot" if team_weakest(result.settings.team) else "the team"
    ax.set_title(f"where survival was lost, {whom}: -ln {_loss(float(total.sum()))} in all", fontsize=9.5)
    ax.legend(loc="upper left", fontsize="small", frameon=False, ncol=max(1, min(3, math.ceil(len(shown) / 3))),
              title="source: total -ln", title_fontsize="small")
    if robot_ax is not None:
        k = by_robot.shape[0]
        ys = np.arange(k)
        fin = np.where(np.isinf(by_robot), 0.0, by_robot)
        right = float(fin.sum(axis=1).max()) if k else 0.0
        right = right * 1.45 if right > 0 else 1.0  # room for the totals written after the bars
        left = np.zeros(k)
        for s in shown:
            v = np.where(np.isinf(by_robot[:, s]), right - left, fin[:, s])
            robot_ax.barh(ys, v, left=left, height=0.7, color=colors[s], edgecolor="none")
            left += v
        for i in range(k):
            robot_ax.text(min(left[i], right), i, f" {_loss(float(by_robot[i].sum()))}", va="center", ha="left",
                          fontsize=8, clip_on=False)
        robot_ax.set_yticks(ys, [f"robot {i}" for i in range(k)])
        for i, lab in enumerate(robot_ax.get_yticklabels()):
            lab.set_color(robot_color(i))
        robot_ax.set_ylim(k - 0.4, -0.6)
        robot_ax.set_xlim(0, right)
        robot_ax.set_xlabel("-ln survival")
        robot_ax.set_title("per robot", fontsize=9.5)
    return ax


def losses_figure(result: PlanResult) -> Figure:
    """A new Figure of where a plan's survival was lost (:func:`plot_losses`: along the path and per robot)."""
    return plot_losses(result).figure


def save_figure(fig: Figure, path: Path, dpi: int) -> None:
    """Write ``fig`` atomically in the format of ``path``'s extension; the same figure gives the same bytes."""
    fmt = FIGURE_FORMATS[path.suffix.lower()]
    # dates, random SVG ids and the writer's version would make every file different: pin them
    metadata = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None, "ModDate": None}}[fmt]
    with matplotlib.rc_context({"svg.hashsalt": "sraf"}):
        atomic_write(path, lambda p: fig.savefig(p, format=fmt, dpi=dpi, metadata=metadata))


def save_plan_figure(result: PlanResult, tmap, path, *, dpi: int = 100, **kwargs) -> Figure:
    """Write a picture of a plan to ``path`` (.png, .svg or .pdf, by extension) and return the Figure.

    The file is written atomically; the same plan gives the same bytes.

    Raises
    ------
    PlotError
        Unknown extension or missing directory (checked before drawing).
    """
    path = check_figure_path(path)
    fig = plan_figure(result, tmap, **kwargs)
    save_figure(fig, path, dpi)
    return fig


def plan_png(result: PlanResult, tmap, *, dpi: int = 80, **kwargs) -> bytes:
    """The picture of a plan as PNG bytes (what Jupyter shows for a :class:`PlanResult`)."""
    fig = plan_figure(result, tmap, **kwargs)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def plot_plans(results, tmap, path=None, *, titles=None, ncols: int | None = None, dpi: int = 100,
               footprints: int = 3, threats=None) -> Figure:
    """Several plans on the same map side by side (e.g. discrete vs continuous), with one colorbar.

    Parameters
    ----------
    results : sequence of PlanResult
    tmap : ThreatMap or array_like
    path : str or Path, optional
        Also write the figure there (.png, .svg, .pdf), atomically.
    titles : sequence of str, optional
        One per plan; default each plan's formation, criteria and objective.  A title that does
        not give the survival is followed by the plan's objective and team survival under its model.
    ncols : int, optional
        Panels per row (default: all in one row, at most 3).
    threats : list, optional
        Threat sources drawn on every panel (as for :func:`plot_plan`); default each plan's or the map's.

    Each panel draws its plan's threats (:func:`sraf.plot.style.plan_threats`); the figure has one
    legend, below the panels, with every entry any panel needs.
    """
    results = list(results)
    if not results:
        raise PlotError("plot_plans needs at least one plan")
    if titles is not None and len(titles) != len(results):
        raise PlotError(f"plot_plans: {len(titles)} titles for {len(results)} plans")
    if path is not None:
        path = check_figure_path(path)
    shape = harm_stack(tmap)[0].shape[1:]
    ncols = min(3, len(results)) if ncols is None else max(1, int(ncols))
    nrows = math.ceil(len(results) / ncols)
    w, _ = _figsize(shape, ncols, nrows)
    side = 5.0 / max(shape)
    # each row: its map, a title of up to three lines and the axis labels; below them one legend for all
    fig = Figure(figsize=(w, nrows * (shape[0] * side + 1.5) + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    handles: dict[str, object] = {}
    for n, ax in enumerate(axes.ravel()):
        if n >= len(results):
            ax.set_axis_off()
            continue
        plot_plan(results[n], tmap, ax, footprints=footprints, colorbar=False, legend=True,
                  title=None if titles is None else titles[n], threats=threats)
        # one legend for the figure: every entry of every panel, once (panels may differ in team size,
        # marks and threats)
        for hnd in ax._sraf_handles:
            label = re.sub(r", step \d+$", "", hnd.get_label())  # panels draw their own steps' lines of sight
            if label not in handles:
                hnd.set_label(label)
                handles[label] = hnd
        ax.get_legend().remove()
    im = axes[0, 0].images[0]
    fig.colorbar(im, ax=axes.ravel().tolist(), label="harm probability", shrink=0.85)
    fig.legend(handles=list(handles.values()), loc="outside lower center", ncol=max(1, min(len(handles), 3 * ncols)),
               fontsize="small", frameon=False, handlelength=2.2, columnspacing=1.2)
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


class _CanvasGifWriter(AbstractMovieWriter):
    """matplotlib's PillowWriter, but each frame is the canvas as blitted instead of a full redraw of the figure."""

    def setup(self, fig, outfile, dpi=None):
        super().setup(fig, outfile, dpi=dpi)
        self._images: list = []

    def grab_frame(self, **savefig_kwargs):
        canvas = self.fig.canvas
        w, h = canvas.get_width_height()
        rgba = Image.frombuffer("RGBA", (w, h), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
        self._images.append(rgba.convert("RGB"))  # opaque frames: RGB quantises better to GIF's palette

    def finish(self):
        # exactly what PillowWriter.finish writes
        self._images[0].save(self.outfile, save_all=True, append_images=self._images[1:],
                             duration=int(1000 / self.fps), loop=0)


def robot_survival_so_far(result: PlanResult) -> np.ndarray:
    """Each robot's survival probability up to and including each pose: shape ``(poses, robots)``.

    The planner's own per-step values; the last row is the plan's ``robot_survival``.
    """
    rows = np.asarray(result.step_log_survival, dtype=float)
    cum = np.cumsum(rows, axis=0) if len(rows) else np.zeros((0, len(result.cells[0])))
    if len(cum) < len(result.poses):  # continuous: a row per move, none for the start
        cum = np.concatenate([np.zeros((1, cum.shape[1])), cum])
    return np.exp(cum)


#: the smallest text of an animation's survival bars (points): read at 100 % on a GIF of 80 dpi
BAR_FONT = 9.5


def _survival_panel(ax, k: int, names):
    """Horizontal bars, one for the team and one per robot (0 to 1), whose widths the frames update."""
    ys = np.arange(k + 1)
    colors = ["#303030"] + [robot_color(i) for i in range(k)]
    ax.barh(ys, np.ones(k + 1), color="#e6e6e6", height=0.7, zorder=1)
    bars = ax.barh(ys, np.zeros(k + 1), color=colors, height=0.7, edgecolor=OUTLINE_COLOR, linewidth=0.5, zorder=2)
    texts = [ax.text(0.02, y, "", va="center", ha="left", fontsize=BAR_FONT, zorder=3,
                     bbox=dict(boxstyle="round,pad=0.1", facecolor="white", edgecolor="none", alpha=0.8)) for y in ys]
    ax.set_yticks(ys, names)
    ax.set_ylim(k + 0.6, -0.6)
    ax.set_xlim(0, 1)
    ax.set_xticks([0, 0.5, 1])
    ax.set_xlabel("survival so far", fontsize=BAR_FONT)
    ax.tick_params(labelsize=BAR_FONT)
    return list(bars), texts


def _attach_panel(fig, ax, side, k: int) -> None:
    """Put the survival bars beside the map: their top level with the map's, just right of its colourbar."""
    renderer = fig.canvas.get_renderer()
    fw, fh = fig.bbox.width, fig.bbox.height
    box = ax.get_position()
    right = max([box.x1] + [c.get_tightbbox(renderer).x1 / fw for c in ax.child_axes])
    labels = max((t.get_window_extent(renderer).width for t in side.get_yticklabels()), default=40.0) / fw
    left = right + labels + 0.03
    height = min(box.height, (0.32 * (k + 1) + 0.1) * fig.dpi / fh)
    width = max(0.05, 0.98 - left)
    side.set_position([left, box.y1 - height, width, height])


def animate_plan(result: PlanResult, tmap, path, *, max_frames: int = 40, fps: float = 4.0, dpi: int = 80,
                 on_progress=None, threats=None) -> int:
    """Write a GIF of the team moving along its plan, with the team's and each robot's survival so far.

    Each robot in its own colour (as in :func:`plot_plan`), the map of the
    current step (a stack ``(T, H, W)`` shows the map each step is read on),
    bars of the team's and each robot's survival so far, and a legend.  Long
    paths are subsampled to at most ``max_frames`` frames (the start and the
    goal always included), so a GIF stays small.  Deterministic: the same plan
    gives the same bytes.  ``on_progress(i, n)`` is called after frame ``i`` of ``n``.

    Returns
    -------
    int
        The number of frames written.
    """
    path = check_animation_path(path)
    if max_frames < 2:
        raise PlotError(f"max_frames must be at least 2, got {max_frames}")
    if not (fps > 0 and math.isfinite(fps)):
        raise PlotError(f"fps must be a positive number, got {fps}")
    stack, obstacles = harm_stack(tmap)
    after = result.settings.after
    cells = np.array(result.cells)
    n, k = cells.shape[:2]
    frames = [int(t) for t in np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))]
    surv = survival_so_far(result)  # the planner's own numbers, not recomputed
    per_robot = robot_survival_so_far(result)
    marks = {m.step: m for m in step_marks(result)}
    shape = stack.shape[1:]

    w, h = _figsize(shape)
    fig = Figure(figsize=(w + 3.0, max(h + 0.3, 1.6 + 0.35 * k)), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(fig.add_gridspec(1, 2, width_ratios=[w, 2.8])[0, 0])  # the second column: the bars' room
    side = fig.add_axes([0.8, 0.5, 0.15, 0.3])  # placed beside the map once the layout is done (_attach_panel)
    side.set_in_layout(False)
    plot_plan(result, tmap, ax, footprints=0, legend=False, title="", labels=False, threats=threats)
    tracks = plan_threats(threats, tmap, result)
    walking = [j for j, tr in enumerate(tracks) if tr.moves]
    for line in ax.lines:
        gid = line.get_gid() or ""
        if gid.startswith("robot-"):
            line.set_alpha(0.35)  # the full plan stays faint; the travelled part is drawn on top
        elif gid.startswith("sight-") and walking:
            line.set_visible(False)  # drawn from where a patrol stood at one step: wrong in every other frame
    image = ax.images[0]
    lw = _line_width(shape)
    offsets = path_offsets(k)
    done = [ax.plot([], [], color=robot_color(i), linestyle=robot_dashes(i), linewidth=lw * 1.3, zorder=6,
                    path_effects=_halo(lw * 1.3 + 2.0))[0] for i in range(k)]
    now = _footprint_patches(cells[0], lw=lw)
    for p in now:
        p.set_zorder(6)
        ax.add_patch(p)
    ms = _marker_size(shape)
    # the robots now: filled discs, larger than the start's rings and with a heavy edge
    robots = ax.scatter(cells[0, :, 1], cells[0, :, 0], s=(ms * 1.35) ** 2, c=[robot_color(i) for i in range(k)],
                        edgecolors="black", linewidths=1.8, zorder=11)
    by_gid = {a.get_gid(): a for a in (*ax.lines, *ax.patches)}
    guards = [(tracks[j], by_gid.get(f"threat-{j}"), by_gid.get(f"threat-range-{j}")) for j in walking]
    bars, texts = _survival_panel(side, k, ["team"] + [f"robot {i}" for i in range(k)])
    head = ax.set_title("", fontsize="medium")
    s = result.settings
    name = f"{result.formation.name}, {result.formation.robots} robots; {s.team}/{s.path}, {s.model} model"
    handles = _robot_handles(k) + [
        Line2D([], [], marker="o", linestyle="none", color="#bbbbbb", markeredgecolor="black", markeredgewidth=1.8,
               markersize=10, label="robot now"),
        Line2D([], [], marker="o", linestyle="none", color="white", markeredgecolor=OUTLINE_COLOR, markeredgewidth=2.0,
               markersize=9, label="start (ring)")]
    if tracks:
        handles.append(Line2D([], [], marker="X", color="black", markeredgecolor="white", markersize=9,
                              linestyle="none", label="threat (now)" if walking else "threat"))
    if walking:
        handles.append(Line2D([], [], color=THREAT_COLOR, linestyle=":", linewidth=1.4,
                              path_effects=_halo(2.8, OUTLINE_COLOR), label="patrol's walk"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=min(4, len(handles)),
              fontsize="small", frameon=False)

    moving = [*done, *now, robots, head, *bars, *texts, *(a for _, *arts in guards for a in arts if a is not None)]
    if len(stack) > 1:
        for cax in ax.child_axes:  # the colourbar names the map of the step each frame shows (in its title)
            cax.set_ylabel("harm probability (the map of the step)")
        # the map changes with the step: drawn per frame too, and then whatever lies on it (obstacles,
        # the faint plan, threats), in their own order, so that the new map does not hide them
        drawn = set(map(id, moving))
        over = sorted((a for a in (*ax.images[1:], *ax.patches, *ax.lines, *ax.collections, *ax.texts)
                       if id(a) not in drawn),
                      key=lambda a: a.get_zorder())
        moving[:0] = [image, *over]
    for a in moving:  # drawn per frame on top of a cached background (blitting), not by a full redraw
        a.set_animated(True)

    def draw(t: int):
        if len(stack) > 1:
            image.set_data(stack[map_index(t, len(stack), after)])
        for i, line in enumerate(done):
            line.set_data(cells[: t + 1, i, 1] + offsets[i, 1], cells[: t + 1, i, 0] + offsets[i, 0])
        for tr, centre, ring in guards:
            th = tr.at(t)
            if centre is not None:
                centre.set_data([th.col], [th.row])
            if ring is not None:
                ring.set_center((th.col, th.row))
        for p, (r, c) in zip(now, cells[t]):
            p.set_xy((c - 0.5, r - 0.5))
        robots.set_offsets(np.column_stack([cells[t, :, 1], cells[t, :, 0]]))
        for bar, text, p in zip(bars, texts, [surv[t], *per_robot[t]]):
            bar.set_width(p)
            text.set_text(f"{p:.4g}")
        note = ""
        if t in marks:
            m = marks[t]
            note = f" ({m.kind} about robot {m.robot})" if m.kind == "rotation" else f" ({m.kind})"
        if len(stack) > 1:
            note += f"; map {map_index(t, len(stack), after)}"
        head.set_text(f"{name}\nstep {t}/{n - 1}{note}: team survival so far {surv[t]:.4g}")

    # lay out once, with a title of the final size, then freeze the layout and cache the static picture
    fig.set_dpi(dpi)
    draw(frames[-1])
    fig.canvas.draw()
    fig.set_layout_engine("none")
    _attach_panel(fig, ax, side, k)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def write(tmp: Path) -> None:
        writer = _CanvasGifWriter(fps=fps)
        with writer.saving(fig, str(tmp), dpi):
            for i, t in enumerate(frames):
                fig.canvas.restore_region(background)
                draw(t)
                for a in moving:
                    fig.draw_artist(a)
                writer.grab_frame()
                if on_progress is not None:
                    on_progress(i + 1, len(frames))

    atomic_write(path, write)
    return len(frames)
