"""``sraf view``: turn a plan's JSON (``sraf plan --json``, ``compare --json``, ``front --json``) into a browser viewer.

``sraf view RESULT.json -o plan.html`` writes one self-contained HTML file (no
network access; open it in any browser).  The JSON holds the plan, not the
map: the map is ``--map FILE``, or the map of ``--scenario FILE.toml`` (its
threats too), or else the file the plan's ``settings.map`` names when that is
a map file that exists.  A ``compare`` result shows its best plan; a front
shows its chart, each point opening its plan.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..formats.mapfiles import MAP_SUFFIXES, load_map
from ..formats.result_schema import read_result
from . import UsageError, wrote
from .outputs import Target, check_targets, map_inputs

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("view", help="write a browser viewer (one HTML file) of a plan's or a front's JSON",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("result", metavar="RESULT.json", help="the output of sraf plan/compare/front --json")
    p.add_argument("-o", "--output", required=True, metavar="FILE.html", help="the viewer to write (.html)")
    p.add_argument("--map", default=None, metavar="FILE",
                   help=f"the map the plan was made on ({', '.join(MAP_SUFFIXES)}); default the file settings.map names")
    p.add_argument("--scenario", default=None, metavar="FILE.toml",
                   help="take the map (and its threats) from this scenario file instead")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def _map_for(args, plan: dict):
    """The map (and scenario threats) the viewer draws, and the files it was read from."""
    if args.map is not None and args.scenario is not None:
        raise UsageError("view: give --map or --scenario, not both")
    if args.scenario is not None:
        from ..formats.scenario import load_scenario

        sc = load_scenario(args.scenario)
        tmap = sc.threat_map()
        return tmap, list(sc.threats) or None, [("the scenario file", args.scenario)] + map_inputs(tmap, sc.map_file)
    name = args.map
    if name is None:
        named = (plan.get("settings") or {}).get("map")
        if not (isinstance(named, str) and named.lower().endswith(MAP_SUFFIXES) and Path(named).is_file()):
            what = f"its map {named!r} is not a map file here" if named else "it names no map"
            raise UsageError(f"{args.result}: {what}; give --map FILE or --scenario FILE.toml")
        name = named
    tmap = load_map(name)
    return tmap, None, map_inputs(tmap, name)


def run(args) -> int:
    from ..plot.viewer import ViewerError, check_html_path, front_html, plan_html, save_html

    try:
        out = check_html_path(args.output)
    except ViewerError as exc:
        raise UsageError(f"-o {exc}") from None
    kind, data = read_result(args.result)  # every key the viewer reads is checked first, one line naming it
    kind, plan = ("plan", data["best"]) if kind == "compare" else (kind, data)
    first = plan if kind == "plan" else (plan["points"][0] if plan["points"] else {})
    settings_src = plan if kind == "plan" else data
    tmap, threats, inputs = _map_for(args, {"settings": settings_src.get("settings") or first.get("settings") or {}})
    check_targets([Target("-o", str(out))], [("the result file", args.result), *inputs])
    shape = (settings_src.get("settings") or {}).get("map_shape")
    if shape is not None and tuple(shape) != tuple(tmap.shape):
        raise UsageError(f"{args.result}: the plan was made on a {shape[0]}x{shape[1]} map, "
                         f"the map given is {tmap.shape[0]}x{tmap.shape[1]}")
    try:
        page = front_html(plan, tmap, threats=threats) if kind == "front" else plan_html(plan, tmap, threats=threats)
    except ViewerError as exc:
        raise UsageError(f"{args.result}: {exc}") from None
    save_html(out, page)
    if not args.quiet:
        wrote(out)  # on stderr, as every command's outputs
    return 0
