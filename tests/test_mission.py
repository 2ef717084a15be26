"""Missions (docs/model.md §6.4): sensing, the belief, replanning, execution and the truth's score.

- the sensing rule against an independent reference written from docs/model.md alone (exact
  rational segment / open-square test, tests/reference_sight.py's ``through_interior``);
- a hand-worked case: a threat behind a wall is not seen until the corner is turned;
- over 100+ random seeded missions (both models, tspr/tsvi, pts/pmm, rotation, a shape
  library, shielding, line of sight, priors, every policy): every plan equals a fresh
  ``sraf.plan`` on the belief rebuilt from what was sensed, from the pose the team was in;
  executed value <= omniscient value; the bookkeeping (poses, cells, one sensed entry per step);
- properties: prior = truth executes the omniscient plan and never replans; radius 0 and
  ``replan="never"`` executes the first plan; deterministic;
- bad input: one line each.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

import sraf
from reference_sight import through_interior
from sraf.errors import NoPathError, SettingsError
from sraf.missions import observed_cells
from sraf.model.maps import Threat, ThreatMap
from sraf.search.pipeline import Pipeline
from sraf.search.planner import evaluate_poses

# ----------------------------------------------------------------------------- the sensing rule


def reference_observed(robot_cells, radius, obstacles) -> set:
    """docs/model.md §6.4 from scratch: cells within ``radius`` of a robot (Euclidean between centres, exact)
    that it sees: no obstacle cell but the observed cell itself has the robot->cell segment in its interior."""
    h, w = obstacles.shape
    out = set()
    walls = [(r, c) for r in range(h) for c in range(w) if obstacles[r, c]]
    for a in robot_cells:
        for r in range(h):
            for c in range(w):
                d2 = (r - a[0]) ** 2 + (c - a[1]) ** 2
                if math.isinf(radius) or Fraction(d2) <= Fraction(radius) ** 2:
                    if not any(o != (r, c) and through_interior(a, (r, c), o) for o in walls):
                        out.add((r, c))
    return out


@pytest.mark.parametrize("seed", range(12))
def test_sensing_matches_independent_reference(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(5, 11, size=2)
    obstacles = rng.random((h, w)) < rng.choice([0.1, 0.25, 0.4])
    free = np.argwhere(~obstacles)
    robots = [tuple(map(int, free[k])) for k in rng.choice(len(free), size=min(3, len(free)), replace=False)]
    for radius in (0.0, 1.0, 1.5, 2.0, 3.0, 5.0, math.inf):
        got = observed_cells(np.array(robots), radius, obstacles, (h, w))
        want = reference_observed(robots, radius, obstacles)
        assert {tuple(map(int, x)) for x in np.argwhere(got)} == want, (radius, robots)


def test_corner_touch_does_not_block_and_wall_faces_are_seen():
    obstacles = np.zeros((5, 7), dtype=bool)
    obstacles[1:, 3] = True
    seen = observed_cells(np.array([(0, 3)]), math.inf, obstacles, obstacles.shape)
    assert seen[3, 6]  # the ray (0,3)->(3,6) touches the corner of (1,3) only
    assert seen[1, 3] and not seen[2, 3]  # the wall's first cell is seen (its face), the one behind it is not
    assert not seen[4, 0]
    seen = observed_cells(np.array([(0, 2)]), math.inf, obstacles, obstacles.shape)
    assert not seen[3, 6]


# ----------------------------------------------------------------------------- the hand-worked case


def test_threat_behind_a_wall_is_seen_when_the_corner_is_turned():
    # a wall down column 3 from row 1: the only way from (4, 1) to (4, 5) is through (0, 3); the threat at
    # (3, 6) is seen from no cell left of the wall (every ray to it crosses column 3 below row 0.5), first
    # from (0, 3), whose ray along the diagonal only touches the wall's corner
    obstacles = np.zeros((5, 7), dtype=bool)
    obstacles[1:, 3] = True
    guard = Threat((3, 6), 1.0, "step", p_harm=0.9)
    m = sraf.mission(np.zeros((5, 7)), [(0, 0)], obstacles=obstacles, threats=[guard], start=(4, 1), goal=(4, 5),
                     sensing_radius=math.inf)
    corner = m.poses.index((0, 0, 3))
    assert [n for n, s in enumerate(m.sensed) if s.threats] == [corner]
    assert m.sensed[corner].threats == (0,)
    assert [p.step for p in m.plans] == [0, corner]  # the background is 0 everywhere: only the threat changes it
    assert m.team_survival == 1.0 == m.omniscient_survival  # the replan keeps out of its reach
    first = m.plans[0].poses
    assert any(abs(r - 3) ** 2 + abs(c - 6) ** 2 <= 1 for _, r, c in first)  # the first plan walked into it
    assert m.first_plan_survival == pytest.approx(0.1)


# ----------------------------------------------------------------------------- random missions

FORMATIONS = [([(0, 0)], None), ("column", 2), ("line", 2), ("wedge", 3), ("column", 3)]


def random_mission(seed: int) -> dict:
    """The keywords of one seeded random mission (small map, every §5 setting for 2-D maps drawn)."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(7, 11)), int(rng.integers(6, 10))
    harm = np.where(rng.random((h, w)) < 0.6, 0.0, rng.uniform(0, 0.4, (h, w)))
    obstacles = rng.random((h, w)) < 0.08
    threats = [Threat((float(rng.integers(0, h)), float(rng.integers(0, w))), float(rng.uniform(1.0, 3.0)),
                      str(rng.choice(["step", "linear", "gaussian"])), p_harm=float(rng.uniform(0.3, 0.9)),
                      line_of_sight=bool(rng.random() < 0.5)) for _ in range(int(rng.integers(1, 5)))]
    form, robots = FORMATIONS[int(rng.integers(len(FORMATIONS)))]
    model = str(rng.choice(["discrete", "continuous"]))
    kw = dict(formation=form, robots=robots, obstacles=obstacles, threats=threats, model=model,
              team=str(rng.choice(["tspr", "tsvi"])), path=str(rng.choice(["pts", "pmm"])),
              rotation_step=int(rng.choice([0, 90, 45])) if robots else 0,
              connectivity=int(rng.choice([4, 8, 16])), goal="top",
              start="bottom" if rng.random() < 0.5 else (h - 3, int(rng.integers(2, w - 2))),
              sensing_radius=float(rng.choice([0.0, 1.0, 2.0, 3.5, math.inf])),
              replan=str(rng.choice(["on_change", "every_step", "never"])))
    if robots and rng.random() < 0.3:
        kw["reshape"] = ["line" if form != "line" else "column"]
        kw["reshape_cost"] = float(rng.choice([0.0, 0.1]))
    if model == "discrete" and rng.random() < 0.4:
        kw["shielding"] = float(rng.choice([0.5, 1.0]))
    if robots and rng.random() < 0.2:
        kw["vulnerability"] = [float(v) for v in rng.uniform(0.5, 2.0, robots)]
    if rng.random() < 0.3:
        kw["prior"] = np.where(rng.random((h, w)) < 0.5, 0.0, rng.uniform(0, 0.5, (h, w)))
    return harm, kw


def plan_kwargs(kw: dict) -> dict:
    return {k: v for k, v in kw.items() if k not in ("prior", "sensing_radius", "replan", "threats")}


def beliefs(m, harm, kw):
    """The belief before each plan, rebuilt from ``m.sensed`` alone: (harm grid, threat sources) per plan."""
    prior = kw.get("prior")
    b = np.zeros_like(harm) if prior is None else np.array(prior, dtype=float)
    threats = list(getattr(prior, "threats", ()))
    out, done = [], -1
    side = isinstance(kw["start"], str)
    for n, p in enumerate(m.plans):
        if not (side and n == 0):  # a side start's first plan is on the prior, before step 0 is sensed
            while done < p.step:
                done += 1
                for r, c in m.sensed[done].cells:
                    b[r, c] = harm[r, c]
                threats += [kw["threats"][i] for i in m.sensed[done].threats]
        out.append((b.copy(), list(threats)))
    return out


def run_random(seed: int, **change):
    """The random mission ``seed`` (with ``change``), or None when its start is on an obstacle or the goal cut off."""
    harm, kw = random_mission(seed)
    kw |= change
    try:
        return harm, kw, sraf.mission(harm, **kw)
    except NoPathError:
        return harm, kw, None
    except SettingsError as exc:
        if "is invalid" not in str(exc):
            raise
        return harm, kw, None


def check_mission(seed: int) -> bool:
    harm, kw, m = run_random(seed)
    if m is None:
        return False
    lib = bool(kw.get("reshape"))
    # the bookkeeping: one sensed entry per pose, the poses a walk of the plans, ending at the goal
    assert len(m.sensed) == len(m.poses) == len(m.cells)
    assert m.plans[0].step == 0 and m.poses[0] == m.plans[0].poses[0] or isinstance(kw["start"], str)
    assert m.poses[-1] == m.plans[-1].poses[-1]
    assert m.poses[-1][1] == 0 or any(r == 0 for r, _ in m.cells[-1])
    for p in m.plans:
        assert m.poses[p.step] == p.poses[0]
    if kw["replan"] == "never":
        assert all(p.step == 0 for p in m.plans)
    # every plan is exactly sraf.plan on the belief from the pose the team was in
    side = isinstance(kw["start"], str)
    for n, (p, (b, threats)) in enumerate(zip(m.plans, beliefs(m, harm, kw))):
        start = kw["start"] if side and n == 0 else p.poses[0] + ((p.shapes[0],) if lib else ())
        fresh = sraf.plan(b, **(plan_kwargs(kw) | {"start": start}), threats=threats)
        assert math.isclose(p.log_objective, fresh.log_objective, rel_tol=1e-12, abs_tol=1e-300) or \
            p.log_objective == fresh.log_objective, (seed, n)
        # and the plan's path has that value on the belief
        belief = ThreatMap(b, kw["obstacles"], threats=tuple(threats))
        pipe = Pipeline(belief, fresh.settings)
        lat = pipe.lattice
        layer = {(lat.rotation[l], lat.shape_of[l]): l for l in range(lat.n_layers)}
        internal = [(layer[(j, s)], r, c) for (j, r, c), s in zip(p.poses, p.shapes)]
        ev = evaluate_poses(lat, pipe.harm(), internal, team=kw["team"], path=kw["path"], model=kw["model"])
        assert ev["log_objective"] == pytest.approx(p.log_objective, rel=1e-12, abs=1e-300)
    # what was executed is worth no more than the plan on the truth
    best = m.omniscient.log_objective
    assert m.log_objective <= best or m.log_objective == pytest.approx(best, rel=1e-12, abs=1e-12)
    if kw["team"] == "tspr" and kw["path"] == "pts" and not kw.get("reshape_cost"):
        assert m.team_survival <= m.omniscient_survival * (1 + 1e-12)
    return True


@pytest.mark.parametrize("block", range(6))
def test_every_plan_equals_a_fresh_plan_on_its_belief(block):
    ran = sum(check_mission(seed) for seed in range(block * 20, block * 20 + 20))
    assert ran >= 17  # a few draws cut the goal off: those are NoPathError, not missions


def test_prior_equal_to_the_truth_executes_the_omniscient_plan_and_never_replans():
    for seed in range(12):
        harm, kw = random_mission(seed)
        kw |= {"replan": "on_change"}
        kw.pop("prior", None)
        truth = ThreatMap(harm, kw["obstacles"], threats=tuple(kw["threats"]))
        try:
            m = sraf.mission(truth, **{k: v for k, v in kw.items() if k not in ("obstacles", "threats")}, prior=truth)
        except (NoPathError, SettingsError):
            continue
        assert len(m.plans) == 1 and m.replans == 0
        assert m.poses == m.omniscient.poses
        assert m.team_survival == pytest.approx(m.omniscient_survival, rel=1e-12, abs=0)
        assert all(not s.threats for s in m.sensed)


def test_radius_zero_and_never_executes_the_first_plan():
    for seed in range(12):
        harm, kw, m = run_random(seed, replan="never", sensing_radius=0.0)
        if m is None:
            continue
        first = m.plans[-1]  # the last plan made at step 0 (a side start plans on the prior first)
        assert all(p.step == 0 for p in m.plans)
        assert m.poses == first.poses
        assert m.team_survival == pytest.approx(m.first_plan_survival, rel=1e-12, abs=0)
        # radius 0: each robot observes its own cell only
        assert all(set(s.cells) == set(map(tuple, cells)) for s, cells in zip(m.sensed, m.cells))


def test_deterministic():
    harm, kw = random_mission(7)
    a, b = sraf.mission(harm, **kw).to_dict(), sraf.mission(harm, **kw).to_dict()
    for d in (a, b):
        for p in d["plans"]:
            p.pop("seconds")
        d.pop("stats")
    assert a == b


def test_json_names_of_the_design():
    import json

    harm, kw = random_mission(3)
    d = json.loads(json.dumps(sraf.mission(harm, **kw).to_dict(), allow_nan=False))
    for key in ("poses", "cells", "plans", "sensed", "team_survival", "robot_survival", "omniscient_survival",
                "first_plan_survival"):
        assert key in d
    assert set(d["plans"][0]) >= {"step", "poses", "objective", "seconds"}
    assert set(d["sensed"][0]) == {"cells", "threats"}
    assert d["settings"]["replan"] == kw["replan"]


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("change,msg", [
    ({"sensing_radius": -1}, "sensing_radius must be a number >= 0"),
    ({"sensing_radius": float("nan")}, "sensing_radius must be a number >= 0"),
    ({"sensing_radius": "far"}, "sensing_radius must be a number >= 0"),
    ({"replan": "sometimes"}, "replan policy 'sometimes' is unknown"),
    ({"prior": np.zeros((3, 3))}, "prior: its shape 3x3 differs from the truth's 6x5"),
    ({"prior": np.zeros((2, 6, 5))}, "prior: a stack of maps"),
    ({"prior": ThreatMap(np.zeros((6, 5)), np.eye(6, 5, dtype=bool))}, "prior: its obstacles differ"),
])
def test_bad_input_is_one_line(change, msg):
    kw = dict(sensing_radius=2.0) | change
    with pytest.raises(SettingsError) as err:
        sraf.mission(np.zeros((6, 5)), "column", robots=2, **kw)
    assert msg in str(err.value) and "\n" not in str(err.value)


def test_a_stack_is_refused():
    with pytest.raises(SettingsError, match="stack of maps; missions run on one 2-D map") as err:
        sraf.mission(np.zeros((3, 6, 5)), "column", robots=2, sensing_radius=2.0)
    assert "\n" not in str(err.value)


def test_a_horizon_counts_from_step_0():
    rng = np.random.default_rng(3)
    harm = rng.uniform(0, 0.2, (10, 8))
    threats = [Threat((4, 4), 2.0, "step", p_harm=0.8)]
    m = sraf.mission(harm, "column", robots=2, threats=threats, prior=harm, sensing_radius=3, horizon=14, wait=True)
    assert m.replans >= 1 and m.steps <= 14
    for p in m.plans[1:]:
        fresh = sraf.plan(harm, "column", robots=2, threats=threats, start=p.poses[0], horizon=14 - p.step, wait=True)
        assert p.log_objective == pytest.approx(fresh.log_objective, rel=1e-12)
        assert len(p.poses) - 1 <= 14 - p.step


def test_a_replan_keeps_the_rest_of_the_plan_only_when_nothing_can_beat_it():
    rng = np.random.default_rng(5)
    harm = rng.uniform(0, 0.3, (14, 9))
    far = [Threat((1.0, 8.0), 1.0, "step", p_harm=0.5)]  # off to the side: seen, but no better path appears
    kw = dict(formation="column", robots=2, start=(11, 4), goal=(0, 4), threats=far, prior=harm, sensing_radius=3)
    m = sraf.mission(harm, **kw, replan="every_step")
    assert m.replans >= 5 and all(p.kept for p in m.plans if p.step > 0)
    fresh = sraf.mission(harm, **kw, replan="every_step", reuse=False)
    assert not any(p.kept for p in fresh.plans)
    for a, b in zip(m.plans, fresh.plans):
        assert a.log_objective == pytest.approx(b.log_objective, rel=1e-12)
    # a prior that overestimates: sensing lowers harm, so a better path may appear: every replan searches afresh
    high = np.minimum(harm + 0.3, 1.0)
    m = sraf.mission(harm, **(kw | {"prior": high}), replan="on_change")
    assert m.replans >= 1 and not any(p.kept for p in m.plans)
    # pmm's value does not add up step by step: always a fresh search
    m = sraf.mission(harm, **kw, replan="every_step", path="pmm")
    assert m.replans >= 5 and not any(p.kept for p in m.plans)


@pytest.mark.parametrize("position,seen", [((1.5, 1.5), False), ((0.5, 1.5), True), ((1.4, 0.0), True),
                                           ((1.6, 0.0), False), ((-0.5, 0.0), True), ((-0.6, 0.0), False)])
def test_a_threat_is_sensed_when_it_stands_in_an_observed_cell(position, seen):
    # a robot at (0, 0) with radius 1 observes (0, 0), (0, 1) and (1, 0); a threat stands in every cell whose
    # closed square holds its position (on an edge or a corner: two or four); off the map in none
    t = Threat(position, 0.5, "step", p_harm=0.5)
    m = sraf.mission(np.zeros((4, 4)), [(0, 0)], threats=[t], start=(0, 0), goal=(0, 1), sensing_radius=1.0,
                     replan="never")
    assert set(m.sensed[0].cells) == {(0, 0), (0, 1), (1, 0)}
    assert (m.sensed[0].threats == (0,)) is seen
