"""The notebook display of sraf's results (registered in :mod:`sraf.notebook` when ``sraf`` is imported).

Registering imports no matplotlib: each renderer imports its figure code on first use.
"""

from __future__ import annotations

from ..errors import NoPathError
from ..notebook import register

__all__ = ["plan_png_repr", "plan_html_repr", "front_png_repr", "front_html_repr", "ranked_png_repr",
           "ranked_html_repr", "replay_color", "replay_gif_drawing"]


def plan_png_repr(res):
    """A plan's picture, on the map it was planned on."""
    if res.threat_map is None:
        return None
    from .plans import plan_png
    return plan_png(res, res.threat_map)


def plan_html_repr(res):
    """A plan's browser viewer, inline (in an iframe, so that its page keeps its own ids and styles)."""
    if res.threat_map is None:
        return None
    from .viewer import inline_html, plan_html
    return inline_html(plan_html(res, res.threat_map))


def front_png_repr(front):
    """A front's figure."""
    import io

    from .front import front_figure
    buf = io.BytesIO()
    front_figure(front).savefig(buf, format="png", dpi=80, metadata={"Software": None})
    return buf.getvalue()


def front_html_repr(front):
    """A front in the browser viewer, inline: its chart, each point opening its plan."""
    tmap = front.points[-1].plan.threat_map if front.points else None
    if tmap is None:
        return None
    from .viewer import front_html, inline_html
    return inline_html(front_html(front, tmap))


def _best(ranked):
    try:
        return ranked.best
    except NoPathError:
        return None


def ranked_png_repr(ranked):
    """A comparison's (or a choice's) best plan."""
    best = _best(ranked)
    return None if best is None else plan_png_repr(best)


def ranked_html_repr(ranked):
    """A comparison's table and its best plan's viewer."""
    best = _best(ranked)
    if best is None or best.threat_map is None:
        return None
    from .viewer import comparison_html, inline_html
    return inline_html(comparison_html(ranked, best.threat_map))


for _kind, _png, _html in (("plan", plan_png_repr, plan_html_repr), ("front", front_png_repr, front_html_repr),
                           ("ranked", ranked_png_repr, ranked_html_repr)):
    register(_kind, "png", _png)
    register(_kind, "html", _html)


# The IR-SIM replay (sraf.evaluate.replay, a layer below plotting) asks this registry how it is drawn:
# each robot's colour in its world file, and the GIF's picture under the simulator's robots.
def replay_color(i: int) -> str:
    """Robot ``i``'s colour, as in the plan pictures (:func:`sraf.plot.style.robot_color`)."""
    from .style import robot_color
    return robot_color(i)


def replay_gif_drawing(args: tuple):
    """:func:`sraf.plot.replay.replay_background` of ``(env, tmap, xs, ys, result, stack)``: its ``caption``."""
    from .replay import replay_background
    return replay_background(*args)


register("replay", "color", replay_color)
register("replay", "gif", replay_gif_drawing)
