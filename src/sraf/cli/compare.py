"""``sraf compare``: plan one scenario for every formation x rotation x criteria named, and rank them.

``sraf compare --map FILE`` or ``sraf compare SCENARIO.toml`` (its map, threats,
start, goal and options; flags override it).  Every combination of the
candidate formations (``--formation``: default every built-in for the team
size), rotation steps (``--rotation-steps``), team criteria (``--teams``), path
criteria (``--paths``) and models (``--models``) is planned on the same map,
start and goal, and the table lists them best first.  A list flag's default is
its singular flag (``--rotation-step 45``, ``--team tsvi``, ...) when given,
else the scenario file's value, else ``0,90`` / ``tspr`` / ``pts`` / ``discrete``.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from ..model.formation import make_formation
from ..model.moves import MODELS, TEAM_CRITERIA
from ..numbers import fmt_prob
from ..search.ranking import SORT_KEYS, Comparison, candidates, compare
from ..settings import PATH_CRITERIA, candidate_formations
from . import UsageError
from .outputs import figure_path, progress_bar
from .plan import add_plan_arguments, given_flags, scenario_from_args

__all__ = ["register", "run", "format_table"]

def format_table(cmp: Comparison) -> str:
    """The comparison as a text table, best first."""
    head = (f"{'#':>3}  {'formation':<10} {'rot':>4} {'team':<5} {'path':<5} {'model':<11}"
            f"{'objective':>13} {'team surv':>13} {'survivors':>9} {'steps':>6}")
    lines = [f"{len(cmp.rows)} candidate(s), best first by {cmp.sort.replace('_', ' ')}:", head]
    for i, row in enumerate(cmp.rows, start=1):
        lead = f"{i:>3}  {row.formation:<10} {row.rotation_step:>4} {row.team:<5} {row.path:<5} {row.model:<11}"
        if row.error:
            lines.append(f"{lead}  -- {row.error}")
        else:
            lines.append(f"{lead}{fmt_prob(row.objective, row.log_objective):>13} "
                         f"{fmt_prob(row.team_survival, row.log_team_survival):>13} "
                         f"{row.expected_survivors:>9.3f} {row.steps:>6}")
    return "\n".join(lines) + "\n"


def _list(flag: str, text: str, options=None, cast=str) -> list:
    items = [x.strip() for x in text.split(",") if x.strip()]
    if not items:
        raise UsageError(f"sraf compare: {flag} is empty; give a comma-separated list")
    out = []
    for x in items:
        try:
            v = cast(x.lower())
        except ValueError:
            raise UsageError(f"sraf compare: {flag}: {x!r} is not a whole number of degrees") from None
        if options is not None and v not in options:
            raise UsageError(f"sraf compare: {flag}: {x!r} is unknown; choose from {', '.join(options)}")
        if v not in out:
            out.append(v)
    return out


def _pick(args, single: str, plural: str, flag: str, options, cast, fallback) -> list:
    """The values to try: ``--<flag>s`` list, else ``fallback`` (the singular flag, the scenario or the default)."""
    many = getattr(args, plural)
    if single in given_flags(args) and many is not None:
        raise UsageError(f"sraf compare: give --{flag} or --{flag}s, not both")
    if many is not None:
        return _list(f"--{flag}s", many, options, cast)
    return _list(f"--{flag}", ",".join(str(v) for v in fallback), options, cast)


def register(sub) -> None:
    p = sub.add_parser("compare", help="plan every formation x rotation x criteria named and rank them",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                   help="scenario file (map, threats, start/goal, criteria); flags override it")
    p.add_argument("--map", default=None, metavar="FILE", help="map file (replaces the scenario's map)")
    add_plan_arguments(p)
    # compare's defaults differ from plan's; which flags were typed is known from given_flags()
    p.set_defaults(formation="all", rotation_step=None, team=None, path=None, model=None)
    g = p.add_argument_group("candidates (comma-separated lists)")
    g.add_argument("--rotation-steps", metavar="DEG,...", help="rotation steps to try (default 0,90)")
    g.add_argument("--teams", metavar="LIST", help="team criteria: tspr,tsvi (default tspr)")
    g.add_argument("--paths", metavar="LIST", help="path criteria: pts,pmm (default pts)")
    g.add_argument("--models", metavar="LIST", help="models: discrete,continuous (default discrete)")
    p.add_argument("--sort", choices=SORT_KEYS, default=None,
                   help="rank by this (default: objective for one team and path criterion, else team_survival)")
    p.add_argument("--json", action="store_true", help="print one JSON object: sort, table, best plan")
    p.add_argument("--plot", type=figure_path, metavar="FILE",
                   help="figure of the best plans side by side (.png, .svg, .pdf)")
    p.add_argument("--plot-top", type=int, default=4, metavar="N", help="plans in the --plot figure (default 4)")
    try:
        p.add_argument("--quiet", "-q", action="store_true", help="no progress bar on the terminal")
    except argparse.ArgumentError:  # the shared planning flags may already provide it
        pass
    p.set_defaults(func=run)


def run(args) -> int:
    if args.plot_top < 1:
        raise UsageError(f"sraf compare: --plot-top must be at least 1, got {args.plot_top}")
    if args.scenario is None and args.map is None:
        raise UsageError("sraf compare: no map; give a scenario file (sraf compare SCENARIO.toml) or --map FILE")
    given = given_flags(args)
    # the scenario file (if any), with the singular flags applied, supplies the defaults of the lists
    for dest, plural in (("rotation_step", "rotation_steps"), ("team", "teams"), ("path", "paths"),
                         ("model", "models")):
        if dest in given and getattr(args, plural) is not None:
            raise UsageError(f"sraf compare: give --{dest.replace('_', '-')} or --{plural.replace('_', '-')}, "
                             "not both")
    for plural, options, cast in (("rotation_steps", None, int), ("teams", TEAM_CRITERIA, str),
                                  ("paths", PATH_CRITERIA, str), ("models", MODELS, str)):
        if getattr(args, plural) is not None:  # check the lists before any file is read
            _list("--" + plural.replace("_", "-"), getattr(args, plural), options, cast)
    sc = scenario_from_args(args)
    from_file = args.scenario is not None
    rot = sc.rotation_step if isinstance(sc.rotation_step, tuple) else (sc.rotation_step,)
    steps = _pick(args, "rotation_step", "rotation_steps", "rotation-step", None, int,
                  rot if from_file or "rotation_step" in given else (0, 90))
    teams = _pick(args, "team", "teams", "team", TEAM_CRITERIA, str, (sc.team,))
    paths = _pick(args, "path", "paths", "path", PATH_CRITERIA, str, (sc.path,))
    models = _pick(args, "model", "models", "model", MODELS, str, (sc.model,))
    robots = sc.robots
    if "formation" in given or sc.candidates is not None:
        spec = sc.candidates if sc.candidates is not None else (sc.formation,)
    else:  # compare's default: every built-in for the team size
        spec = "all"
    formations = candidate_formations(spec, robots)
    for f in formations:  # a misspelt formation is a usage error, not a table of failures
        make_formation(f, robots=robots if isinstance(f, str) else None, spacing=sc.spacing)
    tmap = sc.threat_map()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cands = candidates(sc.plan_settings(), formations, robots=robots, spacing=sc.spacing, rotation_steps=steps,
                           teams=teams, paths=paths, models=models)
        with progress_bar(len(cands), "compare", not getattr(args, "quiet", False)) as bar:
            cmp = compare(tmap, cands, sort=args.sort, on_progress=lambda: bar.update(1))
    shown: list[str] = []
    for w in caught:  # one line per distinct warning (e.g. rotation layers dropped), not a traceback-like dump
        msg = str(w.message).splitlines()[0] if str(w.message) else w.category.__name__
        if msg not in shown:
            shown.append(msg)
            print(f"sraf: warning: {msg}", file=sys.stderr)
    best = cmp.best  # raises NoPathError when no candidate has a path
    if args.plot is not None:
        from ..plot.plans import plot_plans
        top = [(row, res) for row, res in zip(cmp.rows, cmp.results) if res is not None][: args.plot_top]
        titles = [f"#{i} {row.formation}, rot {row.rotation_step}, {row.team}/{row.path}/{row.model}\n"
                  f"objective {fmt_prob(row.objective, row.log_objective)}, "
                  f"team survival {fmt_prob(row.team_survival, row.log_team_survival)}"
                  for i, (row, _) in enumerate(top, start=1)]
        plot_plans([res for _, res in top], tmap, args.plot, titles=titles, ncols=2 if len(top) == 4 else None)
    if args.json:
        out = {"sort": cmp.sort, "table": [r.to_dict() for r in cmp.rows], "best": best.to_dict()}
        json.dump(out, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_table(cmp))
    return 0
