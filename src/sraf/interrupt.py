"""Ctrl-C within a fraction of a second during the long phases that never look at signals.

Python sees Ctrl-C only between its own bytecodes: a compiled numba loop (the weights'
``_gather``, a layer's shielded values, a threat's visibility) or one long numpy call runs to
its end first, seconds on a large map.  :func:`in_worker` runs such a phase in a worker
thread (the compiled loops release the GIL) while the calling thread waits in short steps, so
the KeyboardInterrupt is raised in the caller at once.  The searches have their own stop flag
(:func:`sraf.search.planner._interruptible`); a phase without one cannot be stopped from outside,
so it is left to end in its daemon thread and its result is dropped (a process that exits does
not wait for it).
"""

from __future__ import annotations

import threading

__all__ = ["in_worker", "WORKER_ABOVE"]

#: phases over fewer poses than this run in the caller's thread: they end within a fraction of a second
WORKER_ABOVE = 1 << 20


def in_worker(fn, *args, work: int = WORKER_ABOVE, **kwargs):
    """``fn(*args, **kwargs)``, run in a worker thread when ``work`` (poses) is at least :data:`WORKER_ABOVE`.

    Its exceptions are raised here; Ctrl-C raises KeyboardInterrupt here within 0.05 s.  Only the
    main thread receives signals: called from any other thread, ``fn`` runs inline.
    """
    if work < WORKER_ABOVE or threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    box: dict = {}
    done = threading.Event()  # not Thread.join: a join interrupted by Ctrl-C may not wait again

    def run():
        try:
            box["out"] = fn(*args, **kwargs)
        except BaseException as exc:  # handed to the caller below
            box["exc"] = exc
        finally:
            done.set()

    threading.Thread(target=run, name="sraf-phase", daemon=True).start()
    while not done.wait(0.05):
        pass
    if "exc" in box:
        raise box.pop("exc")
    return box.pop("out")
