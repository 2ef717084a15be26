"""Independent reference for docs/model.md section 6.3: ``k_of_n`` and ``existence="per_threat"``.

Written from docs/model.md alone.  The lattice (poses, legal moves, ends) is ``tests/reference.py``'s and
a robot's ``ln`` survivability at a pose or along a move is ``tests/reference_sight.py``'s (section 5.1:
background, threat sources, line of sight, shielding, vulnerability).  Here: every simple path from a
start pose to a goal pose is enumerated (survival never rises along a path, so simple paths suffice),
and each is scored in exact rational arithmetic:

- per cell: robot ``i`` survives with ``s_i = exp(sum of its logs)``; the objective is
  ``P(at least k of n) = sum over sets A with |A| >= k of prod_{i in A} s_i prod_{i not in A} (1 - s_i)``;
- per threat: each threat ``t`` with ``p = p_exist`` exists once; given the set ``E`` that exists,
  robot ``i`` survives with ``bg_i * prod_{t in E} S_{t,i}`` (``S_{t,i}``: its survival of ``t``'s harm
  ``p_harm * profile * ...`` at every exposure) independently of the others, and the objective is
  ``sum_E prod_{t in E} p_t prod_{t not in E} (1 - p_t) * P(at least k of n | E)``.

Each survival is the float ``exp(ln)`` read as an exact ``Fraction``; sums and products are exact, and
the log of the final fraction is taken from its numerator and denominator.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

import reference as R
import reference_sight as RS

NEG_INF = float("-inf")


@dataclass(frozen=True)
class _Sure:
    """A threat as it harms once it exists (its p_exist taken out)."""

    position: tuple
    range: float
    profile: str
    p_harm: float
    line_of_sight: bool
    p_exist: float = 1.0


def _given(t) -> _Sure:
    return _Sure(tuple(t.position), t.range, t.profile, t.p_harm, t.line_of_sight)


def flog(x: Fraction) -> float:
    """``ln`` of an exact non-negative fraction (``-inf`` at 0)."""
    if x <= 0:
        return NEG_INF
    return math.log(x.numerator) - math.log(x.denominator)


def _surv(log: float) -> Fraction:
    return Fraction(0) if log == NEG_INF else Fraction(math.exp(log))


def at_least(s: list, k: int) -> Fraction:
    """P(at least k of independent events of probabilities ``s``), exactly (by enumeration)."""
    n = len(s)
    tot = Fraction(0)
    for alive in itertools.product((0, 1), repeat=n):
        if sum(alive) < k:
            continue
        p = Fraction(1)
        for a, x in zip(alive, s):
            p *= x if a else 1 - x
        tot += p
    return tot


@dataclass
class Problem:
    """One tiny case: the reference lattice and each move's per-robot logs, per harm part."""

    lat: object
    starts: list
    goals: set
    parts: int  # 1 per cell; 1 + threats per threat
    start_logs: dict  # pose -> (parts, robots) logs (discrete: the start pose counts)
    move_logs: dict  # (pose, pose) -> (parts, robots)
    p: list  # p_exist of each threat part
    k: int
    n: int
    existence: str
    shapes: int = 1


def problem(bg, obstacles, threats, offsets, *, start, goal, k, existence, model, rotation_step, connectivity,
            sigma=0.0, v=None) -> Problem:
    bg = np.asarray(bg, dtype=float)
    lat = R.lattice_for(np.zeros_like(bg), obstacles, offsets, model=model, rotation_step=rotation_step,
                        connectivity=connectivity)
    n = len(offsets)
    if existence == "per_cell":
        groups = [(bg, list(threats))]
        p = []
    else:
        groups = [(bg, [])] + [(np.zeros_like(bg), [_given(t)]) for t in threats]
        p = [t.p_exist for t in threats]
    caches = [{} for _ in groups]

    def logs(src, dst):
        return tuple(RS.move_logs(b, obstacles, th, lat.cells(src) if src else lat.cells(dst), lat.cells(dst),
                                  model=model, sigma=sigma, v=v, cache=cache)
                     for (b, th), cache in zip(groups, caches))

    def pose_logs(pose):
        return tuple(tuple(RS.robot_log(b, obstacles, th, lat.cells(pose), i, sigma, v) for i in range(n))
                     for b, th in groups)

    move_logs = {}
    for a in lat.poses:
        for mv in lat.moves[a]:
            move_logs[(a, mv.target)] = logs(a, mv.target)
    starts = lat.start_poses(start)
    start_logs = {s: (pose_logs(s) if model == "discrete" else tuple((0.0,) * n for _ in groups)) for s in starts}
    return Problem(lat, starts, set(lat.goal_poses(goal)), len(groups), start_logs, move_logs, p, k, n, existence)


def robot_part_logs(pb: Problem, poses) -> list:
    """``[part][robot]`` log sums along ``poses`` (each move checked legal on the reference lattice)."""
    poses = [tuple(int(x) for x in q) for q in poses]
    acc = [list(x) for x in pb.start_logs[poses[0]]]
    for a, b in zip(poses[:-1], poses[1:]):
        step = pb.move_logs[(a, b)]  # KeyError: an illegal move
        for part in range(pb.parts):
            for i in range(pb.n):
                acc[part][i] = _add(acc[part][i], step[part][i])
    return acc


def _add(a, b):
    return NEG_INF if NEG_INF in (a, b) else a + b


def score_logs(pb: Problem, acc, k=None) -> float:
    """The exact log objective from ``[part][robot]`` log sums."""
    k = pb.k if k is None else k
    if pb.existence == "per_cell":
        return flog(at_least([_surv(x) for x in acc[0]], k))
    tot = Fraction(0)
    T = pb.parts - 1
    for exists in itertools.product((0, 1), repeat=T):
        w = Fraction(1)
        for e, pt in zip(exists, pb.p):
            w *= Fraction(pt) if e else 1 - Fraction(pt)
        if w == 0:
            continue
        s = []
        for i in range(pb.n):
            x = _surv(acc[0][i])
            for t, e in enumerate(exists):
                if e:
                    x *= _surv(acc[1 + t][i])
            s.append(x)
        tot += w * at_least(s, k)
    return flog(tot)


def score(pb: Problem, poses, k=None) -> float:
    """The exact log objective of one path (poses as ``(j, r, c)``)."""
    return score_logs(pb, robot_part_logs(pb, poses), k)


def simple_paths(pb: Problem, limit: int = 200_000):
    """Every simple path from a start pose to a goal pose (goal poses end a path); None past ``limit``."""
    out = []
    moves = {a: [mv.target for mv in pb.lat.moves[a]] for a in pb.lat.poses}

    def dfs(path, seen):
        if len(out) > limit:
            return
        u = path[-1]
        if u in pb.goals:
            out.append(list(path))
            return
        for v in moves[u]:
            if v not in seen:
                seen.add(v)
                path.append(v)
                dfs(path, seen)
                path.pop()
                seen.discard(v)

    for s in pb.starts:
        dfs([s], {s})
    return None if len(out) > limit else out


def optimum(pb: Problem, limit: int = 200_000, k=None):
    """``(best exact log objective, one best path)`` over every simple path; None if too many, (None, None) if none."""
    paths = simple_paths(pb, limit)
    if paths is None:
        return None
    best, arg = None, None
    for path in paths:
        x = score(pb, path, k)
        if best is None or x > best:
            best, arg = x, path
    return best, arg
