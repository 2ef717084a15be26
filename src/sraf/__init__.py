"""sraf: survivability-optimal paths and formations for robot teams crossing threat maps.

Implements (and extends) Shapira & Agmon, *Path Planning for Optimizing
Survivability of Multi-Robot Formation in Adversarial Environments* (IROS 2015).

>>> import sraf
>>> res = sraf.plan(sraf.paper_environment(0), "column", robots=3)
>>> 0.0 < res.objective <= 1.0
True
"""

from .errors import FormationError, MapError, NoPathError, ResourceError, SettingsError, SrafError
from .model.formation import BUILTINS, Formation, make_formation
from .model.maps import Threat, ThreatMap, paper_environment, threat_field
from .model.timeline import MapStack, Patrol, patrol_stack
from .plot import notebook as _notebook  # noqa: F401  (registers what Jupyter shows for results)
from .search.planner import PlanResult, plan, run_plan
from .search.ranking import Choice, Comparison, Row, choose, compare
from .settings import PlanSettings

__all__ = [
    "plan",
    "run_plan",
    "front",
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
#: compiled kernels (start-up time, bench B11)
_LAZY = {"front": "search.timed", "Front": "search.timed", "FrontPoint": "search.timed"}


def __getattr__(name: str):
    """``sraf.front`` and its types, imported on first use."""
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # later look-ups skip this hook
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
