"""Ctrl-C anywhere in the command line is "sraf: interrupted" and exit 130 (issue 24, item 12).

A Ctrl-C while the command starts used to kill it by signal (exit -2, with a
traceback): ``import sraf`` loaded numpy and numba before ``main`` had its
handler.  One while numpy loads can come out as numpy's ImportError.  One
while the finished process exits killed it by signal after its work was done.
Each case is made exactly (the signal sent by the process to itself at that
moment), not by timing.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sraf
from sraf.cli import main

SRC = str(Path(sraf.__file__).resolve().parent.parent)

#: a child that sends itself SIGINT the moment numpy starts loading, then runs the command line
AT_NUMPY = """
import os, signal, sys
class CtrlC:
    def find_spec(self, name, path=None, target=None):
        if name == "numpy":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, CtrlC())
from sraf.cli import main
sys.exit(main())
"""

#: a child whose command succeeds, then gets SIGINT while the process exits
AT_EXIT = """
import os, signal, sys, time
from sraf.cli import main
rc = main()
os.kill(os.getpid(), signal.SIGINT)
time.sleep(0.5)
sys.exit(rc)
"""


def _child(code: str, args, tmp_path):
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=600,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


@pytest.fixture
def map_csv(tmp_path):
    path = tmp_path / "m.csv"
    np.savetxt(path, np.random.default_rng(5).uniform(0.0, 0.5, (6, 6)), delimiter=",")
    return path


def test_import_sraf_cli_loads_no_numpy():
    # so that main's handler is in place before anything slow loads
    r = subprocess.run([sys.executable, "-c", "import sys, sraf.cli, sraf; print(sorted(m for m in sys.modules "
                        "if m.split('.')[0] in ('numpy', 'numba')))"], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=SRC), timeout=600)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


def test_ctrl_c_while_numpy_loads_is_exit_130(map_csv, tmp_path):
    out = tmp_path / "o.html"
    r = _child(AT_NUMPY, ["plan", "--map", str(map_csv), "--html", str(out)], tmp_path)
    assert r.returncode == 130 and r.stderr.strip() == "sraf: interrupted", (r.returncode, r.stderr)
    assert not out.exists()


def test_ctrl_c_while_the_finished_command_exits_keeps_its_exit_code(map_csv, tmp_path):
    out = tmp_path / "o.html"
    r = _child(AT_EXIT, ["plan", "--map", str(map_csv), "--html", str(out), "-q"], tmp_path)
    assert r.returncode == 0 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_a_ctrl_c_a_library_turns_into_its_own_error_is_still_an_interruption(map_csv, tmp_path, capsys,
                                                                                monkeypatch):
    import sraf.cli.front as front_cli

    def interrupted_import(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # the signal's handler raises KeyboardInterrupt here
        except KeyboardInterrupt:  # what numpy does when it is interrupted while it loads
            raise ImportError("PyCapsule_Import could not import module \"datetime\"") from None
        pytest.fail("no KeyboardInterrupt")

    monkeypatch.setattr(front_cli, "run_front", interrupted_import)
    out = tmp_path / "f.png"
    assert main(["front", "--map", str(map_csv), "--plot", str(out)]) == 130
    assert capsys.readouterr().err.strip() == "sraf: interrupted"
    assert not out.exists()
    # the handler is the default one again (main was called with its own argv: not the process's exit)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_error_that_is_no_interruption_is_not_reported_as_one(map_csv, capsys, monkeypatch):
    import sraf.cli.front as front_cli

    def broken(*args, **kwargs):
        raise ImportError("a real bug")

    monkeypatch.setattr(front_cli, "run_front", broken)
    with pytest.raises(ImportError, match="a real bug"):
        main(["front", "--map", str(map_csv)])
