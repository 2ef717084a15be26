"""An interrupted sweep ends its worker processes at once (issue 24, item 12: orphan workers).

The parent alone records runs, so a run in flight is lost when the sweep is interrupted; the
workers are ended then, not left to finish (or to run on without a parent).  Checked by the
workers' exit codes, not by timing.
"""

import signal
import time

from sraf.experiments import executors


class RecordedPool(executors.ProcessPoolExecutor):
    pools: list = []

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        RecordedPool.pools.append(self)


def test_an_interrupted_sweep_terminates_its_workers(monkeypatch):
    # the "runs" sleep: the first ends at once, the second would run 20 s (a long plan)
    monkeypatch.setattr(executors, "execute_run", time.sleep)
    monkeypatch.setattr(executors, "ProcessPoolExecutor", RecordedPool)
    RecordedPool.pools.clear()
    gen = executors._processes([0.01, 20.0], 2)
    spec, row = next(gen)
    assert (spec, row) == (0.01, None)
    procs = list(RecordedPool.pools[0]._processes.values())
    gen.close()  # what Ctrl-C in the parent does to the loop that reads the results
    for p in procs:
        p.join(timeout=30)
    codes = sorted(p.exitcode for p in procs)
    # the worker still sleeping was terminated (it was waited for to the end, and exited 0, before)
    assert None not in codes and -signal.SIGTERM in codes, codes


def test_a_finished_sweep_shuts_its_workers_down_cleanly(monkeypatch):
    monkeypatch.setattr(executors, "execute_run", abs)
    monkeypatch.setattr(executors, "ProcessPoolExecutor", RecordedPool)
    RecordedPool.pools.clear()
    assert sorted(row for _, row in executors._processes([-1, -2, -3], 2)) == [1, 2, 3]
    procs = list((RecordedPool.pools[0]._processes or {}).values())
    assert all(p.exitcode in (0, None) for p in procs)
