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
import itertools
import json
import math
import sys
import warnings
from dataclasses import dataclass

from ..errors import NoPathError, SettingsError, SrafError
from ..model.formation import BUILTINS, make_formation
from ..model.moves import MODELS, TEAM_CRITERIA
from ..search.planner import PATH_CRITERIA, PlanResult, plan
from . import UsageError
from .outputs import figure_path, progress_bar
from .plan import add_plan_arguments, given_flags, scenario_from_args

__all__ = ["register", "run", "Comparison", "compare_plans", "format_table", "SORT_KEYS"]

#: What a comparison can rank by (higher is better for each).
SORT_KEYS = ("objective", "team_survival", "expected_survivors")


@dataclass(frozen=True)
class Comparison:
    """Every candidate's row and plan, best first.

    Attributes
    ----------
    sort : str
        The ranking key (one of :data:`SORT_KEYS`).
    rows : tuple of dict
        One per candidate: formation, robots, rotation_step, team, path, model,
        objective, log_objective, team_survival, log_team_survival,
        expected_survivors, steps, error (``None`` when it has a plan).
    results : tuple of PlanResult or None
        The plans, aligned with ``rows`` (``None`` where planning failed).
    """

    sort: str
    rows: tuple[dict, ...]
    results: tuple[PlanResult | None, ...]

    @property
    def best(self) -> PlanResult:
        """The best plan."""
        return self.results[0]  # type: ignore[return-value]


def _log_key(res: PlanResult, sort: str) -> float:
    if sort == "objective":
        return res.log_objective
    if sort == "team_survival":
        return res.log_team_survival
    return res.expected_survivors


def compare_plans(tmap, formations, *, robots=None, rotation_steps=(0, 90), teams=("tspr",), paths=("pts",),
                  models=("discrete",), sort: str | None = None, progress=None, **plan_kwargs) -> Comparison:
    """Plan every formation x rotation step x team x path x model combination and rank them.

    Parameters
    ----------
    tmap : ThreatMap or array_like
    formations : list of str or offsets
    robots : int, optional
        Team size for the built-in formations.
    rotation_steps, teams, paths, models : sequences
        The values to combine.
    sort : str, optional
        Ranking key: ``objective`` (default when a single team and path
        criterion is compared, so the objectives mean the same thing) or
        ``team_survival`` (default otherwise) or ``expected_survivors``.  Ties
        go to the higher ``pts`` value, then the shorter path, then the order
        the candidates were named in.
    progress : callable, optional
        Called with no argument after each candidate.
    **plan_kwargs
        start, goal, connectivity, spacing, ... passed to :func:`sraf.plan`.

    Examples
    --------
    >>> import numpy as np
    >>> harm = np.full((6, 5), 0.2); harm[:, 2] = 0.0
    >>> cmp = compare_plans(harm, ["column", "line"], robots=2, rotation_steps=[0])
    >>> [(r["formation"], round(r["objective"], 6)) for r in cmp.rows]  # line: one robot on 0.2 for 6 poses
    [('column', 1.0), ('line', 0.262144)]
    """
    if sort is None:
        sort = "objective" if len(set(teams)) == 1 and len(set(paths)) == 1 else "team_survival"
    if sort not in SORT_KEYS:
        raise SettingsError(f"sort key {sort!r} is unknown; choose one of {', '.join(SORT_KEYS)}")
    entries = []
    combos = list(itertools.product(formations, rotation_steps, teams, paths, models))
    for n, (f, step, team, path, model) in enumerate(combos):
        name = f if isinstance(f, str) else "custom"
        row = {"formation": name, "robots": None, "rotation_step": step, "team": team, "path": path, "model": model}
        try:
            res = plan(tmap, f, robots=robots if isinstance(f, str) else None, rotation_step=step, team=team,
                       path=path, model=model, **plan_kwargs)
        except SrafError as exc:
            row.update(objective=0.0, log_objective=None, team_survival=0.0, log_team_survival=None,
                       expected_survivors=0.0, steps=None, layers=None, error=str(exc))
            entries.append(((False, -math.inf, -math.inf, 0, -n), row, None))
        else:
            row.update(formation=res.formation.name, robots=res.formation.robots, objective=res.objective,
                       log_objective=_num(res.log_objective),
                       team_survival=res.team_survival, log_team_survival=_num(res.log_team_survival),
                       expected_survivors=res.expected_survivors, steps=res.steps,
                       layers=len(res.formation.layers), error=None)
            key = (True, _log_key(res, sort), res.log_pts_value, -res.steps, -n)
            entries.append((key, row, res))
        if progress is not None:
            progress()
    entries.sort(key=lambda e: e[0], reverse=True)
    return Comparison(sort, tuple(e[1] for e in entries), tuple(e[2] for e in entries))


def _num(x: float):
    """JSON-safe log value: finite floats as they are, -inf as the string ``"-inf"``."""
    return x if math.isfinite(x) else ("-inf" if x < 0 else "inf")


def _fmt_prob(p: float, log_p) -> str:
    if p == 0.0 and isinstance(log_p, float) and math.isfinite(log_p):
        return f"exp({log_p:.4g})"
    return f"{p:.6g}"


def format_table(cmp: Comparison) -> str:
    """The comparison as a text table, best first."""
    head = (f"{'#':>3}  {'formation':<10} {'rot':>4} {'team':<5} {'path':<5} {'model':<11}"
            f"{'objective':>13} {'team surv':>13} {'survivors':>9} {'steps':>6}")
    lines = [f"{len(cmp.rows)} candidate(s), best first by {cmp.sort.replace('_', ' ')}:", head]
    for i, row in enumerate(cmp.rows, start=1):
        lead = (f"{i:>3}  {row['formation']:<10} {row['rotation_step']:>4} {row['team']:<5} {row['path']:<5} "
                f"{row['model']:<11}")
        if row["error"]:
            lines.append(f"{lead}  -- {row['error']}")
        else:
            lines.append(f"{lead}{_fmt_prob(row['objective'], row['log_objective']):>13} "
                         f"{_fmt_prob(row['team_survival'], row['log_team_survival']):>13} "
                         f"{row['expected_survivors']:>9.3f} {row['steps']:>6}")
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
        spec = sc.candidates if sc.candidates is not None else sc.formation
        if spec == "all":
            k = 3 if robots is None else robots
            formations = [b for b in BUILTINS if b != "diamond" or k == 4]
        elif isinstance(spec, tuple) and spec and isinstance(spec[0], str):
            formations = list(spec)
        else:
            formations = [spec if isinstance(spec, str) else [tuple(o) for o in spec]]
    else:  # compare's default: every built-in for the team size
        k = 3 if robots is None else robots
        formations = [b for b in BUILTINS if b != "diamond" or k == 4]
    for f in formations:  # a misspelt formation is a usage error, not a table of failures
        make_formation(f, robots=robots if isinstance(f, str) else None, spacing=sc.spacing)
    tmap = sc.threat_map()
    kwargs = sc.plan_kwargs()
    for key in ("robots", "team", "path", "model"):
        kwargs.pop(key)
    total = len(formations) * len(steps) * len(teams) * len(paths) * len(models)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with progress_bar(total, "compare", not getattr(args, "quiet", False)) as bar:
            cmp = compare_plans(tmap, formations, robots=robots, rotation_steps=steps, teams=teams, paths=paths,
                                models=models, sort=args.sort, progress=lambda: bar.update(1), **kwargs)
    shown: list[str] = []
    for w in caught:  # one line per distinct warning (e.g. rotation layers dropped), not a traceback-like dump
        msg = str(w.message).splitlines()[0] if str(w.message) else w.category.__name__
        if msg not in shown:
            shown.append(msg)
            print(f"sraf: warning: {msg}", file=sys.stderr)
    if cmp.results[0] is None:
        raise NoPathError("no candidate has a path: " + "; ".join(
            f"{r['formation']} rot {r['rotation_step']}: {r['error']}" for r in cmp.rows[:3]))
    if args.plot is not None:
        from ..plot.plans import plot_plans
        top = [(row, res) for row, res in zip(cmp.rows, cmp.results) if res is not None][: args.plot_top]
        titles = [f"#{i} {row['formation']}, rot {row['rotation_step']}, {row['team']}/{row['path']}/{row['model']}\n"
                  f"objective {_fmt_prob(row['objective'], row['log_objective'])}, "
                  f"team survival {_fmt_prob(row['team_survival'], row['log_team_survival'])}"
                  for i, (row, _) in enumerate(top, start=1)]
        plot_plans([res for _, res in top], tmap, args.plot, titles=titles, ncols=2 if len(top) == 4 else None)
    if args.json:
        out = {"sort": cmp.sort, "table": [dict(r) for r in cmp.rows], "best": cmp.best.to_dict()}
        json.dump(out, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_table(cmp))
    return 0
