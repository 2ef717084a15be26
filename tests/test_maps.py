import math

import numpy as np
import pytest

from sraf import MapError, Threat, ThreatMap, paper_environment, threat_field
from sraf.model import maps


@pytest.mark.parametrize(
    "harm, fragment",
    [
        ([[0.1, np.nan]], "harm[0, 1] is nan"),
        ([[0.1, np.inf]], "finite"),
        ([[0.1, 1.5]], "outside [0, 1]"),
        ([[-0.1]], "outside [0, 1]"),
        (np.zeros((0, 3)), "empty"),
        (np.zeros(4), "2-D"),
        ([["a", "b"]], "numeric"),
    ],
)
def test_bad_harm_is_rejected_with_the_cell(harm, fragment):
    with pytest.raises(MapError) as info:
        ThreatMap(harm)
    assert fragment in str(info.value)


def test_obstacle_mask_shape_must_match():
    with pytest.raises(MapError, match="obstacle mask has shape"):
        ThreatMap(np.zeros((2, 2)), np.zeros((3, 2), bool))


def test_map_is_immutable_and_log_survivability_has_no_nan():
    m = ThreatMap([[0.0, 1.0], [0.5, 0.25]])
    with pytest.raises(ValueError, match="read-only"):  # numpy's own error for a frozen array
        m.harm[0, 0] = 0.3
    ls = m.log_survivability()
    assert ls[0, 1] == -np.inf and not np.isnan(ls).any()
    assert ls[1, 0] == pytest.approx(np.log(0.5))


@pytest.mark.parametrize("profile", ["step", "linear", "gaussian", "exponential"])
def test_threat_profiles_are_non_increasing_and_bounded(profile):
    t = Threat((0.0, 0.0), 5.0, profile, p_exist=0.8, p_harm=0.5)
    d = np.linspace(0, 7, 200)
    h = t.harm_at(d, np.zeros_like(d))
    assert h[0] == pytest.approx(0.4)
    assert np.all(np.diff(h) <= 1e-15)
    assert np.all(h[d > 5.0] == 0.0)


# harm at distance d of a threat with range 4, p_exist 0.8, p_harm 0.5, from independent formulas
@pytest.mark.parametrize(
    "profile, f",
    [
        ("step", lambda x: 1.0),
        ("linear", lambda x: 1.0 - x),
        ("gaussian", lambda x: math.exp(-2.0 * x * x)),
        ("exponential", lambda x: math.exp(-3.0 * x)),
    ],
)
def test_threat_profiles_have_their_documented_values(profile, f):
    t = Threat((1.0, 2.0), 4.0, profile, p_exist=0.8, p_harm=0.5)
    rows = np.array([1.0, 1.0, 4.0, 1.0, 6.0])
    cols = np.array([2.0, 4.0, 2.0, 6.0, 2.0])  # d = 0, 2, 3, 4 (the range: still inside), 5 (outside)
    want = [0.4 * f(d / 4.0) for d in (0.0, 2.0, 3.0, 4.0)] + [0.0]
    assert t.harm_at(rows, cols) == pytest.approx(want, rel=1e-15, abs=0.0)


def test_a_profile_added_to_the_table_is_accepted_and_used(monkeypatch):
    # the table is the one place a profile lives: validation, PROFILES and harm_at all read it
    monkeypatch.setitem(maps.THREAT_PROFILES, "half", lambda x: np.full_like(x, 0.5))
    t = Threat((0.0, 0.0), 2.0, "half")
    assert t.harm_at(np.array([0.0, 3.0]), np.array([1.0, 0.0])).tolist() == [0.5, 0.0]
    with pytest.raises(MapError, match="profile 'quarter' is unknown; choose one of step, linear"):
        Threat((0.0, 0.0), 2.0, "quarter")


def test_threats_combine_as_independent_events():
    a = Threat((1, 1), 1.0, "step", 0.5, 1.0)
    b = Threat((1, 1), 1.0, "step", 1.0, 0.4)
    m = threat_field((3, 3), [a, b])
    assert m.harm[1, 1] == pytest.approx(1 - 0.5 * 0.6)
    assert m.harm[0, 0] == 0.0


def test_bad_threats_are_rejected():
    with pytest.raises(MapError, match="profile"):
        Threat((0, 0), 1.0, "square")
    with pytest.raises(MapError, match="range"):
        Threat((0, 0), 0.0)
    with pytest.raises(MapError, match="p_harm"):
        Threat((0, 0), 1.0, p_harm=1.2)


def test_paper_environment_is_seeded():
    a, b, c = paper_environment(5), paper_environment(5), paper_environment(6)
    assert a.shape == (20, 20)
    assert a.harm.tobytes() == b.harm.tobytes()
    assert a.harm.tobytes() != c.harm.tobytes()
    # the map is the combination of the seed's threats: recompute it from them independently
    rng = np.random.default_rng(5)
    n = int(rng.integers(8, 15))
    rows, cols = np.mgrid[0:20, 0:20]
    safe = np.ones((20, 20))
    for _ in range(n):
        pr, pc = rng.uniform(0, 19), rng.uniform(0, 19)
        rg = rng.uniform(2.0, 6.0)
        prof = ("step", "linear", "gaussian", "exponential")[int(rng.integers(0, 4))]
        pe, ph = rng.uniform(0.5, 1.0), rng.uniform(0.3, 0.9)
        x = np.hypot(rows - pr, cols - pc) / rg
        f = {"step": np.ones_like(x), "linear": 1 - x, "gaussian": np.exp(-2 * x * x), "exponential": np.exp(-3 * x)}[prof]
        safe *= 1 - np.where(x <= 1, pe * ph * f, 0.0)
    np.testing.assert_allclose(a.harm, 1 - safe, rtol=0, atol=1e-12)
