"""Pictures: plan figures and animations, the figures of experiments, and the browser viewer.

The names below load matplotlib on first use, not on ``import sraf.plot``:
:mod:`sraf.plot.style` (robot colours, step marks) is light enough for the
evaluators and the simulator to import.
"""

from importlib import import_module

__all__ = ["plot_plan", "plan_figure", "save_plan_figure", "plot_plans", "animate_plan", "survival_so_far", "HARM_CMAP",
           "plan_html", "front_html", "save_html"]

_WHERE = {"plan_html": "viewer", "front_html": "viewer", "save_html": "viewer"}


def __getattr__(name: str):
    if name in __all__:
        return getattr(import_module(f"{__name__}.{_WHERE.get(name, 'plans')}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
