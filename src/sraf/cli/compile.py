"""``sraf compile``: compile every search kernel ahead of use (numba caches them on disk).

The first plan of each kind on a machine compiles its kernels (seconds); after
``sraf compile`` (once per machine and sraf version, e.g. after installing) every
plan loads them from numba's cache instead.  The cache is numba's: ``NUMBA_CACHE_DIR``
moves it.
"""

from __future__ import annotations

import sys
import time

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("compile", help="compile every search kernel ahead of use (once per machine)",
                       description=__doc__)
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..search.compiling import compile_all

    def item(what: str, seconds: float) -> None:
        if not args.quiet:
            print(f"ready: {what} ({seconds:.1f} s)", file=sys.stderr, flush=True)

    t = time.perf_counter()
    missing = compile_all(item)
    if missing:  # a kind of plan the tour does not run: a bug of sraf, not of the user's
        print(f"sraf compile: not compiled (they compile when first used): {', '.join(missing)}", file=sys.stderr)
    if not args.quiet:
        print(f"sraf compile: every search kernel compiled and cached in {time.perf_counter() - t:.1f} s",
              file=sys.stderr)
    return 0
