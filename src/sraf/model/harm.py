"""What each robot survives: the background grid, threat sources with line of sight, shielding, vulnerability.

docs/model.md section 5.1.  Robot ``i`` standing on cell ``x`` of a pose survives

    (1 - min(1, v_i bg(x))) * prod_t (1 - min(1, v_i h_t(x) (1 - sigma)^m_it))

where ``bg`` is the map's harm grid (the background), ``h_t`` the harm of threat
source ``t`` (0 where a line-of-sight threat does not see ``x``, :mod:`.sight`),
``v_i`` the robot's vulnerability and ``m_it`` the number of teammates whose
cells lie on the segment from ``t`` to ``x`` (only line-of-sight threats are
shielded).  :class:`Harm` holds the map and the team's settings and gives the
move models (:mod:`.moves`) what they read:

- without shielding every robot has its own field over cells,
  :meth:`Harm.fields` (one per distinct vulnerability: with no sources and every
  ``v_i = 1`` it is exactly ``ThreatMap.log_survivability()``, the paper's map);
- with shielding a robot's survivability depends on the whole pose:
  :meth:`Harm.layer_log_tsc` (every pose of a layer, compiled) and
  :meth:`Harm.pose_log_survival` (the poses of a path, the same code).

:func:`pose_exposure` tells, for one pose, each robot's harm per threat and who
shields whom (for pictures and viewers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .criteria import team_criterion
from .maps import ThreatMap, as_threat_map
from .sight import blocks, threat_box, visibility
from .terrain import TARGET_HEIGHT, box_visibility, check_target_height

__all__ = ["Harm", "PoseExposure", "pose_exposure", "harm_of_plan", "ln_s"]


def ln_s(harm: float) -> float:
    """``ln(1 - harm)`` of one probability: ``0.0`` (not ``-0.0``) at 0, ``-inf`` (not an error) at or above 1."""
    # math.log1p, not np.log1p: the two can differ in the last bit, and a path's value must not
    # depend on how many cells were read at once
    return 0.0 if harm == 0.0 else math.log1p(-harm) if harm < 1.0 else -math.inf


def _log1m_capped(x: np.ndarray) -> np.ndarray:
    """``ln(1 - min(1, x))`` elementwise, ``-inf`` where ``x >= 1``."""
    with np.errstate(divide="ignore"):
        return np.log1p(-np.minimum(x, 1.0)) + 0.0  # + 0.0: no -0.0 where x is 0


@dataclass(frozen=True, eq=False)
class Harm:
    """A map's harm as a team meets it: background, threat sources, shielding ``sigma``, vulnerabilities.

    Build it with :meth:`of`.  ``vulnerability`` is ``None`` (every robot 1) or one
    value per robot.  ``target_height`` (metres) is where a line-of-sight threat looks at a
    robot above its cell's ground, over a map with an elevation (docs/model.md section 6.2).
    """

    tmap: ThreatMap
    shielding: float = 0.0
    vulnerability: tuple[float, ...] | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)
    target_height: float = TARGET_HEIGHT

    @classmethod
    def of(cls, tmap, settings=None, *, shielding=None, vulnerability=None, target_height=None) -> Harm:
        """The harm of ``tmap`` (a ThreatMap, a Harm or a grid) under ``settings`` (a PlanSettings) or the keywords.

        A :class:`Harm` given without settings or keywords is returned as it is.
        """
        if isinstance(tmap, Harm):
            if settings is None and shielding is None and vulnerability is None and target_height is None:
                return tmap
            target_height = tmap.target_height if target_height is None and settings is None else target_height
            tmap = tmap.tmap
        if settings is not None:
            shielding = getattr(settings, "shielding", 0.0) if shielding is None else shielding
            vulnerability = getattr(settings, "vulnerability", None) if vulnerability is None else vulnerability
            target_height = (getattr(settings, "target_height", TARGET_HEIGHT) if target_height is None
                             else target_height)
        v = None if vulnerability is None else tuple(float(x) for x in vulnerability)
        th = TARGET_HEIGHT if target_height is None else check_target_height(target_height)
        return cls(as_threat_map(tmap), float(shielding or 0.0), v, target_height=th)

    def components(self) -> tuple[Harm, ...]:
        """The independent parts of the harm: the background alone, then each threat source alone.

        Each robot's ``ln s`` (at a pose, or swept along a move) is the sum of its parts' (the
        background and every threat harm independently), so Monte Carlo can draw one event per
        part.  Without sources this is ``(self,)``.
        """
        if not self.threats:
            return (self,)
        m = self.tmap
        background = m.replace(meta={}, threats=(), merged_threats=())
        zero = np.zeros(m.shape)
        return (Harm(background, self.shielding, self.vulnerability, target_height=self.target_height),) + tuple(
            Harm(m.replace(harm=zero, meta={}, threats=(t,), merged_threats=()), self.shielding,
                 self.vulnerability, target_height=self.target_height) for t in self.threats)

    # ------------------------------------------------------------------------- what differs from the paper's map
    @property
    def threats(self) -> tuple:
        return self.tmap.threats

    @property
    def uniform(self) -> bool:
        """True when every robot reads the map's own ``ln s`` (no sources, every vulnerability 1): the paper's model."""
        return not self.threats and (self.vulnerability is None or all(v == 1.0 for v in self.vulnerability))

    @property
    def shielded(self) -> bool:
        """True when harm depends on the whole pose: shielding above 0 and some line-of-sight threat."""
        return self.shielding > 0.0 and any(t.line_of_sight for t in self.threats)

    def vulnerabilities(self, robots: int) -> np.ndarray:
        """Each robot's vulnerability, ``(robots,)``."""
        if self.vulnerability is None:
            return np.ones(robots)
        if len(self.vulnerability) != robots:
            raise ValueError(f"vulnerability has {len(self.vulnerability)} values for {robots} robots")
        return np.array(self.vulnerability, dtype=np.float64)

    def robot_fields(self, robots: int) -> tuple[int, ...]:
        """Which field of :meth:`fields` each robot reads (robots of equal vulnerability share one)."""
        v = self.vulnerabilities(robots).tolist()
        order = list(dict.fromkeys(v))
        return tuple(order.index(x) for x in v)

    # ------------------------------------------------------------------------- per-threat fields
    def _threat_harm(self, t: int):
        """``(box, h)``: threat ``t``'s harm over its box, 0 where it does not see the cell."""
        key = ("threat", t)
        if key not in self._cache:
            th = self.threats[t]
            if th.line_of_sight and self.tmap.elevation is not None:  # over the terrain (section 6.2)
                box, seen = box_visibility(th, self.tmap.obstacles, self.tmap.elevation, self.target_height,
                                           self.tmap.shape)
            elif th.line_of_sight:
                box, seen = visibility(th, self.tmap.obstacles, self.tmap.shape)
            else:
                box, seen = threat_box(th, self.tmap.shape), None
            r0, r1, c0, c1 = box
            rows, cols = np.mgrid[r0:r1, c0:c1].astype(np.float64)
            h = th.harm_at(rows, cols)
            if seen is not None:
                h = np.where(seen, h, 0.0)
            self._cache[key] = (box, h)
        return self._cache[key]

    def fields(self, robots: int, *, shieldable: bool = True) -> np.ndarray:
        """``ln s`` over cells, one field per distinct vulnerability, ``(F, H, W)`` (see :meth:`robot_fields`).

        With ``shieldable=False`` the line-of-sight threats are left out (what a pose's
        shields cannot change, for :meth:`layer_log_tsc`).
        """
        if self.uniform:
            return self.tmap.log_survivability()[None]
        v = list(dict.fromkeys(self.vulnerabilities(robots).tolist()))
        out = np.empty((len(v),) + self.tmap.shape)
        for f, vf in enumerate(v):
            acc = _log1m_capped(vf * self.tmap.harm) if vf != 1.0 else self.tmap.log_survivability()
            for t, th in enumerate(self.threats):
                if th.line_of_sight and not shieldable:
                    continue
                (r0, r1, c0, c1), h = self._threat_harm(t)
                acc[r0:r1, c0:c1] += _log1m_capped(vf * h)
            out[f] = acc
        return out

    def cell_log_survival(self, robot, rows, cols) -> np.ndarray:
        """Robot ``robot``'s ``ln s`` of the given cells without shielding (arrays broadcast together)."""
        robot, rows, cols = np.broadcast_arrays(np.asarray(robot), np.asarray(rows), np.asarray(cols))
        bg = self.tmap.harm[rows, cols]
        v = (np.ones(robot.shape) if self.vulnerability is None
             else np.array(self.vulnerability, dtype=np.float64)[robot.astype(np.int64)])
        out = np.array([ln_s(min(1.0, x)) for x in (v * bg).ravel().tolist()]).reshape(bg.shape)
        for t in range(len(self.threats)):
            (r0, r1, c0, c1), h = self._threat_harm(t)
            inside = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
            ht = np.zeros(bg.shape)
            ht[inside] = h[rows[inside] - r0, cols[inside] - c0]
            out += np.array([ln_s(min(1.0, x)) for x in (v * ht).ravel().tolist()]).reshape(bg.shape)
        return out

    # ------------------------------------------------------------------------- shielding: per pose
    def _sources(self, robots: int):
        """The compiled kernels' view of the line-of-sight threats: per cell, its threats and their seen harm."""
        key = ("sources", robots)
        if key not in self._cache:
            h, w = self.tmap.shape
            los = [t for t, th in enumerate(self.threats) if th.line_of_sight]
            cell_ids, tids, vals = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0)]
            for t in los:
                (r0, r1, c0, c1), ht = self._threat_harm(t)
                rr, cc = np.nonzero(ht > 0.0)
                cell_ids.append((rr + r0) * w + (cc + c0))
                tids.append(np.full(len(rr), t, np.int64))
                vals.append(ht[rr, cc])
            ids = np.concatenate(cell_ids)
            order = np.argsort(ids, kind="stable")
            ptr = np.zeros(h * w + 1, np.int64)
            np.cumsum(np.bincount(ids, minlength=h * w), out=ptr[1:])
            pos = np.array([th.position for th in self.threats], dtype=np.float64).reshape(-1, 2)
            self._cache[key] = (self.fields(robots, shieldable=False), np.array(self.robot_fields(robots), np.int64),
                                ptr, np.concatenate(tids)[order], np.concatenate(vals)[order], pos,
                                self.vulnerabilities(robots))
        return self._cache[key]

    def layer_log_tsc(self, offsets: np.ndarray, valid: np.ndarray, team: str) -> np.ndarray:
        """``ln TSC`` of every anchor of one layer (``offsets`` ``(k, 2)``), with shielding; 0 where not ``valid``."""
        fixed, rf, ptr, tid, val, pos, v = self._sources(len(offsets))
        out = np.zeros(valid.shape)
        _layer_logs(np.ascontiguousarray(offsets, dtype=np.int64), valid, fixed, rf, ptr, tid, val, pos, v,
                    self.shielding, team_criterion(team).weakest, out)
        return out

    def pose_log_survival(self, cells) -> np.ndarray:
        """Each robot's ``ln`` survivability at each pose of ``cells`` ``(n, k, 2)``, shielding counted: ``(n, k)``."""
        cells = np.ascontiguousarray(cells, dtype=np.int64)
        n, k = cells.shape[:2]
        fixed, rf, ptr, tid, val, pos, v = self._sources(k)
        out = np.zeros((n, k))
        _cells_logs(cells, fixed, rf, ptr, tid, val, pos, v, self.shielding, out)
        return out


def harm_of_plan(result_or_cells, tmap, *, shielding=None, vulnerability=None, target_height=None) -> Harm:
    """The :class:`Harm` an evaluator reads for a plan: ``tmap`` with the plan's own settings unless given.

    A :class:`~sraf.search.planner.PlanResult` brings its shielding, vulnerability and (when
    ``tmap`` has none) its threat sources; bare cells get the keywords or the paper's model.
    """
    settings = getattr(result_or_cells, "settings", None)  # a PlanResult's PlanSettings, or none for bare cells
    kept = getattr(result_or_cells, "harm", None)
    if (kept is not None and shielding is None and vulnerability is None and target_height is None
            and any(tmap is m for m in _maps_of(getattr(result_or_cells, "threat_map", None)))):
        return kept  # the plan's own harm of that map, with the visibilities it computed
    if isinstance(tmap, Harm):
        hm = tmap
        tmap = hm.tmap
        shielding = hm.shielding if shielding is None else shielding
        vulnerability = hm.vulnerability if vulnerability is None else vulnerability
        target_height = hm.target_height if target_height is None else target_height
    tmap = as_threat_map(tmap)
    # the threats this map already holds in its grid are not added again
    threats = tuple(t for t in getattr(result_or_cells, "threats", ()) if t not in tmap.merged_threats)
    if threats and not tmap.threats:
        tmap = tmap.with_threats(threats)
    if shielding is None:
        shielding = getattr(settings, "shielding", 0.0)
    if vulnerability is None:
        vulnerability = getattr(settings, "vulnerability", None)
    if target_height is None:
        target_height = getattr(settings, "target_height", None)
    return Harm.of(tmap, shielding=shielding, vulnerability=vulnerability, target_height=target_height)


def _maps_of(planned) -> tuple:
    """The map a plan was made on, as itself and (a stack) its first map: what its kept harm describes."""
    if planned is None:
        return ()
    first = getattr(planned, "first", None)
    return (planned,) if first is None else (planned, first)


@njit(cache=True, nogil=True, error_model="numpy")
def _robot_log(i, rows, cols, fixed, rf, ptr, tid, val, pos, v, sigma, w):
    """Robot ``i``'s ``ln s`` at a pose (its robots on ``rows, cols``), its shields counted."""
    ri, ci = rows[i], cols[i]
    s = fixed[rf[i], ri, ci]
    cell = ri * w + ci
    for e in range(ptr[cell], ptr[cell + 1]):
        t = tid[e]
        pr, pc = pos[t, 0], pos[t, 1]
        x = v[i] * val[e]
        for j in range(rows.shape[0]):
            if j != i and blocks(pr, pc, float(ri), float(ci), rows[j], cols[j]):
                x *= 1.0 - sigma
        if x >= 1.0:
            return -np.inf
        if x > 0.0:
            s += math.log1p(-x)
    return s


@njit(cache=True, nogil=True, error_model="numpy")
def _layer_logs(offsets, valid, fixed, rf, ptr, tid, val, pos, v, sigma, use_min, out):
    h, w = valid.shape
    k = offsets.shape[0]
    rows = np.empty(k, np.int64)
    cols = np.empty(k, np.int64)
    for r in range(h):
        for c in range(w):
            if not valid[r, c]:
                continue
            for i in range(k):
                rows[i] = r + offsets[i, 0]
                cols[i] = c + offsets[i, 1]
            acc = 0.0
            for i in range(k):
                x = _robot_log(i, rows, cols, fixed, rf, ptr, tid, val, pos, v, sigma, w)
                acc = min(acc, x) if use_min else acc + x
            out[r, c] = acc


@njit(cache=True, nogil=True, error_model="numpy")
def _cells_logs(cells, fixed, rf, ptr, tid, val, pos, v, sigma, out):
    w = fixed.shape[2]
    for n in range(cells.shape[0]):
        rows = cells[n, :, 0].copy()
        cols = cells[n, :, 1].copy()
        for i in range(cells.shape[1]):
            out[n, i] = _robot_log(i, rows, cols, fixed, rf, ptr, tid, val, pos, v, sigma, w)


@dataclass(frozen=True)
class PoseExposure:
    """One pose's harm, robot by robot and threat by threat (what a picture of a step draws).

    Attributes
    ----------
    cells : ndarray (k, 2)
        Each robot's cell.
    background : ndarray (k,)
        Each robot's harm from the background grid (vulnerability applied, capped at 1).
    threat_harm : ndarray (k, T)
        Each robot's harm from each threat source: 0 out of range or out of sight,
        vulnerability and shields applied, capped at 1.
    in_sight : ndarray of bool (k, T)
        The threat reaches the robot: harm above 0 at its cell and, for a line-of-sight
        threat, seen past the obstacles (shields aside).
    shields : tuple of (threat, robot, shielding robot)
        Every shield counted (only with shielding above 0 and only line-of-sight threats).
    log_survival : ndarray (k,)
        Each robot's ``ln`` survivability at the pose.
    """

    cells: np.ndarray
    background: np.ndarray
    threat_harm: np.ndarray
    in_sight: np.ndarray
    shields: tuple[tuple[int, int, int], ...]
    log_survival: np.ndarray


def pose_exposure(harm: Harm | ThreatMap, cells, *, shielding: float | None = None,
                  vulnerability=None, target_height=None) -> PoseExposure:
    """Each robot's harm per threat at one pose, and which robot shields which from which threat.

    ``cells`` is ``(k, 2)``: each robot's cell (a row of ``PlanResult.cells``).

    Examples
    --------
    >>> from sraf.model.maps import Threat, ThreatMap
    >>> m = ThreatMap([[0.0] * 3] * 4, threats=(Threat((-2, 1), 9, "step", 1, 0.5, line_of_sight=True),))
    >>> e = pose_exposure(m, [(0, 1), (1, 1), (2, 1)], shielding=1.0)
    >>> e.threat_harm[:, 0].tolist(), e.shields
    ([0.5, 0.0, 0.0], ((0, 1, 0), (0, 2, 0), (0, 2, 1)))
    """
    hm = Harm.of(harm, shielding=shielding, vulnerability=vulnerability, target_height=target_height)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    k = len(cells)
    v = hm.vulnerabilities(k)
    bg = np.minimum(1.0, v * hm.tmap.harm[cells[:, 0], cells[:, 1]])
    n = len(hm.threats)
    th = np.zeros((k, n))
    seen = np.zeros((k, n), dtype=bool)
    shields = []
    for t, threat in enumerate(hm.threats):  # one pose: k robots x T threats, for a picture
        (r0, r1, c0, c1), h = hm._threat_harm(t)
        pr, pc = threat.position
        for i, (r, c) in enumerate(cells.tolist()):
            if not (r0 <= r < r1 and c0 <= c < c1) or h[r - r0, c - c0] <= 0.0:
                continue
            seen[i, t] = True
            x = v[i] * h[r - r0, c - c0]
            if threat.line_of_sight and hm.shielding > 0.0:
                for j, (rj, cj) in enumerate(cells.tolist()):
                    if j != i and blocks(pr, pc, float(r), float(c), rj, cj):
                        shields.append((t, i, j))
                        x *= 1.0 - hm.shielding
            th[i, t] = min(1.0, x)
    log_s = hm.pose_log_survival(cells[None])[0] if hm.shielded else hm.cell_log_survival(np.arange(k), cells[:, 0],
                                                                                          cells[:, 1])
    return PoseExposure(cells, bg, th, seen, tuple(shields), log_s)
