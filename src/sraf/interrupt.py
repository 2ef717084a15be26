"""Ctrl-C within a fraction of a second during the long phases that never look at signals: the one mechanism.

Python sees Ctrl-C only between its own bytecodes: a compiled numba loop (the weights'
``_gather``, a layer's shielded values, a threat's visibility, a search) or one long numpy call
runs to its end first, seconds on a large map.  :func:`in_worker` runs such a phase in a worker
thread (the compiled loops release the GIL) while the calling thread waits in short steps, so
the KeyboardInterrupt is raised in the caller at once.

- A phase with a stop flag (the searches: :func:`interruptible` hands a compiled search its
  flag as its last argument) is stopped by it: the flag is raised, the phase returns at its next
  check (every few milliseconds) and the KeyboardInterrupt is raised after.
- A phase without one cannot be stopped from outside, so it is left to end in its daemon thread
  and its result is dropped (a process that exits does not wait for it: ``sraf.cli.main``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

__all__ = ["in_worker", "interruptible", "WORKER_ABOVE"]

#: phases over fewer poses (or search nodes) than this run in the caller's thread: they end within a
#: fraction of a second
WORKER_ABOVE = 1 << 20


def in_worker(fn: Callable, *args, work: int = WORKER_ABOVE, stop: np.ndarray | None = None, **kwargs):
    """``fn(*args, **kwargs)``, run in a worker thread when ``work`` (poses) is at least :data:`WORKER_ABOVE`.

    Its exceptions are raised here; Ctrl-C raises KeyboardInterrupt here within 0.05 s.  ``stop``:
    the phase's stop flag (``stop[0] = 1`` on Ctrl-C, then the phase is waited for: it returns at its
    next check); without one the phase is abandoned to its daemon thread.  Only the main thread
    receives signals: called from any other thread, ``fn`` runs inline.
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
    try:
        while not done.wait(0.05):
            pass
    except KeyboardInterrupt:
        if stop is not None:  # the phase sees its flag: stopped, and waited for
            stop[0] = 1
            done.wait()
        raise
    if "exc" in box:
        raise box.pop("exc")
    return box.pop("out")


def interruptible(kernel: Callable, n_nodes: int, *args):
    """Run a compiled search ``kernel(*args, stop)`` so that Ctrl-C stops it within a fraction of a second.

    The search over ``n_nodes`` nodes runs in a worker (:func:`in_worker`) with a stop flag as
    its last argument, raised on Ctrl-C; the kernel returns at its next check and the
    KeyboardInterrupt is raised here.
    """
    stop = np.zeros(1, dtype=np.uint8)
    return in_worker(kernel, *args, stop, work=n_nodes, stop=stop)
