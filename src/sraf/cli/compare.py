"""``sraf compare``: plan one scenario for every formation x rotation x criteria named, and rank them.

``sraf compare --map FILE`` or ``sraf compare SCENARIO.toml`` (its map, threats,
start, goal and options; flags override it).  Every combination of the
candidate formations (``--formation``: default every built-in for the team
size), rotation steps (``--rotation-step``), team criteria (``--team``), path
criteria (``--path``) and models (``--model``), each flag a comma list, is
planned on the same map, start and goal, and the table lists them best first.
A flag left out takes the scenario file's value, else ``0,90`` / ``tspr`` /
``pts`` / ``discrete``.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import SettingsError
from ..numbers import fmt_prob
from ..progress import progress
from ..search.ranking import SORT_KEYS, Comparison, compare
from ..settings import MODELS, PATH_CRITERIA, TEAM_CRITERIA, parse_choice
from . import UsageError, reported_warnings, wrote
from .outputs import Target, check_targets, figure_path
from .plan import (
    add_plan_arguments,
    add_scenario_arguments,
    flag_name,
    given_flags,
    parse_rotation_steps,
    ranked_json,
    scenario_from_args,
    scenario_inputs,
)

__all__ = ["register", "run", "format_table"]


def format_table(cmp: Comparison) -> str:
    """The comparison as a text table, best first."""
    # a library's name (column+line+wedge) widens the column; a table of fixed formations keeps its layout
    wf = max([10] + [len(r.formation) for r in cmp.rows if "+" in r.formation])
    head = (f"{'#':>3}  {'formation':<{wf}} {'rot':>4} {'team':<5} {'path':<5} {'model':<11}"
            f"{'objective':>13} {'team surv':>13} {'survivors':>9} {'steps':>6}")
    lines = [f"{len(cmp.rows)} candidate(s), best first by {cmp.sort.replace('_', ' ')}:", head]
    for i, row in enumerate(cmp.rows, start=1):
        lead = f"{i:>3}  {row.formation:<{wf}} {row.rotation_step:>4} {row.team:<5} {row.path:<5} {row.model:<11}"
        if row.error:
            lines.append(f"{lead}  -- {row.error}")
        else:
            lines.append(f"{lead}{fmt_prob(row.objective, row.log_objective):>13} "
                         f"{fmt_prob(row.team_survival, row.log_team_survival):>13} "
                         f"{row.expected_survivors:>9.3f} {row.steps:>6}")
    return "\n".join(lines) + "\n"


#: the criteria flags that take a comma list here (dest), their hidden plural aliases, the parser of one item
_LISTS = (
    ("team", "teams", lambda label, x: parse_choice(label, x, TEAM_CRITERIA, "team criterion")),
    ("path", "paths", lambda label, x: parse_choice(label, x, PATH_CRITERIA, "path criterion")),
    ("model", "models", lambda label, x: parse_choice(label, x, MODELS, "model")),
)
#: every plural spelling of earlier versions (``--rotation-steps 0,90``), kept working but not shown in --help
_ALIASES = (("rotation_step", "rotation_steps"),) + tuple((single, plural) for single, plural, _ in _LISTS)


def _take_aliases(args) -> None:
    """Move a plural alias (``--teams``) onto its flag (``--team``), as if that had been typed."""
    for single, plural in _ALIASES:
        text = getattr(args, plural)
        if text is None:
            continue
        flag, other = "--" + plural.replace("_", "-"), "--" + single.replace("_", "-")
        if single in given_flags(args):
            raise UsageError(f"sraf compare: give {other} or {flag}, not both")
        setattr(args, single, text)
        args.given_flags = given_flags(args) | {single}
        args.flag_names = dict(getattr(args, "flag_names", None) or {}) | {single: flag}


def _lists(args) -> dict[str, list]:
    """The criteria lists given (``--team tspr,tsvi`` -> ``{"teams": ["tspr", "tsvi"]}``), parsed, without repeats.

    They are taken out of the planning flags: the scenario keeps its own value, the lists say what to try.
    """
    out = {}
    for single, plural, parse in _LISTS:
        if single not in given_flags(args):
            continue
        flag = flag_name(args, single)
        items = [x.strip() for x in getattr(args, single).split(",") if x.strip()]
        if not items:
            raise UsageError(f"sraf compare: {flag} is empty; give a comma-separated list")
        try:
            out[plural] = list(dict.fromkeys(parse(f"sraf compare: {flag}", x) for x in items))
        except SettingsError as exc:
            raise UsageError(str(exc)) from None
        args.given_flags = given_flags(args) - {single}
    return out


def register(sub) -> None:
    p = sub.add_parser("compare", help="plan every formation x rotation x criteria named and rank them",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scenario_arguments(p, "compare")
    add_plan_arguments(p, lists=True)  # only the flags typed count (given_flags): compare's defaults are its own
    for _, plural in _ALIASES:
        p.add_argument("--" + plural.replace("_", "-"), default=None, help=argparse.SUPPRESS)
    p.add_argument("--sort", choices=SORT_KEYS, default=None,
                   help="rank by this (default: objective for one team and path criterion, else team_survival)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: the best plan (as sraf plan --json), sort and table")
    p.add_argument("--plot", type=figure_path, metavar="FILE",
                   help="figure of the best plans side by side (.png, .svg, .pdf)")
    p.add_argument("--plot-top", type=int, default=4, metavar="N", help="plans in the --plot figure (default 4)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.plot_top < 1:
        raise UsageError(f"sraf compare: --plot-top must be at least 1, got {args.plot_top}")
    if args.scenario is None and args.map is None:
        raise UsageError("sraf compare: no map; give a scenario file (sraf compare SCENARIO.toml) or --map FILE")
    _take_aliases(args)
    if "rotation_step" in given_flags(args):  # a bad step is refused before any file is read
        parse_rotation_steps(f"sraf compare: {flag_name(args, 'rotation_step')}", args.rotation_step)
    lists = _lists(args)
    sc = scenario_from_args(args, choice=True)
    if "formation" not in given_flags(args) and sc.candidates is None:
        # compare's default: every built-in for the team size (a file's one formation is not a restriction)
        sc = sc.updated(formation=None, candidates="all")
    tmap = sc.threat_map()
    targets = [Target("--plot", str(args.plot))] if args.plot is not None else []
    check_targets(targets, scenario_inputs(args, sc, tmap))
    with reported_warnings():
        cands = sc.candidate_settings(teams=lists.get("teams"), paths=lists.get("paths"),
                                      models=lists.get("models"))
        with progress(len(cands), "compare", not args.quiet) as bar:
            cmp = compare(tmap, cands, sort=args.sort, on_progress=lambda: bar.update(1))
    best = cmp.best  # raises NoPathError when no candidate has a path
    if args.plot is not None:
        from ..plot.plans import plot_plans
        top = [(row, res) for row, res in zip(cmp.rows, cmp.results) if res is not None][: args.plot_top]
        titles = [f"#{i} {row.formation}, rot {row.rotation_step}, {row.team}/{row.path}/{row.model}\n"
                  f"objective {fmt_prob(row.objective, row.log_objective)}, "
                  f"team survival {fmt_prob(row.team_survival, row.log_team_survival)}"
                  for i, (row, _) in enumerate(top, start=1)]
        plot_plans([res for _, res in top], tmap, args.plot, titles=titles, ncols=2 if len(top) == 4 else None)
        wrote(args.plot)
    if args.json:  # the shape of plan --json: the best plan's keys, sort and table
        json.dump(ranked_json(best, cmp.rows, cmp.sort), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_table(cmp))
    return 0
