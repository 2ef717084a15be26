"""Ranking candidates: plan each formation x rotation x criteria x model and order them, best first.

One ranker for the library and the CLI: :func:`compare` plans every candidate
(:class:`~sraf.settings.PlanSettings`) on one map and returns a
:class:`Comparison` of :class:`Row` values; :func:`choose` is the SRAF problem
(formation and path) on top of it.  The CLI only formats the rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from ..errors import SettingsError, SrafError
from ..results import Choice, Comparison, PlanResult, Row
from ..settings import PlanSettings, candidates
from .planner import plan_map, run_plan

__all__ = ["Row", "Comparison", "Choice", "SORT_KEYS", "compare", "candidates", "choose", "solve_scenario"]

#: what a comparison can be ranked by
SORT_KEYS = ("objective", "team_survival", "expected_survivors")


def _log_key(res: PlanResult, sort: str) -> float:
    if sort == "objective":
        return res.log_objective
    if sort == "team_survival":
        return res.log_team_survival
    return res.expected_survivors


def compare(tmap, candidates: Iterable[PlanSettings], *, sort: str | None = None,
            on_progress: Callable[[], None] | None = None) -> Comparison:
    """Plan every candidate on ``tmap`` and rank them, best first.

    Ranked by ``sort`` (higher first; default ``objective`` when every candidate
    has the same team and path criteria, so that objectives mean the same thing,
    else ``team_survival``), then by the ``pts`` value (the ``pmm`` tie-break),
    then by fewer steps; ties keep the candidates' order.  A
    candidate that cannot be planned (no path, a formation that does not fit)
    is a row with its ``error``, ranked last.  ``on_progress`` is called after
    each candidate.
    """
    candidates = list(candidates)
    if sort is None:
        sort = "objective" if len({(s.team, s.path) for s in candidates}) <= 1 else "team_survival"
    if sort not in SORT_KEYS:
        raise SettingsError(f"sort key {sort!r} is unknown; choose one of {', '.join(SORT_KEYS)}")
    tmap = plan_map(tmap)  # a stack (or a (T, H, W) array) plans over time
    entries = []
    for n, s in enumerate(candidates):
        f = s.formation
        # a library of shapes is one candidate, named by its shapes (its first is where it starts)
        head = dict(formation="+".join([f.name] + [g.name for g in s.reshape]), robots=f.robots,
                    rotation_step=f.rotation_step, team=s.team, path=s.path,
                    model=s.model)
        try:
            res = run_plan(tmap, s)
        except SrafError as exc:
            row = Row(**head, objective=0.0, log_objective=-math.inf, team_survival=0.0,
                      log_team_survival=-math.inf, expected_survivors=0.0, steps=None, layers=None, error=str(exc))
            entries.append(((False, -math.inf, -math.inf, 0, -n), row, None))
        else:
            row = Row(**head, objective=res.objective, log_objective=res.log_objective,
                      team_survival=res.team_survival, log_team_survival=res.log_team_survival,
                      expected_survivors=res.expected_survivors, steps=res.steps,
                      layers=len(f.layers) + sum(len(g.layers) for g in s.reshape), error=None)
            entries.append(((True, _log_key(res, sort), res.log_pts_value, -res.steps, -n), row, res))
        if on_progress is not None:
            on_progress()
    if not entries:
        raise SrafError("no candidates to compare")
    entries.sort(key=lambda e: e[0], reverse=True)
    return Comparison(sort, tuple(e[1] for e in entries), tuple(e[2] for e in entries))


def choose(harm, formations=None, *, robots: int | None = None, rotation_steps=None, spacing: int | None = None,
           sensing_range: float | None = None, obstacles=None, threats=None, **settings) -> Choice:
    """Solve the SRAF problem: plan for each candidate formation and return the best.

    Parameters
    ----------
    formations : list, optional
        Candidates: names, offset lists or :class:`~sraf.model.formation.Formation`
        values; default all built-ins for ``robots`` robots (``diamond`` only when
        ``robots == 4``).
    rotation_steps : list of int, optional
        Rotation steps to try for each candidate (default: ``settings``'
        ``rotation_step``, else each Formation's own, else 0).
    threats : list of Threat, optional
        Threat sources on top of ``harm`` (as :func:`sraf.plan`).
    **settings
        The other settings of :func:`sraf.plan` (``team``, ``path``, ``model``,
        ``start``, ``goal``, ``connectivity``, ``rotation_step``, ``shielding``,
        ``vulnerability``: one value per robot, so every candidate must have as many).  With ``reshape``
        (and ``reshape_reach``, ``reshape_cost``), the library is one more candidate
        starting in the first formation, compared with every fixed formation.

    Examples
    --------
    >>> import numpy as np
    >>> ch = choose(np.full((6, 6), 0.1), robots=3)
    >>> [row.formation for row in ch.table][:1], ch.best.formation.name
    (['column'], 'column')
    """
    if rotation_steps is None and settings.get("rotation_step") is not None:
        rotation_steps = [settings["rotation_step"]]
    settings.pop("rotation_step", None)
    library = settings.pop("reshape", None) or ()  # built for each candidate's team, not the default one
    base = PlanSettings.build(robots=robots, **{k: v for k, v in settings.items()})
    cands = candidates(base, "all" if formations is None else formations, robots=robots, spacing=spacing,
                       sensing_range=sensing_range, rotation_steps=rotation_steps, reshape=library)
    cmp = compare(plan_map(harm, obstacles, threats), cands)
    return Choice(cmp.best, cmp.rows)


def solve_scenario(scenario, tmap=None) -> tuple[PlanResult, Choice | None]:
    """Plan a :class:`~sraf.formats.scenario.Scenario`: ``(best plan, Choice or None)``.

    One formation: its plan and ``None``.  Several (a scenario that chooses): every candidate
    compared, the best plan and the :class:`Choice`.  ``tmap`` defaults to the scenario's own
    map (:meth:`~sraf.formats.scenario.Scenario.threat_map`).
    """
    tmap = scenario.threat_map() if tmap is None else tmap
    if not scenario.is_choice:
        return run_plan(tmap, scenario.plan_settings()), None
    cmp = compare(tmap, scenario.candidate_settings())
    return cmp.best, Choice(cmp.best, cmp.rows)
