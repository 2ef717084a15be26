"""``start`` may be a pose ``(j, r, c)`` (docs/model.md §6.4): the plan starts from exactly that pose.

Checked against the independent reference (tests/reference.py): its value iteration from that one
pose, on small random maps, for both move models, both team and both path criteria.
"""

import copy
import itertools

import numpy as np
import pytest

import reference as R
import sraf
from cases import Case
from sraf.errors import SettingsError


def _from_pose(case: Case, pose):
    """The reference's best value from exactly ``pose`` (its lattice with that one start pose)."""
    lat = copy.copy(case.lattice())  # the reference caches its lattices: the copy takes the override
    lat.start_poses = lambda _start: [pose] if pose in lat.valid else []
    return R.brute_force_lattice(lat, case.start, case.goal, case.team, case.path)


@pytest.mark.parametrize("model,team,path", list(itertools.product(R.MODELS, R.TEAMS, R.PATHS)))
@pytest.mark.parametrize("seed", range(3))
def test_pose_start_matches_reference(seed, model, team, path):
    rng = np.random.default_rng(seed)
    harm = rng.uniform(0.0, 0.6, (6, 5))
    obstacles = rng.random((6, 5)) < 0.1
    case = Case.named("L3", harm, obstacles, goal="top", team=team, path=path, model=model, rotation_step=90)
    poses = sorted(case.lattice().valid)
    for pose in [poses[k] for k in rng.choice(len(poses), size=4, replace=False)]:
        ref = _from_pose(case, pose)
        res = case.plan(start=pose)
        assert res.poses[0] == pose
        R.assert_log_close(res.log_objective, ref.log_objective, f"from {pose}", tol=1e-12)
        # the path returned has the value it reports
        ev = case.evaluate(list(res.poses))
        R.assert_log_close(ev.log_objective, res.log_objective, "re-evaluated", tol=1e-12)


def test_pose_start_with_a_library_names_its_shape():
    harm = np.random.default_rng(4).uniform(0, 0.4, (8, 7))
    res = sraf.plan(harm, "column", robots=3, reshape=["line"], start=(0, 4, 3, 1))
    assert res.poses[0] == (0, 4, 3) and res.shapes[0] == 1
    assert res.settings.to_dict()["start"] == [0, 4, 3, 1]


@pytest.mark.parametrize("start,msg", [((1, 4, 3), "shape 0 has no layer 1"), ((0, 4, 3, 2), "there is no shape 2"),
                                       ((0, 7, 3), "start pose [0, 7, 3] is invalid"),
                                       ((0, 4, 30), "off the 8x7 map"), ((-1, 4, 3), "negative layer"),
                                       ((0, 4, 3, -1), "negative layer")])
def test_bad_pose_start_is_one_line(start, msg):
    with pytest.raises(SettingsError, match=None) as err:
        sraf.plan(np.zeros((8, 7)), "column", robots=3, start=start)
    assert msg in str(err.value) and "\n" not in str(err.value)


def test_pose_start_round_trips_through_settings():
    s = sraf.PlanSettings.build("column", robots=3, rotation_step=90, start="1,4,3")
    assert s.start == (1, 4, 3)
    assert sraf.PlanSettings.from_dict(s.to_dict()) == s
