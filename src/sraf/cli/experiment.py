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
from ..experiments.executors import _cpu_count
from . import UsageError, wrote
from .outputs import Target, check_targets

#: the files ``--report DB --out DIR`` writes into DIR
REPORT_FILES = ("summary.csv", "summary.png", "missions.png")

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


def _capped_workers(workers: int | None, scheduler: str | None) -> int | None:
    """``--workers``, at most the CPUs this process may use when they run here (a notice on stderr when capped).

    A sweep's runs are CPU-bound: more local processes than cores only share them, and each
    process adds its start-up and memory.  Workers of a remote Dask scheduler are not counted.
    """
    if workers is None or (scheduler is not None and scheduler != "local"):
        return workers
    cores = _cpu_count()
    if workers > cores:
        print(f"sraf experiment: --workers {workers} is more than the {cores} CPU(s) here; using {cores} "
              "(more processes than cores only slow a sweep)", file=sys.stderr)
        return cores
    return workers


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
            wrote(f)
        return 0
    if args.config is None:
        raise UsageError("sraf experiment: give CONFIG.toml (or --report DB)")
    if args.out is not None:
        raise UsageError("sraf experiment: --out goes with --report")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"sraf experiment: --workers must be at least 1, got {args.workers}")
    workers = _capped_workers(args.workers, args.scheduler)
    sweep = load_config(args.config)
    db = Path(args.db) if args.db else Path(args.config).with_suffix(".sqlite")
    maps = sorted({run.map_path for run in sweep.runs if run.map_path is not None})
    check_targets([Target("--db", str(db))], [("the sweep configuration", args.config)]
                  + [("the sweep's map", m) for m in maps])
    outcome = run_sweep(sweep, db, workers=workers, scheduler=args.scheduler, show_progress=not args.quiet)
    if not args.quiet:
        print(f"sweep {sweep.name}: {outcome.total} run(s), {outcome.skipped} already done, "
              f"{outcome.computed} computed ({outcome.errors} with an error) in {outcome.seconds:.1f} s -> {db}",
              file=sys.stderr)
    return 0
