"""Ranking candidates: plan each formation x rotation x criteria x model and order them, best first.

One ranker for the library and the CLI: :func:`compare` plans every candidate
(:class:`~sraf.settings.PlanSettings`) on one map and returns a
:class:`Comparison` of :class:`Row` values; :func:`choose` is the SRAF problem
(formation and path) on top of it.  The CLI only formats the rows.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

from ..errors import NoPathError, SettingsError, SrafError
from ..model.formation import Formation, make_formation
from ..notebook import render
from ..numbers import json_float
from ..settings import PlanSettings, candidate_formations, parse_reshape
from .planner import PlanResult, plan_map, run_plan

__all__ = ["Row", "Comparison", "Choice", "SORT_KEYS", "compare", "candidates", "choose"]

#: what a comparison can be ranked by
SORT_KEYS = ("objective", "team_survival", "expected_survivors")


@dataclass(frozen=True)
class Row:
    """One candidate of a comparison: its settings and how it did (``error`` when it has no plan)."""

    formation: str
    robots: int
    rotation_step: int
    team: str
    path: str
    model: str
    objective: float
    log_objective: float
    team_survival: float
    log_team_survival: float
    expected_survivors: float
    steps: int | None
    layers: int | None
    error: str | None

    def to_dict(self) -> dict:
        """Plain data, JSON-ready (``-inf`` logs as the string ``"-inf"``, ``None`` where there is no plan)."""
        d = asdict(self)
        for k in ("log_objective", "log_team_survival"):
            d[k] = None if self.error else json_float(d[k])
        return d


@dataclass(frozen=True)
class Comparison:
    """Every candidate, best first: ``rows[i]`` and ``results[i]`` (``None`` where it has no plan)."""

    sort: str
    rows: tuple[Row, ...]
    results: tuple[PlanResult | None, ...]

    @property
    def best(self) -> PlanResult:
        """The best plan (raises :class:`NoPathError` when no candidate has one)."""
        if self.results[0] is None:
            raise NoPathError("no candidate has a path: " + "; ".join(
                f"{r.formation} rot {r.rotation_step}: {r.error}" for r in self.rows[:3]))
        return self.results[0]

    def _repr_png_(self):
        """The best plan's picture (Jupyter; drawn by :mod:`sraf.plot`, see :mod:`sraf.notebook`)."""
        return render("ranked", "png", self)

    def _repr_html_(self):
        """The table and the best plan's viewer (Jupyter)."""
        return render("ranked", "html", self)


@dataclass(frozen=True)
class Choice:
    """Formation choice: the best plan and the table of every candidate, best first."""

    best: PlanResult
    table: tuple[Row, ...]

    def _repr_png_(self):
        """The best plan's picture (Jupyter; drawn by :mod:`sraf.plot`, see :mod:`sraf.notebook`)."""
        return render("ranked", "png", self)

    def _repr_html_(self):
        """The table and the best plan's viewer (Jupyter)."""
        return render("ranked", "html", self)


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


def candidates(base: PlanSettings, formations=None, *, robots: int | None = None, spacing: int | None = None,
               sensing_range: float | None = None, rotation_steps=None, teams=None, paths=None,
               models=None, reshape=None) -> list[PlanSettings]:
    """Every combination of the lists given, on top of ``base`` (a list left out keeps ``base``'s value).

    ``formations`` are names (``"all"``: every built-in for ``robots``), offsets or
    :class:`~sraf.model.formation.Formation` values; names and offsets are built with
    ``robots`` (names only), ``spacing`` and ``sensing_range``; each formation x rotation step is
    built once (so dropped rotation layers are warned about once, not once per criterion).

    ``reshape`` (default ``base.reshape``): a library of shapes is one more candidate per
    rotation step and criteria, starting in the first formation and changing into the
    library's shapes (with ``base``'s reach and cost); every formation is also a fixed candidate.
    """
    forms = [base.formation] if formations is None else candidate_formations(formations, robots)
    teams, paths, models = teams or [base.team], paths or [base.path], models or [base.model]
    built = [make_formation(f if isinstance(f, Formation) else
                            make_formation(f, robots=robots if isinstance(f, str) else None, spacing=spacing,
                                           sensing_range=sensing_range), rotation_step=step)
             for f in forms for step in ([None] if rotation_steps is None else rotation_steps)]
    # every other setting (ends, connectivity, harm model, time) is base's: each candidate is base.replace(...)
    fixed = {"reshape": (), "reshape_reach": PlanSettings.reshape_reach, "reshape_cost": PlanSettings.reshape_cost}
    out = [base.replace(formation=form, team=team, path=path, model=model, **fixed)
           for form, team, path, model in itertools.product(built, teams, paths, models)]
    library = base.reshape if reshape is None else reshape
    if library:
        n_steps = len(built) // len(forms)
        for first, team, path, model in itertools.product(built[:n_steps], teams, paths, models):
            out.append(base.replace(formation=first, team=team, path=path, model=model,
                                    reshape=parse_reshape("reshape", library, first)))
    return out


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
