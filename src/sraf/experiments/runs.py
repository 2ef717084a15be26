"""One run of a sweep: its map, its endpoints, its plan and its metric, as one row of the database.

Everything a run computes derives from its :class:`~sraf.experiments.config.RunSpec`
(the seed included), so the same spec gives the same row in any process; only the
timing columns differ.
"""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import NoPathError, SrafError
from ..evaluate.exposure import sampled_exposure
from ..formats.mapfiles import load_map
from ..model.maps import Threat, ThreatMap, paper_environment
from ..search.planner import run_plan
from ..settings import PlanSettings, setting_specs
from .config import RANDOM, RunSpec, sha256_file
from .store import COLUMN_NAMES, canonical

__all__ = ["execute_run"]


@functools.lru_cache(maxsize=16)
def _generated_map(size: int, seed: int, n_threats: int | None) -> ThreatMap:
    return paper_environment(seed, size=size, n_threats=n_threats)


@functools.lru_cache(maxsize=16)
def _file_map(path: str, sha256: str) -> ThreatMap:
    # A missing or changed file on a worker is an environment problem, not a result: raise a non-SrafError
    # so that the run is not recorded and is retried next time.
    try:
        if sha256_file(Path(path)) != sha256:
            raise RuntimeError(f"{path}: map file changed since the sweep was configured")
        return load_map(path)
    except (OSError, SrafError) as exc:
        raise RuntimeError(f"{path}: map file not readable on this worker ({exc})") from None


def _map_of(spec: RunSpec) -> ThreatMap:
    m = spec.settings["map"]
    if "generator" in m:
        return _generated_map(m["size"], m["seed"], m["n_threats"])
    return _file_map(spec.map_path, m["sha256"])


def _random_endpoint(tmap: ThreatMap, offsets, target_col: int, edge: str) -> str:
    """Anchor cell ``"R,C"`` putting the layer-0 formation on ``edge`` with its centre nearest ``target_col``."""
    h, w = tmap.shape
    drs = [o[0] for o in offsets]
    dcs = [o[1] for o in offsets]
    row = h - 1 - max(drs) if edge == "bottom" else -min(drs)
    free = tmap.free
    best = None
    for c in range(-min(dcs), w - max(dcs)):
        cells = [(row + dr, c + dc) for dr, dc in offsets]
        if all(0 <= r < h and free[r, cc] for r, cc in cells):
            d = abs(c + (min(dcs) + max(dcs)) / 2 - target_col)
            if best is None or d < best[0]:
                best = (d, c)
    if best is None:
        raise NoPathError(f"random {'start' if edge == 'bottom' else 'goal'}: the formation fits nowhere on the "
                          f"{edge} edge")
    return f"{row},{best[1]}"


def _mission_run(tmap: ThreatMap, settings: PlanSettings, spec: dict, row: dict):
    """A mission on ``tmap`` (the truth; prior harm 0): its ``mission`` column, and what it executed as a plan.

    What it returns holds, under a plan's names, what the mission executed and its score on the truth.
    """
    from ..missions import run_mission

    m = run_mission(tmap, settings, sensing_radius=spec["sensing_radius"], replan=spec["replan"])
    row["mission"] = json.dumps({"sensing_radius": spec["sensing_radius"], "replan": m.replan,
                                 "omniscient_survival": m.omniscient_survival,
                                 "omniscient_objective": m.omniscient_objective,
                                 "first_plan_survival": m.first_plan_survival,
                                 "first_plan_objective": m.first_plan_objective, "plans": len(m.plans),
                                 "replans": m.replans, "seconds_planning": m.stats.get("seconds_planning")},
                                allow_nan=False)
    return _Executed(m)


class _Executed:
    """A mission's executed path, read as a plan by the sweep's columns and its metric."""

    def __init__(self, m):
        self.m = m
        self.objective, self.log_objective = m.objective, m.log_objective
        self.team_survival, self.log_team_survival = m.team_survival, m.log_team_survival
        self.robot_survival = m.robot_survival
        self.expected_survivors = float(sum(m.robot_survival))
        self.steps, self.poses, self.cells = m.steps, m.poses, m.cells


def execute_run(spec: RunSpec) -> dict:
    """Compute one run and return its row (column -> value); a SrafError is recorded in ``error``.

    Everything derives from ``spec``: the same spec gives the same row in any process
    (the timing columns aside).  Other exceptions propagate: such runs are not recorded.
    """
    t0 = time.perf_counter()
    s = spec.settings
    form = spec.formation
    m = s["map"]
    row = dict.fromkeys(COLUMN_NAMES)
    row.update(
        run_key=spec.key, run_index=spec.index, sweep=spec.sweep, settings=canonical(s),
        map=f"paper:{m['size']}:{m['seed']}" if "generator" in m else m["file"],
        map_seed=m.get("seed"), formation="+".join([form.name] + [g.name for g in spec.reshape]), robots=form.robots,
        offsets=json.dumps([list(o) for o in form.offsets]), spacing=form.spacing,
        rotation_step=form.rotation_step, team=s["team"], path=s["path"], model=s["model"],
        connectivity=s["connectivity"], seed=s["seed"], start=s["start"], goal=s["goal"],
        sraf_version=__version__,
    )
    tmap = _map_of(spec)
    try:
        start, goal = s["start"], s["goal"]
        if RANDOM in (start, goal):
            # The seed draws a target column for each end, independent of the map and the formation, so
            # that every formation on a map starts and ends at the same place.
            rng = np.random.default_rng([s["seed"], 0x5EED])
            cols = rng.integers(0, tmap.shape[1], size=2)
            if start == RANDOM:
                start = _random_endpoint(tmap, form.layers[0], int(cols[0]), "bottom")
            if goal == RANDOM:
                goal = _random_endpoint(tmap, form.layers[0], int(cols[1]), "top")
        row["start_cell"], row["goal_cell"] = start, goal
        # every planner setting the run's key holds, under its own name (the rest keep their defaults)
        given = {k: s[k] for k in setting_specs() if k not in ("formation", "reshape", "start", "goal") and k in s}
        settings = PlanSettings(formation=form, reshape=spec.reshape, start=start, goal=goal, **given)
        if s.get("threats"):
            tmap = tmap.with_threats(Threat(**(t | {"position": tuple(t["position"])})) for t in s["threats"])
        t_plan = time.perf_counter()
        if "mission" in s:  # docs/mission.md: the executed path is the run's plan, scored on the truth
            res = _mission_run(tmap, settings, s["mission"], row)
        else:
            res = run_plan(tmap, settings)
        row["seconds_plan"] = time.perf_counter() - t_plan
        row.update(
            objective=res.objective, log_objective=res.log_objective, team_survival=res.team_survival,
            log_team_survival=res.log_team_survival, expected_survivors=res.expected_survivors,
            robot_survival=json.dumps(list(res.robot_survival)), steps=res.steps,
            poses=json.dumps([list(p) for p in res.poses]),
        )
        t_metric = time.perf_counter()
        measured = res if "mission" not in s else np.asarray(res.cells)  # a mission: the cells it executed
        extra = {} if "mission" not in s else {"shielding": settings.shielding or None,
                                               "vulnerability": settings.vulnerability}
        row["metric"] = sampled_exposure(measured, tmap, n_time=s["metric"]["n_time"],
                                         n_points=s["metric"]["n_points"], **extra).metric
        row["seconds_metric"] = time.perf_counter() - t_metric
    except SrafError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
    row["seconds_total"] = time.perf_counter() - t0
    return row
