"""The memory this process may still use, and sizes in bytes as people read them: the ground floor's memory probe.

Every layer that refuses work up front reads :func:`available_memory`: the model (a map
stack's size, :func:`sraf.model.timeline.check_stack`), the budget of a plan
(:mod:`sraf.budget`), the map readers.  Tests stand in for a smaller machine by patching
``sraf.memory.available_memory`` (every caller looks it up here, at call time).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["available_memory", "format_bytes"]


def available_memory() -> int:
    """Bytes this process can still allocate: the least of free RAM, its address-space limit and its cgroup's."""
    page = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096
    limits = []
    try:
        with open("/proc/meminfo", "rb") as f:  # MemAvailable counts reclaimable cache, which AVPHYS_PAGES does not
            limits += [int(line.split()[1]) * 1024 for line in f if line.startswith(b"MemAvailable:")]
    except (OSError, ValueError, IndexError):
        pass
    if not limits:
        try:
            limits.append(os.sysconf("SC_AVPHYS_PAGES") * page)
        except (AttributeError, ValueError, OSError):  # pragma: no cover - not Linux: the limits below, if any
            pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm", "rb") as f:
                used = int(f.read().split()[0]) * page
            limits.append(soft - used)
    except (ImportError, OSError, ValueError, IndexError):
        pass
    # the cgroup's limit less its use: v2 (memory.max, "max" = none), else v1 (a huge number = none)
    for cap_file, used_file in (("memory.max", "memory.current"),
                                ("memory/memory.limit_in_bytes", "memory/memory.usage_in_bytes")):
        try:
            cg = Path("/sys/fs/cgroup")
            cap = (cg / cap_file).read_text().strip()
            if cap != "max" and int(cap) < 2**60:
                limits.append(int(cap) - int((cg / used_file).read_text()))
            break
        except (OSError, ValueError):
            continue
    return max(0, min(limits)) if limits else sys.maxsize  # nothing known: refuse nothing up front


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human size (``'19.4 GiB'``); a count past float range (a huge int) is ``'>1e+308 B'``."""
    try:
        n = float(n)
    except OverflowError:
        return ">1e+308 B"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}" if abs(n) < 1e5 else f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")
