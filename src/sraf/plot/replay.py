"""The drawing of an IR-SIM replay's GIF (:func:`sraf.evaluate.replay.replay`), in the style of sraf's plan pictures.

The replay (the evaluate layer) runs the simulator and returns what the robots drove; it asks
:mod:`sraf.notebook`'s registry how to draw (filled by :mod:`sraf.plot.notebook` when ``sraf`` is
imported: this module is loaded when a GIF is first drawn), so that the evaluators never import
plotting.
"""

from __future__ import annotations

import numpy as np

from ..model.maps import ThreatMap
from ..model.timeline import map_index
from ..settings import settings_of
from .style import robot_color

__all__ = ["replay_background"]


def replay_background(env, tmap: ThreatMap, xs: np.ndarray, ys: np.ndarray, result=None, stack=None):
    """The GIF in the style of sraf's plan pictures: harm map with colourbar, each robot's plan in its colour.

    The planned paths are drawn faint, under the trajectories IR-SIM's robots
    drive (in the same colours).  Over a map stack the map drawn is the one of the
    step the team is making (the map its move leaves under).  Returns ``caption(step)``, which sets the
    title: the waypoint the team is heading for and, for a PlanResult, the
    team's survival so far under the plan's model, and draws the recorded
    trajectories ``rec`` (per robot, rows ``(t, x, y, heading)``) so far.
    """
    # matplotlib only when a GIF is drawn: the evaluators import without it
    from matplotlib import patheffects
    from matplotlib.colors import ListedColormap

    from .plans import HARM_CMAP, OBSTACLE_COLOR, survival_so_far

    ax = env._env_plot.ax
    h, w = tmap.shape
    res, (ox, oy) = tmap.resolution, tmap.origin
    extent = (ox, ox + w * res, oy, oy + h * res)
    im = ax.imshow(tmap.harm, cmap=HARM_CMAP, vmin=0.0, vmax=1.0, extent=extent, origin="upper", zorder=0,
                   interpolation="nearest")
    if tmap.obstacles is not None and tmap.obstacles.any():
        ax.imshow(np.ma.masked_where(~tmap.obstacles, np.ones(tmap.shape)), cmap=ListedColormap([OBSTACLE_COLOR]),
                  vmin=0, vmax=1, extent=extent, origin="upper", zorder=0.5, interpolation="nearest")
    halo = [patheffects.withStroke(linewidth=4.0, foreground="white")]
    for i in range(xs.shape[1]):
        ax.plot(xs[:, i], ys[:, i], "--", color=robot_color(i), lw=1.6, zorder=1, label=f"robot {i}")
    # what the robots drove, drawn by sraf (solid, over the dashed plan), updated with each frame
    driven = [ax.plot([], [], "-", color=robot_color(i), lw=2.2, zorder=2, path_effects=halo)[0]
              for i in range(xs.shape[1])]
    ax.figure.colorbar(im, ax=ax, label="harm probability", shrink=0.8)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=min(4, xs.shape[1]), fontsize=10, frameon=False,
              title="dashed: plan, solid: driven in IR-SIM", title_fontsize=10)
    surv = survival_so_far(result) if hasattr(result, "step_log_survival") else None
    model = settings_of(result).model if surv is not None else None
    n = xs.shape[0] - 1

    after = settings_of(result).after

    def caption(step: int, rec) -> None:
        if stack is not None and stack.steps > 1:
            im.set_data(stack.maps[map_index(max(step - 1, 0), stack.steps, after)].harm)
        for line, rows in zip(driven, rec):
            line.set_data([r[1] for r in rows], [r[2] for r in rows])
        text = f"IR-SIM replay: heading for step {step}/{n}"
        if surv is not None:
            text += f"\nplanned team survival so far {surv[step]:.4g} ({model} model)"
        ax.set_title(text, fontsize=11)

    return caption

