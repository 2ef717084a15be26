"""Float64 weights by default, float32 only as a memory option with its stated bound (issue 24 item 3)."""

import numpy as np
import pytest

import sraf
from sraf.budget import estimate
from sraf.settings import PlanSettings


def test_large_continuous_plans_keep_float64_weights():
    # 8 layers x 1000 x 1000 x 18 moves = 144 M weight entries: float32 above 32 M, before
    est = estimate((1000, 1000), PlanSettings.build("wedge", robots=5, rotation_step=45, model="continuous"))
    assert "float64" in est.describe() and "float32" not in est.describe()


def _mirror_map(gap):
    """Two mirror routes around an obstacle column, the right one ``gap`` more harmful per cell."""
    harm = np.full((7, 3), 0.1)
    harm[:, 2] += gap
    obstacles = np.zeros((7, 3), bool)
    obstacles[1:6, 1] = True
    return harm, obstacles


@pytest.mark.parametrize("gap", [3e-8, 1e-9])
def test_float32_weights_are_within_their_stated_bound(gap, monkeypatch):
    harm, obstacles = _mirror_map(gap)
    kw = dict(start=(6, 1), goal=(0, 1), connectivity=4, model="continuous", obstacles=obstacles)
    exact = sraf.plan(harm, [(0, 0)], **kw)
    assert all(c <= 1 for step in exact.cells for _, c in step)  # the safer, left route
    mirror = sraf.plan(harm[:, ::-1], [(0, 0)], **dict(kw, obstacles=obstacles[:, ::-1]))
    assert exact.log_objective == pytest.approx(mirror.log_objective, rel=1e-15)
    monkeypatch.setattr("sraf.model.moves.FLOAT32_ABOVE", 10)
    rounded = sraf.plan(harm, [(0, 0)], **kw)
    assert rounded.stats["weights_dtype"] == "float32"
    assert rounded.log_objective <= exact.log_objective
    assert rounded.log_objective == pytest.approx(exact.log_objective, rel=2.0**-23)
