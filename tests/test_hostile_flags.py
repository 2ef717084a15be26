"""Inputs that were silently accepted (issue 24, item 12): each is now one line, exit 2, before any work.

A ``--threat`` giving ``p_harm`` (or any key) twice or two profiles, where the
last one won; ``--wait --no-wait`` together, where the last one won; a
scenario's ``[map] steps`` without a threat on patrol, which was ignored.
"""

from __future__ import annotations

import numpy as np
import pytest

from sraf.cli import main
from sraf.formats.scenario import Scenario, ScenarioError, load_scenario
from sraf.formats.scenario.fields import parse_threat_flag


@pytest.fixture
def work(tmp_path):
    m = tmp_path / "m.csv"
    np.savetxt(m, np.random.default_rng(2).uniform(0.0, 0.4, (6, 6)), delimiter=",")

    def snapshot() -> dict:
        return {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    return tmp_path, m, snapshot


def _refused(argv, capsys, needle: str) -> None:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err, err


@pytest.mark.parametrize("text, needle", [
    ("3,4,2,p_harm=0.5,p_harm=0.9", "gives p_harm twice"),
    ("3,4,2,p_exist=0.5,P_EXIST=0.4", "gives p_exist twice"),
    ("3,4,2,gaussian,linear", "gives two profiles"),
    ("3,4,2,step,step", "gives two profiles"),
    ("3,4,2,los,p_harm=0.2,los", "gives los twice"),
])
def test_a_threat_flag_giving_a_key_twice_is_refused(work, capsys, text, needle):
    d, m, snapshot = work
    before = snapshot()
    _refused(["plan", "--map", str(m), "--threat", text, "--html", str(d / "o.html")], capsys, needle)
    assert snapshot() == before  # no output, the map unchanged
    with pytest.raises(ScenarioError, match=needle):
        parse_threat_flag("--threat", text)


def test_a_threat_flag_with_each_key_once_still_reads():
    t = parse_threat_flag("--threat", "3,4,2,gaussian,p_exist=0.5,p_harm=0.8,los")
    assert (t.profile, t.p_exist, t.p_harm, t.line_of_sight) == ("gaussian", 0.5, 0.8, True)


@pytest.mark.parametrize("command", ["plan", "front", "compare"])
@pytest.mark.parametrize("flags", [["--wait", "--no-wait"], ["--no-wait", "--wait"], ["--wait", "--robots", "2", "--no-wait"]])
def test_wait_and_no_wait_together_are_refused(work, capsys, command, flags):
    d, m, snapshot = work
    before = snapshot()
    _refused([command, "--map", str(m), *flags], capsys, "contradict each other")
    assert snapshot() == before


def test_a_flag_repeated_alike_is_not_a_contradiction(work, capsys):
    d, m, _ = work
    assert main(["plan", "--map", str(m), "--no-wait", "--no-wait", "--robots", "2"]) == 0
    capsys.readouterr()


def test_map_steps_without_a_patrol_is_refused(work, capsys):
    d, m, snapshot = work
    toml = d / "s.toml"
    toml.write_text('[map]\nshape = [6, 6]\nsteps = 4\n[formation]\nname = "column"\nrobots = 2\n', encoding="utf-8")
    before = snapshot()
    _refused(["plan", str(toml)], capsys, "s.toml: map.steps is the number of maps of threats on patrol")
    assert snapshot() == before
    with pytest.raises(ScenarioError, match="no threat has a patrol"):
        load_scenario(toml)
    with pytest.raises(ScenarioError, match="map.steps"):
        Scenario(shape=(6, 6)).updated(steps=3)
    # with a threat on patrol, steps is its stack's length
    sc = Scenario(shape=(6, 6)).updated(steps=3, threats=[{"patrol": [[1, 0], [1, 5]], "speed": 1.0, "range": 2.0}])
    assert sc.threat_map().harm.shape == (3, 6, 6)
