"""A tiny progress bar and spinner on stderr, drawn only on a terminal.

Usage (the whole API)::

    from sraf.progress import progress

    with progress(total=len(jobs), desc="comparing", enabled=not args.quiet) as bar:
        for job in jobs:
            run(job)
            bar.update()          # or bar.update(n); bar.set_description("...")

    with progress(None, "planning 4.2M poses", enabled=not args.quiet):
        slow_call()               # total=None: a spinner with the elapsed time

Nothing is drawn unless ``enabled`` is true *and* the stream (default
``sys.stderr``) is a TTY, so pipes, logs and tests stay clean.  The bar
redraws at most ten times a second, from the caller's thread; the spinner
animates from a daemon thread.  When the block ends the line is cleared.
"""

from __future__ import annotations

import shutil
import sys
import threading
import time

__all__ = ["progress", "Progress", "should_draw"]

_SPIN = "|/-\\"
_MIN_INTERVAL = 0.1


def should_draw(enabled: bool = True, stream=None) -> bool:
    """True when ``enabled`` and ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    if not enabled:
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or file-like without isatty
        return False


def _fmt_time(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    return f"{m:d}:{s:02d}"


class Progress:
    """A progress bar (``total`` given) or spinner (``total=None``); see :func:`progress`."""

    def __init__(self, total: int | None, desc: str = "", *, enabled: bool = True, stream=None):
        self.total = None if total is None else max(0, int(total))
        self.desc = desc
        self.n = 0
        self.stream = sys.stderr if stream is None else stream
        self.active = should_draw(enabled, self.stream)
        self._t0 = time.monotonic()
        self._last = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tick = 0

    # -- public
    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps (redraws at most every 0.1 s)."""
        self.n += n
        if self.active and self.total is not None:
            now = time.monotonic()
            if now - self._last >= _MIN_INTERVAL or self.n >= self.total:
                self._last = now
                self._draw()

    def set_description(self, desc: str) -> None:
        """Change the text in front of the bar (e.g. the current stage)."""
        self.desc = desc
        if self.active:
            self._draw()

    # -- context manager
    def __enter__(self) -> Progress:
        if self.active:
            self._draw()
            if self.total is None:
                self._thread = threading.Thread(target=self._spin, name="sraf-progress", daemon=True)
                self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.active:
            with self._lock:
                self.stream.write("\r\033[K")
                self.stream.flush()

    # -- drawing
    def _spin(self) -> None:
        while not self._stop.wait(_MIN_INTERVAL):
            self._tick += 1
            self._draw()

    def line(self) -> str:
        """The text of the current state (without terminal control codes)."""
        elapsed = _fmt_time(time.monotonic() - self._t0)
        head = f"{self.desc}: " if self.desc else ""
        if self.total is None:
            return f"{head}{_SPIN[self._tick % len(_SPIN)]} {elapsed}"
        frac = 1.0 if self.total == 0 else min(1.0, self.n / self.total)
        tail = f" {self.n}/{self.total} {elapsed}"
        width = max(10, min(40, shutil.get_terminal_size((80, 24)).columns - len(head) - len(tail) - 8))
        filled = int(frac * width)
        return f"{head}{frac:4.0%} [{'#' * filled}{'.' * (width - filled)}]{tail}"

    def _draw(self) -> None:
        cols = shutil.get_terminal_size((80, 24)).columns
        with self._lock:
            self.stream.write("\r" + self.line()[: max(1, cols - 1)] + "\033[K")
            self.stream.flush()


def progress(total: int | None = None, desc: str = "", enabled: bool = True, *, stream=None) -> Progress:
    """A progress bar for ``total`` steps (or a spinner if ``total`` is None), as a context manager.

    Parameters
    ----------
    total : int or None
        Number of steps; ``None`` shows a spinner with the elapsed time.
    desc : str
        Text in front of the bar.
    enabled : bool
        False (e.g. ``--quiet``) draws nothing; so does a stream that is not a TTY.
    stream : file, optional
        Where to draw (default ``sys.stderr``).

    Examples
    --------
    >>> import io
    >>> with progress(3, "work", stream=io.StringIO()) as bar:   # not a TTY: silent
    ...     for _ in range(3):
    ...         bar.update()
    >>> bar.n, bar.active
    (3, False)
    """
    return Progress(total, desc, enabled=enabled, stream=stream)
