"""Knowing when numba compiles: the first plan of a kind compiles its kernels (cached on disk afterwards).

Compiling takes seconds, once per kind of plan and machine; it must neither pass
silently nor be reported as planning time.  :func:`watch` measures the compile
time inside a block (only real compiles: loading a kernel from numba's disk cache
is not one), and :func:`set_notice` installs what to do when a compile starts (the
CLI prints one line on stderr).

>>> with watch() as w:
...     pass
>>> w.seconds
0.0
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from numba.core import event

__all__ = ["watch", "set_notice", "CompileTime"]

_lock = threading.Lock()
_watches: list[CompileTime] = []
_notice: Callable[[], None] | None = None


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
            if notice is not None:
                notice()

    def on_end(self, ev) -> None:
        self._depth.n -= 1
        if self._depth.n == 0:
            spent = time.perf_counter() - self._depth.t0
            with _lock:
                for w in _watches:
                    w.seconds += spent


event.register("numba:compile", _Listener())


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


def set_notice(callback: Callable[[], None] | None) -> None:
    """Call ``callback()`` whenever a compile starts (``None``: nothing); the CLI says so on stderr."""
    global _notice
    _notice = callback
