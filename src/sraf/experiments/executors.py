"""Running a sweep: serially, on local processes, or on a Dask cluster; the parent alone writes the database.

:func:`run_sweep` plans the runs that are not yet in the database and commits
each finished run in its own transaction, so a sweep killed at any moment
(even ``kill -9``) and started again redoes no finished run and loses none.
The executors only compute rows (:func:`~sraf.experiments.runs.execute_run`);
whichever one runs them, the rows are the same.
"""

from __future__ import annotations

import ast
import logging
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

from ..errors import SrafError
from ..optional import require
from ..progress import progress
from ..settings import parse_int
from .config import RunSpec, Sweep
from .runs import execute_run
from .store import done_keys, insert_run, open_db

__all__ = ["SweepError", "SweepOutcome", "run_sweep"]

Results = Iterator[tuple[RunSpec, dict | BaseException]]


class SweepError(SrafError):
    """Some runs failed with an unexpected error; they were not recorded and are retried next time."""


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did: runs in the sweep, skipped as done, computed, failed with a recorded error."""

    total: int
    skipped: int
    computed: int
    errors: int
    seconds: float


def _serial(pending: list[RunSpec]) -> Results:
    for spec in pending:
        try:
            yield spec, execute_run(spec)
        except Exception as exc:  # noqa: BLE001 - reported after the sweep, run retried next time
            yield spec, exc


def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    # fork would copy numba's and threads' state into the children; forkserver/spawn start clean.
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


#: what to add when a script starts worker processes unguarded (each worker runs the script again)
_MAIN_GUARD = ('run_sweep starts worker processes that run the calling script again: put the code that calls it '
               'under `if __name__ == "__main__":` (or pass workers=1)')


def _is_main_guard(node: ast.AST) -> bool:
    """``node`` is ``if __name__ == "__main__":`` (either way round)."""
    if not (isinstance(node, ast.If) and isinstance(node.test, ast.Compare) and len(node.test.ops) == 1
            and isinstance(node.test.ops[0], ast.Eq)):
        return False
    sides = [node.test.left, *node.test.comparators]
    return {type(x) for x in sides} == {ast.Name, ast.Constant} and \
        any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides) and \
        any(isinstance(x, ast.Constant) and x.value == "__main__" for x in sides)


def _unguarded_script_call() -> bool:
    """The main script's top level is calling us outside ``if __name__ == "__main__":``.

    Worker processes (forkserver, spawn, a local Dask cluster) import the main script again
    before they start; an unguarded call would then run again in every worker and break the pool.
    Code run from a REPL, a notebook, ``python -c`` or exec has no script file and is not re-run.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    name = getattr(getattr(main, "__spec__", None), "name", None)
    if name is not None and (name == "__main__" or name.endswith(".__main__")):
        return False  # ``python -m package``: multiprocessing does not run a package's __main__ again
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_globals is getattr(main, "__dict__", None)
                                     and frame.f_code.co_name == "<module>"):
        frame = frame.f_back
    if frame is None or path is None or frame.f_code.co_filename != path:
        return False
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
    except (OSError, SyntaxError, ValueError):
        return False
    line = frame.f_lineno
    return not any(_is_main_guard(node) and node.lineno <= line <= (node.end_lineno or node.lineno)
                   for node in tree.body)


def _watch_parent(pid: int) -> None:
    """Worker initializer: exit when the sweep's process is gone (e.g. killed with ``kill -9``).

    Without it the pool's workers wait for work forever once their parent is killed.
    """

    def watch() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pragma: no cover - pid reused by another user's process
                os._exit(1)

    threading.Thread(target=watch, name="sraf-parent-watch", daemon=True).start()


def _processes(pending: list[RunSpec], workers: int) -> Results:
    # A bounded window of runs in flight: a kill loses at most these, and memory stays flat for huge sweeps.
    window = 2 * workers
    todo = iter(pending)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                               initializer=_watch_parent, initargs=(os.getpid(),))
    finished = False
    try:
        running = {}
        for spec in todo:
            running[pool.submit(execute_run, spec)] = spec
            if len(running) >= window:
                break
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                spec = running.pop(fut)
                exc = fut.exception()
                yield spec, (exc if exc is not None else fut.result())
                nxt = next(todo, None)
                if nxt is not None:
                    running[pool.submit(execute_run, nxt)] = nxt
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:  # interrupted (Ctrl-C, an error in the parent, the consumer gone): no run in flight is kept
            _stop_pool(pool)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Drop the queued runs and end the workers now, not when their runs end.

    Their runs are lost either way (the parent alone records a row); waiting for them kept the
    parent alive for as long as its longest run, and a second Ctrl-C during that wait (or a
    process-group SIGINT caught in a worker's compiled code) left the workers running with no
    parent but the watch thread, which needs the GIL to notice.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())  # the pool keeps no public list
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)
        if p.is_alive():  # pragma: no cover - ignored SIGTERM
            p.kill()
            p.join(timeout=5)


#: seconds to wait for a Dask scheduler to answer
_CONNECT_TIMEOUT = 30


def _dask_connect(workers: int | None, scheduler: str) -> tuple:
    """``(client, local cluster or None)``: connected, or a SrafError naming the scheduler."""
    distributed = require("dask.distributed", "dask", "--scheduler (sweeps on Dask)")
    cluster = None
    try:
        if scheduler == "local":
            # No dashboard, and the scheduler's HTTP server on a free port: a second cluster on the machine
            # would otherwise clash over port 8787.
            # Worker logs below CRITICAL are silenced: at shutdown a worker's last heartbeat may meet the closed
            # scheduler and log CommClosedError with a traceback (seen in CI once, the sweep complete); a run's
            # own errors come back with its future and are reported per run.
            cluster = distributed.LocalCluster(n_workers=workers or _cpu_count(), threads_per_worker=1,
                                               processes=True, dashboard_address=None, silence_logs=logging.CRITICAL,
                                               scheduler_kwargs={"dashboard_address": ":0"})
            return distributed.Client(cluster), cluster
        return distributed.Client(scheduler, timeout=_CONNECT_TIMEOUT), None
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise SrafError(f"--scheduler {scheduler}: cannot connect ({exc})") from None


def _dask_close(connection: tuple) -> None:
    client, cluster = connection
    client.close()
    if cluster is not None:
        cluster.close()


def _dask(pending: list[RunSpec], connection: tuple) -> Results:
    """Run ``pending`` on a connected Dask client (:func:`_dask_connect`), closing it when done."""
    import dask.distributed as distributed

    client = connection[0]
    try:
        # Keys from the run keys: resubmitting a run after a restart names the same task.
        futures = [client.submit(execute_run, spec, key=f"sraf-run-{spec.key}", pure=False) for spec in pending]
        by_key = {fut.key: spec for fut, spec in zip(futures, pending)}
        for fut in distributed.as_completed(futures):
            spec = by_key[fut.key]
            try:
                yield spec, fut.result()
            except Exception as exc:  # noqa: BLE001 - reported after the sweep, run retried next time
                yield spec, exc
            fut.release()
    finally:
        _dask_close(connection)


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_sweep(sweep: Sweep, db, *, workers: int | None = None, scheduler: str | None = None,
              show_progress: bool = True) -> SweepOutcome:
    """Compute every run of ``sweep`` that is not yet in ``db`` and record it there.

    Parameters
    ----------
    sweep : Sweep
        From :func:`~sraf.experiments.config.load_config` or :func:`~sraf.experiments.config.parse_config`.
    db : path
        SQLite file (created if missing).  Runs whose key is already there are skipped.
    workers : int, optional
        Local processes (default: the usable CPUs); 1 runs serially in this process.  With a Dask
        ``scheduler="local"`` it is the number of Dask workers.
    scheduler : str, optional
        ``None`` for local processes, ``"local"`` for a local Dask cluster, or a Dask scheduler
        address (``tcp://host:8786``).  Map files must be readable at the same path on the workers.
        Needs the ``dask`` extra (``pip install 'sraf[dask]'``).
    show_progress : bool
        Show a progress bar (:func:`sraf.progress.progress`, on a terminal only).

    Returns
    -------
    SweepOutcome

    Raises
    ------
    SweepError
        When runs failed with an unexpected (non-SrafError) exception; every other run is recorded
        and the failed ones are retried by the next invocation.
    """
    if workers is not None:
        workers = parse_int("--workers", workers, lo=1)
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # a worker starting up is running an unguarded script again: stop it before it sweeps
        raise SystemExit(f"sraf: error: {_MAIN_GUARD}")
    if (scheduler == "local" or (scheduler is None and (workers is None or workers > 1))) and _unguarded_script_call():
        raise SweepError(_MAIN_GUARD)
    t0 = time.perf_counter()
    # Read-only first: a corrupt or foreign database is refused before anything is touched ...
    done = done_keys(db)
    pending = [spec for spec in sweep.runs if spec.key not in done]
    skipped = len(sweep.runs) - len(pending)
    # ... and an unreachable scheduler before the database is created.
    dask = _dask_connect(workers, scheduler) if scheduler is not None and pending else None
    try:
        con = open_db(db, checked=True)
    except BaseException:
        if dask is not None:
            _dask_close(dask)
        raise
    try:
        computed = errors = 0
        failures: list[tuple[RunSpec, BaseException]] = []
        if dask is not None:
            results: Iterable = _dask(pending, dask)
        else:
            n = min(_cpu_count() if workers is None else workers, len(pending))
            results = _serial(pending) if n <= 1 else _processes(pending, n)
        desc = f"sweep {sweep.name}" + (f" ({skipped} already done)" if skipped else "")
        with progress(len(pending), desc, show_progress) as bar:
            for spec, row in results:
                if isinstance(row, BaseException):
                    failures.append((spec, row))
                else:
                    insert_run(con, row)
                    computed += 1
                    errors += row["error"] is not None
                bar.update(1)
    finally:
        con.close()
    if failures:
        spec, exc = failures[0]
        raise SweepError(f"{len(failures)} run(s) failed unexpectedly and were not recorded (first: run "
                         f"{spec.index}: {type(exc).__name__}: {exc}); run the sweep again to retry them")
    return SweepOutcome(len(sweep.runs), skipped, computed, errors, time.perf_counter() - t0)
