"""The one path evaluator: each robot's ``ln`` survivability at each step of a path, and the path's values.

Every reader of a path's survival — the planners' re-evaluation of the poses they return, the
exposure metric, Monte Carlo, the pictures — computes it here.  A 2-D map is a stack of one map.
Rows are the poses visited (discrete: pose ``n`` under map ``n``, the start included) or the
moves made (continuous: move ``n``, leaving at step ``n``, swept over map ``n``; a wait costs
each robot ``1 ln s`` of its cell), as :meth:`~sraf.model.moves.MoveModel.step_log_survival`.
"""

from __future__ import annotations

import numpy as np

from .criteria import path_criterion
from .harm import Harm
from .maps import ThreatMap
from .moves import move_model
from .timeline import MapStack, map_steps

__all__ = ["step_log_survival", "stack_step_log_survival", "path_values", "source_step_log_survival", "path_losses"]


def step_log_survival(harm: Harm | ThreatMap, cells, model: str) -> np.ndarray:
    """Each robot's ``ln`` survivability per step of a path on one map (``cells``: ``(poses, robots, 2)``)."""
    return move_model(model).step_log_survival(harm, cells)


def stack_step_log_survival(stack: MapStack, after: str, cells, model: str, *, shielding: float = 0.0,
                            vulnerability=None, harms=None) -> np.ndarray:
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
        tmap = (Harm.of(stack.maps[int(mp[a])], shielding=shielding, vulnerability=vulnerability) if harms is None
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

def source_step_log_survival(tmap, cells, model: str, *, after: str = "hold", shielding: float = 0.0,
                             vulnerability=None, given_exists: bool = False, kept=None) -> np.ndarray:
    """Each robot's ``ln`` survivability per step of a path, source by source: ``(1 + T, rows, robots)``.

    Source 0 is the background grid, source ``1 + t`` the ``t``-th threat of the map, in the order a
    plan lists them (``PlanResult.threats``: the map's threat sources, then the threats combined into
    its grid, :attr:`~sraf.model.maps.ThreatMap.merged_threats`).  ``tmap`` is a
    :class:`~sraf.model.maps.ThreatMap` (rows as :func:`step_log_survival`) or a
    :class:`~sraf.model.timeline.MapStack` (rows as :func:`stack_step_log_survival`, ``after`` and the
    waits as there; threat ``t`` is the ``t``-th threat of each step's map).  Every source is
    evaluated alone by the same move model, so the sources add up to what the path evaluator gives
    (docs/model.md §6.3):

    - a robot's ``ln s`` of a cell is a sum over sources (each capped at harm 1 on its own, vulnerability
      and shields applied), and the continuous model's swept ``ln S`` is a positive-weighted sum of cell
      values: both are linear in the sources, so the sum over sources equals the evaluator's rows up to
      the floats' rounding (a sum taken in another order);
    - a threat combined into the grid is split out of it (its own ``ln(1 - h_t)`` at each cell, the
      background what is left), where that is exact: every vulnerability 1, as a scenario combines
      them; otherwise it stays in the background (its rows 0).  Where the grid's harm is 1 and a
      combined threat's harm is 1 too, that threat takes the ``-inf`` and the background nothing.

    ``given_exists``: each threat's rows given that it exists (its ``p_exist`` taken as 1), for
    ``existence="per_threat"`` (combined threats keep their ``p_exist``: it is inside the grid).
    ``kept``: the plan's own :class:`~sraf.model.harm.Harm` of the (first) map, whose visibilities
    are reused.
    """
    from dataclasses import replace

    mm = move_model(model)
    cells = np.asarray(cells, dtype=np.int64)
    stack = tmap if isinstance(tmap, MapStack) else None
    maps = stack.maps if stack is not None else (Harm.of(tmap).tmap,)
    slots = max(len(m.threats) + len(m.merged_threats) for m in maps)
    v = None if vulnerability is None else tuple(float(x) for x in vulnerability)
    split_merged = v is None or all(x == 1.0 for x in v)
    parts: dict[int, list[Harm]] = {}

    def parts_of(i: int) -> list[Harm]:
        if i not in parts:
            m = maps[i]
            plain = dict(resolution=m.resolution, origin=m.origin, name=m.name)
            zero = np.zeros(m.shape)
            out = [Harm(ThreatMap(m.harm, m.obstacles, **plain), float(shielding or 0.0), v)]
            for t, th in enumerate(m.threats + m.merged_threats):
                source = t < len(m.threats)
                if given_exists and source:
                    th = replace(th, p_exist=1.0)
                one = Harm(ThreatMap(zero, m.obstacles, **plain, threats=(th,)), float(shielding or 0.0), v)
                cached = None if kept is None or i != 0 or given_exists or not source else \
                    getattr(kept, "_cache", {}).get(("threat", t))
                if cached is not None and kept.threats[t] == th:
                    one._cache[("threat", 0)] = cached  # the plan's own visibility of this threat
                out.append(one)
            parts[i] = out
        return parts[i]

    n_rows = len(cells) if mm.counts_start else max(len(cells) - 1, 0)
    out = np.zeros((1 + slots, n_rows, cells.shape[1]))
    for s in range(1 + slots):
        def harm_of(i: int, s=s) -> Harm:
            p = parts_of(i)
            if s < len(p):
                return p[s]
            m = maps[i]  # a map with fewer threats than another: this slot harms nothing there
            return Harm(ThreatMap(np.zeros(m.shape), m.obstacles), float(shielding or 0.0), v)

        if stack is None:
            out[s] = mm.step_log_survival(harm_of(0), cells)
        else:
            out[s] = stack_step_log_survival(stack, after, cells, model, harms=harm_of)
    # threats combined into a grid: split out of the background (rows of the maps that hold them)
    merged = np.zeros(out.shape[1:])
    if stack is None:
        step_maps = np.zeros(n_rows, dtype=np.int64)
    else:
        step_maps = map_steps(n_rows, stack.steps, after)
    for s in range(1, 1 + slots):
        holds = np.array([s - 1 >= len(maps[i].threats) and s - 1 < len(maps[i].threats) + len(maps[i].merged_threats)
                          for i in step_maps], dtype=bool)
        if not holds.any():
            continue
        if not split_merged:
            out[s][holds] = 0.0
            continue
        merged[holds] += out[s][holds]
    with np.errstate(invalid="ignore"):
        rest = out[0] - merged
    both_inf = np.isnan(rest)  # -inf in the grid and in a combined threat: the threat takes it
    rest[both_inf] = 0.0
    out[0] = np.minimum(rest, 0.0)  # rounding never shows as a background gain
    return out


def path_losses(sources: np.ndarray, rows: np.ndarray, team: str, *, reshape_rows=(), reshape_cost: float = 0.0,
                p_exist=None) -> dict:
    """Where a path's survival was lost: ``-ln`` survival split into sources (docs/model.md §6.3).

    ``sources`` is :func:`source_step_log_survival` (background, then each threat), ``rows`` the
    evaluator's own rows (steps x robots, what the weakest robot of a step is read from),
    ``reshape_rows`` the rows whose move changed the shape (each costing ``reshape_cost``).
    ``p_exist`` (``existence="per_threat"``): each threat's probability of existing, the
    threats' rows then given that they exist.  Returns ``{"sources", "by_robot", "by_step",
    "total"}``, the sources named ``"background"``, ``"threat 0"``, ... and ``"reshape"``:

    - ``by_robot`` (robots x S): robot ``i``'s ``-ln`` survival from each source; a row sums to
      ``-ln`` of its survival (the reshape column is 0: a cost is no harm).  With ``p_exist``,
      threat ``t``'s entry is ``-ln[(1 - p) + p S_it]``, ``S_it`` robot ``i``'s survival of ``t`` given
      that ``t`` exists.
    - ``by_step`` (rows x S), the team's: for a criterion of every robot (``tspr``) the team's loss
      at each step, from each source, plus the reshape cost of the step; with ``p_exist`` a
      threat's ``-ln[(1 - p) + p S_t]`` (``S_t`` the whole team's, given it exists) is spread over
      the steps in proportion to what each step lost to it given that it exists.  For the weakest
      robot's criterion (``tsvi``), each step's weakest robot (the first if several): its loss
      from each source, plus the step's reshape cost.
    - ``total`` (S): the column sums of ``by_step``.  They sum to ``-ln`` of the path's ``pts``
      value under its team criterion: ``tspr``'s team survival times ``e^-c`` per reshape;
      ``tsvi``'s product of the steps' weakest robots, times the same.
    """
    from .criteria import team_criterion

    sources = np.asarray(sources, dtype=np.float64)
    rows = np.asarray(rows, dtype=np.float64)
    n_src, n_rows, k = sources.shape
    names = ("background", *(f"threat {t}" for t in range(n_src - 1)), "reshape")
    S = len(names)
    by_robot = np.zeros((k, S))
    by_step = np.zeros((n_rows, S))
    weakest = team_criterion(team).weakest
    who = np.argmin(rows, axis=1) if n_rows and weakest else np.zeros(n_rows, dtype=np.int64)
    for s in range(n_src):
        part = sources[s]
        # p_exist 1: the per-cell value itself (log1p(expm1(x)) may differ from x in the last bit)
        given = p_exist is not None and s >= 1 and p_exist[s - 1] is not None and float(p_exist[s - 1]) != 1.0
        if not given:
            by_robot[:, s] = -part.sum(axis=0)
            by_step[:, s] = -(part[np.arange(n_rows), who] if weakest else part.sum(axis=1))
            continue
        p = float(p_exist[s - 1])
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
    for a in (by_robot, by_step):
        a.setflags(write=False)
    total = by_step.sum(axis=0) + 0.0
    total.setflags(write=False)
    return {"sources": names, "by_robot": by_robot, "by_step": by_step, "total": total}
