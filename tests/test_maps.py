import numpy as np
import pytest

from sraf import MapError, Threat, ThreatMap, paper_environment, threat_field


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
    with pytest.raises(MapError, match=None) as info:
        ThreatMap(harm)
    assert fragment in str(info.value)


def test_obstacle_mask_shape_must_match():
    with pytest.raises(MapError, match="obstacle mask has shape"):
        ThreatMap(np.zeros((2, 2)), np.zeros((3, 2), bool))


def test_map_is_immutable_and_log_survivability_has_no_nan():
    m = ThreatMap([[0.0, 1.0], [0.5, 0.25]])
    with pytest.raises(ValueError):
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
    assert 0.0 <= a.harm.min() and a.harm.max() <= 1.0 and a.harm.max() > 0.3
