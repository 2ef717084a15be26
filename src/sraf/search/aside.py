"""Compiling a first plan's search kernels in a second process, while the first compiles the rest.

A first plan compiles its weights kernels and then its search kernels, one after the other, on
one core.  The search's do not depend on the weights' (only on the dtypes they are handed), so
a second process can compile them into numba's disk cache meanwhile, and the search loads them
from there (:func:`sraf.search.compiling.compile_aside`, :func:`sraf.search.compiling.settle`).
This module imports neither numpy nor numba, so that ``sraf demo`` starts the second process
before its own imports.  ``SRAF_COMPILE_ASIDE=0`` turns it off.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys

__all__ = ["MODELS", "start", "pending", "wait", "abandon"]

#: the move models whose search loop a second process compiles (the ones a plan compiles after its weights)
MODELS = ("continuous",)

_pending: list[subprocess.Popen] = []


def start(model: str) -> bool:
    """Start compiling ``model``'s search loop in a second process (one with a second core): whether it started.

    The process stops at once when the loop is cached already.  It writes nothing but numba's
    cache files; it is stopped at exit if still running.
    """
    if (model not in MODELS or _pending or os.environ.get("SRAF_COMPILE_ASIDE", "1") == "0"
            or len(os.sched_getaffinity(0)) < 2):
        return False
    env = dict(os.environ, SRAF_COMPILE_NOTICE="0", SRAF_COMPILE_ASIDE="0")
    try:
        proc = subprocess.Popen([sys.executable, "-c", f"from sraf.search.compiling import _aside; _aside({model!r})"],
                                env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:  # no process to be had: the search compiles its kernels itself
        return False
    _pending.append(proc)
    atexit.register(abandon)
    return True


def pending() -> bool:
    """A second process was started and not waited for."""
    return bool(_pending)


def wait() -> None:
    """Wait for the second process to end (its kernels are then in the cache, unless it failed)."""
    while _pending:
        _pending.pop().wait()


def abandon() -> None:
    """Stop the second process if it still runs (numba writes each cache file whole, or not at all)."""
    while _pending:
        proc = _pending.pop()
        if proc.poll() is None:
            proc.terminate()
            proc.wait()
