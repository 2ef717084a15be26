"""``sraf front``: how safe the team can be if it must arrive within n steps (docs/model.md section 5.3).

Prints the Pareto front of arrival step against the ``pts`` objective for a map
or a scenario (a 2-D map: the safest path with at most n moves; a map stack:
waits and moving threats); ``--json`` prints ``{"points": [{"steps",
"objective", "log_objective", "poses", "cells", "step_log_survival"}, ...]}``.
``--plot FILE`` draws the front, ``--plot-point N FILE`` the plan of its point
arriving within N steps, ``--html FILE`` the browser viewer: the front's chart,
each point opening its plan.
"""

from __future__ import annotations

import json
import sys

from ..numbers import fmt_prob
from ..search.timed import Front, run_front
from . import UsageError, reported_warnings
from .outputs import Target, check_targets, write_all
from .plan import add_plan_arguments, add_scenario_arguments, scenario_from_args, scenario_inputs

__all__ = ["register", "format_front"]


def register(sub) -> None:
    p = sub.add_parser("front", help="the survival / arrival-time front: the safest plan within each number of steps",
                       description=__doc__.split("\n\n")[0].replace("\n", " "))
    add_scenario_arguments(p, "front")
    add_plan_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--plot", metavar="FILE", default=None, help="draw the front (.png, .svg, .pdf)")
    p.add_argument("--plot-point", nargs=2, metavar=("N", "FILE"), default=None,
                   help="draw the plan of the point arriving within N steps")
    p.add_argument("--html", metavar="FILE.html", default=None,
                   help="a browser viewer of the front: its chart, each point opening its plan (one self-contained file)")
    p.set_defaults(func=run)


def run(args) -> int:
    sc = scenario_from_args(args)
    if sc.is_choice:
        raise UsageError("sraf front: give one formation and one rotation step (a front is for one team)")
    tmap = sc.threat_map()
    targets = []
    if args.plot is not None:
        from ..plot.plans import check_figure_path

        targets.append(Target("--plot", str(check_figure_path(args.plot))))
    point = None
    if args.plot_point is not None:
        from ..plot.plans import check_figure_path

        try:
            point = int(args.plot_point[0])
        except ValueError:
            raise UsageError(f"--plot-point: N must be a whole number of steps, got {args.plot_point[0]!r}") from None
        if point < 0:
            raise UsageError(f"--plot-point: N is a number of steps, at least 0, got {point}")
        targets.append(Target("--plot-point", str(check_figure_path(args.plot_point[1]))))
    if args.html is not None:
        from ..plot.viewer import check_html_path

        targets.append(Target("--html", str(check_html_path(args.html))))
    check_targets(targets, scenario_inputs(args, sc, tmap))
    with reported_warnings():
        front = run_front(tmap, sc.plan_settings())
    writes = []  # every check is made before the first file is written; then all of them or none
    if args.plot is not None:
        from ..plot.front import save_front_figure

        writes.append((args.plot, lambda: save_front_figure(front, args.plot)))
    if point is not None:
        from ..plot.plans import save_plan_figure

        chosen = [p for p in front if p.steps <= point]
        if not chosen:
            raise UsageError(f"--plot-point: no plan arrives within {point} steps; the front starts at "
                             f"{front[0].steps}")
        writes.append((args.plot_point[1], lambda: save_plan_figure(chosen[-1].plan, tmap, args.plot_point[1])))
    if args.html is not None:
        from ..plot.viewer import front_html, save_html

        writes.append((args.html, lambda: save_html(args.html, front_html(front, tmap))))
    write_all(writes)
    if args.json:
        json.dump(front.to_dict(), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_front(front))
    return 0


def format_front(front: Front) -> str:
    """The front as a table: steps, objective, and the gain over the previous point."""
    s = front.settings
    lines = [f"front of {front.map_info.get('map')} ({s.formation.name}, team {s.team}, model {s.model}), "
             f"horizon {front.horizon}:",
             f"  {'steps':>5} {'objective':>12} {'ln':>12} {'waits':>5}"]
    for p in front:
        waits = sum(a == b for a, b in zip(p.plan.poses, p.plan.poses[1:]))
        lines.append(f"  {p.steps:>5} {fmt_prob(p.objective, p.log_objective):>12} {p.log_objective:>12.6g} {waits:>5}")
    lines.append(f"({front.stats.get('seconds_total', 0.0):.3f} s)")
    return "\n".join(lines) + "\n"
