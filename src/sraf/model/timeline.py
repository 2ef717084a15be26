"""Time-varying threat maps: a stack of maps, one per step, and patrolling threats.

A :class:`MapStack` holds ``T`` harm grids of one shape over one obstacle mask
(obstacles do not move).  Step ``n`` of a plan is under map :func:`map_index`
``(n)``: the stack in order, then the last map held (``after="hold"``) or the
stack repeated (``after="cycle"``) — docs/model.md section 5.2.  Stacks come from a
``(T, H, W)`` array (an ``.npy`` file), a list of maps, or threats on patrol
(:class:`Patrol`, :func:`patrol_stack`).
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .. import memory
from ..errors import MapError, ResourceError, SettingsError
from ..memory import format_bytes
from .maps import Threat, ThreatMap, as_threat_map, threat_field

__all__ = ["AFTER", "MAX_MAPS", "MAX_PLACEMENTS", "check_stack",
           "MapStack", "Patrol", "as_map_stack", "is_stack", "map_index", "map_steps", "patrol_stack",
           "step_threats"]

#: what follows the last map of a stack: it holds, or the stack starts again
AFTER = ("hold", "cycle")

#: the most maps a stack may hold.  Every map is set up in Python, one by one (its ThreatMap, its
#: weights for the time-expanded search: 0.1-0.4 ms each, measured), so 10**4 maps cost seconds
#: and a stack of 10**6 maps minutes; the time-expanded search itself is cheap next to that
MAX_MAPS = 10_000
#: the most threat placements (a threat's harm over its box, on one map: ~0.1 ms each, measured)
#: a patrol stack may compute: patrolling threats x steps
MAX_PLACEMENTS = 20_000
#: bytes a map of a stack holds per cell while it is built and planned: its harm, its ln s
_STACK_BYTES_PER_CELL = 16


def check_stack(label: str, what: str, maps: float, shape, placements: float = 0.0,
                advice: str = "use fewer maps") -> None:
    """Refuse a stack of ``maps`` maps of ``shape`` (``placements`` threat placements to build them) up front.

    Nothing is allocated: the counts are compared with :data:`MAX_MAPS`, :data:`MAX_PLACEMENTS`
    and the memory of the maps with :func:`sraf.memory.available_memory`.  ``what`` names what asks for the maps
    (``"patrol 0 at speed 1e-06 walks its loop of 26 cells in"``), followed by the count.
    """
    h, w = (int(v) for v in shape)
    need = float(maps) * h * w * _STACK_BYTES_PER_CELL
    steps = f"{maps:.3g}" if maps >= 1e6 or maps != int(maps) else f"{int(maps)}"
    if not maps <= MAX_MAPS:  # also NaN / infinity
        raise ResourceError(f"{label}: {what} {steps} steps, a map each ({format_bytes(need)} of maps); a stack "
                            f"holds at most {MAX_MAPS} maps: {advice}")
    if placements > MAX_PLACEMENTS:
        raise ResourceError(f"{label}: {what} {steps} steps: {placements:.3g} placements of a threat on a map, at "
                            f"most {MAX_PLACEMENTS} are computed: {advice}")
    have = memory.available_memory()
    if need > have:
        fit = int(have // max(1, h * w * _STACK_BYTES_PER_CELL))
        raise ResourceError(f"{label}: {what} {steps} steps, a map each: they need {format_bytes(need)}, but "
                            f"{format_bytes(have)} of memory is available (at most {fit} maps of {h}x{w} fit): {advice}")


def map_index(n: int, t: int, after: str) -> int:
    """The index of the map in force at step ``n`` of a stack of ``t`` maps.

    >>> [map_index(n, 3, "hold") for n in range(5)], [map_index(n, 3, "cycle") for n in range(5)]
    ([0, 1, 2, 2, 2], [0, 1, 2, 0, 1])
    """
    if after not in AFTER:
        raise SettingsError(f"after {after!r} is unknown; choose one of {', '.join(AFTER)}")
    return min(n, t - 1) if after == "hold" else n % t


def map_steps(steps: int, t: int, after: str) -> np.ndarray:
    """The map index of each step ``0..steps - 1`` (what an animation or an evaluator reads at step ``n``)."""
    n = np.arange(int(steps), dtype=np.int64)
    map_index(0, t, after)  # checks after
    return np.minimum(n, t - 1) if after == "hold" else n % t


@dataclass(frozen=True, eq=False)
class MapStack:
    """``T`` threat maps of one shape and one obstacle mask: the map of each step.

    Parameters
    ----------
    maps : tuple of ThreatMap
        The maps in step order (at least one); every one has the stack's shape and obstacles.
    name : str
        Where the stack came from, for messages and titles.
    patrols : tuple of Patrol
        The patrolling threats it was built from, if any (for pictures).

    Examples
    --------
    >>> s = as_map_stack(np.zeros((3, 4, 5)))
    >>> s.steps, s.shape, s.at(7, "cycle") is s.maps[1]
    (3, (4, 5), True)
    """

    maps: tuple[ThreatMap, ...]
    name: str = "stack"
    patrols: tuple = ()

    def __post_init__(self) -> None:
        maps = tuple(self.maps)
        if not maps:
            raise MapError(f"{self.name}: a map stack needs at least one map")
        if len(maps) > MAX_MAPS:
            check_stack(self.name, "the stack has maps for", len(maps), maps[0].shape)
        first = maps[0]
        for i, m in enumerate(maps[1:], 1):
            if m.shape != first.shape:
                raise MapError(f"{self.name}: map {i} of the stack has shape {m.shape}, map 0 has {first.shape}; "
                               "every map of a stack has one shape")
            if not np.array_equal(m.free, first.free):
                raise MapError(f"{self.name}: map {i} of the stack has other obstacles than map 0; obstacles do not move")
        object.__setattr__(self, "maps", maps)

    @property
    def steps(self) -> int:
        """``T``, the number of maps."""
        return len(self.maps)

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of every map."""
        return self.maps[0].shape

    @property
    def first(self) -> ThreatMap:
        """Map 0 (its obstacles, resolution and origin are the stack's)."""
        return self.maps[0]

    @property
    def obstacles(self) -> np.ndarray | None:
        """The obstacle mask of every map (``None``: no obstacles)."""
        return self.maps[0].obstacles

    @property
    def resolution(self) -> float:
        """Metres per cell (map 0's)."""
        return self.maps[0].resolution

    @property
    def origin(self) -> tuple[float, float]:
        """World ``(x, y)`` of the lower-left corner (map 0's)."""
        return self.maps[0].origin

    @property
    def free(self) -> np.ndarray:
        """Cells a robot may occupy (the same under every map)."""
        return self.maps[0].free

    @property
    def harm(self) -> np.ndarray:
        """The ``(T, H, W)`` harm stack."""
        return np.stack([m.harm for m in self.maps])

    def at(self, n: int, after: str = "hold") -> ThreatMap:
        """The map in force at step ``n``."""
        return self.maps[map_index(n, self.steps, after)]


def is_stack(harm) -> bool:
    """``harm`` is a stack: a MapStack, a 3-D array, or a list of 2-D maps."""
    if isinstance(harm, MapStack):
        return True
    if isinstance(harm, ThreatMap):
        return False
    if isinstance(harm, (list, tuple)) and harm and all(isinstance(m, ThreatMap) for m in harm):
        return True
    try:
        return np.ndim(harm) == 3
    except ValueError:  # ragged nested lists: a stack of maps of different shapes
        return isinstance(harm, (list, tuple)) and all(np.ndim(m) == 2 for m in harm)


def as_map_stack(harm, obstacles=None, *, name: str = "stack") -> MapStack:
    """``harm`` as a :class:`MapStack`: a stack, a ``(T, H, W)`` array, a list of maps, or one 2-D map (``T = 1``).

    ``obstacles`` (2-D) apply to every map.
    """
    if isinstance(harm, MapStack):
        if obstacles is None:
            return harm
        harm = list(harm.maps)
    if isinstance(harm, ThreatMap) or (not isinstance(harm, (list, tuple)) and np.ndim(harm) == 2):
        return MapStack((as_threat_map(harm, obstacles),), name=getattr(harm, "name", name))
    if isinstance(harm, (list, tuple)):
        items = list(harm)
    else:
        arr = np.asarray(harm, dtype=np.float64)
        if arr.ndim != 3:
            raise MapError(f"{name}: a map stack must be (T, H, W), got {arr.ndim} dimension(s)")
        items = list(arr) if len(arr) <= MAX_MAPS else check_stack(name, "the stack has maps for", len(arr),
                                                                   arr.shape[1:])
    if len(items) > MAX_MAPS:  # refused before a ThreatMap is made of each (a ThreatMap a map: minutes for 10**6)
        check_stack(name, "the stack has maps for", len(items), np.shape(items[0])[-2:])
    maps = []
    for i, m in enumerate(items):
        if isinstance(m, ThreatMap):
            maps.append(as_threat_map(m, obstacles))
            continue
        if np.ndim(m) != 2:
            raise MapError(f"{name}: map {i} of the stack must be a 2-D grid, got {np.ndim(m)} dimension(s)")
        maps.append(ThreatMap(m, obstacles, name=f"{name}[{i}]"))
    return MapStack(tuple(maps), name=name)


@dataclass(frozen=True)
class Patrol:
    """A threat walking a closed loop of waypoints at ``speed`` cells per step.

    The threat starts at ``waypoints[0]`` at step 0 and goes along straight segments through
    the waypoints in order and back to the first (two waypoints: to and fro).

    >>> p = Patrol(Threat((0, 0), 1.0), ((0, 0), (0, 4)), 2.0)
    >>> [p.position(n) for n in range(5)]
    [(0.0, 0.0), (0.0, 2.0), (0.0, 4.0), (0.0, 2.0), (0.0, 0.0)]
    >>> p.period
    4.0
    """

    threat: Threat
    waypoints: tuple[tuple[float, float], ...]
    speed: float

    def __post_init__(self) -> None:
        pts = tuple((float(r), float(c)) for r, c in self.waypoints)
        if not pts:
            raise MapError("a patrol needs at least one waypoint")
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise MapError(f"patrol speed must be a positive number of cells per step, got {self.speed}")
        object.__setattr__(self, "waypoints", pts)

    @cached_property
    def _segments(self) -> tuple[list[float], list[float]]:
        """Each segment's length and the loop's length up to each waypoint (a step finds its segment by bisection)."""
        pts = self.waypoints
        segs = [math.dist(a, b) for a, b in zip(pts, pts[1:] + pts[:1])]
        return segs, list(itertools.accumulate(segs, initial=0.0))

    @property
    def length(self) -> float:
        """Length of the closed loop, in cells."""
        return sum(self._segments[0])

    @property
    def period(self) -> float:
        """Steps to walk the loop once."""
        return self.length / self.speed

    def position(self, n: int) -> tuple[float, float]:
        """Where the threat is at step ``n``."""
        pts = self.waypoints
        total = self.length
        if total == 0.0:
            return pts[0]
        # the speed reduced first: n * speed overflows to infinity for a speed near 1e308
        s = math.fmod(n * math.fmod(self.speed, total), total)
        segs, cum = self._segments
        i = bisect.bisect_left(cum, s, 1) - 1  # the first segment ending at or after s
        while i < len(segs) and segs[i] == 0:  # a waypoint repeated: the next segment that has a length
            i += 1
        if i >= len(segs):
            return pts[0]
        a, b = pts[i], pts[(i + 1) % len(pts)]
        f = (s - cum[i]) / segs[i]
        return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))

    def check_on(self, shape: tuple[int, int], label: str = "patrol") -> None:
        """Refuse a waypoint off a map of ``shape``."""
        h, w = shape
        for r, c in self.waypoints:
            if not (0 <= r <= h - 1 and 0 <= c <= w - 1):
                raise MapError(f"{label}: waypoint ({r:g}, {c:g}) is off the {h}x{w} map")


def step_threats(threats, patrols, n: int) -> list[Threat]:
    """The threats at step ``n``: the static ones, and each patrol's threat where it stands then.

    The one place a patrol's position becomes a threat (a threat's line of sight, when it has
    one, is the threat's own: it moves with it).
    """
    # replace(), not a new Threat: whatever else a threat carries (its line of sight, ...) moves with it
    moved = [replace(p.threat, position=p.position(n)) for p in patrols]
    return list(threats) + moved


def patrol_stack(shape, patrols, *, threats=(), background=None, obstacles=None, steps: int | None = None,
                 name: str = "patrol", separate: bool = False) -> MapStack:
    """The stack of maps of threats on patrol: map ``n`` has each patrol's threat at its step-``n`` position.

    Parameters
    ----------
    shape : (H, W)
    patrols : list of Patrol
    threats : list of Threat
        Threats that do not move.
    background : array_like (H, W), optional
        Harm under every map (combined as ``1 - (1 - bg)(1 - threats)``).
    obstacles : array_like of bool (H, W), optional
    steps : int, optional
        Number of maps; default: the longest patrol's period, rounded up (so that
        ``after="cycle"`` repeats the patrols when their periods are whole steps).
    separate : bool
        Keep every threat a threat source of its map (:attr:`ThreatMap.threats`, what
        vulnerabilities need, docs/model.md §5.1) instead of combining it into the harm grid.  Threats
        with ``line_of_sight`` are always kept as sources: map ``n`` has them at their
        step-``n`` positions.
    """
    h, w = int(shape[0]), int(shape[1])
    for i, p in enumerate(patrols):
        p.check_on((h, w), f"{name}: patrol {i}")
    # the maps are counted, and refused, before the first is made (a slow patrol's loop can take
    # 10**7 steps, a subnormal speed infinitely many)
    placements = len(patrols) + len(threats)
    if steps is None:
        periods = [p.period for p in patrols] + [1.0]
        i = int(np.argmax(periods))
        if not periods[i] - 1e-9 <= MAX_MAPS:
            p = patrols[i]
            check_stack(name, f"patrol {i} at speed {p.speed:g} walks its loop of {p.length:g} cells in",
                        periods[i], (h, w), periods[i] * placements,
                        "give it a higher speed, or fewer steps ([map] steps)")
        steps = max([math.ceil(x - 1e-9) for x in periods])
    if steps < 1:
        raise MapError(f"{name}: a patrol stack needs at least one step, got {steps}")
    check_stack(name, "the patrol stack asks for", steps, (h, w), steps * placements,
                "use fewer steps ([map] steps), fewer patrols or faster ones")
    bg = None if background is None else as_threat_map(background).log_survivability()
    maps = []
    for n in range(steps):
        moved = step_threats(threats, patrols, n)
        kept = tuple(t for t in moved if separate or t.line_of_sight)
        field = threat_field((h, w), [t for t in moved if not (separate or t.line_of_sight)], obstacles=obstacles,
                             name=f"{name}[{n}]")
        if bg is not None:
            with np.errstate(divide="ignore"):
                harm = 0.0 - np.expm1(bg + np.log1p(-field.harm))
            field = ThreatMap(np.clip(harm, 0.0, 1.0), obstacles, name=field.name)
        maps.append(field.with_threats(kept) if kept else field)
    return MapStack(tuple(maps), name=name, patrols=tuple(patrols))
