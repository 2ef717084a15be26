"""``sraf simulate``: plan, then replay the plan in IR-SIM and measure the exposure the robots drove.

``sraf simulate SCENARIO.toml`` or ``sraf simulate --map FILE``, with the planning
flags of ``sraf plan`` (one formation: a replay drives one plan).  With ``--mission``
(and ``--sensing-radius R``, ``--prior FILE``, ``--replan POLICY`` or a scenario's
``[mission]``) the team runs a mission first (docs/mission.md) and IR-SIM drives the path it
executed, replans included; the metric reads the truth.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from ..evaluate.exposure import DEFAULT_N_POINTS, DEFAULT_N_TIME, exact_exposure, sampled_exposure
from ..evaluate.replay import KINEMATICS, replay
from ..files import atomic_write
from ..numbers import json_float
from ..search.planner import run_plan
from . import UsageError, reported_warnings
from .mission import add_mission_arguments, mission_inputs
from .outputs import OUTPUTS, Target, check_targets
from .plan import add_plan_arguments, add_scenario_arguments, scenario_from_args, scenario_inputs

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("simulate", help="replay a plan in the IR-SIM robot simulator and measure its exposure",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(p, "simulate")
    add_plan_arguments(p)
    p.add_argument("--kinematics", default="omni", choices=KINEMATICS, help="omnidirectional or differential drive")
    p.add_argument("--speed", type=float, default=1.0, help="top speed, metres per second (default 1)")
    p.add_argument("--step-time", type=float, default=0.1, help="simulator time step, seconds (default 0.1)")
    p.add_argument("--n-time", type=int, default=DEFAULT_N_TIME,
                   help=f"exposure time samples per plan step (default {DEFAULT_N_TIME})")
    p.add_argument("--n-points", type=int, default=DEFAULT_N_POINTS,
                   help=f"exposure points per robot body, a square (default {DEFAULT_N_POINTS})")
    p.add_argument("--gif", metavar="FILE.gif", default=None, type=_ANIMATION.type,
                   help="save an animation of the replay (.gif)")
    p.add_argument("--world", metavar="FILE", default=None, help="also save the generated IR-SIM world file (YAML)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    g = p.add_argument_group("missions (docs/mission.md)")
    g.add_argument("--mission", action="store_true",
                   help="run a mission (sense, replan) and drive the path it executed instead of one plan")
    add_mission_arguments(g)
    p.set_defaults(func=run)


#: the animation row of the output table: simulate's --gif is checked like plan's --animate
_ANIMATION = next(out for out in OUTPUTS if out.flag == "--animate")


def run(args) -> int:
    if args.mission:
        return _run_mission(args)
    given = [flag for flag, v in (("--sensing-radius", args.sensing_radius), ("--prior", args.prior),
                                  ("--replan", args.replan)) if v is not None]
    if given:
        raise UsageError(f"sraf simulate: {given[0]} goes with --mission")
    sc = scenario_from_args(args)
    if sc.is_choice:
        # a replay drives one plan; choosing among formations is sraf compare's job
        what = f"--formation {args.formation!r}" if sc.candidates is not None else "several rotation steps"
        raise UsageError(f"{what}: sraf simulate replays one formation at one rotation step; "
                         "choose one with sraf compare first")
    tmap = sc.threat_map()
    targets = [Target(flag, str(value)) for flag, value in (("--gif", args.gif), ("--world", args.world))
               if value is not None]
    check_targets(targets, scenario_inputs(args, sc, tmap))
    result = run_plan(tmap, sc.plan_settings())
    rep = replay(result, tmap, kinematics=args.kinematics, speed=args.speed, step_time=args.step_time,
                 gif=args.gif, n_time=args.n_time, n_points=args.n_points)
    if args.world:
        atomic_write(args.world, lambda p: p.write_text(rep.world, encoding="utf-8"))
    planned = sampled_exposure(result, tmap, n_time=args.n_time, n_points=args.n_points)
    # the exact limit is the continuous sweep, which has no shielding model (docs/model.md §5.1)
    exact = None if result.settings.shielding else exact_exposure(result, tmap)
    if args.json:
        out = {
            "objective": result.objective, "team_survival": result.team_survival,
            "robot_survival": list(result.robot_survival), "steps": result.steps,
            "poses": [list(p) for p in result.poses], "cells": [[list(c) for c in s] for s in result.cells],
            "settings": result.to_dict()["settings"],
            "planned_metric": json_float(planned.metric), "exact_metric": None if exact is None else json_float(exact.metric),
            "simulated_metric": json_float(rep.exposure.metric), "arrived": rep.arrived, "sim_steps": rep.sim_steps,
            "sim_time": rep.sim_time, "kinematics": rep.kinematics, "gif": rep.gif,
        }
        json.dump(out, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        s, m = result.settings, result.map_info
        sys.stdout.write(
            f"map         {m['map']} ({m['map_shape'][0]}x{m['map_shape'][1]})\n"
            f"plan        {result.formation.name}, {result.formation.robots} robots, {s.team}/{s.path}/"
            f"{s.model}, {result.steps} steps, team survival {result.team_survival:.6g}\n"
            f"exposure    planned {planned.metric:.6g} "
            f"({'no exact limit with shielding' if exact is None else f'exact limit {exact.metric:.6g}'}), "
            f"driven in IR-SIM {rep.exposure.metric:.6g}  (mean -ln s per sample; lower is better)\n"
            f"IR-SIM      {rep.kinematics} robots, {rep.sim_steps} steps ({rep.sim_time:.1f} s simulated), "
            f"{'every waypoint reached' if rep.arrived else 'SOME WAYPOINTS MISSED (time limit)'}\n"
        )
        if rep.gif:
            sys.stdout.write(f"animation   {rep.gif}\n")
    return 0


def _run_mission(args) -> int:
    """``sraf simulate --mission``: the mission's executed path driven in IR-SIM, measured on the truth."""
    sc, truth, prior, radius, replan, inputs = mission_inputs(args, "sraf simulate --mission")
    targets = [Target(flag, str(value)) for flag, value in (("--gif", args.gif), ("--world", args.world))
               if value is not None]
    check_targets(targets, inputs)
    from ..missions import run_mission

    with reported_warnings():
        m = run_mission(truth, sc.plan_settings(), prior=prior, sensing_radius=radius, replan=replan)
    s = m.settings
    cells = np.asarray(m.cells)
    harm = {"shielding": s.shielding or None, "vulnerability": s.vulnerability}
    rep = replay(cells, truth, kinematics=args.kinematics, speed=args.speed, step_time=args.step_time,
                 gif=args.gif, n_time=args.n_time, n_points=args.n_points, **harm)
    if args.world:
        atomic_write(args.world, lambda p: p.write_text(rep.world, encoding="utf-8"))
    planned = sampled_exposure(cells, truth, n_time=args.n_time, n_points=args.n_points, **harm)
    if args.json:
        out = m.to_dict() | {
            "planned_metric": json_float(planned.metric), "simulated_metric": json_float(rep.exposure.metric),
            "arrived": rep.arrived, "sim_steps": rep.sim_steps, "sim_time": rep.sim_time,
            "kinematics": rep.kinematics, "gif": rep.gif}
        json.dump(out, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(
            f"map         {truth.name} ({truth.shape[0]}x{truth.shape[1]})\n"
            f"mission     {s.formation.name}, {s.formation.robots} robots, {s.team}/{s.path}/{s.model}; sensing "
            f"radius {m.sensing_radius:g}, replan {m.replan}: {m.steps} steps executed, {m.replans} replan(s), "
            f"team survival {m.team_survival:.6g} (omniscient {m.omniscient_survival:.6g}, first plan "
            f"{m.first_plan_survival:.6g})\n"
            f"exposure    executed {planned.metric:.6g}, driven in IR-SIM {rep.exposure.metric:.6g}  "
            "(mean -ln s per sample; lower is better)\n"
            f"IR-SIM      {rep.kinematics} robots, {rep.sim_steps} steps ({rep.sim_time:.1f} s simulated), "
            f"{'every waypoint reached' if rep.arrived else 'SOME WAYPOINTS MISSED (time limit)'}\n"
        )
        if rep.gif:
            sys.stdout.write(f"animation   {rep.gif}\n")
    return 0
