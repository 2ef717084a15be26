"""Team and path criteria as objects: what each one means, and what the search needs to know of it.

A team criterion turns each robot's ``ln`` survivability at a step into the team's value at that
step (docs/model.md §1: ``tspr`` the product over robots, ``tsvi`` the weakest robot); a path
criterion turns the team's values along a path into the path's value (``pts`` the product over
the path, ``pmm`` its weakest step, ties broken by ``pts``).  As OMPL's ``OptimizationObjective``,
each says how values combine and whether the objective decomposes step by step (``tspr`` and
``tsvi`` do: a label-setting search is exact for them; ``k_of_n`` does not, and is searched over
Pareto sets of per-robot survivals, :mod:`sraf.search.pareto`); the searches and evaluators ask the object,
and no module outside this one compares a criterion's name.

>>> import numpy as np
>>> rows = np.log(np.array([[0.9, 0.5], [0.8, 1.0]]))
>>> np.exp(team_criterion("tspr").combine(rows)).round(3).tolist(), np.exp(team_criterion("tsvi").combine(rows)).tolist()
([0.45, 0.8], [0.5, 0.8])
>>> path_criterion("pmm").value(np.log(np.array([0.45, 0.8]))) == float(np.log(0.45))
True
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["TeamCriterion", "PathCriterion", "TEAMS", "PATHS", "TEAM_CRITERIA", "PATH_CRITERIA", "team_criterion",
           "path_criterion", "register_team", "register_path"]


@dataclass(frozen=True)
class TeamCriterion:
    """How the robots' ``ln`` survivabilities at a step make the team's value at that step.

    ``weakest``: the value is the minimum over robots (the compiled weights then take the
    minimum, not the sum, of the robots' terms); ``decomposes``: the objective is a sum (or a
    minimum) of per-step values, so that a label-setting search over poses is exact; ``takes_k``: the
    objective counts survivors against a threshold ``k`` (the ``k`` setting goes with it, and only with it).
    """

    name: str
    doc: str
    weakest: bool
    decomposes: bool = True
    takes_k: bool = False

    def combine(self, rows: np.ndarray) -> np.ndarray:
        """The team's ``ln`` value per step from ``rows`` (steps x robots)."""
        rows = np.asarray(rows, dtype=np.float64)
        if rows.shape[0] == 0:
            return np.zeros(0)
        return rows.min(axis=1) if self.weakest else rows.sum(axis=1)


@dataclass(frozen=True)
class PathCriterion:
    """How the team's per-step ``ln`` values along a path make the path's value.

    ``bottleneck``: the path's value is its weakest step (a widest-path search, then the
    ``pts`` tie-break among the paths that keep to it); otherwise the sum of the steps.
    """

    name: str
    doc: str
    bottleneck: bool
    decomposes: bool = True

    def value(self, step: np.ndarray) -> float:
        """The path's ``ln`` value from the team's ``ln`` value per step (a path with no step has value 0)."""
        step = np.asarray(step, dtype=np.float64)
        if not len(step):
            return 0.0
        return float(step.min()) if self.bottleneck else float(step.sum())


#: the registered team criteria, by name (what ``team=`` takes)
TEAMS: dict[str, TeamCriterion] = {}
#: the registered path criteria, by name (what ``path=`` takes)
PATHS: dict[str, PathCriterion] = {}


def register_team(criterion: TeamCriterion) -> TeamCriterion:
    """Add a team criterion (its name becomes a value of ``team=``, ``--team`` and scenario files)."""
    TEAMS[criterion.name] = criterion
    return criterion


def register_path(criterion: PathCriterion) -> PathCriterion:
    """Add a path criterion (its name becomes a value of ``path=``, ``--path`` and scenario files)."""
    PATHS[criterion.name] = criterion
    return criterion


register_team(TeamCriterion("tspr", "every robot survives: the product over robots", weakest=False))
register_team(TeamCriterion("tsvi", "the most vulnerable robot survives: the minimum over robots", weakest=True))
# P(at least k of the n robots survive), a Poisson binomial of the robots' survivals over the whole path
# (docs/model.md section 6.3): not a sum of per-step values, so it is searched by sraf.search.pareto;
# ``combine`` is tspr's (each robot's step values still multiply along the path)
register_team(TeamCriterion("k_of_n", "at least k of the n robots survive (with k): the Poisson binomial of their "
                            "survivals", weakest=False, decomposes=False, takes_k=True))
register_path(PathCriterion("pts", "the product over the path", bottleneck=False))
register_path(PathCriterion("pmm", "the path's weakest step, ties broken by the product", bottleneck=True))

#: the names, in registration order (what parsers offer): live views, so that a criterion registered later is offered
TEAM_CRITERIA = TEAMS.keys()
PATH_CRITERIA = PATHS.keys()


def _lookup(table: dict, kind: str) -> Callable:
    def get(name):
        if isinstance(name, (TeamCriterion, PathCriterion)):
            return name
        try:
            return table[name]
        except KeyError:
            raise ValueError(f"{kind} criterion {name!r} is unknown; choose one of {', '.join(table)}") from None
    return get


#: the team criterion of a name (or the criterion itself)
team_criterion: Callable[[str], TeamCriterion] = _lookup(TEAMS, "team")
#: the path criterion of a name (or the criterion itself)
path_criterion: Callable[[str], PathCriterion] = _lookup(PATHS, "path")
