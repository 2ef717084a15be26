"""Pictures of plans: the harm map with each robot's path, side-by-side comparisons, and GIF animations.

Headless and free of pyplot state: every figure is a
:class:`matplotlib.figure.Figure` drawn with the Agg renderer, so this module
works on servers and in threads.  The map is drawn as in the paper's Figs. 5-6,
from light blue (harm 0) to black (harm 1); axes are ``x = column`` and
``y = row`` with row 0 at the top (the direction of travel); robots' paths
are red lines through the cells' centres.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.animation import AbstractMovieWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LinearSegmentedColormap, ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, PathPatch, Rectangle
from matplotlib.path import Path as MplPath
from matplotlib.ticker import MaxNLocator
from PIL import Image

from ..errors import SrafError
from ..formats.files import atomic_write
from ..model.maps import ThreatMap, as_threat_map
from ..model.moves import move_model
from ..numbers import fmt_prob
from ..search.planner import PlanResult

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
    "save_plan_figure",
    "plot_plans",
    "animate_plan",
]

#: Harm 0 is light blue, harm 1 black (the paper's Figs. 5-6).
HARM_CMAP = LinearSegmentedColormap.from_list("sraf_harm", ["#add8e6", "#000000"])
#: Figure formats by file extension.
FIGURE_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
#: Animation formats by file extension.
ANIMATION_FORMATS = {".gif": "gif"}

PATH_COLOR = "#e8000b"
START_COLOR = "#00c040"
GOAL_COLOR = "#ffd000"
FOOTPRINT_COLOR = "#ff8c00"
OBSTACLE_COLOR = "#8c8c8c"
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
    return move_model(result.settings["model"]).step_log_survival(as_threat_map(tmap), np.asarray(result.cells))


def survival_so_far(result: PlanResult, tmap=None) -> np.ndarray:
    """Team survival probability of the path up to and including each pose (one value per pose).

    The team survives the prefix when every robot survives every step so far
    (robots' harms independent).  The last value is the plan's
    ``team_survival``; when the model counts only moves (continuous) the first
    is 1 (no move yet).  ``tmap`` as for :func:`step_log_survival`.
    """
    rows = step_log_survival(result, tmap)
    cum = np.cumsum(rows.sum(axis=1))  # ln s <= 0, so sums of -inf stay -inf, never NaN
    if not move_model(result.settings["model"]).counts_start:
        cum = np.concatenate([[0.0], cum])
    return np.exp(cum)


# --------------------------------------------------------------------------- drawing

def _title(result: PlanResult) -> str:
    s, f = result.settings, result.formation
    rot = "rigid" if f.rotation_step == 0 else f"rotating {f.rotation_step}\N{DEGREE SIGN}"
    return (f"{f.name}, {f.robots} robots, {rot}\n"
            f"team {s.get('team')}, path {s.get('path')}, {s.get('model')} model: "
            f"objective {fmt_prob(result.objective, result.log_objective)}")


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
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    ax.set_aspect("equal")
    return im


def _footprint_patches(cells, color, *, linestyle="-", lw=1.6):
    return [Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor=color, linewidth=lw, linestyle=linestyle)
            for r, c in cells]


def _line_width(tmap: ThreatMap) -> float:
    return float(np.clip(40.0 / max(tmap.shape), 0.8, 2.5))


def plot_plan(result: PlanResult, tmap, ax=None, *, footprints: int = 3, title: str | None = None,
              colorbar: bool = True, legend: bool = True):
    """Draw a plan on its map and return the matplotlib Axes.

    Parameters
    ----------
    result : PlanResult
        The plan (from :func:`sraf.plan`).
    tmap : ThreatMap or array_like
        The map it was planned on.
    ax : matplotlib Axes, optional
        Where to draw; default a new Agg :class:`~matplotlib.figure.Figure`.
    footprints : int
        Footprints (the formation's cells) drawn between the start and the goal
        footprints, evenly spaced along the path.
    title : str, optional
        Default: formation, criteria and objective.
    colorbar, legend : bool
        Draw the harm colorbar and the legend.
    """
    tmap = as_threat_map(tmap)
    if ax is None:
        fig = Figure(figsize=_figsize(tmap.shape), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
    im = _draw_map(ax, tmap)
    lw = _line_width(tmap)
    cells = np.array(result.cells)  # (T, k, 2)
    steps = _footprint_steps(len(cells), footprints)
    for t in steps[1:-1]:
        for p in _footprint_patches(cells[t], FOOTPRINT_COLOR, linestyle="--", lw=lw * 0.7):
            ax.add_patch(p)
    for i in range(cells.shape[1]):
        ax.plot(cells[:, i, 1], cells[:, i, 0], color=PATH_COLOR, linewidth=lw, solid_capstyle="round", zorder=3)
    for p in _footprint_patches(cells[0], START_COLOR, lw=lw):
        ax.add_patch(p)
    for p in _footprint_patches(cells[-1], GOAL_COLOR, lw=lw):
        ax.add_patch(p)
    ms = float(np.clip(160.0 / max(tmap.shape), 6, 10))
    ax.plot(cells[0, 0, 1], cells[0, 0, 0], "o", color=START_COLOR, markeredgecolor="white", markersize=ms, zorder=4)
    ax.plot(cells[-1, 0, 1], cells[-1, 0, 0], "*", color=GOAL_COLOR, markeredgecolor="black",
            markersize=ms * 1.5, zorder=4)
    ax.set_title(_title(result) if title is None else title, fontsize="medium")
    if colorbar:
        ax.figure.colorbar(im, ax=ax, label="harm probability", shrink=0.85)
    if legend:
        handles = [
            Line2D([], [], color=PATH_COLOR, linewidth=2, label="robot paths"),
            Line2D([], [], marker="o", linestyle="none", color=START_COLOR, markeredgecolor="white",
                   markersize=8, label="start (robot 0)"),
            Line2D([], [], marker="*", linestyle="none", color=GOAL_COLOR, markeredgecolor="black",
                   markersize=10, label="goal (robot 0)"),
            Patch(fill=False, edgecolor=FOOTPRINT_COLOR, linestyle="--", label="formation en route"),
        ]
        if tmap.obstacles is not None and tmap.obstacles.any():
            handles.append(Patch(facecolor=OBSTACLE_COLOR, edgecolor="#3c3c3c", hatch="///", label="obstacle"))
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=min(3, len(handles)),
                  fontsize="small", frameon=False)
    return ax


def _figsize(shape, ncols: int = 1, nrows: int = 1) -> tuple[float, float]:
    h, w = shape
    side = 5.0 / max(h, w)
    return (ncols * (w * side + 1.6), nrows * (h * side + 2.0))


def plan_figure(result: PlanResult, tmap, **kwargs) -> Figure:
    """A new Figure showing one plan (keywords as for :func:`plot_plan`)."""
    return plot_plan(result, tmap, **kwargs).figure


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


def plot_plans(results, tmap, path=None, *, titles=None, ncols: int | None = None, dpi: int = 100,
               footprints: int = 3) -> Figure:
    """Several plans on the same map side by side (e.g. discrete vs continuous), with one colorbar.

    Parameters
    ----------
    results : sequence of PlanResult
    tmap : ThreatMap or array_like
    path : str or Path, optional
        Also write the figure there (.png, .svg, .pdf), atomically.
    titles : sequence of str, optional
        One per plan; default each plan's formation, criteria and objective.
    ncols : int, optional
        Panels per row (default: all in one row, at most 3).
    """
    results = list(results)
    if not results:
        raise PlotError("plot_plans needs at least one plan")
    if titles is not None and len(titles) != len(results):
        raise PlotError(f"plot_plans: {len(titles)} titles for {len(results)} plans")
    if path is not None:
        path = check_figure_path(path)
    tmap = as_threat_map(tmap)
    ncols = min(3, len(results)) if ncols is None else max(1, int(ncols))
    nrows = math.ceil(len(results) / ncols)
    fig = Figure(figsize=_figsize(tmap.shape, ncols, nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for n, ax in enumerate(axes.ravel()):
        if n >= len(results):
            ax.set_axis_off()
            continue
        plot_plan(results[n], tmap, ax, footprints=footprints, colorbar=False, legend=n == 0,
                  title=None if titles is None else titles[n])
    im = axes[0, 0].images[0]
    fig.colorbar(im, ax=axes.ravel().tolist(), label="harm probability", shrink=0.85)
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


def animate_plan(result: PlanResult, tmap, path, *, max_frames: int = 40, fps: float = 4.0, dpi: int = 80,
                 on_progress=None) -> int:
    """Write a GIF of the team moving along its plan, with the team's survival probability so far.

    Long paths are subsampled to at most ``max_frames`` frames (the start and
    the goal always included), so a GIF stays small.  Deterministic: the same
    plan gives the same bytes.  ``on_progress(i, n)`` is called after frame ``i`` of ``n``.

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
    tmap = as_threat_map(tmap)
    cells = np.array(result.cells)
    n = len(cells)
    frames = [int(t) for t in np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))]
    surv = survival_so_far(result)  # the planner's own numbers, not recomputed

    fig = Figure(figsize=_figsize(tmap.shape), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    plot_plan(result, tmap, ax, footprints=0, legend=False, title="")
    for line in ax.lines[: cells.shape[1]]:  # the full plan stays faint; the travelled part is drawn on top
        line.set_alpha(0.3)
    lw = _line_width(tmap)
    done = [ax.plot([], [], color=PATH_COLOR, linewidth=lw * 1.3, zorder=5)[0] for _ in range(cells.shape[1])]
    now = _footprint_patches(cells[0], FOOTPRINT_COLOR, lw=lw * 1.2)
    for p in now:
        p.set_zorder(6)
        ax.add_patch(p)
    ms = float(np.clip(140.0 / max(tmap.shape), 3, 8))
    robots = ax.plot([], [], "o", color=PATH_COLOR, markeredgecolor="white", markersize=ms, zorder=7)[0]
    head = ax.set_title("", fontsize="medium")
    name = f"{result.formation.name}, {result.formation.robots} robots, {result.settings.get('model')} model"

    moving = [*done, *now, robots, head]
    for a in moving:  # drawn per frame on top of a cached background (blitting), not by a full redraw
        a.set_animated(True)

    def draw(t: int):
        for i, line in enumerate(done):
            line.set_data(cells[: t + 1, i, 1], cells[: t + 1, i, 0])
        for p, (r, c) in zip(now, cells[t]):
            p.set_xy((c - 0.5, r - 0.5))
        robots.set_data(cells[t, :, 1], cells[t, :, 0])
        head.set_text(f"{name}\nstep {t}/{n - 1}: team survival so far {surv[t]:.4g}")

    # lay out once, with a title of the final size, then freeze the layout and cache the static picture
    fig.set_dpi(dpi)
    draw(frames[-1])
    fig.canvas.draw()
    fig.set_layout_engine("none")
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
