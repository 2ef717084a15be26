"""``sraf plan``: plan one formation (or choose among several) across a map file."""

from __future__ import annotations

import json
import math
import sys

from ..formation import BUILTINS
from ..io import load_map
from ..planner import Choice, PlanResult, choose, plan
from .outputs import add_output_arguments, write_outputs

__all__ = ["register", "add_plan_arguments", "plan_kwargs", "format_plan", "candidates"]


def add_plan_arguments(p) -> None:
    """The planning flags of DESIGN.md section 3 (shared by the commands that plan)."""
    p.add_argument("--formation", default="column",
                   help="column | line | wedge | diamond | 'r,c;r,c;...' offsets | a comma list of names | all")
    p.add_argument("--robots", type=int, default=None, help="team size for a built-in formation (default 3)")
    p.add_argument("--spacing", type=int, default=1, help="multiplies every offset (default 1)")
    p.add_argument("--rotation-step", type=int, default=0, metavar="DEG",
                   help="0 = rigid; 90, 45 or another divisor of 360 (default 0)")
    p.add_argument("--connectivity", type=int, choices=(4, 8), default=8)
    p.add_argument("--team", default="tspr", help="tspr | tsvi (default tspr)")
    p.add_argument("--path", default="pts", help="pts | pmm (default pts)")
    p.add_argument("--model", default="discrete", help="discrete | continuous (default discrete)")
    p.add_argument("--start", default="bottom", help="R,C or a side: bottom | top | left | right (default bottom)")
    p.add_argument("--goal", default="top", help="R,C or a side (default top)")


def plan_kwargs(args) -> dict:
    return dict(start=args.start, goal=args.goal, team=args.team, path=args.path, model=args.model,
                rotation_step=args.rotation_step, connectivity=args.connectivity, spacing=args.spacing)


def candidates(spec: str, robots: int | None):
    """``None`` for a single formation, else the list of candidate names."""
    s = spec.strip().lower()
    if s == "all":
        k = 3 if robots is None else robots
        return [b for b in BUILTINS if b != "diamond" or k == 4]
    if "," in s and not any(ch.isdigit() for ch in s):
        return [x.strip() for x in s.split(",") if x.strip()]
    return None


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a formation's path across a map", description=__doc__)
    p.add_argument("--map", required=True, metavar="FILE", help="harm map (.csv: comma-separated, first line = row 0; .npy)")
    add_plan_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    add_output_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    tmap = load_map(args.map)
    cands = candidates(args.formation, args.robots)
    if cands is None:
        result = plan(tmap, args.formation, robots=args.robots, **plan_kwargs(args))
        choice = None
    else:
        choice = choose(tmap, cands, robots=3 if args.robots is None else args.robots, **plan_kwargs(args))
        result = choice.best
    write_outputs(args, result, tmap, choice)
    if args.json:
        out = result.to_dict()
        if choice is not None:
            out["table"] = [dict(row) for row in choice.table]
        json.dump(out, sys.stdout, allow_nan=False, default=_json_default)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_plan(result, choice))
    return 0


def _json_default(x):
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _fmt_prob(p: float, log_p: float) -> str:
    if p == 0.0 and math.isfinite(log_p):
        return f"exp({log_p:.4g})"
    return f"{p:.6g}"


def format_plan(res: PlanResult, choice: Choice | None = None) -> str:
    """A readable summary of a plan (and the formation-choice table)."""
    s = res.settings
    lines = []
    if choice is not None:
        lines.append("formation choice (best first):")
        lines.append(f"  {'formation':<10} {'rot':>4} {'objective':>12} {'team surv':>12} {'survivors':>9} {'steps':>5}")
        for row in choice.table:
            if row["error"]:
                lines.append(f"  {row['formation']:<10} {row['rotation_step']:>4}  -- {row['error']}")
            else:
                lines.append(f"  {row['formation']:<10} {row['rotation_step']:>4} {row['objective']:>12.6g} "
                             f"{row['team_survival']:>12.6g} {row['expected_survivors']:>9.3f} {row['steps']:>5}")
        lines.append("")
    f = res.formation
    lines.append(f"map         {s['map']} ({s['map_shape'][0]}x{s['map_shape'][1]})")
    lines.append(f"formation   {f.name}, {f.robots} robots, offsets {list(f.offsets)}, "
                 f"rotation step {f.rotation_step} ({len(f.layers)} layer(s))")
    lines.append(f"criteria    team {s['team']}, path {s['path']}, model {s['model']}, "
                 f"{s['connectivity']}-connected")
    lines.append(f"start/goal  {s['start']} -> {s['goal']}")
    lines.append(f"objective   {_fmt_prob(res.objective, res.log_objective)}  (ln {res.log_objective:.6g})")
    if s["path"] == "pmm":
        lines.append(f"pts value   {_fmt_prob(res.pts_value, res.log_pts_value)}  (tie-break)")
    lines.append(f"team survival {_fmt_prob(res.team_survival, res.log_team_survival)}, "
                 f"expected survivors {res.expected_survivors:.3f} of {f.robots}")
    lines.append("robot survival " + ", ".join(f"r{i}={p:.4g}" for i, p in enumerate(res.robot_survival)))
    lines.append(f"steps       {res.steps}  ({res.stats['valid_poses']} valid poses, "
                 f"{res.stats['seconds_total']:.3f} s)")
    lines.append("poses (layer j, row, col): " + " ".join(f"({j},{r},{c})" for j, r, c in res.poses))
    return "\n".join(lines) + "\n"
