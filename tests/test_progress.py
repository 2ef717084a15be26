"""The progress bar / spinner: drawn only on a terminal and never with --quiet."""

import io
import sys
import time

import numpy as np

import sraf.cli.plan as cli_plan
from sraf.cli import main
from sraf.progress import progress, should_draw


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_silent_when_not_a_terminal():
    s = io.StringIO()
    with progress(5, "work", True, stream=s) as bar:
        for _ in range(5):
            bar.update()
        bar.set_description("other")
    assert s.getvalue() == "" and bar.n == 5 and not bar.active


def test_silent_when_disabled_even_on_a_terminal():
    s = FakeTTY()
    with progress(5, "work", False, stream=s) as bar:
        bar.update(5)
    with progress(None, "spin", False, stream=s):
        time.sleep(0.15)
    assert s.getvalue() == ""


def test_bar_on_a_terminal_shows_counts_and_clears_its_line():
    s = FakeTTY()
    with progress(4, "compare", True, stream=s) as bar:
        for _ in range(4):
            bar.update()
        assert "compare: 100%" in bar.line() and "4/4" in bar.line()
    text = s.getvalue()
    assert text.startswith("\r") and "compare:   0%" in text and "4/4" in text
    assert text.endswith("\r\033[K") and "\n" not in text


def test_spinner_animates_and_stops_with_the_block():
    s = FakeTTY()
    with progress(None, "planning", True, stream=s):
        time.sleep(0.45)
    drawn = s.getvalue()
    assert drawn.count("planning: ") >= 3  # animated from its own thread
    time.sleep(0.25)
    assert s.getvalue() == drawn  # and nothing after the block ended


def test_should_draw_handles_odd_streams():
    class Closed:
        def isatty(self):
            raise ValueError("I/O operation on closed file")

    assert not should_draw(True, Closed()) and not should_draw(True, object()) and should_draw(True, FakeTTY())


def test_plan_spins_on_a_terminal_for_big_lattices_unless_quiet(tmp_path, monkeypatch, capsys):
    np.savetxt(tmp_path / "m.csv", np.full((6, 5), 0.1), delimiter=",")
    argv = ["plan", "--map", str(tmp_path / "m.csv"), "--rotation-step", "90"]
    monkeypatch.setattr(cli_plan, "PROGRESS_POSES", 100)  # 4 layers x 30 cells = 120 poses
    tty = FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(argv) == 0
    assert "planning (0.0M poses" in tty.getvalue()
    tty2 = FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty2)
    assert main(argv + ["--quiet"]) == 0
    assert tty2.getvalue() == ""
    monkeypatch.setattr(cli_plan, "PROGRESS_POSES", 1000)  # below the threshold: no spinner either
    assert main(argv) == 0
    assert tty2.getvalue() == ""
    capsys.readouterr()
