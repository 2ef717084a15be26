"""Threat maps: a validated harm grid, optional obstacles, and seeded generators.

``harm[r, c]`` is the probability that a robot passing cell ``(r, c)`` is
harmed (the paper's ``P^E * P^H``); survivability is ``s = 1 - harm``.  Row 0
is the top of the map and "forward" is towards row 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from ..errors import MapError
from .terrain import check_elevation, eye_elevation

__all__ = [
    "ThreatMap",
    "Threat",
    "Transform",
    "normalise_crs",
    "same_crs",
    "parse_world_point",
    "world_point_text",
    "WORLD_KINDS",
    "PROFILES",
    "THREAT_PROFILES",
    "as_threat_map",
    "threat_field",
    "paper_environment",
]

#: Threat profiles, by name: ``f(x)`` of the relative distance ``x = d / range`` in ``[0, 1]``, with
#: ``f(0) = 1``, non-increasing (a threat is 0 beyond its range whatever ``f`` says).  The one place a
#: profile is defined: a new one is a new entry here.
THREAT_PROFILES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "step": np.ones_like,  # full harm up to the range
    "linear": lambda x: 1.0 - x,
    "gaussian": lambda x: np.exp(-2.0 * x * x),  # sigma = range / 2
    "exponential": lambda x: np.exp(-3.0 * x),  # e^-3 (5 %) left at the range
}
PROFILES = tuple(THREAT_PROFILES)
# The profiles paper_environment draws from, by index: fixed, so that a seed keeps its map when a
# profile is added to the table.
_PAPER_PROFILES = ("step", "linear", "gaussian", "exponential")


class Transform(tuple):
    """A map's affine transform, in GDAL's order: ``(a, b, c, d, e, f)`` with world
    ``x = a·col + b·row + c`` and ``y = d·col + e·row + f`` at a cell's *corner* (its centre is at
    ``col + ½, row + ½``) — docs/model.md §6.1.  A plain 6-tuple to read (``affine.Affine(*t)``).

    The ROS ``resolution``/``origin`` is the north-up case (:meth:`north_up`).  The translation is
    kept exactly at the corner the source gave (a raster's top-left corner, a ROS map's bottom-left
    one), so that neither a GeoTIFF's nor a ROS map's numbers are rounded on their way back out;
    ``explicit`` is False for the north-up transform of ``resolution``/``origin`` (a ROS map, or the
    default 1 unit per cell), True for one given as coefficients (a raster's).
    """

    def __new__(cls, coefficients, *, anchor=None, explicit: bool = True):
        try:
            vals = tuple(float(v) for v in coefficients)
        except (TypeError, ValueError):
            raise MapError(f"transform must be 6 numbers (a, b, c, d, e, f), got {coefficients!r}") from None
        if len(vals) == 9 and vals[6:] == (0.0, 0.0, 1.0):  # an affine.Affine: its last row
            vals = vals[:6]
        if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
            raise MapError(f"transform must be 6 finite numbers (a, b, c, d, e, f), got {coefficients!r}")
        a, b, _, d, e, _ = vals
        if a * e - b * d == 0.0:
            raise MapError(f"transform {vals} is singular (its cells have no area)")
        self = super().__new__(cls, vals)
        self.anchor = (0, vals[2], vals[5]) if anchor is None else anchor  # (row0, x, y) of corner (0, row0)
        self.explicit = bool(explicit)
        return self

    def __reduce__(self):
        return (_transform, (tuple(self), self.anchor, self.explicit))

    @classmethod
    def north_up(cls, resolution: float, origin, height: int) -> Transform:
        """The ROS map's transform: ``resolution`` units per cell, ``origin`` the lower-left corner's world point."""
        ox, oy = float(origin[0]), float(origin[1])
        return cls((resolution, 0.0, ox, 0.0, -resolution, oy + resolution * height), anchor=(int(height), ox, oy),
                   explicit=False)

    @property
    def north_up_square(self) -> bool:
        """No rotation, square cells, row 0 at the top (what ROS's resolution/origin can say)."""
        a, b, _, d, e, _ = self
        return b == 0.0 and d == 0.0 and a > 0 and e == -a

    def corner(self, rows, cols):
        """World ``(x, y)`` of the points ``(row, col)`` in cell units (cell corners at integers)."""
        a, b, _, d, e, _ = self
        row0, x0, y0 = self.anchor
        u = np.asarray(cols, dtype=np.float64)
        v = np.asarray(rows, dtype=np.float64) - row0
        return x0 + a * u + b * v, y0 + d * u + e * v

    def offsets(self, x, y):
        """``(row - row0, col)`` in cell units of world points, from the kept corner: the inverse of :meth:`corner`."""
        a, b, _, d, e, _ = self
        _, x0, y0 = self.anchor
        dx = np.asarray(x, dtype=np.float64) - x0
        dy = np.asarray(y, dtype=np.float64) - y0
        if b == 0.0 and d == 0.0:
            return dy / e, dx / a
        det = a * e - b * d
        return (a * dy - d * dx) / det, (e * dx - b * dy) / det

    def cells(self, x, y):
        """The cells ``(rows, cols)`` (integer arrays, maybe off the map) containing world points.

        A point on the edge between two cells belongs to the cell beyond it seen from the kept corner
        (a raster's top-left: the lower row and right column; a ROS map's bottom-left: the cell above
        in the world and to the right, as ROS's map_server has it).
        """
        v, u = self.offsets(x, y)
        row0 = self.anchor[0]
        with np.errstate(invalid="ignore"):
            rows = np.floor(v) if row0 == 0 else row0 - 1 - np.floor(-v)
            return rows, np.floor(u)


def _transform(coefficients, anchor, explicit) -> Transform:
    return Transform(coefficients, anchor=anchor, explicit=explicit)


def _geo(feature: str):
    """pyproj, or the one-line error naming the ``geo`` extra."""
    from ..optional import require

    return require("pyproj", "geo", feature)


@lru_cache(maxsize=64)
def normalise_crs(crs) -> str:
    """``crs`` (anything pyproj accepts) as one string: ``"EPSG:N"`` when an authority names it exactly, else WKT."""
    pyproj = _geo("a map's CRS")
    try:
        c = pyproj.CRS.from_user_input(crs)
    except (pyproj.exceptions.CRSError, TypeError, ValueError) as exc:
        raise MapError(f"crs {str(crs)[:80]!r} is not a coordinate reference system pyproj knows "
                       f"({str(exc).splitlines()[0][:120]})") from None
    auth = c.to_authority(min_confidence=100)
    if auth is not None and pyproj.CRS.from_authority(*auth) == c:
        return f"{auth[0]}:{auth[1]}"
    return c.to_wkt()


def same_crs(a: str | None, b: str | None) -> bool:
    """Two normalised CRSs are the same (pyproj's equality; both ``None`` too)."""
    if a is None or b is None:
        return a is b
    if a == b:
        return True
    pyproj = _geo("a map's CRS")
    return pyproj.CRS.from_user_input(a) == pyproj.CRS.from_user_input(b)


@lru_cache(maxsize=64)
def _to_map(crs: str):
    return _geo("lon/lat points").Transformer.from_crs("EPSG:4326", crs, always_xy=True)


@lru_cache(maxsize=64)
def _to_lonlat(crs: str):
    return _geo("lon/lat output").Transformer.from_crs(crs, "EPSG:4326", always_xy=True)


#: world points as text: ``xy:X,Y`` (the map's CRS) or ``lonlat:LON,LAT`` (EPSG:4326)
WORLD_KINDS = ("xy", "lonlat")


def parse_world_point(text) -> tuple[str, float, float] | None:
    """``("xy" | "lonlat", X, Y)`` of ``"xy:X,Y"`` / ``"lonlat:LON,LAT"``; ``None`` if ``text`` is not one.

    >>> parse_world_point("lonlat:-84.3, 36.6"), parse_world_point("3,4")
    (('lonlat', -84.3, 36.6), None)
    """
    if not isinstance(text, str) or ":" not in text:
        return None
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    if kind not in WORLD_KINDS:
        return None
    parts = rest.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise MapError(f"world point {text!r} must be {kind}:X,Y with two numbers") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MapError(f"world point {text!r} must have finite coordinates")
    if kind == "lonlat" and not (-180.0 <= x <= 180.0 and -90.0 <= y <= 90.0):
        raise MapError(f"world point {text!r}: longitude must be in [-180, 180] and latitude in [-90, 90]")
    return kind, x, y


def world_point_text(kind: str, x: float, y: float) -> str:
    """The normal form of a world point: ``"xy:X,Y"`` with every digit (``repr`` of each float)."""
    return f"{kind}:{x!r},{y!r}"


@dataclass(frozen=True, eq=False, init=False)
class ThreatMap:
    """A harm grid with an optional obstacle mask, validated on construction.

    Parameters
    ----------
    harm : array_like, shape (H, W)
        Harm probabilities, finite, every value in ``[0, 1]``.
    obstacles : array_like of bool, shape (H, W), optional
        ``True`` where no robot may stand or sweep.
    resolution, origin : float, (float, float)
        The ROS map's georeference: units per cell, and the world ``(x, y)`` of the map's
        lower-left corner (default 1 and ``(0, 0)``): the north-up case of ``transform``
        (give one or the other).  Read back as properties (north-up square cells only).
    name : str
        Where the map came from, used in messages and figure titles.
    crs : optional
        The coordinate reference system of the world coordinates (anything pyproj accepts; kept
        as ``"EPSG:N"`` or WKT, see :func:`normalise_crs`); needs the ``geo`` extra.
    transform : 6 numbers, optional
        The affine transform in GDAL's order (:class:`Transform`, docs/model.md §6.1).
    elevation : array_like, shape (H, W), optional
        The ground in metres (finite): line-of-sight threats see over it as columns of
        constant height per cell (docs/model.md section 6.2); ``None``: section 5.1's line
        of sight past the obstacles alone.

    Examples
    --------
    >>> m = ThreatMap([[0.0, 0.5], [0.25, 1.0]])
    >>> m.shape
    (2, 2)
    >>> float(m.survivability[0, 1])
    0.5
    >>> g = ThreatMap(np.zeros((2, 3)), transform=(10.0, 0, 500.0, 0, -10.0, 1000.0))
    >>> g.cell_of("xy:525,995"), g.world_cells([(1, 0)])
    ((0, 2), [(505.0, 985.0)])
    """

    harm: np.ndarray
    obstacles: np.ndarray | None = None
    name: str = "map"
    meta: dict = field(default_factory=dict, compare=False)
    #: threat sources kept apart from ``harm`` (the background): those with line of sight, or any
    #: threat when robots differ in vulnerability (see :mod:`sraf.model.harm`)
    threats: tuple = ()
    #: threats already combined into ``harm`` (a scenario's, where that is exact): never read as harm
    #: again, but reported with a plan's threats (``PlanResult.threats``, ``--json``) and drawn
    merged_threats: tuple = ()
    #: the world's coordinate reference system (``"EPSG:N"`` or WKT), or None
    crs: str | None = None
    #: the affine transform (:class:`Transform`): always set (ROS resolution/origin, or 1 unit per cell)
    transform: Transform | None = None
    #: ground height per cell (metres), or None: terrain line of sight (docs/model.md §6)
    elevation: np.ndarray | None = None

    def __init__(self, harm, obstacles=None, resolution=None, origin=None, name: str = "map", meta=None,
                 threats=(), merged_threats=(), crs=None, transform=None, elevation=None) -> None:
        for key, value in (("harm", harm), ("obstacles", obstacles), ("name", name),
                           ("meta", {} if meta is None else meta), ("threats", threats),
                           ("merged_threats", merged_threats), ("crs", crs), ("elevation", elevation),
                           ("transform", _Georeference(resolution, origin, transform))):
            object.__setattr__(self, key, value)
        self.__post_init__()

    def __post_init__(self) -> None:
        try:
            harm = np.array(self.harm, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MapError(f"{self.name}: harm is not a numeric grid ({exc})") from None
        if harm.ndim != 2:
            raise MapError(f"{self.name}: harm must be a 2-D grid, got {harm.ndim} dimension(s)")
        if harm.size == 0:
            raise MapError(f"{self.name}: harm grid is empty")
        lo, hi = harm.min(), harm.max()
        if not (lo >= 0.0 and hi <= 1.0):  # NaN fails both: the first bad cell is looked for only then
            bad = ~np.isfinite(harm)
            if bad.any():
                r, c = np.argwhere(bad)[0]
                raise MapError(f"{self.name}: harm[{r}, {c}] is {harm[r, c]}; every value must be finite")
            r, c = np.argwhere((harm < 0) | (harm > 1))[0]
            raise MapError(
                f"{self.name}: harm[{r}, {c}] = {harm[r, c]:g} is outside [0, 1]; "
                "harm values are probabilities"
            )
        harm.setflags(write=False)
        object.__setattr__(self, "harm", harm)
        if self.obstacles is not None:
            obs = np.asarray(self.obstacles)
            if obs.shape != harm.shape:
                raise MapError(
                    f"{self.name}: obstacle mask has shape {obs.shape}, harm has {harm.shape}"
                )
            obs = obs.astype(bool, copy=True)
            obs.setflags(write=False)
            object.__setattr__(self, "obstacles", obs)
        object.__setattr__(self, "transform", self._georeference(*self.transform))
        if self.crs is not None:
            object.__setattr__(self, "crs", normalise_crs(self.crs))
        for key in ("threats", "merged_threats"):
            threats = tuple(getattr(self, key))
            for t in threats:
                if not isinstance(t, Threat):
                    raise MapError(f"{self.name}: {key} must be Threat values, got {t!r}")
            object.__setattr__(self, key, tuple(self.place(t) for t in threats))
        if self.elevation is not None:
            object.__setattr__(self, "elevation", check_elevation(self.elevation, harm.shape,
                                                                  f"{self.name}: elevation"))
            for t in self.threats:
                if t.line_of_sight:
                    eye_elevation(t, self.elevation)  # off the map without eye_elevation: refused here

    def _georeference(self, resolution, origin, transform) -> Transform:
        if transform is not None:
            if resolution is not None or origin is not None:
                raise MapError(f"{self.name}: give transform or resolution/origin, not both")
            return transform if isinstance(transform, Transform) else Transform(transform)
        resolution = 1.0 if resolution is None else resolution
        try:
            res = float(resolution)
        except (TypeError, ValueError):
            res = math.nan
        if not (np.isfinite(res) and res > 0):
            raise MapError(f"{self.name}: resolution must be a positive number, got {resolution}")
        origin = (0.0, 0.0) if origin is None else origin
        return Transform.north_up(res, (float(origin[0]), float(origin[1])), self.harm.shape[0])

    def replace(self, **changes) -> ThreatMap:
        """A copy with ``changes`` (fields by name), keeping everything else: CRS, transform, elevation, threats."""
        return replace(self, **changes)

    def with_threats(self, threats) -> ThreatMap:
        """This map with ``threats`` added to its threat sources (the harm grid stays the background)."""
        return self.replace(meta=dict(self.meta), threats=self.threats + tuple(threats))

    def with_elevation(self, elevation) -> ThreatMap:
        """This map with the ground ``elevation`` (metres, ``(H, W)``; ``None`` removes it)."""
        return self.replace(meta=dict(self.meta), elevation=elevation)

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the grid."""
        return self.harm.shape  # type: ignore[return-value]

    @property
    def survivability(self) -> np.ndarray:
        """``1 - harm``."""
        return 1.0 - self.harm

    @property
    def free(self) -> np.ndarray:
        """Boolean mask of cells a robot may occupy."""
        if self.obstacles is None:
            return np.ones(self.shape, dtype=bool)
        return ~self.obstacles

    def log_survivability(self) -> np.ndarray:
        """``ln(1 - harm)``, with ``-inf`` (never NaN) where harm is 1."""
        out = np.negative(self.harm)
        with np.errstate(divide="ignore"):
            return np.log1p(out, out=out)

    # ------------------------------------------------------------------------- the world (docs/model.md §6.1)
    @property
    def georeferenced(self) -> bool:
        """The map has a CRS or a transform given as such (a raster's): its plans report world coordinates."""
        return self.crs is not None or self.transform.explicit

    def _ros(self, what: str):
        if not self.transform.north_up_square:
            raise MapError(f"{self.name}: {what} (ROS) needs a north-up map with square cells; its transform is "
                           f"{tuple(self.transform)}")

    @property
    def resolution(self) -> float:
        """Units per cell (ROS): the north-up transform's cell size."""
        self._ros("resolution")
        return self.transform[0]

    @property
    def origin(self) -> tuple[float, float]:
        """World ``(x, y)`` of the map's lower-left corner (ROS map_server)."""
        self._ros("origin")
        row0, x0, y0 = self.transform.anchor
        if row0 == self.shape[0]:
            return (x0, y0)
        x, y = self.transform.corner(self.shape[0], 0)
        return (float(x), float(y))

    @property
    def cell_size(self) -> tuple[float, float]:
        """``(along a row, along a column)``: the lengths of a cell's sides in the CRS's units."""
        a, b, _, d, e, _ = self.transform
        return (math.hypot(a, d), math.hypot(b, e))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the map's corners in its CRS."""
        h, w = self.shape
        x, y = self.transform.corner([0, 0, h, h], [0, w, 0, w])
        return (float(x.min()), float(y.min()), float(x.max()), float(y.max()))

    def _bounds_text(self) -> str:
        x0, y0, x1, y1 = self.bounds
        return f"x in [{x0:.10g}, {x1:.10g}], y in [{y0:.10g}, {y1:.10g}]" + (f" ({self.crs})" if self.crs and
                                                                             len(self.crs) < 40 else "")

    def world_cells(self, cells):
        """World ``(x, y)`` of the centres of ``cells`` (``(r, c)`` pairs, any nesting), same nesting."""
        arr = np.asarray(cells, dtype=np.float64)
        x, y = self.cell_centres(arr[..., 0], arr[..., 1])
        return _pairs(np.stack([x, y], axis=-1))

    def cell_centres(self, rows, cols):
        """World ``(x, y)`` arrays of the centres of cells ``(rows, cols)``."""
        return self.transform.corner(np.asarray(rows, dtype=np.float64) + 0.5, np.asarray(cols, dtype=np.float64) + 0.5)

    def to_map_crs(self, point) -> tuple[float, float]:
        """World ``(x, y)`` in the map's CRS of a world point ``"xy:X,Y"`` / ``"lonlat:LON,LAT"``."""
        parsed = parse_world_point(point) if isinstance(point, str) else None
        if parsed is None:
            raise MapError(f"{point!r} is not a world point ('xy:X,Y' or 'lonlat:LON,LAT')")
        kind, x, y = parsed
        if kind == "xy":
            return x, y
        if self.crs is None:
            raise MapError(f"{self.name}: world point {point!r} is in lon/lat and the map has no CRS; "
                           "give a georeferenced map (a GeoTIFF) or use xy:X,Y")
        tx, ty = _to_map(self.crs).transform(x, y)
        if not (math.isfinite(tx) and math.isfinite(ty)):
            raise MapError(f"{self.name}: world point {point!r} has no position in the map's CRS")
        return float(tx), float(ty)

    def lonlat(self, x, y):
        """``(lon, lat)`` arrays of world points ``(x, y)`` in the map's CRS (needs a CRS)."""
        if self.crs is None:
            raise MapError(f"{self.name}: the map has no CRS, so its points have no lon/lat")
        return _to_lonlat(self.crs).transform(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))

    def position_of(self, point) -> tuple[float, float]:
        """A world point as a threat position: continuous ``(row, col)``, cell centres at integers (may be off the map)."""
        x, y = self.to_map_crs(point)
        v, u = self.transform.offsets(x, y)
        return float(self.transform.anchor[0] + v) - 0.5, float(u) - 0.5

    def cell_of(self, point) -> tuple[int, int]:
        """The cell ``(r, c)`` that contains a world point; off the map is a MapError naming its bounds.

        A point on the edge between two cells: see :meth:`Transform.cells`.
        """
        x, y = self.to_map_crs(point)
        h, w = self.shape
        r, c = (float(v) for v in self.transform.cells(x, y))
        if not (0 <= r < h and 0 <= c < w):
            raise MapError(f"{self.name}: world point {point!r} ({x:.10g}, {y:.10g}) is off the map "
                           f"({self._bounds_text()})")
        return int(r), int(c)

    @property
    def lonlat_crs(self) -> bool:
        """The map's CRS is geographic (degrees)."""
        return self.crs is not None and _geo("a map's CRS").CRS.from_user_input(self.crs).is_geographic

    def metres_per_unit(self, what: str) -> float:
        """Metres per unit of the CRS (1 without a CRS, as ROS maps are in metres); a geographic CRS is refused."""
        if self.crs is None:
            return 1.0
        c = _geo(what).CRS.from_user_input(self.crs)
        if c.is_geographic:
            raise MapError(f"{self.name}: {what} needs a map in metres and its CRS is geographic (degrees); "
                           "put it into a metric CRS first (--to-crs EPSG:N, docs/geo.md)")
        return float(c.axis_info[0].unit_conversion_factor)

    def cells_of_metres(self, metres: float, what: str) -> float:
        """``metres`` in cells (square cells required)."""
        w, h = self.cell_size
        if not math.isclose(w, h, rel_tol=1e-9):
            raise MapError(f"{self.name}: {what} needs square cells; this map's are {w:.6g} x {h:.6g} "
                           "(put it into a metric CRS with square cells: --to-crs EPSG:N)")
        return metres / (w * self.metres_per_unit(what))

    def place(self, t: Threat) -> Threat:
        """``t`` on this map: a world position becomes ``(row, col)`` and ``range_m`` a range in cells."""
        if t.placed:
            return t
        pos = self.position_of(t.position) if isinstance(t.position, str) else t.position
        rng = t.range if t.range_m is None else self.cells_of_metres(t.range_m, f"threat range_m = {t.range_m:g}")
        return replace(t, position=pos, range=rng, range_m=None)


@dataclass(frozen=True)
class _Georeference:
    """What the constructor was given, until :meth:`ThreatMap.__post_init__` makes it the map's transform."""

    resolution: object
    origin: object
    transform: object

    def __iter__(self):
        return iter((self.resolution, self.origin, self.transform))


def _pairs(arr: np.ndarray):
    if arr.ndim == 1:
        return (float(arr[0]), float(arr[1]))
    return [_pairs(a) for a in arr]


def as_threat_map(harm, obstacles=None) -> ThreatMap:
    """Return ``harm`` as a :class:`ThreatMap` (arrays and nested lists are validated)."""
    if isinstance(harm, ThreatMap):
        if obstacles is None:
            return harm
        return harm.replace(obstacles=obstacles, meta={})
    return ThreatMap(harm, obstacles)


@dataclass(frozen=True)
class Threat:
    """A threat at ``position`` (row, col) whose influence fades to 0 at ``range``.

    ``harm(d) = p_exist * p_harm * profile(d / range)`` for distance ``d`` (in cells,
    Euclidean between cell centres) up to the range, 0 beyond it.  ``profile`` is a
    name in :data:`THREAT_PROFILES` (``step``, ``linear``, ``gaussian``, ``exponential``).
    With ``line_of_sight`` the threat harms only cells it sees past the map's obstacles,
    and teammates in between shield (docs/model.md section 5.1, :mod:`sraf.model.sight`).
    The position may be off the map (the threat reaches in) or on an obstacle.

    World threats (docs/model.md §6.1): ``position`` may be a world point (``"xy:X,Y"`` in the
    map's CRS, ``"lonlat:LON,LAT"``) and ``range_m`` (metres) replace ``range``; such a threat is
    placed on the map it is given to (:meth:`ThreatMap.place`: its exact point, in cells).

    Over a map with an ``elevation`` (docs/model.md section 6.2, :mod:`sraf.model.terrain`) the
    eye is ``height`` metres (default 2) above the ground of its cell, or at the absolute
    ``eye_elevation`` (required for a threat off the map); give at most one of the two.
    Without an elevation both are unused.
    """

    position: tuple[float, float] | str
    range: float | None = None
    profile: str = "linear"
    p_exist: float = 1.0
    p_harm: float = 1.0
    line_of_sight: bool = False
    #: the range in metres, for a map that knows its units (square cells); placed as ``range``
    range_m: float | None = field(default=None, repr=False)
    #: the eye above its cell's ground in metres (``None``: 2), over a map with an elevation
    height: float | None = None
    #: the eye's absolute height in metres (instead of ``height``; required off the map)
    eye_elevation: float | None = None

    def __repr__(self) -> str:
        # height and eye_elevation only when given, so that a threat without them reads as it always did
        extra = "".join(f", {k}={getattr(self, k)!r}" for k in ("height", "eye_elevation")
                        if getattr(self, k) is not None)
        return (f"Threat(position={self.position!r}, range={self.range!r}, profile={self.profile!r}, "
                f"p_exist={self.p_exist!r}, p_harm={self.p_harm!r}, line_of_sight={self.line_of_sight!r}{extra})")

    def __post_init__(self) -> None:
        if isinstance(self.position, str):
            if parse_world_point(self.position) is None:
                raise MapError(f"threat position must be (row, col) numbers or a world point 'xy:X,Y' / "
                               f"'lonlat:LON,LAT', got {self.position!r}")
            kind, x, y = parse_world_point(self.position)
            object.__setattr__(self, "position", world_point_text(kind, x, y))
        else:
            try:
                r, c = (float(x) for x in self.position)
            except (TypeError, ValueError):
                raise MapError(f"threat position must be (row, col) numbers, got {self.position!r}") from None
            if not (np.isfinite(r) and np.isfinite(c)):
                raise MapError(f"threat position must be finite, got {self.position!r}")
            object.__setattr__(self, "position", (r, c))
        if not isinstance(self.line_of_sight, (bool, np.bool_)):
            raise MapError(f"threat line_of_sight must be true or false, got {self.line_of_sight!r}")
        object.__setattr__(self, "line_of_sight", bool(self.line_of_sight))
        if self.profile not in THREAT_PROFILES:
            raise MapError(f"threat profile {self.profile!r} is unknown; choose one of {', '.join(THREAT_PROFILES)}")
        if (self.range is None) == (self.range_m is None):
            raise MapError("a threat needs a range: give range (cells) or range_m (metres), one of them")
        for key in ("range", "range_m"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float, np.number)) and np.isfinite(v) and v > 0):
                raise MapError(f"threat {key} must be a positive number, got {v}")
        for name in ("p_exist", "p_harm"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise MapError(f"threat {name} = {v} is outside [0, 1]")
        for name in ("height", "eye_elevation"):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
                raise MapError(f"threat {name} must be a finite number of metres, got {v!r}")
            if name == "height" and v < 0:
                raise MapError(f"threat height must be >= 0 (metres above its cell's ground), got {v!r}")
            object.__setattr__(self, name, float(v) + 0.0)
        if self.height is not None and self.eye_elevation is not None:
            raise MapError("threat gives both height and eye_elevation; give one (height above its cell's ground, "
                           "or the eye's absolute elevation)")

    @property
    def placed(self) -> bool:
        """Its position and range are in cells (not a world point or metres still to place on a map)."""
        return not isinstance(self.position, str) and self.range_m is None

    def harm_at(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Harm this threat alone causes at the given cell centres."""
        if not self.placed:
            raise MapError(f"threat at {self.position!r} (range_m {self.range_m}) must be placed on a map first: "
                           "give it to a georeferenced map (ThreatMap.place)")
        d = np.hypot(rows - self.position[0], cols - self.position[1]) / self.range
        f = THREAT_PROFILES[self.profile](d)
        return np.where(d <= 1.0, self.p_exist * self.p_harm * f, 0.0)

    def to_dict(self) -> dict:
        """Plain data: ``position, range, profile, p_exist, p_harm, line_of_sight`` (the scenario's keys), and
        ``range_m`` / ``height`` / ``eye_elevation`` when given."""
        pos = self.position if isinstance(self.position, str) else list(self.position)
        out = {"position": pos, "range": self.range, "profile": self.profile,
               "p_exist": self.p_exist, "p_harm": self.p_harm, "line_of_sight": self.line_of_sight}
        if self.range_m is not None:
            del out["range"]
            out["range_m"] = self.range_m
        return out | {k: getattr(self, k) for k in ("height", "eye_elevation") if getattr(self, k) is not None}


def threat_field(shape: tuple[int, int], threats, *, obstacles=None, name: str = "threats") -> ThreatMap:
    """Combine threats into a map: ``harm = 1 - prod(1 - h_threat)``.

    Examples
    --------
    >>> m = threat_field((3, 3), [Threat((1, 1), 1.0, "step", 0.5, 1.0)])
    >>> float(m.harm[1, 1]), float(m.harm[0, 0])
    (0.5, 0.0)
    """
    h, w = int(shape[0]), int(shape[1])
    if h <= 0 or w <= 0:
        raise MapError(f"map shape must be positive, got {shape}")
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    log_safe = np.zeros((h, w))
    with np.errstate(divide="ignore"):
        for t in threats:
            log_safe += np.log1p(-t.harm_at(rows, cols))
    harm = 0.0 - np.expm1(log_safe)  # 0.0 - x: no -0.0 harm
    return ThreatMap(np.clip(harm, 0.0, 1.0), obstacles, name=name)


def paper_environment(seed: int = 0, *, size: int = 20, n_threats: int | None = None) -> ThreatMap:
    """A paper-like environment: ``size`` x ``size`` cells of random threats (seeded).

    Like the paper's 20x20 experimental maps: ``n_threats`` (default 8-14) threats
    scattered uniformly, each with a range of influence of 2-6 cells, a random
    profile, existence probability 0.5-1 and harm probability 0.3-0.9.  The same
    seed gives the same map.

    Examples
    --------
    >>> a, b = paper_environment(3), paper_environment(3)
    >>> bool((a.harm == b.harm).all()), a.shape
    (True, (20, 20))
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 15)) if n_threats is None else int(n_threats)
    threats = [
        Threat(
            position=(float(rng.uniform(0, size - 1)), float(rng.uniform(0, size - 1))),
            range=float(rng.uniform(2.0, 6.0)),
            profile=_PAPER_PROFILES[int(rng.integers(0, len(_PAPER_PROFILES)))],
            p_exist=float(rng.uniform(0.5, 1.0)),
            p_harm=float(rng.uniform(0.3, 0.9)),
        )
        for _ in range(n)
    ]
    return threat_field((size, size), threats, name=f"paper-env-{seed}")
