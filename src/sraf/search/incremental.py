"""Replanning from the goal backwards, repaired where the map changed (docs/model.md section 6.4).

A :class:`BackwardSearch` keeps, for the continuous model with path criterion ``pts`` (whose
value adds up move by move, with either team criterion: ``tspr`` sums the robots' ``-ln S``
of a move, ``tsvi`` takes the weakest robot's, and ``pts`` adds those up), a search from the
goal towards the start: each pose's cost-to-go ``g`` (``-ln`` survival from it to the goal),
its travel-to-go ``t`` among exactly equal costs, and its best move ``via``.  A plan from a
pose is then a lookup and a walk along ``via``; a pose the search has not settled yet
continues it (it stops once the queue's least label exceeds the start's: D* Lite's rule,
without a heuristic).

When the map's harm changes, the ``ln S`` fields change in a window around the changed cells;
the moves from the anchors that read them are re-weighted (old and new weights, exactly as the
forward search computes them), and :func:`sraf.search._dstarkernel.repair` resets the poses
whose best move got worse and every pose whose best path runs through one (Ramalingam & Reps),
labels them from their neighbours and offers the moves that got cheaper to their poses; the
search then continues to the start.  Where the poses to reset exceed :attr:`BackwardSearch.limit`
the search starts afresh.

Exactness: the weights are the forward search's floats; ``g`` is the least float path sum
computed from the goal, the unique fixed point a fresh backward search reaches too (the tests
compare the arrays bit for bit).  The path's value is re-evaluated by the one path evaluator.
Ties: among paths of exactly equal ``g`` the least travel wins; the forward search ties paths
within :mod:`sraf.search.tierule`'s slack (64 ulps), so where two paths differ by less than
that the forward search may return the one of less travel, the backward one the cheaper:
objectives then differ by at most the slack (about ``1.4e-14`` of a value below 1).
"""

from __future__ import annotations

import numpy as np

from ..model.geometry import segment_stencil
from ..model.harm import Harm
from ..model.lattice import Lattice
from ..model.moves import _channels, _gather_table, _stencil_weights
from ..settings import PlanSettings
from . import _dstarkernel as K
from ._stencilkernel import _stencil_offsets
from .pareto import needs_pareto
from .planner import evaluate_poses

__all__ = ["BackwardSearch", "supported", "LIMIT", "POPS_PER_CALL"]

#: the compiled search returns to Python after this many pops (tens of milliseconds), so that Ctrl-C stops it
POPS_PER_CALL = 1 << 17

#: the repair resets at most this share of the poses, beyond it a fresh backward search is made.  Measured
#: (150 x 150, wedge 5 at 45 deg, a disk of harm raised 1/3 of the way from the goal, start near the bottom):
#: 15% of the poses reset, repair 0.18 s against a fresh backward search's 1.08 s; 31%: 0.69 s against 0.65 s.
LIMIT = 0.25


def supported(settings: PlanSettings, pipe) -> bool:
    """The backward search covers these settings: continuous model, ``pts``, an additive team criterion (``tspr``,
    ``tsvi``; not ``k_of_n`` or ``per_threat``, searched over Pareto sets), no time-expanded search."""
    return (settings.model == "continuous" and not pipe.path.bottleneck and pipe.team.decomposes
            and not settings.timed and not needs_pareto(settings))


class BackwardSearch:
    """Cost-to-go over the pose lattice from the goal, kept and repaired across plans (see the module docstring)."""

    def __init__(self, lat: Lattice, settings: PlanSettings, goal_mask: np.ndarray, limit: float = LIMIT):
        self.lat, self.settings, self.goal_mask = lat, settings, goal_mask
        self.limit = max(1, int(limit * lat.n_poses))
        self.rin_start, self.rin = K.reverse_moves(lat)
        h, w = lat.shape
        self.hw = h * w
        self.counts = {"fresh": 0, "repaired": 0, "lookups": 0, "popped": 0, "reset": 0}
        self.lns = None  # the padded ln s fields the labels are of
        self.base = None
        self.g = self.t = self.via = self.mark = self.hg = self.ht = self.hv = None

    # ------------------------------------------------------------------------ set-up
    def _fields(self, harm: Harm):
        lat = self.lat
        lns, disp, terms = _channels(lat, harm)
        return lns, disp, terms

    def _statics(self, sw):
        lat = self.lat
        reads, target, swept, sweep_start = _stencil_offsets(sw.terms, sw.base.shape, lat.tables, lat.pad,
                                                             lat.valid_padded.shape)
        vh, vw = lat.valid_padded.shape[1:]
        msrc = lat.tables[0]
        self.srcoff = (msrc * vh * vw + lat.pad * vw + lat.pad).astype(np.int64)
        self.reads, self.target, self.swept, self.sweep_start = reads, target, swept, sweep_start
        self.use_min = bool(sw.use_min)
        self.round32 = sw.dtype == np.float32
        self.has_cost = sw.move_cost is not None
        self.move_cost = sw.move_cost if self.has_cost else np.zeros(0)
        self.vw = vw

    def _common(self):
        lat = self.lat
        return (self.base.ravel(), lat.valid_padded.ravel(), lat.free_padded.ravel(), self.reads, self.target,
                self.swept, self.sweep_start, self.srcoff, self.use_min, self.round32, self.has_cost, self.move_cost,
                lat.has_obstacles, self.vw)

    def fresh(self, harm: Harm) -> None:
        """A new backward search on ``harm`` (labels at the goal only; :meth:`settle` continues it)."""
        lat = self.lat
        sw = _stencil_weights(lat, harm, self.settings.team)
        self.base = sw.base
        self.lns, self.disp, _ = self._fields(harm)
        self._statics(sw)
        n = lat.n_poses
        self.g = np.full(n, np.inf)
        self.t = np.full(n, np.inf)
        self.via = np.full(n, -1, dtype=np.int16 if len(lat.moves) < 2**15 else np.int32)
        self.mark = np.zeros(n, np.uint8)
        goals = np.flatnonzero(self.goal_mask)
        self.g[goals] = 0.0
        self.t[goals] = 0.0
        cap = max(1024, 2 * len(goals))
        self.hg, self.ht, self.hv = np.zeros(cap), np.zeros(cap), np.zeros(cap, np.int64)
        self.hn = np.zeros(2, np.int64)
        self.hg[:len(goals)] = 0.0
        self.ht[:len(goals)] = 0.0
        self.hv[:len(goals)] = goals  # equal keys: a heap already
        self.hn[0] = len(goals)
        self.counts["fresh"] += 1

    def _grow(self, need: int) -> None:
        cap = self.hg.shape[0]
        if need <= cap:
            return
        cap = max(need, 2 * cap)
        n = int(self.hn[0])
        for name in ("hg", "ht", "hv"):
            old = getattr(self, name)
            new = np.empty(cap, old.dtype)
            new[:n] = old[:n]
            setattr(self, name, new)

    def settle(self, node: int) -> None:
        """Continue the search until ``node``'s label is exact (``-1``: until the queue is empty)."""
        lat = self.lat
        h, w = lat.shape
        dst, dr, dc = lat.move_arrays()
        before = int(self.hn[1])
        while code := K.run(*self._common(), lat.tables[0], dr, dc, lat.travel, self.rin_start, self.rin, h, w, self.g,
                            self.t, self.via, self.hg, self.ht, self.hv, self.hn, node, POPS_PER_CALL):
            if code == 1:
                self._grow(2 * self.hg.shape[0])
        self.counts["popped"] += int(self.hn[1]) - before

    # ------------------------------------------------------------------------ the map changes
    def update(self, harm: Harm) -> str:
        """Bring the labels to ``harm``: ``"same"``, ``"repaired"`` or ``"fresh"``."""
        if self.base is None:
            self.fresh(harm)
            return "fresh"
        lns, _, _ = self._fields(harm)
        diff = lns != self.lns
        if not diff.any():
            return "same"
        lat = self.lat
        p = lat.pad
        ys, xs = np.nonzero(diff.any(axis=0))
        # base[R, C] reads lns (padded by 2p) at (R + p + r, C + p + c) for its stencils' cells (r, c)
        cells = [(r, c) for v in self.disp for r, c, _ in segment_stencil((0, 0), v)] or [(0, 0)]
        rr = [r for r, _ in cells]
        cc = [c for _, c in cells]
        hp, wp = self.base.shape[1:]
        R0, R1 = max(0, ys.min() - p - max(rr)), min(hp, ys.max() - p - min(rr) + 1)
        C0, C1 = max(0, xs.min() - p - max(cc)), min(wp, xs.max() - p - min(cc) + 1)
        if R0 >= R1 or C0 >= C1:
            self.lns = lns
            return "same"
        window = self._base_window(lns, R0, R1, C0, C1)
        changed = window != self.base[:, R0:R1, C0:C1]
        if not changed.any():
            self.lns = lns
            return "same"
        cr, ccs = np.nonzero(changed.any(axis=0))
        terms = _gather_terms(lat)
        h, w = lat.shape
        # anchor r reads base row r + p + terms[k, i, 1]
        a0 = max(0, R0 + cr.min() - p - int(terms[:, :, 1].max()))
        a1 = min(h, R0 + cr.max() - p - int(terms[:, :, 1].min()) + 1)
        b0 = max(0, C0 + ccs.min() - p - int(terms[:, :, 2].max()))
        b1 = min(w, C0 + ccs.max() - p - int(terms[:, :, 2].min()) + 1)
        P = lat.moves_per_layer
        w0 = K.box_weights(*self._common(), lat.layer_start, a0, a1, b0, b1, P)
        self.base[:, R0:R1, C0:C1] = window
        self.lns = lns
        w1 = K.box_weights(*self._common(), lat.layer_start, a0, a1, b0, b1, P)
        self._grow(int(self.hn[0]) + self.limit + w0.size + 16)
        dst, dr, dc = lat.move_arrays()
        m = K.repair(w0, w1, a0, b0, *self._common(), lat.layer_start, lat.tables[0], dst, dr, dc, lat.travel,
                     self.rin_start, self.rin, h, w, self.g, self.t, self.via, self.mark, self.hg, self.ht, self.hv,
                     self.hn, self.limit)
        if m < 0:
            self.fresh(harm)
            return "fresh"
        self.counts["repaired"] += 1
        self.counts["reset"] += int(m)
        return "repaired"

    def _base_window(self, lns, R0, R1, C0, C1) -> np.ndarray:
        """``base[:, R0:R1, C0:C1]`` of ``lns`` (the same floats as :func:`_stencil_weights`' whole fields)."""
        p = self.lat.pad
        n_fields = len(lns)
        out = np.zeros((len(self.disp) * n_fields, R1 - R0, C1 - C0))
        for d, v in enumerate(self.disp):
            for f in range(n_fields):
                acc = out[d * n_fields + f]
                for r, c, coef in segment_stencil((0, 0), v):
                    acc += coef * lns[f, R0 + p + r:R1 + p + r, C0 + p + c:C1 + p + c]
        return out

    # ------------------------------------------------------------------------ a plan
    def path(self, harm: Harm, start_node: int) -> list[tuple[int, int, int]] | None:
        """The internal poses of an optimal path from ``start_node`` on ``harm`` (``None``: no path)."""
        self.update(harm)
        self.settle(int(start_node))
        self.counts["lookups"] += 1
        if not np.isfinite(self.g[start_node]):
            return None
        lat = self.lat
        h, w = lat.shape
        dst, dr, dc = lat.move_arrays()
        nodes = K.trace(self.via, self.g, int(start_node), dst, dr, dc, h, w)
        l, rem = np.divmod(nodes, self.hw)
        r, c = np.divmod(rem, w)
        return list(zip(l.tolist(), r.tolist(), c.tolist()))

    def plan(self, harm: Harm, pose: tuple[int, int, int]):
        """``(poses, shapes, log objective)`` of an optimal plan from the internal pose ``(l, r, c)`` (``None``: no path).

        The poses are as :class:`~sraf.results.PlanResult`'s, the value re-evaluated by the one path evaluator.
        """
        lat, s = self.lat, self.settings
        l, r, c = pose
        internal = self.path(harm, l * self.hw + r * lat.shape[1] + c)
        if internal is None:
            return None
        ev = evaluate_poses(lat, harm, internal, team=s.team, path=s.path, model=s.model)
        poses = tuple((lat.rotation[a], b, d) for a, b, d in internal)
        return poses, tuple(lat.shape_of[a] for a, _, _ in internal), float(ev["log_objective"])

    @property
    def nbytes(self) -> int:
        """Bytes the kept search holds: labels, moves, marks, queue, the ``ln S`` fields and ``ln s``."""
        arrays = [self.g, self.t, self.via, self.mark, self.hg, self.ht, self.hv, self.base, self.lns]
        return int(sum(a.nbytes for a in arrays if a is not None))


def _gather_terms(lat: Lattice) -> np.ndarray:
    """Each move's robots' ``(displacement, start row, start column)`` (the offsets the fields are read at)."""
    return _gather_table(lat.moves)[1]
