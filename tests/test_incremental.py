"""The backward search and its repair (sraf.search.incremental): exact against fresh searches.

- after each of >= 50 seeded random belief changes (harm disks, threat sources joining,
  obstacles, rotation, a costed library, vulnerability, tspr and tsvi) the repaired cost-to-go
  and travel-to-go of every pose are bit for bit those of a fresh backward search on the
  same map, and the plan from the start has the value of a fresh sraf.plan;
- a mission with reuse on takes the repair (counted), and every plan equals sraf.plan on its belief.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import sraf
from sraf.model.harm import Harm
from sraf.model.maps import Threat, ThreatMap
from sraf.search.incremental import BackwardSearch
from sraf.search.pipeline import Pipeline
from sraf.search.planner import plan_harm, run_plan

CASES = [
    dict(formation="wedge", robots=5, rotation_step=45, team="tspr"),
    dict(formation="line", robots=3, rotation_step=90, team="tsvi"),
    dict(formation="column", robots=2, rotation_step=0, team="tspr", vulnerability=[0.5, 1.5]),
    dict(formation="wedge", robots=3, rotation_step=0, team="tspr", reshape=["line"], reshape_cost=0.1),
    dict(formation="column", robots=1, rotation_step=0, team="tsvi", connectivity=16),
]


def _change(rng, tmap: ThreatMap) -> ThreatMap:
    """A random belief change: a disk of new harms, sometimes lowered to 0, sometimes a threat source joining."""
    h, w = tmap.shape
    harm = tmap.harm.copy()
    r, c, rad = int(rng.integers(0, h)), int(rng.integers(0, w)), float(rng.uniform(1.0, 4.0))
    yy, xx = np.mgrid[:h, :w]
    disk = (yy - r) ** 2 + (xx - c) ** 2 <= rad * rad
    harm[disk] = 0.0 if rng.random() < 0.25 else rng.uniform(0.0, 0.8, int(disk.sum()))
    threats = tuple(tmap.threats)
    if rng.random() < 0.3:
        threats += (Threat((float(rng.uniform(0, h - 1)), float(rng.uniform(0, w - 1))), float(rng.uniform(1, 3)),
                           str(rng.choice(["step", "linear", "gaussian"])), p_harm=float(rng.uniform(0.3, 0.9)),
                           line_of_sight=bool(rng.random() < 0.5)),)
    return ThreatMap(harm, tmap.obstacles, threats=threats)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_repair_equals_a_fresh_backward_search_bit_for_bit(case):
    rng = np.random.default_rng(100 + case)
    h, w = 16, 14
    harm = np.where(rng.random((h, w)) < 0.4, 0.0, rng.uniform(0, 0.4, (h, w)))
    obstacles = rng.random((h, w)) < 0.06
    obstacles[h - 4:, :] = False
    tmap, s = plan_harm(harm, CASES[case]["formation"], obstacles=obstacles, model="continuous", start=(h - 3, w // 2),
                        goal="top", **{k: v for k, v in CASES[case].items() if k != "formation"})
    pipe = Pipeline(tmap, s)
    lat = pipe.lattice
    src, goal = pipe.ends()
    bs = BackwardSearch(lat, s, goal)
    repaired = 0
    for n in range(12):  # 5 cases x 12 changes: 60 belief changes
        found = bs.plan(Harm.of(tmap, s), (0, h - 3, w // 2))
        fresh = run_plan(tmap, s)
        assert found is not None
        assert math.isclose(found[2], fresh.log_objective, rel_tol=1e-12, abs_tol=1e-300), (case, n)
        # the labels after the repair (completed) are the fresh backward search's, exactly
        full = copy.deepcopy(bs)
        full.settle(-1)
        ref = BackwardSearch(lat, s, goal)
        ref.fresh(Harm.of(tmap, s))
        ref.settle(-1)
        assert np.array_equal(full.g, ref.g), (case, n, int((full.g != ref.g).sum()))
        assert np.array_equal(full.t, ref.t), (case, n)
        tmap = _change(rng, tmap)
        repaired += bs.update(Harm.of(tmap, s)) == "repaired"
    assert repaired >= 3  # the repair ran, not only fresh searches


def test_a_mission_takes_the_repair_and_every_plan_equals_sraf_plan():
    rng = np.random.default_rng(7)
    h, w = 40, 30
    harm = rng.uniform(0.0, 0.2, (h, w))
    threats = [Threat((float(rng.uniform(5, h - 10)), float(rng.uniform(3, w - 3))), 2.5, "linear", p_harm=0.8)
               for _ in range(8)]
    kw = dict(robots=3, rotation_step=45, model="continuous", start=(h - 3, w // 2), goal="top", threats=threats)
    m = sraf.mission(harm, "wedge", **kw, sensing_radius=4.0, replan="on_change")
    counts = m.stats["backward"]
    assert counts["repaired"] >= 3 and counts["lookups"] == sum(1 for p in m.plans if not p.kept)
    assert counts["bytes"] > 0
    off = sraf.mission(harm, "wedge", **kw, sensing_radius=4.0, replan="on_change", reuse=False)
    assert "backward" not in off.stats
    # the replans with the repair: each is sraf.plan on the belief it was made on
    b = np.zeros_like(harm)
    known = []
    done = -1
    for p in m.plans:
        while done < p.step:
            done += 1
            for r, c in m.sensed[done].cells:
                b[r, c] = harm[r, c]
            known += [threats[i] for i in m.sensed[done].threats]
        fresh = sraf.plan(b, "wedge", **(kw | {"start": p.poses[0], "threats": known}))
        assert math.isclose(p.log_objective, fresh.log_objective, rel_tol=1e-12, abs_tol=1e-300)
    assert m.log_objective == pytest.approx(off.log_objective, rel=1e-12, abs=1e-300)


def test_the_repair_falls_back_to_a_fresh_search_above_its_limit():
    rng = np.random.default_rng(3)
    harm = rng.uniform(0, 0.3, (20, 20))
    tmap, s = plan_harm(harm, "column", robots=2, model="continuous", start=(17, 10), goal="top")
    pipe = Pipeline(tmap, s)
    bs = BackwardSearch(pipe.lattice, s, pipe.ends()[1], limit=1e-9)  # at most one pose reset
    bs.plan(Harm.of(tmap, s), (0, 17, 10))
    bs.settle(-1)
    worse = ThreatMap(np.where(np.arange(20)[:, None] > 10, 0.9, harm), tmap.obstacles)
    assert bs.update(Harm.of(worse, s)) == "fresh"
    found = bs.plan(Harm.of(worse, s), (0, 17, 10))
    assert math.isclose(found[2], run_plan(worse, s).log_objective, rel_tol=1e-12)
