"""One planning case, its settings held once: the planner and the reference solvers are called from it.

A :class:`Case` is a map, a team (as the reference sees it, offsets, and as
``sraf.plan`` takes it) and the settings of one plan.  ``case.plan()`` calls
the planner, ``case.brute_force()`` / ``case.networkx_best()`` /
``case.lattice()`` / ``case.evaluate(poses)`` the independent reference
(``tests/reference.py``), all with the same settings, so that no test types
the same keyword list twice::

    case = Case.named("column3", harm, obstacles, start="bottom", goal="top", model="continuous")
    ref, res = case.brute_force(), case.plan()
    ev = case.evaluate(res.poses)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

import reference as R
import sraf

#: Formations: id -> (offsets for the reference, the same team as ``sraf.plan`` keywords)
FORMATIONS = {
    "single": (((0, 0),), {"formation": [(0, 0)]}),
    "column2": (R.builtin_offsets("column", 2), {"formation": "column", "robots": 2}),
    "column3": (R.builtin_offsets("column", 3), {"formation": "column", "robots": 3}),
    "wedge3": (R.builtin_offsets("wedge", 3), {"formation": "wedge", "robots": 3}),
    "line3": (R.builtin_offsets("line", 3), {"formation": "line", "robots": 3}),
    "L3": (((0, 0), (1, 0), (1, 1)), {"formation": [(0, 0), (1, 0), (1, 1)]}),
}


@dataclass(frozen=True, eq=False)
class Case:
    """A planning case: the map, the team and every setting of one plan, given once.

    ``offsets`` is the team for the reference; ``formation`` the same team as
    ``sraf.plan`` keywords (``{"formation": "column", "robots": 3}``, or offsets).
    The settings default to the library's (docs/model.md §1) and are always
    passed explicitly to both sides.
    """

    harm: np.ndarray
    obstacles: np.ndarray | None
    offsets: tuple
    formation: dict = field(default_factory=dict)
    start: object = "bottom"
    goal: object = "top"
    team: str = "tspr"
    path: str = "pts"
    model: str = "discrete"
    rotation_step: int = 0
    connectivity: int = 8
    sensing_range: float | None = None

    @classmethod
    def named(cls, fname: str, harm, obstacles=None, **settings) -> Case:
        """The case of formation ``fname`` (a key of :data:`FORMATIONS`) on ``harm``."""
        offsets, kw = FORMATIONS[fname]
        return cls(harm, obstacles, offsets, kw, **settings)

    def replace(self, **changes) -> Case:
        """This case with some settings changed."""
        return dataclasses.replace(self, **changes)

    # ----------------------------------------------------------------- the one list of settings
    def settings(self) -> dict:
        """The settings the planner and the reference share."""
        return dict(start=self.start, goal=self.goal, team=self.team, path=self.path, model=self.model,
                    rotation_step=self.rotation_step, connectivity=self.connectivity)

    def plan_kwargs(self, **extra) -> dict:
        """``sraf.plan``'s keywords (without the map)."""
        kw = dict(self.formation) | self.settings()
        if self.obstacles is not None:
            kw["obstacles"] = self.obstacles
        if self.sensing_range is not None:
            kw["sensing_range"] = self.sensing_range
        return kw | extra

    def reference_settings(self) -> dict:
        """The reference solvers' keywords (``reference.brute_force``, ``networkx_best``)."""
        return self.settings() | {"sensing_range": self.sensing_range}

    # ----------------------------------------------------------------- the calls
    def plan(self, **extra):
        """``sraf.plan`` on this case."""
        return sraf.plan(self.harm, **self.plan_kwargs(**extra))

    def brute_force(self):
        """``reference.brute_force`` on this case (``None``: no path)."""
        return R.brute_force(self.harm, self.obstacles, self.offsets, **self.reference_settings())

    def networkx_best(self, method: str = "dijkstra"):
        """``reference.networkx_best`` on this case."""
        return R.networkx_best(self.harm, self.obstacles, self.offsets, method=method, **self.reference_settings())

    def lattice(self) -> R.Lattice:
        """The reference's lattice of this case."""
        return R.lattice_for(self.harm, self.obstacles, self.offsets, model=self.model,
                             rotation_step=self.rotation_step, connectivity=self.connectivity,
                             sensing_range=self.sensing_range)

    def layers(self) -> dict:
        """The reference's rotation layers of this case's team."""
        return R.layers(self.offsets, self.rotation_step, self.sensing_range)

    def evaluate(self, poses) -> R.Evaluation:
        """The reference's evaluation of ``poses`` under this case's settings."""
        return R.evaluate(self.harm, self.obstacles, self.layers(), poses, team=self.team, path=self.path,
                          model=self.model, connectivity=self.connectivity)
