"""No file left behind (issue 24, item 12): every check before the first output, then all the outputs or none.

A ``--plot-point`` with no plan at that step or a negative step, a Ctrl-C
between two outputs of ``sraf front``, a full disk under ``sraf view``,
``sraf plan --html`` or ``--save-scenario``: each is one line and its exit
code (2, or 130 for Ctrl-C), with no output file and no temporary file left
and the inputs unchanged.  A full disk is simulated by a write that puts part
of its text on disk and then raises ``OSError(ENOSPC)``, as the kernel does.
"""

from __future__ import annotations

import errno
import json
import pathlib
import sys
import types

import numpy as np
import pytest

import sraf
from sraf.cli import main


@pytest.fixture
def work(tmp_path):
    """A directory holding a small map file; returns it and a snapshot function of its files."""
    harm = np.random.default_rng(11).uniform(0.0, 0.5, (7, 6))
    m = tmp_path / "m.csv"
    np.savetxt(m, harm, delimiter=",")

    def snapshot() -> dict:
        return {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    return tmp_path, m, snapshot


def _one_line(capsys, needle: str) -> str:
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err, err
    return err


def _full_disk(monkeypatch):
    """Every text write puts half its text on disk, then fails as a full disk does."""
    real = pathlib.Path.write_text

    def write_text(self, data, *args, **kwargs):
        real(self, data[: len(data) // 2], *args, **kwargs)
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(pathlib.Path, "write_text", write_text)


@pytest.mark.parametrize("n, needle", [("-1", "at least 0, got -1"), ("0", "no plan arrives within 0 steps")])
def test_plot_point_without_a_plan_leaves_no_file(work, capsys, n, needle):
    d, m, snapshot = work
    before = snapshot()
    argv = ["front", "--map", str(m), "--robots", "2", "--plot", str(d / "f.png"), "--plot-point", n,
            str(d / "g.png"), "--html", str(d / "f.html")]
    assert main(argv) == 2
    _one_line(capsys, needle)
    assert snapshot() == before  # no f.png, g.png, f.html, nor a temporary file; the map unchanged


def test_a_negative_plot_point_is_refused_before_any_work(work, capsys, monkeypatch):
    d, m, snapshot = work
    import sraf.cli.front as front_cli

    monkeypatch.setattr(front_cli, "run_front", lambda *a, **k: pytest.fail("planned before the check"))
    assert main(["front", "--map", str(m), "--plot-point", "-3", str(d / "g.png")]) == 2
    _one_line(capsys, "--plot-point")


def test_ctrl_c_between_the_outputs_of_front_leaves_none(work, capsys, monkeypatch):
    d, m, snapshot = work
    before = snapshot()
    import sraf.plot.viewer as viewer

    def interrupted(*args, **kwargs):
        assert (d / "f.png").exists()  # the first output was written: the interruption comes between two
        raise KeyboardInterrupt

    monkeypatch.setattr(viewer, "save_html", interrupted)
    argv = ["front", "--map", str(m), "--robots", "2", "--plot", str(d / "f.png"), "--html", str(d / "f.html")]
    assert main(argv) == 130
    assert capsys.readouterr().err.strip() == "sraf: interrupted"
    assert snapshot() == before


def test_a_failing_second_output_of_front_removes_the_first(work, capsys, monkeypatch):
    d, m, snapshot = work
    before = snapshot()
    _full_disk(monkeypatch)  # the viewer is text: its write fails, after the PNG was written
    argv = ["front", "--map", str(m), "--robots", "2", "--plot", str(d / "f.png"), "--html", str(d / "f.html")]
    assert main(argv) == 2
    _one_line(capsys, f"{d / 'f.html'}: No space left on device")
    assert snapshot() == before


def test_a_full_disk_under_view_and_plan_html_leaves_no_partial_page(work, capsys, monkeypatch):
    d, m, snapshot = work
    assert main(["plan", "--map", str(m), "--robots", "2", "--json"]) == 0
    res = d / "r.json"
    res.write_text(capsys.readouterr().out)
    before = snapshot()
    _full_disk(monkeypatch)
    assert main(["view", str(res), "--map", str(m), "-o", str(d / "o.html")]) == 2
    _one_line(capsys, f"{d / 'o.html'}: No space left on device")
    assert snapshot() == before
    assert main(["plan", "--map", str(m), "--robots", "2", "--html", str(d / "p.html"), "-q"]) == 2
    _one_line(capsys, f"{d / 'p.html'}: No space left on device")
    assert snapshot() == before


def test_a_full_disk_under_save_scenario_removes_the_plan_s_pictures(work, capsys, monkeypatch):
    d, m, snapshot = work
    before = snapshot()
    real = pathlib.Path.write_text

    def write_text(self, data, *args, **kwargs):  # the viewer's page is written; the scenario's TOML is not
        if self.suffix == ".toml":
            real(self, data[:10], *args, **kwargs)
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return real(self, data, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "write_text", write_text)
    argv = ["plan", "--map", str(m), "--robots", "2", "--html", str(d / "p.html"), "--plot", str(d / "p.png"),
            "--save-scenario", str(d / "s.toml"), "-q"]
    assert main(argv) == 2
    _one_line(capsys, f"{d / 's.toml'}: No space left on device")
    assert snapshot() == before


def test_outputs_that_existed_before_are_not_removed(work, capsys, monkeypatch):
    d, m, snapshot = work
    (d / "f.png").write_bytes(b"an older picture")
    before = snapshot()
    _full_disk(monkeypatch)
    argv = ["front", "--map", str(m), "--robots", "2", "--plot", str(d / "f.png"), "--html", str(d / "f.html")]
    assert main(argv) == 2
    capsys.readouterr()
    after = snapshot()
    assert set(after) == set(before)  # f.png stays (rewritten: it is the user's name), f.html never appears
    assert after["f.png"].startswith(b"\x89PNG")


def test_ctrl_c_while_the_cli_starts_is_exit_130(capsys, monkeypatch):
    # the first thing main() loads raises KeyboardInterrupt, as a Ctrl-C at that moment would
    fake = types.ModuleType("sraf.search.compiling")

    def set_notice(notice):
        if notice is not None:
            raise KeyboardInterrupt

    fake.set_notice = set_notice
    fake.NOTICE = "sraf: compiling"  # what the notice says (read before it is set)
    monkeypatch.setitem(sys.modules, "sraf.search.compiling", fake)
    monkeypatch.setattr(sraf.search, "compiling", fake, raising=False)
    assert main(["plan", "--help"]) == 130
    assert capsys.readouterr().err.strip() == "sraf: interrupted"


def test_every_output_succeeds_together(work, capsys):
    d, m, snapshot = work
    argv = ["front", "--map", str(m), "--robots", "2", "--plot", str(d / "f.png"), "--plot-point", "30",
            str(d / "g.png"), "--html", str(d / "f.html"), "--json"]
    assert main(argv) == 0
    front = json.loads(capsys.readouterr().out)
    assert front["points"] and {"f.png", "g.png", "f.html"} <= set(snapshot())
    assert not [n for n in snapshot() if n.startswith(".")]  # no temporary file
