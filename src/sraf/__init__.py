"""sraf: survivability-optimal paths and formations for robot teams crossing threat maps.

Implements (and extends) Shapira & Agmon, *Path Planning for Optimizing
Survivability of Multi-Robot Formation in Adversarial Environments* (IROS 2015).

>>> import sraf
>>> res = sraf.plan(sraf.paper_environment(0), "column", robots=3)
>>> 0.0 < res.objective <= 1.0
True
"""

from .errors import FormationError, MapError, NoPathError, ResourceError, SettingsError, SrafError
from .plot import notebook as _notebook  # noqa: F401  (registers what Jupyter shows for results; loads no numpy)

__all__ = [
    "plan",
    "run_plan",
    "front",
    "mission",
    "MissionResult",
    "Front",
    "FrontPoint",
    "MapStack",
    "Patrol",
    "patrol_stack",
    "choose",
    "compare",
    "PlanSettings",
    "PlanResult",
    "Choice",
    "Comparison",
    "Row",
    "ThreatMap",
    "Threat",
    "threat_field",
    "paper_environment",
    "visibility",
    "Formation",
    "make_formation",
    "BUILTINS",
    "SrafError",
    "MapError",
    "FormationError",
    "SettingsError",
    "NoPathError",
    "ResourceError",
]

__version__ = "0.2.0"

#: names imported when first used: a plain plan never loads the plans over time and their
#: compiled kernels (start-up time, bench B11), and ``import sraf`` loads neither numpy nor
#: numba, so that the command line's Ctrl-C handler is in place before they load (a Ctrl-C
#: while they do is "sraf: interrupted", exit 130, not a traceback)
_LAZY = {
    **dict.fromkeys(("BUILTINS", "Formation", "make_formation"), "model.formation"),
    **dict.fromkeys(("Threat", "ThreatMap", "paper_environment", "threat_field"), "model.maps"),
    **dict.fromkeys(("MapStack", "Patrol", "patrol_stack"), "model.timeline"),
    **dict.fromkeys(("PlanResult", "plan", "run_plan"), "search.planner"),
    **dict.fromkeys(("Choice", "Comparison", "Row", "choose", "compare"), "search.ranking"),
    "PlanSettings": "settings",
    "visibility": "model.terrain",
    **dict.fromkeys(("front", "Front", "FrontPoint"), "search.timed"),
    **dict.fromkeys(("mission", "MissionResult"), "missions"),
}


def __getattr__(name: str):
    """The library's names, each imported on first use."""
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # later look-ups skip this hook
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
