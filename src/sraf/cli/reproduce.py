"""``sraf reproduce``: the paper's experiment (section IV-E), discrete vs continuous model.

Three seeded 20x20 random-threat maps, a column of 3 robots (tspr + pts), 10 runs
per map with start and goal drawn from the seed, each planned under both models,
judged by the sampled-exposure metric on the plans and on IR-SIM's trajectories,
with a paired t-test per map.  Writes summary.json, runs.csv, figures and report.md.
"""

from __future__ import annotations

import sys

from ..evaluate.replay import KINEMATICS
from ..experiments.reproduce import reproduce

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's experiment (discrete vs continuous model)",
                       description=__doc__)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--seed", type=int, default=0, help="seed of the maps and the runs' endpoints (default 0)")
    p.add_argument("--runs", type=int, default=10, help="runs per environment (default 10)")
    p.add_argument("--environments", type=int, default=3, help="number of random maps (default 3)")
    p.add_argument("--size", type=int, default=20, help="map side in cells (default 20)")
    p.add_argument("--no-sim", action="store_true", help="skip the IR-SIM replays (plans only)")
    p.add_argument("--kinematics", default="omni", choices=KINEMATICS, help="IR-SIM robots (default omni)")
    p.add_argument("--n-time", type=int, default=10, help="exposure time samples per step (default 10)")
    p.add_argument("--n-points", type=int, default=9, help="exposure points per robot body, a square (default 9)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    def on_progress(msg: str) -> None:
        if not args.quiet:
            print(f"sraf reproduce: {msg}", file=sys.stderr, flush=True)

    res = reproduce(args.out, seed=args.seed, runs=args.runs, simulate=not args.no_sim,
                    environments=args.environments, size=args.size, n_time=args.n_time, n_points=args.n_points,
                    kinematics=args.kinematics, on_progress=on_progress)
    out = sys.stdout
    out.write(f"{'environment':<14} {'runs':>4} {'discrete':>10} {'continuous':>10} {'p':>8}"
              + (f" {'sim disc':>10} {'sim cont':>10} {'sim p':>8}" if not args.no_sim else "") + "\n")
    for e in res.environments:
        p = "n/a" if e.p_value is None else f"{e.p_value:.3g}"
        line = f"{e.name:<14} {e.runs:>4} {e.discrete_mean:>10.4g} {e.continuous_mean:>10.4g} {p:>8}"
        if not args.no_sim:
            sp = "n/a" if e.sim_p_value is None else f"{e.sim_p_value:.3g}"
            line += f" {e.sim_discrete_mean:>10.4g} {e.sim_continuous_mean:>10.4g} {sp:>8}"
        out.write(line + "\n")
        if e.p_value_note:
            out.write(f"  (p-value n/a: {e.p_value_note})\n")
    out.write(f"wrote {', '.join(res.files)} in {args.out}\n")
    return 0
