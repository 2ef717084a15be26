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

__all__ = ["step_log_survival", "stack_step_log_survival", "path_values"]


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
