"""Knowing when numba compiles: the first plan of a kind compiles its kernels (cached on disk afterwards).

Compiling takes seconds, once per kind of plan and machine; it must neither pass
silently nor be reported as planning time.  :func:`watch` measures the compile
time inside a block (only real compiles: loading a kernel from numba's disk cache
is not one), and :func:`set_notice` installs what to do when a compile of sraf's
kernels starts: by default a warning of the ``sraf`` logger, once per process (on
stderr when logging is not configured); the CLI prints its own line.  The environment
variable ``SRAF_COMPILE_NOTICE=0`` silences both (the test suite sets it, so that
tests of messages see exactly their lines whichever test compiles first).
:func:`compile_all` (``sraf compile``) compiles every kernel ahead of use.

>>> with watch() as w:
...     pass
>>> w.seconds
0.0
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager

from numba.core import event

__all__ = ["watch", "set_notice", "CompileTime", "compile_all", "compile_aside", "settle", "NOTICE"]

#: what a first run says when it compiles (the library once per process, the CLI once per command)
NOTICE = ("sraf: compiling the search kernels (first run on this machine, about 10-30 s; cached afterwards; "
          "`sraf compile` does it ahead of use)")

_lock = threading.Lock()
_watches: list[CompileTime] = []
_said = threading.Event()


def _library_notice() -> None:
    """The library's notice: one warning of the ``sraf`` logger per process (stderr when logging is not set up)."""
    if not _said.is_set():
        _said.set()
        logging.getLogger("sraf").warning(NOTICE)


_notice: Callable[[], None] | None = _library_notice


def _ours(ev) -> bool:
    """True when the compile is of one of sraf's kernels (not the user's own numba code)."""
    dispatcher = (ev.data or {}).get("dispatcher")
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    return module == "sraf" or module.startswith("sraf.")


class CompileTime:
    """Seconds spent compiling while a :func:`watch` block ran."""

    def __init__(self) -> None:
        self.seconds = 0.0


class _Listener(event.Listener):
    """Times outermost compiles (a kernel's compile triggers nested ones for its helpers)."""

    def __init__(self) -> None:
        self._depth = threading.local()

    def on_start(self, ev) -> None:
        depth = getattr(self._depth, "n", 0)
        self._depth.n = depth + 1
        if depth == 0:
            self._depth.t0 = time.perf_counter()
            notice = _notice
            if notice is not None and _ours(ev) and os.environ.get("SRAF_COMPILE_NOTICE", "1") != "0":
                notice()

    def on_end(self, ev) -> None:
        self._depth.n -= 1
        if self._depth.n == 0:
            spent = time.perf_counter() - self._depth.t0
            with _lock:
                for w in _watches:
                    w.seconds += spent


event.register("numba:compile", _Listener())


def _blas_known() -> None:
    """Spare numba's start-up the import of ``scipy.linalg`` (0.2-0.5 s of every process's first kernel).

    When numba first compiles or loads a kernel it imports ``numba.np.arraymath``, which asks
    whether scipy's BLAS is there (``ensure_blas``: ``import scipy.linalg.cython_blas``), to know
    whether ``np.dot`` compiles.  sraf requires scipy, so the answer is yes without asking: the
    module is imported here with the check answered, and ``ensure_blas`` put back for the first
    kernel (anyone's) that calls BLAS, which imports scipy's then as before.
    """
    import importlib.util
    import sys

    if "numba.np.arraymath" in sys.modules or importlib.util.find_spec("scipy") is None:
        return
    try:
        import numba.np.linalg as linalg

        ensure_blas = linalg.ensure_blas
    except (ImportError, AttributeError):  # another numba layout: its own start-up as it is
        return
    linalg.ensure_blas = lambda: None
    try:
        import numba.np.arraymath  # noqa: F401 - imported with the check answered
    finally:
        linalg.ensure_blas = ensure_blas


_blas_known()


@contextmanager
def watch() -> Iterator[CompileTime]:
    """Measure the seconds numba spends compiling inside the block (in any thread)."""
    w = CompileTime()
    with _lock:
        _watches.append(w)
    try:
        yield w
    finally:
        with _lock:
            _watches.remove(w)


def set_notice(callback: Callable[[], None] | None) -> Callable[[], None] | None:
    """Call ``callback()`` whenever a compile of sraf's kernels starts (``None``: nothing); returns the previous one.

    The default is the library's: one warning of the ``sraf`` logger per process.  The CLI
    installs its own line on stderr for the command's run, and puts the previous back after.
    """
    global _notice
    previous, _notice = _notice, callback
    return previous


def _tour() -> list[tuple[str, Callable[[], object]]]:
    """Small plans, one of each kind that compiles its own kernels: ``(what, run)``.

    Each kind of plan compiles its own specialisation of the searches (the discrete and the
    continuous model, with and without the least-travel tie-break, weights stored as float64
    or float32 or computed in the search, a costed library of shapes, line-of-sight threats,
    plans over time, 64-bit flags for many moves a layer, 64-bit pose numbers for lattices of
    2**31 poses and more); the thresholds that pick a kind by size are lowered here so that a
    12x12 map runs every one of them.
    """
    import numpy as np

    from .. import budget
    from ..model import moves
    from ..model.maps import Threat
    from ..model.timeline import Patrol, patrol_stack
    from .planner import plan
    from .timed import front

    rng = np.random.default_rng(0)
    harm = rng.uniform(0.05, 0.5, (12, 12))  # no harm-free cell: the plain searches
    free = harm.copy()
    free[4:8] = 0.0  # harm-free cells: the tie-breaking searches
    wall = np.zeros((12, 12), bool)
    wall[6, 2:9] = True
    sight = [Threat((3.0, 5.0), 6.0, line_of_sight=True)]
    patrol = [Patrol(Threat((6.0, 1.0), 3.0), [(6, 1), (6, 10)], 1.0)]

    def both(model, **kw):
        return lambda: [plan(m, "column", robots=3, rotation_step=90, model=model, **kw) for m in (harm, free)]

    def patched(what, value, run):
        def go():
            with ExitStack() as stack:
                for module, name in what:
                    stack.enter_context(_set(module, name, value))
                return run()
        return go

    int64 = lambda n: np.dtype(np.int64)  # noqa: E731 - as budget.index_dtype above 2**31 poses
    return [
        ("discrete model", both("discrete")),
        ("continuous model", both("continuous")),
        ("continuous model, float32 weights", patched([(moves, "FLOAT32_ABOVE")], 0, both("continuous"))),
        ("continuous model, weights computed in the search", patched([(moves, "STENCIL_ABOVE")], 0,
                                                                      both("continuous"))),
        ("a library of shapes with a reshape cost", lambda: [
            plan(m, "column", robots=3, reshape="line", reshape_cost=0.5, model=model)
            for m in (harm, free) for model in ("discrete", "continuous")]),
        ("line-of-sight threats, shielding", lambda: [
            plan(m, "column", robots=3, obstacles=wall, threats=sight, model=model, shielding=shield)
            for m in (harm, free) for model, shield in (("discrete", 0.5), ("discrete", 0.0), ("continuous", 0.0))]),
        ("many moves a layer (64-bit flags; a library searched move by move)", lambda: [
            [plan(m, "column", robots=8, rotation_step=90, connectivity=16),
             plan(m, "column", robots=5, rotation_step=90, connectivity=16, reshape="line", reshape_reach=3)]
            for m in (harm, free)]),
        ("plans over time (horizon, map stacks, patrols, fronts)", lambda: [
            [plan(m, "column", robots=3, horizon=30, model=model), front(m, "column", robots=3, model=model),
             plan(patrol_stack(m.shape, patrol, background=m), "column", robots=3, model=model)]
            for m in (harm, free) for model in ("discrete", "continuous")]),
        ("64-bit pose numbers (lattices of 2**31 poses and more)", patched(
            [(budget, "index_dtype")], int64, lambda: [both(model)() for model in ("discrete", "continuous")])),
    ]


@contextmanager
def _set(module, name: str, value):
    """``module.name = value`` inside the block."""
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def kernels() -> list:
    """Every compiled kernel of sraf that runs on its own (not inlined into its callers): numba dispatchers."""
    import importlib

    from numba.core.registry import CPUDispatcher

    names = ("sraf.search._kernel", "sraf.search._stencilkernel", "sraf.search._timekernel", "sraf.model.sight",
             "sraf.model.moves", "sraf.model.harm", "sraf.model.lattice")
    found = []
    for name in names:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if (isinstance(value, CPUDispatcher) and value.py_func.__module__ == name
                    and value.targetoptions.get("inline", "never") == "never"):
                found.append(value)
    return found


def compile_all(on_item: Callable[[str, float], None] | None = None) -> list[str]:
    """Compile every kernel ahead of use (numba caches them on disk): what ``sraf compile`` runs.

    Runs :func:`_tour`'s small plans, so that a first real plan of any kind loads its kernels
    from the cache instead of compiling them; ``on_item(what, seconds)`` after each.  Returns
    the kernels not in the cache afterwards (none, unless the tour misses a kind of plan).
    While it runs, the size thresholds of :func:`_tour` are lowered module-wide: plan nothing
    else in other threads meanwhile (``sraf compile`` is a process of its own).
    """
    previous = set_notice(None)
    try:
        for what, run in _tour():
            t = time.perf_counter()
            run()
            if on_item is not None:
                on_item(what, time.perf_counter() - t)
    finally:
        set_notice(previous)
    return [f"{k.py_func.__module__}.{k.py_func.__name__}" for k in kernels() if not cached(k)]


#: the search loop that a plan of each move model compiles after its weights (:mod:`sraf.search.aside`)
_SEARCH_LOOPS = {"continuous": ("sraf.search._kernel", "_labels_run")}


def _search_loop(model: str):
    """The compiled search loop a plan of ``model`` runs (None: not one compiled aside)."""
    import importlib

    where = _SEARCH_LOOPS.get(model)
    return None if where is None else getattr(importlib.import_module(where[0]), where[1])


def compile_aside(model: str) -> bool:
    """Compile ``model``'s search loop in a second process while this one compiles the weights (:mod:`sraf.search.aside`).

    Started when the loop is not cached yet and numba's cache is writable (else a second
    process started already, by ``sraf demo`` before its imports, is stopped).  The search
    waits for it (:func:`settle`) and loads the loop from the cache; if it failed, the search
    compiles the loop itself.  Returns whether a second process is compiling.
    """
    from . import aside

    kernel = _search_loop(model)
    if kernel is None or cached(kernel) or not _cache_writable(kernel):
        aside.abandon()
        return False
    if not (aside.pending() or aside.start(model)):
        return False
    _share_helpers()
    return True


def _share_helpers() -> None:
    """Compile here, first, the loop's helper that the second process needs: it loads it from the cache.

    ``_rq_gather`` (a level's gathering, compiled on its own) is compiled when the second process
    types the loop, a second after it starts; compiled here by then (it is quick), the second
    process only loads it, and both processes' shares of the work come out about even.  Its types
    are the queue's, which the loop's caller makes: a queue of ``int32`` nodes (lattices of fewer
    than 2**31 poses).  If the second process gets there first, both compile it, nothing worse.
    """
    from numba import types

    from . import _kernel

    if not cached(_kernel._rq_gather):
        _kernel._rq_gather.compile((types.float64[:, ::1], types.int32[:, ::1], types.int64[::1], types.uint64,
                                    types.uint64, types.float64))


def settle(before: Callable[[], object] | None = None) -> None:
    """Wait for the search loop being compiled aside (:func:`compile_aside`), if any: the searches call it first.

    ``before()`` runs first when there is something to wait for (a kernel the search needs
    after, compiled here meanwhile).  The wait counts as compile time in :func:`watch`.
    """
    from . import aside

    if not aside.pending():
        return
    t = time.perf_counter()
    if before is not None:
        before()
    aside.wait()
    spent = time.perf_counter() - t
    with _lock:
        for w in _watches:
            w.seconds += spent


def _cache_writable(kernel) -> bool:
    """True when numba can write ``kernel``'s cache (else a compile aside is lost)."""
    try:
        return kernel._cache._cache_path is not None and os.access(kernel._cache._cache_path, os.W_OK)
    except Exception:  # noqa: BLE001 - another numba layout: not known to be writable
        return False


def _aside(model: str) -> None:
    """The process of :func:`compile_aside`: a small plan of ``model``, its weights computed uncompiled.

    Every compiled function of :mod:`sraf.model` is replaced by its Python source (they compute
    the weights of a 4x4 map in milliseconds), and the path's tracing too, so only the search's
    loop compiles, for the types a plan of that model hands it.
    """
    import importlib
    import sys

    import numpy as np
    from numba.core.registry import CPUDispatcher

    kernel = _search_loop(model)
    if kernel is None or cached(kernel):
        return
    from .planner import plan

    for name, module in list(sys.modules.items()):
        if name.startswith("sraf.model") and module is not None:
            for attr, value in list(vars(module).items()):
                if isinstance(value, CPUDispatcher) and value.py_func.__module__.startswith("sraf.model"):
                    setattr(module, attr, value.py_func)
    planner = importlib.import_module("sraf.search.planner")
    planner.trace_nodes = planner.trace_nodes.py_func  # compiled by the search's caller while it waits (settle)
    harm = np.random.default_rng(0).uniform(0.05, 0.5, (4, 4))
    plan(harm, "column", robots=3, rotation_step=90, model=model)


def cached(kernel) -> bool:
    """True when numba's disk cache holds a compiled ``kernel`` of its current source (any signature)."""
    try:
        return bool(kernel._cache._cache_file._load_index())  # numba's index of the kernel's cached signatures
    except Exception:  # noqa: BLE001 - no cache (or another numba layout): not known to be cached
        return False
