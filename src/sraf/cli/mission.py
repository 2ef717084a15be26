"""``sraf mission``: a team that senses threats on its way and replans (docs/model.md section 6.4).

``sraf mission SCENARIO.toml`` or ``--map FILE`` with the planning flags: the team starts from
``--prior FILE`` (a map of the truth's shape; default: harm 0, no threat sources), observes every
cell within ``--sensing-radius R`` cells that it sees past the obstacles, and replans
``--replan on_change|every_step|never``.  A scenario's ``[mission]`` table gives the same
(``prior``, ``sensing_radius``, ``replan``); flags override it.  ``--json`` prints the mission:
the executed poses and cells, every plan (step, poses, objective on the belief, seconds), what was
sensed at each step, and the truth's survival of what was executed, of the omniscient plan and of
the first plan.  The scenario's threats stay threat sources (a threat is sensed where it stands).
"""

from __future__ import annotations

import dataclasses
import json
import sys

from ..formats.mapfiles import load_map
from ..model.timeline import MapStack, Patrol
from ..numbers import fmt_prob
from ..settings import REPLANS, parse_replan, parse_sensing_radius
from . import UsageError, reported_warnings
from .plan import add_plan_arguments, add_scenario_arguments, scenario_from_args

__all__ = ["register", "format_mission"]


def register(sub) -> None:
    p = sub.add_parser("mission", help="sense threats on the way and replan: a mission on a belief, scored on the truth",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    add_scenario_arguments(p, "mission")
    add_plan_arguments(p)
    p.add_argument("--prior", metavar="FILE", default=None,
                   help="the map the team believes at the start (same shape as the truth; default: harm 0)")
    p.add_argument("--sensing-radius", metavar="R", default=None,
                   help="each robot observes the cells it sees within R cells (Euclidean; 'inf': all it sees)")
    p.add_argument("--replan", metavar="POLICY", default=None,
                   help=f"{' | '.join(REPLANS)}: when the team plans again after step 0 (default on_change)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.set_defaults(func=run)


def _truth(sc):
    """The scenario's map with its threats as threat sources (never combined into the grid: each is sensed)."""
    if any(isinstance(t, Patrol) for t in sc.threats):
        raise UsageError("sraf mission: threats on patrol make a stack of maps; missions run on one 2-D map for now")
    tmap = dataclasses.replace(sc, threats=()).threat_map()
    if isinstance(tmap, MapStack):
        raise UsageError(f"sraf mission: the map is a stack of {tmap.steps} maps; missions run on one 2-D map for now")
    return tmap.with_threats(sc.threats) if sc.threats else tmap


def run(args) -> int:
    # every value is checked before anything is planned
    radius_text = args.sensing_radius
    radius = parse_sensing_radius("--sensing-radius", radius_text) if radius_text is not None else None
    replan = parse_replan("--replan", args.replan) if args.replan is not None else None
    sc = scenario_from_args(args)
    if sc.is_choice:
        raise UsageError("sraf mission: give one formation and one rotation step (a mission is one team's)")
    radius = sc.sensing_radius if radius is None else radius
    if radius is None:
        raise UsageError("sraf mission: give --sensing-radius R (or [mission] sensing_radius in the scenario)")
    replan = replan or sc.replan or "on_change"
    truth = _truth(sc)
    prior = None
    prior_file, label = (args.prior, "--prior") if args.prior is not None else (sc.prior, f"{sc.source}: mission.prior")
    if prior_file is not None:
        prior = load_map(prior_file)
        if prior.shape != truth.shape:
            raise UsageError(f"{label} {prior_file}: its shape {prior.shape[0]}x{prior.shape[1]} differs from the "
                             f"map's {truth.shape[0]}x{truth.shape[1]}")
    from ..missions import run_mission

    with reported_warnings():
        m = run_mission(truth, sc.plan_settings(), prior=prior, sensing_radius=radius, replan=replan)
    if args.json:
        json.dump(m.to_dict(), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_mission(m))
    return 0


def format_mission(m) -> str:
    """A readable summary of a mission."""
    s = m.settings
    lines = [f"mission     {s.formation.name}, {s.formation.robots} robots; team {s.team}, path {s.path}, "
             f"model {s.model}; sensing radius {m.sensing_radius:g}, replan {m.replan}",
             f"steps       {m.steps}, {len(m.plans)} plan(s) ({m.replans} after step 0, at steps "
             f"{[p.step for p in m.plans if p.step > 0]}; {sum(p.kept for p in m.plans)} kept the plan before), "
             f"{m.stats.get('seconds_planning', 0.0):.3f} s planning",
             f"sensed      {sum(len(x.threats) for x in m.sensed)} threat source(s) joined the belief",
             f"survival    executed {fmt_prob(m.team_survival, m.log_team_survival)}, omniscient "
             f"{fmt_prob(m.omniscient_survival)}, first plan {fmt_prob(m.first_plan_survival)}",
             "robot survival " + ", ".join(f"r{i}={p:.4g}" for i, p in enumerate(m.robot_survival)),
             "poses (shape, layer j, row, col): " + " ".join(f"({k},{j},{r},{c})" for k, (j, r, c)
                                                             in zip(m.shapes, m.poses)) if s.reshape else
             "poses (layer j, row, col): " + " ".join(f"({j},{r},{c})" for j, r, c in m.poses)]
    return "\n".join(lines) + "\n"
