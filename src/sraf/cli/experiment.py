"""``sraf experiment``: run a parameter sweep into SQLite (resumable, parallel), or report on one.

``sraf experiment CONFIG.toml [--db FILE] [--workers N] [--scheduler ADDRESS|local] [-q]``
computes the runs of the sweep that are not yet in the database;
``sraf experiment --report DB [--out DIR]`` prints summary tables and writes
``summary.csv`` and ``summary.png``.  See docs/experiments.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..experiments import load_config, report, run_sweep
from . import UsageError
from .outputs import Target, check_targets

#: the files ``--report DB --out DIR`` writes into DIR
REPORT_FILES = ("summary.csv", "summary.png")

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("experiment", help="run a parameter sweep into SQLite, or report on one",
                       description="Run a parameter sweep into SQLite (resumable, parallel), or report on one.",
                       epilog="examples: sraf experiment sweep.toml --workers 4 | "
                              "sraf experiment sweep.toml --scheduler local | "
                              "sraf experiment --report sweep.sqlite --out report/  (docs/experiments.md)")
    p.add_argument("config", nargs="?", metavar="CONFIG.toml", help="the sweep configuration")
    p.add_argument("--db", metavar="FILE", help="SQLite database (default: CONFIG with the suffix .sqlite)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local processes, or Dask workers with --scheduler local (default: CPUs; 1 = serial)")
    p.add_argument("--scheduler", metavar="ADDRESS|local",
                   help="run on a Dask cluster: a scheduler address, or 'local' for a local cluster")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar or summary line")
    p.add_argument("--report", metavar="DB", help="summarise a database instead of running a sweep")
    p.add_argument("--out", metavar="DIR", help="with --report: directory for summary.csv and summary.png "
                                                "(default: DB's name + '-report' beside it)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.report is not None:
        if args.config is not None:
            raise UsageError("sraf experiment: give either CONFIG.toml or --report DB, not both")
        db = Path(args.report)
        out = Path(args.out) if args.out else db.with_name(db.stem + "-report")
        check_targets([Target("--out", str(out), "dir", REPORT_FILES)], [("the database", db)])
        rep = report(db, out)
        sys.stdout.write(rep.text)
        for f in rep.files:
            print(f"wrote {f}")
        return 0
    if args.config is None:
        raise UsageError("sraf experiment: give CONFIG.toml (or --report DB)")
    if args.out is not None:
        raise UsageError("sraf experiment: --out goes with --report")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"sraf experiment: --workers must be at least 1, got {args.workers}")
    sweep = load_config(args.config)
    db = Path(args.db) if args.db else Path(args.config).with_suffix(".sqlite")
    maps = sorted({run.map_path for run in sweep.runs if run.map_path is not None})
    check_targets([Target("--db", str(db))], [("the sweep configuration", args.config)]
                  + [("the sweep's map", m) for m in maps])
    outcome = run_sweep(sweep, db, workers=args.workers, scheduler=args.scheduler, show_progress=not args.quiet)
    if not args.quiet:
        print(f"sweep {sweep.name}: {outcome.total} run(s), {outcome.skipped} already done, "
              f"{outcome.computed} computed ({outcome.errors} with an error) in {outcome.seconds:.1f} s -> {db}",
              file=sys.stderr)
    return 0
