"""The one path evaluator: each robot's ``ln`` survivability at each step of a path, and the path's values.

Every reader of a path's survival — the planners' re-evaluation of the poses they return, the
exposure metric, Monte Carlo, the pictures — computes it here.  A 2-D map is a stack of one map.
Rows are the poses visited (discrete: pose ``n`` under map ``n``, the start included) or the
moves made (continuous: move ``n``, leaving at step ``n``, swept over map ``n``; a wait costs
each robot ``1 ln s`` of its cell), as :meth:`~sraf.model.moves.MoveModel.step_log_survival`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .criteria import path_criterion
from .harm import Harm
from .maps import ThreatMap
from .moves import move_model
from .timeline import MapStack, map_steps

__all__ = ["step_log_survival", "stack_step_log_survival", "path_values", "source_step_log_survival", "path_losses",
           "SourceRows"]


def step_log_survival(harm: Harm | ThreatMap, cells, model: str) -> np.ndarray:
    """Each robot's ``ln`` survivability per step of a path on one map (``cells``: ``(poses, robots, 2)``)."""
    return move_model(model).step_log_survival(harm, cells)


def stack_step_log_survival(stack: MapStack, after: str, cells, model: str, *, shielding: float = 0.0,
                            vulnerability=None, harms=None, target_height=None) -> np.ndarray:
    """Each robot's ``ln`` survivability at each step of a path over a stack, from its cells.

    ``cells`` is ``(poses, robots, 2)`` with ``poses[n]`` the pose at step ``n`` (waits repeat it).
    Rows as :meth:`~sraf.model.moves.MoveModel.step_log_survival`: the poses visited, pose ``n``
    under map ``n`` (discrete), or the moves made, move ``n`` (leaving at step ``n``) under map
    ``n``, a wait costing each robot ``1 ln s`` of its cell (continuous).
    """
    mm = move_model(model)
    cells = np.asarray(cells, dtype=np.int64)
    n_rows = len(cells) if mm.counts_start else max(len(cells) - 1, 0)
    mp = map_steps(n_rows, stack.steps, after)
    out = np.zeros((n_rows, cells.shape[1]))
    # runs of steps under one map: a handful of calls (after the stack, one for the rest)
    bounds = np.flatnonzero(np.diff(mp)) + 1
    for a, b in zip(np.r_[0, bounds], np.r_[bounds, n_rows]):
        if a >= b:
            continue
        tmap = (Harm.of(stack.maps[int(mp[a])], shielding=shielding, vulnerability=vulnerability,
                        target_height=target_height) if harms is None
                else harms(int(mp[a])))
        out[a:b] = mm.step_log_survival(tmap, cells[a:b] if mm.counts_start else cells[a:b + 1])
        if not mm.counts_start:
            waits = np.flatnonzero((cells[a + 1:b + 1] == cells[a:b]).all(axis=(1, 2))) + a
            if len(waits):
                out[waits] = mm.wait_log_survival(tmap, cells[waits])
    return out



def path_values(rows: np.ndarray, step: np.ndarray, path: str, cells: np.ndarray) -> dict:
    """A path's values from each robot's ``ln`` survival per step (``rows``) and the team's value per step (``step``).

    What :func:`evaluate_poses` returns (and the plans over time): the log objective under ``path``,
    the log ``pts`` value, the team's and each robot's log survival, the rows and the cells.
    """
    log_pts = float(step.sum())
    return {
        "log_objective": path_criterion(path).value(step),
        "log_pts_value": log_pts,
        "log_team_survival": float(rows.sum()),
        "log_robot_survival": rows.sum(axis=0),
        "step_log_survival": rows,
        "cells": cells,
    }


# ----------------------------------------------------------------------------- where survival was lost

@dataclass(frozen=True)
class SourceRows:
    """Each robot's ``ln`` survivability per step of a path, source by source (:func:`source_step_log_survival`).

    ``names[s]`` is source ``s``: ``"background"``, ``"threat t"`` (``t`` indexes the plan's threat
    list, ``PlanResult.threats``), ``"patrol j"`` (``j`` indexes the stack's patrols) and
    ``"other threats"`` (a map's threat source that is neither: a hand-made stack whose maps hold
    other threats); ``rows[s]`` its ``(rows, robots)`` values, rows as the path evaluator's;
    ``p_exist[s]`` the probability that the source exists once for the whole mission, when its rows
    are given that it exists (``given_exists``), else ``None``.
    """

    names: tuple[str, ...]
    rows: np.ndarray
    p_exist: tuple


def source_step_log_survival(tmap, cells, model: str, *, threats=(), after: str = "hold", shielding: float = 0.0,
                             vulnerability=None, given_exists: bool = False, kept=None) -> SourceRows:
    """Each robot's ``ln`` survivability per step of a path, split by source (docs/model.md §6.3).

    ``tmap`` is a :class:`~sraf.model.maps.ThreatMap` (rows as :func:`step_log_survival`) or a
    :class:`~sraf.model.timeline.MapStack` (rows as :func:`stack_step_log_survival`, ``after`` and
    the waits as there); ``threats`` the plan's list of threats (``PlanResult.threats``), by which
    the threats are named.  Each source is evaluated alone by the same move model, so the sources
    add up to what the path evaluator gives:

    - a robot's ``ln s`` of a cell is a sum over sources (each capped at harm 1 on its own,
      vulnerability and shields applied), and the continuous model's swept ``ln S`` is a
      positive-weighted sum of cell values: both are linear in the sources, so the sum over sources
      equals the evaluator's rows up to the floats' rounding (a sum taken in another order);
    - a threat combined into the grid (:attr:`~sraf.model.maps.ThreatMap.merged_threats`, or a
      patrol of a stack that is not a source of its maps) is split out of it: its own
      ``ln(1 - h_t)`` at each cell, the background what is left, where that is exact: every
      vulnerability 1, as scenarios combine them; otherwise it stays in the background.  Where the
      grid's harm is 1 and a combined threat's is 1 too, that threat takes the ``-inf`` and the
      background nothing; where the grid's harm rounds to 1 and no single threat's does, the
      background takes it.

    ``given_exists`` (``existence="per_threat"``): each threat source's rows given that it exists
    (its ``p_exist`` taken as 1); combined threats keep their ``p_exist``, which is inside the grid.
    ``kept``: the plan's own :class:`~sraf.model.harm.Harm` of its (first) map, whose visibilities
    are reused.
    """
    from dataclasses import replace

    mm = move_model(model)
    cells = np.asarray(cells, dtype=np.int64)
    stack = tmap if isinstance(tmap, MapStack) else None
    maps = stack.maps if stack is not None else (Harm.of(tmap).tmap,)
    patrols = tuple(getattr(stack, "patrols", ()) or ())
    threats = tuple(threats)
    sigma = float(shielding or 0.0)
    v = None if vulnerability is None else tuple(float(x) for x in vulnerability)
    split = v is None or all(x == 1.0 for x in v)
    n_rows = len(cells) if mm.counts_start else max(len(cells) - 1, 0)
    used = sorted({int(i) for i in (map_steps(n_rows, stack.steps, after) if stack is not None else [0])})

    # each map's threats, named: (name, threat, combined into the grid?, index among the map's sources)
    def named(i: int) -> list:
        m = maps[i]
        free_t, free_p, out = set(range(len(threats))), set(range(len(patrols))), []
        moved = [replace(p.threat, position=p.position(i)) for p in patrols]

        def name_of(th) -> str:
            for t in sorted(free_t):
                if threats[t] == th:
                    free_t.discard(t)
                    return f"threat {t}"
            for j in sorted(free_p):
                if moved[j] == th:
                    free_p.discard(j)
                    return f"patrol {j}"
            return "other threats"

        for q, th in enumerate(m.threats):
            out.append((name_of(th), th, False, q))
        for th in m.merged_threats:
            out.append((name_of(th), th, True, None))
        for j in sorted(free_p):  # a patrol that is no source of this map: patrol_stack combined it into the grid
            out.append((f"patrol {j}", moved[j], True, None))
        return out

    per_map = {i: named(i) for i in used}
    found = {n for i in used for n, *_ in per_map[i]}
    names = ("background", *(f"threat {t}" for t in range(len(threats))),
             *(f"patrol {j}" for j in range(len(patrols)) if f"patrol {j}" in found),
             *(("other threats",) if "other threats" in found else ()))
    p_exist = [None] * len(names)
    if given_exists:
        for i in used:
            for name, th, merged, _ in per_map[i]:
                if not merged and name != "other threats":
                    p_exist[names.index(name)] = float(getattr(th, "p_exist", 1.0))
    harms: dict = {}

    def harm_of(i: int, name: str, merged: bool) -> Harm:
        key = (i, name, merged)
        if key not in harms:
            m = maps[i]
            plain = dict(resolution=m.resolution, origin=m.origin, name=m.name)
            if name == "background":
                harms[key] = Harm(ThreatMap(m.harm, m.obstacles, **plain), sigma, v)
            else:
                mine = [(th, q) for nm, th, mg, q in per_map[i] if nm == name and mg == merged]
                if given_exists and not merged and name != "other threats":
                    mine = [(replace(th, p_exist=1.0), q) for th, q in mine]
                h = Harm(ThreatMap(np.zeros(m.shape), m.obstacles, **plain, threats=tuple(th for th, _ in mine)), sigma, v)
                if len(mine) == 1 and i == 0 and kept is not None and not given_exists and mine[0][1] is not None:
                    q = mine[0][1]
                    cached = getattr(kept, "_cache", {}).get(("threat", q))
                    if cached is not None and q < len(kept.threats) and kept.threats[q] == mine[0][0]:
                        h._cache[("threat", 0)] = cached  # the plan's own visibility of this threat
                harms[key] = h
        return harms[key]

    def evaluate(name: str, merged: bool) -> np.ndarray:
        if name != "background" and not any(nm == name and mg == merged for i in used for nm, _, mg, _ in per_map[i]):
            return np.zeros((n_rows, cells.shape[1]))
        if stack is None:
            return mm.step_log_survival(harm_of(0, name, merged), cells)
        return stack_step_log_survival(stack, after, cells, model, harms=lambda i: harm_of(i, name, merged))

    out = np.zeros((len(names), n_rows, cells.shape[1]))
    combined = np.zeros(out.shape[1:])
    for s, name in enumerate(names):
        harms.clear()  # one source's maps at a time: each is a grid of the map's size
        if name == "background":
            out[s] = evaluate(name, False)
            continue
        out[s] = evaluate(name, False)
        mg = evaluate(name, True)
        if split:
            out[s] += mg
            combined += mg
    with np.errstate(invalid="ignore"):
        rest = out[0] - combined
    rest[np.isnan(rest)] = 0.0  # -inf in the grid and in a combined threat: the threat takes it
    # what is left of a grid that held nothing but its combined threats is the rounding of the grid's
    # 1 - prod(1 - h_t) (a few ulps of their sum): 0, and never a background gain
    with np.errstate(invalid="ignore"):
        rest[np.abs(rest) <= 64 * np.finfo(np.float64).eps * np.abs(combined)] = 0.0
    out[0] = np.minimum(rest, 0.0)
    return SourceRows(names, out, tuple(p_exist))


def path_losses(parts: SourceRows, rows: np.ndarray, team: str, *, reshape_rows=(), reshape_cost: float = 0.0) -> dict:
    """Where a path's survival was lost: ``-ln`` survival split into sources (docs/model.md §6.3).

    ``parts`` is :func:`source_step_log_survival`, ``rows`` the evaluator's own rows (steps x robots,
    what the weakest robot of a step is read from), ``reshape_rows`` the rows whose move changed the
    shape (each costing ``reshape_cost``).  Returns ``{"sources", "by_robot", "by_step", "total"}``,
    the sources ``parts.names`` and ``"reshape"``:

    - ``by_robot`` (robots x S): robot ``i``'s ``-ln`` survival from each source; a row sums to
      ``-ln`` of its survival (the reshape column is 0: a cost is no harm).  For a source that
      exists once (``parts.p_exist``), ``-ln[(1 - p) + p S_i]``, ``S_i`` robot ``i``'s survival of it
      given that it exists.
    - ``by_step`` (rows x S), the team's: for a criterion of every robot (``tspr``) the team's loss
      at each step from each source, plus the reshape cost of the step; a source that exists once
      has ``-ln[(1 - p) + p S]`` (``S`` the whole team's survival of it, given it exists) spread over
      the steps in proportion to what each step lost to it given that it exists.  For the weakest
      robot's criterion (``tsvi``): each step's weakest robot (the first if several), its loss from
      each source, plus the step's reshape cost.  Any other criterion (``k_of_n``) gets ``tspr``'s
      rows: every robot's loss.
    - ``total`` (S): the column sums of ``by_step``.  They sum to ``-ln`` of the path's ``pts`` value
      under its team criterion: ``tspr``'s team survival times ``e^-c`` per reshape; ``tsvi``'s
      product over the steps of the weakest robot, times the same.
    """
    from .criteria import team_criterion

    sources = np.asarray(parts.rows, dtype=np.float64)
    rows = np.asarray(rows, dtype=np.float64)
    n_src, n_rows, k = sources.shape
    names = (*parts.names, "reshape")
    S = len(names)
    by_robot = np.zeros((k, S))
    by_step = np.zeros((n_rows, S))
    weakest = team_criterion(team).weakest
    who = np.argmin(rows, axis=1) if n_rows and weakest else np.zeros(n_rows, dtype=np.int64)
    for s in range(n_src):
        part = sources[s]
        p = parts.p_exist[s]
        # p_exist 1: the per-cell value itself (log1p(expm1(x)) may differ from x in the last bit)
        if p is None or float(p) == 1.0:
            by_robot[:, s] = -part.sum(axis=0)
            by_step[:, s] = -(part[np.arange(n_rows), who] if weakest else part.sum(axis=1))
            continue
        p = float(p)
        by_robot[:, s] = -np.log1p(p * np.expm1(part.sum(axis=0)))
        team_loss = float(-np.log1p(p * np.expm1(part.sum())))
        per = -part.sum(axis=1)  # what each step lost to it given that it exists
        if np.isinf(per).any():
            per = np.isinf(per).astype(np.float64)
        total = per.sum()
        by_step[:, s] = per / total * team_loss if total > 0 else 0.0
    for n in reshape_rows:
        by_step[int(n), S - 1] += float(reshape_cost)
    by_robot += 0.0  # no -0.0
    by_step += 0.0
    total = by_step.sum(axis=0) + 0.0
    for a in (by_robot, by_step, total):
        a.setflags(write=False)
    return {"sources": names, "by_robot": by_robot, "by_step": by_step, "total": total}
