"""Patrolling threats with line of sight (docs/model.md §5.1 with §5.2), against the independent references.

Each step's map is built here from the guard's position at that step (walked by hand, not by the
code's patrol) and the exact line-of-sight rule of ``tests/reference_sight.py``; the explicit
time-expanded reference of ``tests/reference_time.py`` then plans over those maps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference as R
import reference_sight as RS
import reference_time as RT
import sraf
from sraf.formats.scenario import Scenario
from sraf.model.timeline import Patrol, patrol_stack
from sraf.search.ranking import solve_scenario

SHAPE = (7, 9)
OBST = np.zeros(SHAPE, dtype=bool)
OBST[3, 2:7] = True  # a wall across the middle: the guard on row 0 cannot see behind it
GUARD = sraf.Threat((0.0, 0.0), 6.0, "step", 1.0, 0.5, line_of_sight=True)
WAYPOINTS = ((0, 0), (0, 8))  # to and fro along row 0: a 16-step loop at one cell a step


def guard_at(n: int) -> tuple[float, float]:
    d = n % 16
    return (0.0, float(d if d <= 8 else 16 - d))


def reference_stack(t: int, bg: np.ndarray) -> list[np.ndarray]:
    """Each step's harm with the guard where it is then, line of sight by the reference's exact rule."""
    out = []
    for n in range(t):
        g = sraf.Threat(guard_at(n), GUARD.range, GUARD.profile, GUARD.p_exist, GUARD.p_harm, line_of_sight=True)
        field = RS.robot_field(bg, OBST, [g], 1.0)
        out.append(np.array([[0.0 - math.expm1(x) for x in row] for row in field]))
    return out


@pytest.mark.parametrize("model", ["discrete", "continuous"])
@pytest.mark.parametrize("team", ["tspr", "tsvi"])
def test_a_patrol_with_line_of_sight_is_planned_exactly(model, team):
    bg = np.full(SHAPE, 0.02)
    stack = patrol_stack(SHAPE, [Patrol(GUARD, WAYPOINTS, 1.0)], background=bg, obstacles=OBST)
    assert stack.steps == 16 and all(m.threats[0].position == guard_at(n) for n, m in enumerate(stack.maps))
    ref_maps = reference_stack(stack.steps, bg)
    offs = R.builtin_offsets("column", 2)
    lats = RT.lattices(ref_maps, OBST, offs, model=model, rotation_step=0, connectivity=8)
    starts, goals = lats[0].start_poses("bottom"), lats[0].goal_poses("top")
    ref = RT.unbounded_best(lats, stack.steps, "cycle", starts, goals, team, "pts", True)
    res = sraf.plan(stack, "column", robots=2, team=team, model=model, after="cycle")
    assert abs(res.log_objective - ref[0]) <= 1e-9 * max(1.0, abs(ref[0]))
    # the wall hides the team from the guard: the maps differ from the same guard without line of sight
    blind = patrol_stack(SHAPE, [Patrol(sraf.Threat((0.0, 0.0), 6.0, "step", 1.0, 0.5), WAYPOINTS, 1.0)],
                         background=bg, obstacles=OBST)
    assert sraf.plan(blind, "column", robots=2, team=team, model=model, after="cycle").log_objective < res.log_objective


def test_scenario_patrol_with_line_of_sight_and_vulnerability(tmp_path):
    """A scenario's line-of-sight patrol stays a threat source of each step's map; with vulnerabilities too."""
    far = sraf.Threat((0.0, 0.0), 12.0, "step", 1.0, 0.5, line_of_sight=True)  # it reaches every cell it sees
    sc = Scenario(shape=SHAPE, obstacles=((3, 2, 3, 6),), threats=(Patrol(far, WAYPOINTS, 1.0),),
                  formation="column", robots=2, after="cycle")
    stack = sc.threat_map()
    assert [m.threats[0].position for m in stack.maps[:3]] == [guard_at(0), guard_at(1), guard_at(2)]
    plain = solve_scenario(sc)[0]
    same = solve_scenario(sc.updated(vulnerability=(1.0, 1.0)))[0]
    assert abs(same.log_objective - plain.log_objective) <= 1e-12 * abs(plain.log_objective)
    weak = solve_scenario(sc.updated(vulnerability=(1.0, 2.0)))[0]
    assert weak.log_objective < plain.log_objective  # robot 1 meets twice the guard's harm
