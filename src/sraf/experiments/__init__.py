"""Experiments: parameter sweeps on SQLite (serial, processes or Dask) and the paper's reproduction.

A sweep flows one way: :mod:`~sraf.experiments.config` (a TOML table -> runs)
-> :mod:`~sraf.experiments.runs` (a run -> a row) -> :mod:`~sraf.experiments.executors`
(many runs, in parallel, into :mod:`~sraf.experiments.store`, the database)
-> :mod:`~sraf.experiments.report`.  The paper's experiment is
:func:`sraf.experiments.reproduce.reproduce`.
"""

from .config import ConfigError, RunSpec, Sweep, load_config, parse_config
from .executors import SweepError, SweepOutcome, run_sweep
from .report import Report, report, summarise
from .runs import execute_run
from .store import COLUMN_NAMES, COLUMNS, SCHEMA_VERSION, TIMING_COLUMNS, open_db, read_runs, run_key

__all__ = [
    "ConfigError",
    "SweepError",
    "RunSpec",
    "Sweep",
    "SweepOutcome",
    "Report",
    "COLUMNS",
    "COLUMN_NAMES",
    "TIMING_COLUMNS",
    "SCHEMA_VERSION",
    "load_config",
    "parse_config",
    "run_key",
    "execute_run",
    "open_db",
    "read_runs",
    "run_sweep",
    "report",
    "summarise",
]
