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
from .search.planner import PlanResult, plan, run_plan
from .search.ranking import Choice, Comparison, Row, choose, compare
from .search.timed import Front, FrontPoint, front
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
