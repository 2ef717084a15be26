"""Threat maps: a validated harm grid, optional obstacles, and seeded generators.

``harm[r, c]`` is the probability that a robot passing cell ``(r, c)`` is
harmed (the paper's ``P^E * P^H``); survivability is ``s = 1 - harm``.  Row 0
is the top of the map and "forward" is towards row 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import MapError
from .terrain import check_elevation, eye_elevation

__all__ = [
    "ThreatMap",
    "Threat",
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


@dataclass(frozen=True, eq=False)
class ThreatMap:
    """A harm grid with an optional obstacle mask, validated on construction.

    Parameters
    ----------
    harm : array_like, shape (H, W)
        Harm probabilities, finite, every value in ``[0, 1]``.
    obstacles : array_like of bool, shape (H, W), optional
        ``True`` where no robot may stand or sweep.
    resolution : float
        Metres per cell (used for world coordinates by I/O and export).
    origin : (float, float)
        World ``(x, y)`` of the lower-left corner of the map, as in ROS map_server.
    name : str
        Where the map came from, used in messages and figure titles.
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
    """

    harm: np.ndarray
    obstacles: np.ndarray | None = None
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    name: str = "map"
    meta: dict = field(default_factory=dict, compare=False)
    #: threat sources kept apart from ``harm`` (the background): those with line of sight, or any
    #: threat when robots differ in vulnerability (see :mod:`sraf.model.harm`)
    threats: tuple = ()
    #: threats already combined into ``harm`` (a scenario's, where that is exact): never read as harm
    #: again, but reported with a plan's threats (``PlanResult.threats``, ``--json``) and drawn
    merged_threats: tuple = ()
    #: the ground in metres, ``(H, W)`` finite, or ``None`` (docs/model.md section 6.2)
    elevation: np.ndarray | None = None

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
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise MapError(f"{self.name}: resolution must be a positive number, got {self.resolution}")
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        for key in ("threats", "merged_threats"):
            threats = tuple(getattr(self, key))
            for t in threats:
                if not isinstance(t, Threat):
                    raise MapError(f"{self.name}: {key} must be Threat values, got {t!r}")
            object.__setattr__(self, key, threats)
        if self.elevation is not None:
            object.__setattr__(self, "elevation", check_elevation(self.elevation, harm.shape,
                                                                  f"{self.name}: elevation"))
            for t in self.threats:
                if t.line_of_sight:
                    eye_elevation(t, self.elevation)  # off the map without eye_elevation: refused here

    def with_threats(self, threats) -> ThreatMap:
        """This map with ``threats`` added to its threat sources (the harm grid stays the background)."""
        return ThreatMap(self.harm, self.obstacles, self.resolution, self.origin, self.name, dict(self.meta),
                         self.threats + tuple(threats), self.merged_threats, self.elevation)

    def with_elevation(self, elevation) -> ThreatMap:
        """This map with the ground ``elevation`` (metres, ``(H, W)``; ``None`` removes it)."""
        return ThreatMap(self.harm, self.obstacles, self.resolution, self.origin, self.name, dict(self.meta),
                         self.threats, self.merged_threats, elevation)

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


def as_threat_map(harm, obstacles=None) -> ThreatMap:
    """Return ``harm`` as a :class:`ThreatMap` (arrays and nested lists are validated)."""
    if isinstance(harm, ThreatMap):
        if obstacles is None:
            return harm
        return ThreatMap(harm.harm, obstacles, harm.resolution, harm.origin, harm.name, threats=harm.threats,
                         merged_threats=harm.merged_threats, elevation=harm.elevation)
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

    Over a map with an ``elevation`` (docs/model.md section 6.2, :mod:`sraf.model.terrain`) the
    eye is ``height`` metres (default 2) above the ground of its cell, or at the absolute
    ``eye_elevation`` (required for a threat off the map); give at most one of the two.
    Without an elevation both are unused.
    """

    position: tuple[float, float]
    range: float
    profile: str = "linear"
    p_exist: float = 1.0
    p_harm: float = 1.0
    line_of_sight: bool = False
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
        if not (np.isfinite(self.range) and self.range > 0):
            raise MapError(f"threat range must be a positive number, got {self.range}")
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

    def harm_at(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Harm this threat alone causes at the given cell centres."""
        d = np.hypot(rows - self.position[0], cols - self.position[1]) / self.range
        f = THREAT_PROFILES[self.profile](d)
        return np.where(d <= 1.0, self.p_exist * self.p_harm * f, 0.0)

    def to_dict(self) -> dict:
        """Plain data: ``position, range, profile, p_exist, p_harm, line_of_sight`` (the scenario's keys), and
        ``height`` / ``eye_elevation`` when given."""
        out = {"position": list(self.position), "range": self.range, "profile": self.profile,
               "p_exist": self.p_exist, "p_harm": self.p_harm, "line_of_sight": self.line_of_sight}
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
