"""``sraf reproduce``: the paper's experiment (section IV-E), discrete vs continuous model.

Three seeded 20x20 random-threat maps, a column of 3 robots (tspr + pts), 10 runs
per map with start and goal drawn from the seed, each planned under both models,
judged by the paper's sampled-exposure metric, the total exposure and the team's
survival under the continuous model, on the plans and on IR-SIM's trajectories,
with a paired test per map; then the plans-only experiment again for every
threat generator and a few seeds, to show how the conclusion depends on those
choices.  Writes summary.json, runs.csv, figures and report.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..evaluate.exposure import DEFAULT_N_POINTS, DEFAULT_N_TIME
from ..evaluate.replay import KINEMATICS
from ..experiments.reproduce import GENERATORS, TESTS, reproduce
from . import wrote

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's experiment (discrete vs continuous model)",
                       description=__doc__)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--seed", type=int, default=0, help="seed of the maps and the runs' endpoints, >= 0 (default 0)")
    p.add_argument("--runs", type=int, default=10, help="runs per environment (default 10)")
    p.add_argument("--environments", type=int, default=3, help="number of random maps (default 3)")
    p.add_argument("--size", type=int, default=20, help="map side in cells (default 20)")
    p.add_argument("--generator", default="smooth", choices=list(GENERATORS),
                   help="threat maps: " + "; ".join(f"{k} = {v[1]}" for k, v in GENERATORS.items()).replace("%", "%%")
                        + " (default smooth)")
    p.add_argument("--test", default="ttest", choices=list(TESTS),
                   help="paired test: " + "; ".join(f"{k} = {v}" for k, v in TESTS.items()) + " (default ttest)")
    p.add_argument("--robustness-seeds", type=int, default=5, metavar="N",
                   help="repeat the plans-only experiment for every generator and seeds SEED .. SEED+N-1, "
                        "for report.md's robustness table (default 5; 0: no table)")
    p.add_argument("--no-sim", action="store_true", help="skip the IR-SIM replays (plans only)")
    p.add_argument("--kinematics", default="omni", choices=KINEMATICS, help="IR-SIM robots (default omni)")
    p.add_argument("--n-time", type=int, default=DEFAULT_N_TIME,
                   help=f"exposure time samples per time unit (default {DEFAULT_N_TIME})")
    p.add_argument("--n-points", type=int, default=DEFAULT_N_POINTS,
                   help=f"exposure points per robot body, a square (default {DEFAULT_N_POINTS})")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    def on_progress(msg: str) -> None:
        if not args.quiet:
            print(f"sraf reproduce: {msg}", file=sys.stderr, flush=True)

    res = reproduce(args.out, seed=args.seed, runs=args.runs, simulate=not args.no_sim,
                    environments=args.environments, size=args.size, n_time=args.n_time, n_points=args.n_points,
                    kinematics=args.kinematics, generator=args.generator, test=args.test,
                    robustness_seeds=args.robustness_seeds, on_progress=on_progress)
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
    if not args.quiet:  # on stderr, as every command's outputs: stdout keeps the table
        for name in res.files:
            wrote(Path(args.out) / name)
    return 0
