"""``sraf plan``: plan one formation (or choose among several) across a map file or a scenario.

``sraf plan scenario.toml`` runs a scenario file; ``--map FILE`` and the
planning flags override what the file says (``--map`` replaces its whole
``[map]`` table; its threats still apply).
"""

from __future__ import annotations

import argparse
import json
import sys

from ..formats.mapfiles import MAP_SUFFIXES
from ..formats.scenario import Scenario, load_scenario, save_scenario
from ..formats.scenario.fields import parse_threat_flag
from ..model.criteria import path_criterion
from ..model.formation import BUILTINS, DEFAULT_FORMATION, DEFAULT_ROBOTS
from ..numbers import fmt_prob
from ..progress import progress
from ..search.planner import PlanResult
from ..search.ranking import Choice, solve_scenario
from ..settings import PlanSettings, end_to_json, parse_rotation_step, setting_specs
from . import UsageError, reported_warnings
from .outputs import (
    Target,
    add_output_arguments,
    check_map_outputs,
    check_targets,
    map_inputs,
    output_targets,
    write_outputs,
)

__all__ = ["register", "add_plan_arguments", "add_scenario_arguments", "format_plan", "given_flags", "flag_name",
           "scenario_from_args", "scenario_inputs", "parse_rotation_steps", "CHOICE_ROTATION_STEPS",
           "PROGRESS_POSES", "ranked_json", "default_sort"]

#: ``sraf plan`` shows a spinner on a terminal when the lattice has more poses than this
PROGRESS_POSES = 1_000_000


#: rotation steps tried when a command chooses among formations (``plan --formation all``,
#: ``compare``, ``demo``) and neither ``--rotation-step`` nor a scenario file names any:
#: rigid and quarter turns
CHOICE_ROTATION_STEPS = (0, 90)


class _Given(argparse.Action):
    """``store``, and remember that the flag was on the command line (so it overrides a scenario)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        given = set(getattr(namespace, "given_flags", ()) or ())
        given.add(self.dest)
        namespace.given_flags = given
        names = dict(getattr(namespace, "flag_names", None) or {})
        names[self.dest] = option_string
        namespace.flag_names = names


class _GivenConst(_Given):
    """A flag without a value (``--wait``, ``--no-wait``) that sets its ``const``, remembered as given."""

    def __init__(self, option_strings, dest, const=None, **kwargs):
        super().__init__(option_strings, dest, nargs=0, const=const, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        before = (getattr(namespace, "flag_names", None) or {}).get(self.dest)
        if before is not None and before != option_string:  # --wait --no-wait: the last would win silently
            parser.error(f"{before} and {option_string} contradict each other; give one of them")
        super().__call__(parser, namespace, self.const, option_string)


def given_flags(args) -> set[str]:
    """Names (argparse ``dest``) of the planning flags given on the command line."""
    return set(getattr(args, "given_flags", ()) or ())


def flag_name(args, dest: str) -> str:
    """The flag the user typed for ``dest`` (``--rotation-steps`` for the alias), for messages."""
    return (getattr(args, "flag_names", None) or {}).get(dest) or "--" + dest.replace("_", "-")


def _choices(options) -> str:
    return " | ".join(map(str, options))


def parse_rotation_steps(label: str, text) -> int | tuple[int, ...]:
    """``--rotation-step``: one step (``90``), or a comma list (``0,90``) to choose among."""
    if not isinstance(text, str):
        return parse_rotation_step(label, text)
    items = [x.strip() for x in text.split(",")]
    if not any(items):
        raise UsageError(f"{label} is empty; give degrees, e.g. 90 or 0,90")
    steps = []
    for item in items:
        if not item:
            continue
        try:
            step = int(item)
        except ValueError:
            raise UsageError(f"{label}: {item!r} is not a whole number of degrees") from None
        steps.append(parse_rotation_step(label, step))
    steps = list(dict.fromkeys(steps))
    return steps[0] if len(items) == 1 else tuple(steps)


#: the planner settings whose flags are written by hand in :func:`add_plan_arguments`, because their
#: flags differ from one flag taking one value: ``--formation`` also takes a list of candidates or
#: ``all`` (and comes with the team's --robots, --spacing, --sensing-range, --rotation-step, which are
#: parts of the Formation, not settings); ``--wait`` is a pair of value-less flags, ``--wait`` / ``--no-wait``
_FLAGS_BY_HAND = frozenset({"formation", "wait"})


def add_plan_arguments(p, *, lists: bool = False) -> None:
    """The planning flags of docs/model.md section 3 (shared by the commands that plan).

    Defaults are the library's (:class:`~sraf.settings.PlanSettings`);
    :func:`given_flags` tells which were typed.  With ``lists`` (``sraf
    compare``) ``--team``, ``--path`` and ``--model`` take comma lists too;
    ``--rotation-step`` always does (a list is a choice among them).
    """
    d = PlanSettings()
    f = d.formation
    p.add_argument("--formation", default=DEFAULT_FORMATION, action=_Given,
                   help=f"{_choices(BUILTINS)} | 'r,c;r,c;...' offsets | a comma list of names | all")
    p.add_argument("--robots", type=int, default=None, action=_Given,
                   help=f"team size for a built-in formation (default {DEFAULT_ROBOTS})")
    p.add_argument("--spacing", type=int, default=f.spacing, action=_Given,
                   help=f"multiplies every offset (default {f.spacing})")
    p.add_argument("--sensing-range", type=float, default=None, metavar="CELLS", action=_Given,
                   help="robots see each other within this Chebyshev distance; the formation must be "
                        "connected at it (default: the spacing)")
    p.add_argument("--rotation-step", default=f.rotation_step, metavar="DEG[,DEG...]", action=_Given,
                   help="0 = rigid; 90, 45 or another divisor of 360; a comma list tries each (default "
                        f"{f.rotation_step}; {','.join(map(str, CHOICE_ROTATION_STEPS))} when choosing among "
                        "formations)")
    # every planner setting's flag, from its SettingSpec (sraf.settings): flag, help, metavar, argparse keywords
    for name, spec in setting_specs().items():
        if name in _FLAGS_BY_HAND:
            continue
        kwargs = {"default": spec.default, "action": _Given, "help": spec.help_text(lists)}
        if spec.metavar is not None:
            kwargs["metavar"] = spec.metavar
        p.add_argument(spec.flag, dest=name, **(kwargs | spec.cli))
    p.add_argument("--threat", action="append", default=None,
                   metavar="ROW,COL,RANGE[,PROFILE][,p_exist=X][,p_harm=X][,los][,height=M][,eye_elevation=M]",
                   help="a threat source, added to the scenario's [[threats]] (repeat for more): position (may be "
                        "off the map; or a world point xy:X,Y / lonlat:LON,LAT), range in cells (or range_m=METRES), "
                        "profile (default linear), probabilities (default 1), 'los' = "
                        "harms only where it sees past the obstacles, and teammates in between shield; with "
                        "--elevation its eye is height=M above its cell's ground (default 2) or at eye_elevation=M "
                        "(required off the map); a negative row needs '=': --threat=-2,5,20,los")
    p.add_argument("--wait", dest="wait", const=True, default=d.wait, action=_GivenConst,
                   help="allow waiting (staying at the pose for a step; the default on a map stack)")
    p.add_argument("--no-wait", dest="wait", const=False, action=_GivenConst,
                   help="no waiting (the default on a 2-D map)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display on the terminal")


def add_scenario_arguments(p, command: str) -> None:
    """The positional ``SCENARIO.toml`` and ``--map FILE`` of every command that plans a scenario."""
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                   help="scenario file (map, threats, formation, criteria, start/goal); flags override it")
    p.add_argument("--map", default=None, metavar="FILE",
                   help=f"map file ({', '.join(MAP_SUFFIXES)}; see docs/maps.md); replaces the scenario's map")
    # georeferenced layers (docs/geo.md): same shape, CRS and transform as the map
    p.add_argument("--obstacles", default=None, metavar="FILE", dest="obstacle_file",
                   help="an obstacle raster (GeoTIFF, or .npy/.csv): non-zero and nodata cells are obstacles")
    p.add_argument("--elevation", default=None, metavar="FILE", dest="elevation_file",
                   help="an elevation raster (metres; nodata cells are obstacles): the map's ThreatMap.elevation")
    p.add_argument("--to-crs", default=None, metavar="CRS", dest="to_crs",
                   help="put the map and its layers into this CRS first (e.g. EPSG:32616: a lon/lat raster into metres)")
    p.set_defaults(command_name=f"sraf {command}")


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a formation's path across a map or a scenario file",
                       description="Plan one formation (or choose among several) across a map file or a scenario. "
                                   "'sraf plan SCENARIO.toml' runs a scenario file; --map and the planning flags "
                                   "override what it says (--map replaces its whole [map] table; its threats still "
                                   "apply).")
    add_scenario_arguments(p, "plan")
    add_plan_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.add_argument("--save-scenario", metavar="FILE.toml", default=None, type=_toml_path,
                   help="after a successful plan, write the settings used as a scenario file")
    add_output_arguments(p)
    p.set_defaults(func=run)


def _toml_path(value: str) -> str:
    from pathlib import Path

    path = Path(value)
    if path.suffix.lower() != ".toml":
        raise argparse.ArgumentTypeError(f"{value!r} must end in .toml")
    if not (path.parent if str(path.parent) else Path(".")).is_dir():
        raise argparse.ArgumentTypeError(f"directory of {value!r} does not exist")
    return value


#: planning flags (argparse dest) that set the Scenario field of the same name; errors name the flag: the
#: team's parts, then every planner setting but the formation (its flag may name candidates: see below)
_FLAG_FIELDS = ("robots", "spacing", "sensing_range", "rotation_step") + tuple(
    name for name in setting_specs() if name != "formation")


def _is_choice(spec: str) -> bool:
    """True when ``--formation`` names several formations (``all`` or ``a,b``), not one."""
    s = spec.strip().lower()
    return s == "all" or ("," in s and not any(ch.isdigit() for ch in s))


def scenario_from_args(args, *, choice: bool = False) -> Scenario:
    """The scenario a planning command runs: the positional ``SCENARIO.toml`` (if any) overridden by the flags.

    Commands that share :func:`add_plan_arguments` (and ``--map``, and
    optionally a positional ``scenario``) can call this too.  A run that
    chooses among formations (``choice``, or a scenario naming several) tries
    :data:`CHOICE_ROTATION_STEPS` unless ``--rotation-step`` or a scenario file
    says otherwise.
    """
    command = getattr(args, "command_name", "sraf plan")
    path = getattr(args, "scenario", None)
    if path is not None:
        if path.lower().endswith(MAP_SUFFIXES):
            raise UsageError(f"{command}: {path} looks like a map file; use --map {path} "
                             "(the positional argument is a scenario .toml)")
        sc = load_scenario(path)
    else:
        sc = Scenario(source=command)
    given = given_flags(args)
    changes = {dest: getattr(args, dest) for dest in _FLAG_FIELDS if dest in given}
    labels = {dest: flag_name(args, dest) for dest in changes}
    if "rotation_step" in changes:
        changes["rotation_step"] = parse_rotation_steps(labels["rotation_step"], changes["rotation_step"])
    if "formation" in given:
        labels["formation"] = labels["candidates"] = "--formation"
        if _is_choice(args.formation):
            changes.update(formation=None, candidates=args.formation)
        else:
            changes.update(formation=args.formation, candidates=None)
    if getattr(args, "threat", None):
        changes["threats"] = sc.threats + tuple(parse_threat_flag("--threat", t) for t in args.threat)
        labels["threats"] = "--threat"
    if getattr(args, "map", None) is not None:
        changes.update(map_file=args.map, map_files=None, generator=None, seed=None, size=None, shape=None,
                       obstacles=(), obstacle_file=None, elevation_file=None, to_crs=None)
        labels["map_file"] = "--map"
    for dest, flag in (("obstacle_file", "--obstacles"), ("elevation_file", "--elevation"), ("to_crs", "--to-crs")):
        if getattr(args, dest, None) is not None:
            changes[dest], labels[dest] = getattr(args, dest), flag
    sc = sc.updated(labels, **changes)
    if (choice or sc.candidates is not None) and path is None and "rotation_step" not in given:
        sc = sc.updated(rotation_step=CHOICE_ROTATION_STEPS)
    if not sc.has_map:
        if path is not None:
            raise UsageError(f"{path}: no map; give a [map] table (file, generator or shape) or --map FILE")
        raise UsageError(f"{command}: no map; give a scenario file ({command} SCENARIO.toml) or --map FILE")
    return sc


def scenario_inputs(args, sc: Scenario, tmap) -> list[tuple[str, str]]:
    """The files a scenario run reads (no output may name one): the scenario file, the map and its parts."""
    found = [("the scenario file", args.scenario)] if getattr(args, "scenario", None) is not None else []
    return found + map_inputs(tmap, sc.map_file)


def run(args) -> int:
    sc = scenario_from_args(args)
    tmap = sc.threat_map()
    targets = output_targets(args)
    if args.save_scenario is not None:
        targets.append(Target("--save-scenario", args.save_scenario))
    check_targets(targets, scenario_inputs(args, sc, tmap))
    check_map_outputs(args, tmap)
    n_poses = sc.poses_estimate(tmap.shape)
    show = not args.quiet and n_poses > PROGRESS_POSES
    # The kernel has no progress hook: a spinner tells the user it is alive.
    with reported_warnings():
        with progress(None, f"planning ({n_poses / 1e6:.1f}M poses: lattice, weights, search)", show):
            result, choice = solve_scenario(sc, tmap)
    # pictures draw map 0 of a stack (the map of each step in animations is the plotting code's to add)
    # pictures and the viewer draw a stack's map of each step; all the files or none
    write_outputs(args, result, tmap, [(args.save_scenario, lambda: save_scenario(sc, args.save_scenario))]
                  if args.save_scenario is not None else ())
    if args.json:
        out = ranked_json(result, choice.table if choice is not None else None)
        json.dump(out, sys.stdout, allow_nan=False, default=_json_default)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_plan(result, choice))
    return 0


def default_sort(rows) -> str:
    """What a ranking of ``rows`` is ordered by when no sort is given (the rule of :func:`sraf.compare`)."""
    return "objective" if len({(r.team, r.path) for r in rows}) <= 1 else "team_survival"


def ranked_json(best: PlanResult, rows=None, sort: str | None = None) -> dict:
    """The one JSON shape of ``plan --json`` and ``compare --json``: the best plan's keys (docs/model.md §3:
    ``objective``, ``poses``, ``cells``, ``team_survival``, ``robot_survival``, ...) at the top level,
    and when candidates were ranked, ``sort`` (what they are ordered by) and ``table`` (one row per
    candidate, best first)."""
    out = best.to_dict()
    if rows is not None:
        out["sort"] = sort or default_sort(rows)
        out["table"] = [row.to_dict() for row in rows]
    return out


def _json_default(x):
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def format_plan(res: PlanResult, choice: Choice | None = None) -> str:
    """A readable summary of a plan (and the formation-choice table)."""
    s, m = res.settings, res.map_info
    lines = []
    if choice is not None:
        lines.append("formation choice (best first):")
        wf = max([10] + [len(r.formation) for r in choice.table if "+" in r.formation])  # a library's name
        lines.append(f"  {'formation':<{wf}} {'rot':>4} {'objective':>12} {'team surv':>12} {'survivors':>9} {'steps':>5}")
        for row in choice.table:
            if row.error:
                lines.append(f"  {row.formation:<{wf}} {row.rotation_step:>4}  -- {row.error}")
            else:
                lines.append(f"  {row.formation:<{wf}} {row.rotation_step:>4} {row.objective:>12.6g} "
                             f"{row.team_survival:>12.6g} {row.expected_survivors:>9.3f} {row.steps:>5}")
        lines.append("")
    f = res.formation
    lines.append(f"map         {m['map']} ({m['map_shape'][0]}x{m['map_shape'][1]})")
    lines.append(f"formation   {f.name}, {f.robots} robots, offsets {list(f.offsets)}, "
                 f"rotation step {f.rotation_step} ({len(f.layers)} layer(s))")
    if res.library:
        lines.append("reshape     " + ", ".join(f"{g.name} {list(g.offsets)}" for g in res.library)
                     + f" (reach {s.reshape_reach}, cost {s.reshape_cost:g}); "
                     f"{len(res.reshape_steps)} reshape move(s) at step(s) {list(res.reshape_steps)}")
    lines.append(f"criteria    team {s.team}, path {s.path}, model {s.model}, {s.connectivity}-connected")
    lines.append(f"start/goal  {end_to_json(s.start)} -> {end_to_json(s.goal)}")
    if res.map_steps:
        lines.append(f"time        {m['maps']} map(s), after {s.after}, "
                     f"waits {'on' if res.wait else 'off'}, horizon {'none' if s.horizon is None else s.horizon}; "
                     f"{sum(a == b for a, b in zip(res.poses, res.poses[1:]))} wait(s)")
    lines.append(f"objective   {fmt_prob(res.objective, res.log_objective)}  (ln {res.log_objective:.6g})")
    if path_criterion(s.path).bottleneck:
        lines.append(f"pts value   {fmt_prob(res.pts_value, res.log_pts_value)}  (tie-break)")
    lines.append(f"team survival {fmt_prob(res.team_survival, res.log_team_survival)}, "
                 f"expected survivors {res.expected_survivors:.3f} of {f.robots}")
    lines.append("robot survival " + ", ".join(f"r{i}={p:.4g}" for i, p in enumerate(res.robot_survival)))
    lines.append(f"steps       {res.steps}  ({res.stats['valid_poses']} valid poses, "
                 f"{res.stats['seconds_total']:.3f} s" + (f"; {res.stats['seconds_compile']:.1f} s compiling, first run only"
                                                 if res.stats.get("seconds_compile") else "") + ")")
    if res.library:
        lines.append("poses (shape, layer j, row, col): " + " ".join(f"({k},{j},{r},{c})" for k, (j, r, c)
                                                                     in zip(res.shapes, res.poses)))
    else:
        lines.append("poses (layer j, row, col): " + " ".join(f"({j},{r},{c})" for j, r, c in res.poses))
    return "\n".join(lines) + "\n"
