"""Formations: robot offsets, the connectivity check, and rotation layers.

A formation is ``k`` robots at integer offsets ``(dr, dc)`` from robot 0 (the
anchor, at ``(0, 0)``).  Rotating it gives *layers*; a layer is named by its
rotation index ``j`` (rotation by ``j * step`` degrees clockwise on screen).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import FormationError

__all__ = ["Formation", "BUILTINS", "DEFAULT_FORMATION", "DEFAULT_ROBOTS", "MAX_OFFSET", "MAX_ROBOTS", "builtin_offsets",
           "make_formation", "parse_offsets", "rotation_layers"]

BUILTINS = ("column", "line", "wedge", "diamond")
DEFAULT_FORMATION = "column"
#: team size of a built-in formation when none is given (the diamond always has 4)
DEFAULT_ROBOTS = 3
#: The largest offset (in cells, either axis) a robot may have from the anchor: a formation wider
#: than this fits on no map that could be planned on (a million cells a side, ten layers, is
#: already terabytes of lattice).  Checked before any offset is built.
MAX_OFFSET = 10**6
#: The most robots a formation may have.  A rotating formation's move table grows as robots
#: squared (every robot may pivot, and each move lists every robot's segment), and each pose
#: costs work per robot: ten thousand robots is past any plan that fits in memory.
MAX_ROBOTS = 10_000

Offsets = tuple[tuple[int, int], ...]


def _unknown_name(name: str) -> FormationError:
    return FormationError(
        f"formation {name!r} is unknown; choose one of {', '.join(BUILTINS)} or give offsets 'r,c;r,c;...'"
    )


def builtin_offsets(name: str, robots: int) -> Offsets:
    """Offsets of a built-in formation with spacing 1 (robot 0 first).

    Examples
    --------
    >>> builtin_offsets("wedge", 5)
    ((0, 0), (1, -1), (1, 1), (2, -2), (2, 2))
    >>> builtin_offsets("line", 3)
    ((0, 0), (0, -1), (0, 1))
    """
    if name not in BUILTINS:
        raise _unknown_name(name)
    k = _check_robots(robots)
    if name == "column":
        return tuple((i, 0) for i in range(k))
    if name == "diamond":
        if k != 4:
            raise FormationError(f"the diamond formation has exactly 4 robots, got robots={k}")
        return ((0, 0), (1, -1), (1, 1), (2, 0))
    out = [(0, 0)]
    for i in range(1, k):
        m = (i + 1) // 2
        side = -1 if i % 2 else 1
        out.append((0, side * m) if name == "line" else (m, side * m))
    return tuple(out)


def _check_robots(robots) -> int:
    try:
        k = int(robots)
    except (TypeError, ValueError, OverflowError):
        raise FormationError(f"robots must be a whole number, got {robots!r}") from None
    if k != robots:
        raise FormationError(f"robots must be a whole number, got {robots!r}")
    if k < 1:
        raise FormationError(f"robots must be at least 1, got {robots}")
    if k > MAX_ROBOTS:
        raise FormationError(f"robots={k} is more than the {MAX_ROBOTS} a formation may have")
    return k


def _check_extent(offsets: Offsets, what: str) -> None:
    """Refuse offsets beyond :data:`MAX_OFFSET` (before any array or layer is built from them)."""
    far = max(offsets, key=lambda o: max(abs(o[0]), abs(o[1])))
    if max(abs(far[0]), abs(far[1])) > MAX_OFFSET:
        raise FormationError(f"{what} puts a robot at offset {far}, more than {MAX_OFFSET} cells from the anchor: "
                             "no map is that large")


def _connected(offsets: Offsets, sensing_range: float) -> bool:
    """The control graph (robots within Chebyshev ``sensing_range`` of each other) is connected.

    Robots are put in square buckets of side ``reach`` (the whole distances that count): two
    robots of one bucket always see each other, so the search walks buckets, and a bucket
    can only see the 8 around it.  Two buckets side by side see each other when their facing
    extremes do (across the other axis they are always within reach); diagonal neighbours
    compare their robots.  About linear in the robots where the naive check is quadratic.
    """
    if len(offsets) == 1:
        return True
    reach = math.floor(sensing_range)  # Chebyshev distances between cells are whole numbers
    if reach < 1:
        return False
    buckets: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for r, c in offsets:
        buckets.setdefault((r // reach, c // reach), []).append((r, c))
    first = (offsets[0][0] // reach, offsets[0][1] // reach)
    seen, stack = {first}, [first]
    while stack:
        here = stack.pop()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nb = (here[0] + dr, here[1] + dc)
                if nb not in seen and nb in buckets and _buckets_see(buckets[here], buckets[nb], dr, dc, reach):
                    seen.add(nb)
                    stack.append(nb)
    return len(seen) == len(buckets)


def _buckets_see(a: list, b: list, dr: int, dc: int, reach: int) -> bool:
    """Some robot of bucket ``a`` sees some robot of ``b``, its neighbour in direction ``(dr, dc)``."""
    if dr == 0 or dc == 0:  # one band of rows (or columns): compare the extremes that face each other
        axis, ahead = (1, dc > 0) if dr == 0 else (0, dr > 0)
        lo, hi = (b, a) if ahead else (a, b)
        return min(p[axis] for p in lo) - max(p[axis] for p in hi) <= reach
    pb = np.asarray(b, dtype=np.int64)
    chunk = max(1, (1 << 20) // len(pb))
    for i in range(0, len(a), chunk):
        pa = np.asarray(a[i:i + chunk], dtype=np.int64)
        if np.abs(pa[:, None, :] - pb[None, :, :]).max(axis=2).min() <= reach:
            return True
    return False


def _problem(offsets: Offsets, sensing_range: float) -> str | None:
    if len(set(offsets)) != len(offsets):
        return "two robots share a cell"
    if not _connected(offsets, sensing_range):
        return f"its control graph is disconnected at sensing range {sensing_range:g}"
    return None


def _ring_step(dr: int, dc: int, steps: int) -> tuple[int, int]:
    """Move ``(dr, dc)`` ``steps`` cells clockwise (on screen) along its Chebyshev ring.

    The ring of radius ``d`` is ``8 d`` cells, numbered clockwise from its top-left corner
    ``(-d, -d)``: the top edge rightwards, the right edge downwards, the bottom edge leftwards,
    the left edge upwards.  Arithmetic on that number, whatever ``d`` and ``steps``.

    >>> _ring_step(2, 0, 2), _ring_step(-1, -1, 1), _ring_step(0, 1, 8)
    ((2, -2), (-1, 0), (0, 1))
    """
    d = max(abs(dr), abs(dc))
    if d == 0:
        return (0, 0)
    if dr == -d and dc < d:
        t = dc + d
    elif dc == d and dr < d:
        t = 3 * d + dr
    elif dr == d and dc > -d:
        t = 5 * d - dc
    else:
        t = 7 * d - dr
    side, along = divmod((t + steps) % (8 * d), 2 * d)
    return ((-d, along - d), (along - d, d), (d, d - along), (d - along, -d))[side]


def _rotate(offsets: Offsets, step: int, j: int) -> Offsets:
    if j == 0:
        return offsets
    if step == 90:
        out = []
        for dr, dc in offsets:
            for _ in range(j):
                dr, dc = dc, -dr
            out.append((dr, dc))
        return tuple(out)
    if step == 45:
        return tuple(_ring_step(dr, dc, j * max(abs(dr), abs(dc))) for dr, dc in offsets)
    theta = math.radians(step * j)
    ct, st = math.cos(theta), math.sin(theta)
    out = []
    for dr, dc in offsets:
        x, y = dc, -dr  # screen -> maths axes (y up)
        xr, yr = x * ct + y * st, -x * st + y * ct  # clockwise on screen
        # round half away from zero, after removing float noise such as 0.5000000001
        r_new, c_new = (int(math.copysign(math.floor(abs(round(v, 9)) + 0.5), v)) for v in (-yr, xr))
        out.append((r_new, c_new))
    return tuple(out)


def rotation_layers(offsets: Offsets, rotation_step: int, sensing_range: float) -> dict[int, Offsets]:
    """Kept rotation layers ``{j: offsets}`` of a formation (docs/model.md §1 "Layers").

    Rotated layers whose robots collide or whose control graph is disconnected
    are dropped with a :class:`UserWarning`; the base layer must be valid.

    Examples
    --------
    >>> sorted(rotation_layers(((0, 0), (1, -1), (1, 1), (2, 0)), 45, 1))
    [0, 2, 4, 6]
    >>> rotation_layers(((0, 0), (1, 0), (2, 0)), 45, 1)[1]
    ((0, 0), (1, -1), (2, -2))
    """
    step = _check_step(rotation_step)
    n = 1 if step == 0 else 360 // step
    layers: dict[int, Offsets] = {}
    dropped = []
    for j in range(n):
        lay = _rotate(offsets, step, j)
        why = _problem(lay, sensing_range)
        if why is None:
            layers[j] = lay
        elif j == 0:
            raise FormationError(f"formation is invalid: {why}")
        else:
            dropped.append(f"{j * step} deg ({why})")
    if dropped:
        warnings.warn(
            f"rotation layers dropped: {'; '.join(dropped)}", UserWarning, stacklevel=3
        )
    return layers


def _check_spacing(spacing) -> int:
    try:
        sp = int(spacing)
    except (TypeError, ValueError, OverflowError):
        raise FormationError(f"spacing must be a positive integer, got {spacing!r}") from None
    if sp != spacing or sp < 1:
        raise FormationError(f"spacing must be a positive integer, got {spacing!r}")
    if sp > MAX_OFFSET:
        raise FormationError(f"spacing {sp} is more than {MAX_OFFSET} cells: no map is that large")
    return sp


def _check_step(rotation_step) -> int:
    try:
        step = int(rotation_step)
    except (TypeError, ValueError):
        raise FormationError(f"rotation step must be an integer number of degrees, got {rotation_step!r}") from None
    if step != rotation_step or step < 0 or step > 360 or (step and 360 % step):
        raise FormationError(
            f"rotation step {rotation_step} does not divide 360; use 0 (rigid), 90, 45 or another divisor of 360"
        )
    return 0 if step == 360 else step


@dataclass(frozen=True)
class Formation:
    """A validated formation with its rotation layers.

    Build one with :func:`make_formation`.  ``layers`` maps rotation index ``j``
    to that layer's offsets; ``order`` lists the kept indices in cyclic order.
    """

    name: str
    offsets: Offsets
    spacing: int
    sensing_range: float
    rotation_step: int
    layers: dict[int, Offsets]

    @property
    def robots(self) -> int:
        """Number of robots ``k``."""
        return len(self.offsets)

    @property
    def order(self) -> tuple[int, ...]:
        """Kept rotation indices, in increasing (cyclic) order."""
        return tuple(sorted(self.layers))

    def with_rotation_step(self, rotation_step) -> Formation:
        """The same team with the rotation layers of another rotation step."""
        step = _check_step(rotation_step)
        if step == self.rotation_step:
            return self
        return Formation(self.name, self.offsets, self.spacing, self.sensing_range, step,
                         rotation_layers(self.offsets, step, self.sensing_range))

    @classmethod
    def from_dict(cls, data: dict) -> Formation:
        """Inverse of :meth:`to_dict`: the offsets are taken as they are (already spaced)."""
        try:
            offsets = parse_offsets(data["offsets"])
            sp = _check_spacing(data.get("spacing", 1))
            rng = float(data.get("sensing_range", sp))
            step = _check_step(data.get("rotation_step", 0))
            name = str(data.get("name", "custom"))
        except (KeyError, TypeError, ValueError) as exc:
            raise FormationError(f"formation description is incomplete or malformed ({exc})") from None
        if offsets[0] != (0, 0):
            raise FormationError(f"formation offsets must start with the anchor (0, 0), got {offsets[0]}")
        _check_extent(offsets, "the formation")
        return cls(name, offsets, sp, rng, step, rotation_layers(offsets, step, rng))

    def to_dict(self) -> dict:
        """Plain-data description (round-trips through :meth:`from_dict`)."""
        return {
            "name": self.name,
            "offsets": [list(o) for o in self.offsets],
            "spacing": self.spacing,
            "sensing_range": self.sensing_range,
            "rotation_step": self.rotation_step,
        }


def parse_offsets(spec) -> Offsets:
    """Offsets from ``"r,c;r,c;..."`` or a list of integer pairs (not yet shifted to the anchor)."""
    if isinstance(spec, str):
        try:
            pairs = [p.split(",") for p in spec.strip().strip(";").split(";")]
            spec = [(int(a), int(b)) for a, b in pairs]
        except ValueError:
            raise FormationError(
                f"formation offsets {spec!r} are not of the form 'r,c;r,c;...' with integers"
            ) from None
    try:
        arr = np.asarray(spec)
    except ValueError:
        raise FormationError("formation offsets must be a list of (row, col) integer pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise FormationError("formation offsets must be a non-empty list of (row, col) pairs")
    if arr.dtype == object and all(isinstance(v, int) and not isinstance(v, bool) for v in arr.ravel()):
        # integers beyond int64: numpy keeps them as Python objects
        raise FormationError(f"formation offset {max(arr.ravel(), key=abs)} is more than {MAX_OFFSET} cells from the "
                             "anchor: no map is that large")
    if not np.issubdtype(arr.dtype, np.number) or not np.all(np.mod(arr, 1) == 0):
        raise FormationError("formation offsets must be integers")
    if arr.shape[0] > MAX_ROBOTS:
        raise FormationError(f"formation offsets give {arr.shape[0]} robots, more than the {MAX_ROBOTS} a formation "
                             "may have")
    return tuple((int(a), int(b)) for a, b in arr)


def make_formation(
    formation=DEFAULT_FORMATION,
    *,
    robots: int | None = None,
    spacing: int | None = None,
    sensing_range: float | None = None,
    rotation_step: int | None = None,
) -> Formation:
    """Build and validate a formation with its rotation layers.

    Parameters
    ----------
    formation : str, sequence of (int, int) or Formation
        A built-in name (``column``, ``line``, ``wedge``, ``diamond``), offsets
        as ``"r,c;r,c;..."``, a list of ``(dr, dc)``, or a :class:`Formation`
        (returned as it is, re-layered if ``rotation_step`` is given).  Custom
        offsets are shifted so that the first robot is the anchor at ``(0, 0)``.
    robots : int
        Team size for built-ins (default 3; 4 for ``diamond``).
    spacing : int
        Multiplies every offset (default 1).
    sensing_range : float
        Chebyshev distance at which robots see each other (default: ``spacing``).
    rotation_step : int
        0 (rigid, the default), 90, 45, or another divisor of 360.

    Examples
    --------
    >>> f = make_formation("column", robots=3, rotation_step=90)
    >>> f.order, f.layers[1]
    ((0, 1, 2, 3), ((0, 0), (0, -1), (0, -2)))
    >>> g = make_formation("column", robots=5, spacing=2)
    >>> make_formation(g) is g, make_formation(g, rotation_step=90).robots
    (True, 5)
    """
    if isinstance(formation, Formation):
        return _given(formation, robots=robots, spacing=spacing, sensing_range=sensing_range,
                      rotation_step=rotation_step)
    sp = _check_spacing(1 if spacing is None else spacing)
    rotation_step = 0 if rotation_step is None else rotation_step
    if isinstance(formation, str) and formation.strip().lower() in BUILTINS:
        name = formation.strip().lower()
        k = (4 if name == "diamond" else DEFAULT_ROBOTS) if robots is None else robots
        base = builtin_offsets(name, k)
    elif isinstance(formation, str) and not any(ch.isdigit() for ch in formation):
        raise _unknown_name(formation)
    else:
        name = "custom"
        base = parse_offsets(formation)
        if robots is not None and int(robots) != len(base):
            raise FormationError(f"robots={robots} but the offsets give {len(base)} robots")
        r0, c0 = base[0]
        base = tuple((r - r0, c - c0) for r, c in base)
    offsets = tuple((dr * sp, dc * sp) for dr, dc in base)
    _check_extent(offsets, f"spacing {sp}" if sp > 1 else "the formation")
    rng = float(sp if sensing_range is None else sensing_range)
    if not (rng > 0):
        raise FormationError(f"sensing range must be positive, got {sensing_range}")
    step = _check_step(rotation_step)
    layers = rotation_layers(offsets, step, rng)
    return Formation(name, offsets, sp, rng, step, layers)


def _given(f: Formation, *, robots, spacing, sensing_range, rotation_step) -> Formation:
    """A Formation passed in keeps its team: only its rotation step may be changed."""
    for what, asked, has in (("robots", robots, f.robots), ("spacing", spacing, f.spacing),
                             ("sensing_range", sensing_range, f.sensing_range)):
        if asked is not None and asked != has:
            raise FormationError(f"{what}={asked} contradicts the Formation given ({what} {has}); "
                                 "pass a formation name to build another team")
    return f if rotation_step is None else f.with_rotation_step(rotation_step)
