"""The compile watcher sees real compiles (not cache loads) and calls the notice once per compile of sraf's kernels;
every first run says so on stderr (CLI and library, a terminal or not); ``sraf compile`` compiles every kernel ahead."""

import logging
import os

import pytest
from numba import njit

from sraf.search import compiling


@pytest.fixture(autouse=True)
def _notice_on(monkeypatch):
    """The suite silences the compile notice (tests/conftest.py); here it is what is tested."""
    monkeypatch.setenv("SRAF_COMPILE_NOTICE", "1")


def _kernels_of(module: str):
    """``outer`` calling ``helper``, two njit functions of a module named ``module`` (as if sraf's own)."""
    scope = {"__name__": module, "njit": njit}
    exec("@njit(cache=False)\ndef helper(x):\n    return x + 1\n\n"
         "@njit(cache=False)\ndef outer(x):\n    return helper(x) * 2\n", scope)
    return scope["outer"]


def test_watch_times_a_compile_and_the_notice_fires_once(monkeypatch):
    calls = []
    previous = compiling.set_notice(lambda: calls.append(1))
    try:
        outer = _kernels_of("sraf.search._test_kernel")  # compiling it compiles helper too: one notice
        with compiling.watch() as first:
            assert outer(1) == 4
        with compiling.watch() as again:  # compiled already: nothing to do
            assert outer(2) == 6
    finally:
        compiling.set_notice(previous)
    assert first.seconds > 0.0
    assert again.seconds == 0.0
    assert calls == [1]


def test_the_notice_is_for_sraf_s_kernels_not_the_user_s_numba_code():
    calls = []
    previous = compiling.set_notice(lambda: calls.append(1))
    try:
        users = _kernels_of("my_project.kernels")
        with compiling.watch() as w:  # timed all the same
            assert users(1) == 4
    finally:
        compiling.set_notice(previous)
    assert w.seconds > 0.0 and calls == []


def test_the_environment_silences_the_notice(monkeypatch):
    calls = []
    previous = compiling.set_notice(lambda: calls.append(1))
    monkeypatch.setenv("SRAF_COMPILE_NOTICE", "0")
    try:
        _kernels_of("sraf._test_silenced")(1)
    finally:
        compiling.set_notice(previous)
    assert calls == []


def test_the_library_warns_once_per_process(caplog, monkeypatch):
    monkeypatch.setattr(compiling, "_said", type(compiling._said)())
    previous = compiling.set_notice(compiling._library_notice)
    try:
        with caplog.at_level(logging.WARNING, logger="sraf"):
            _kernels_of("sraf._test_once_a")(1)
            _kernels_of("sraf._test_once_b")(1)
    finally:
        compiling.set_notice(previous)
    said = [r for r in caplog.records if r.name == "sraf"]
    assert [r.getMessage() for r in said] == [compiling.NOTICE]
    assert "sraf compile" in compiling.NOTICE and said[0].levelno == logging.WARNING


def test_watches_nest_and_end():
    @njit(cache=False)
    def f(x):
        return x - 1

    with compiling.watch() as outer:
        with compiling.watch() as inner:
            f(3)
    with compiling.watch() as later:
        pass
    assert outer.seconds == inner.seconds > 0.0
    assert later.seconds == 0.0
    assert compiling._watches == []


def _run_on_a_terminal(cmd, env):
    """Run ``cmd`` with stderr on a pseudo-terminal; (exit code, stdout, stderr)."""
    import pty
    import subprocess

    master, slave = pty.openpty()
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=slave, env=env, timeout=300)
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the terminal closed
            break
        if not chunk:
            break
        err += chunk
    os.close(master)
    return proc.returncode, proc.stdout.decode(), err.decode()


def test_the_cli_says_once_when_it_compiles_and_not_when_cached(tmp_path):
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    cmd = [sys.executable, "-m", "sraf.cli", "plan", "--map", "examples/field.csv", "-q"]
    rc, out, err = _run_on_a_terminal(cmd, env)
    rc2, out2, err2 = _run_on_a_terminal(cmd, env)
    assert rc == rc2 == 0
    assert err.count("compiling the search kernels") == 1
    assert "compiling" not in err2
    assert out.split("steps")[0] == out2.split("steps")[0]  # the same plan (timings differ)
    # not on a terminal (a pipe, a log): the same one line on stderr, stdout the plan only
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cold")
    piped = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert piped.returncode == 0 and piped.stderr.splitlines() == [compiling.NOTICE]
    assert piped.stdout.split("steps")[0] == out.split("steps")[0].replace("\r\n", "\n")
    cached = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert cached.returncode == 0 and cached.stderr == ""


def test_the_library_s_first_call_says_it_compiles(tmp_path):
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    code = "import sraf; print(sraf.plan(sraf.paper_environment(1), 'column').steps)"
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    again = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == again.returncode == 0, first.stderr
    assert first.stderr.splitlines() == [compiling.NOTICE]  # logging's last-resort handler: stderr
    assert again.stderr == "" and first.stdout == again.stdout


def test_sraf_compile_caches_every_kernel_so_that_no_plan_compiles(tmp_path):
    """After ``sraf compile`` every kernel is in numba's cache and the demo compiles nothing.

    Run on the suite's own numba cache (where the other tests compiled most kernels already),
    so that it takes seconds, not minutes; a kernel the tour misses fails it all the same.
    """
    import subprocess
    import sys

    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "sraf", "compile"], capture_output=True, text=True, env=env,
                          timeout=3600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert lines[-1].startswith("sraf compile: every search kernel compiled and cached in ")
    assert not [line for line in lines if "not compiled" in line or "compiling the search" in line]
    assert len([line for line in lines if line.startswith("ready: ")]) == len(compiling._tour())
    check = ("from sraf.search import compiling; ks = compiling.kernels(); "
             "print(len(ks), [k.py_func.__name__ for k in ks if not compiling.cached(k)])")
    out = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, env=env, timeout=600)
    n, missing = out.stdout.strip().split(" ", 1)
    assert int(n) > 20 and missing == "[]"
    demo = subprocess.run([sys.executable, "-m", "sraf", "demo", "-q"], capture_output=True, text=True, env=env,
                          timeout=600)
    assert demo.returncode == 0 and "sraf demo:" in demo.stdout and demo.stderr == ""


def test_cached_is_false_for_a_kernel_never_compiled(tmp_path):
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    check = ("from sraf.search import compiling; ks = compiling.kernels(); "
             "print(sum(compiling.cached(k) for k in ks), len(ks))")
    out = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "0" and int(out.stdout.split()[1]) > 20


def test_a_new_kind_of_plan_reuses_the_compiled_search(tmp_path):
    """A rotating wedge has more moves a layer than a rigid column: it must not compile the search again."""
    import subprocess
    import sys

    code = ("import sraf; m = sraf.paper_environment(1)\n"
            "first = sraf.plan(m, 'column')\n"
            "print(first.stats['seconds_compile'] > 0, [sraf.plan(m, 'wedge', robots=5, rotation_step=45, path=p)"
            ".stats['seconds_compile'] for p in ('pts', 'pmm')])")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True [0.0, 0.0]"


COMPILES = """
import json, sys
from numba.core import event
seen = []

class Record(event.Listener):
    def on_start(self, ev):
        d = ev.data["dispatcher"]
        seen.append([d.py_func.__module__ + "." + d.py_func.__qualname__, str(ev.data["args"])])

    def on_end(self, ev):
        pass

event.register("numba:compile", Record())
import numpy as np
import sraf
m = sraf.paper_environment(1).harm
z = m.copy()
z[8:11] = 0.0  # harm-free rows: the tie-breaking searches
for harm in (m, z):
    sraf.plan(harm, "column", robots=3, rotation_step=90)
    sraf.plan(harm, "column", robots=3, model="continuous")
sraf.front(m, "column", robots=3)
print(json.dumps(seen))
"""


def test_a_cold_start_compiles_each_kernel_once_and_no_error_message_code(tmp_path):
    """What the cold start costs, counted (not timed): each kernel compiles once per kind of plan.

    A literal ``0`` typed first made numba compile the search loops once for ``Literal[int](0)``
    and again for ``int64`` (the first ``sraf.plan`` took 19 s of CPU instead of 10), and a slice
    copy compiled numba's error-message code (2 s of the first ``sraf demo``).
    """
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), SRAF_COMPILE_NOTICE="0")
    proc = subprocess.run([sys.executable, "-c", COMPILES], capture_output=True, text=True, env=env, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    ours = [(name, sig) for name, sig in seen if name.startswith("sraf.")]
    names = {name for name, _ in ours}
    assert {"sraf.search._kernel._nodes_loop",
            "sraf.search._kernel._nodes_ties", "sraf.search._kernel._labels_run",
            "sraf.search._timekernel.sweep_time"} <= names  # the check sees the searches compile
    assert [(name, sig) for name, sig in ours if "Literal" in sig] == []
    assert len(ours) == len(set(ours))  # no kernel compiled twice for one signature
    assert [name for name, _ in seen if "raise_with_shape_context" in name] == []


ASIDE = """
import json, sys
from numba.core import event
seen = []

class Record(event.Listener):
    def on_start(self, ev):
        d = ev.data["dispatcher"]
        seen.append(d.py_func.__module__ + "." + d.py_func.__qualname__)

    def on_end(self, ev):
        pass

event.register("numba:compile", Record())
from sraf.cli import main
code = main(["demo", "-q"])
print(json.dumps([code, seen]), file=sys.stderr)
"""


def test_a_first_demo_compiles_its_search_loop_in_a_second_process(tmp_path):
    """The first ``sraf demo`` compiles the weights here and the search loop aside (sraf.search.aside), into the cache."""
    import json
    import subprocess
    import sys

    cache = tmp_path / "cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), SRAF_COMPILE_ASIDE="1")
    proc = subprocess.run([sys.executable, "-c", ASIDE], capture_output=True, text=True, env=env, timeout=1800)
    code, seen = json.loads(proc.stderr.splitlines()[-1])
    assert code == 0 and "sraf demo:" in proc.stdout
    assert "sraf.model.moves._gather" in seen  # this process compiled the weights
    assert "sraf.search._kernel._labels_run" not in seen  # and loaded the search loop from the cache
    assert list(cache.rglob("_kernel._labels_run-*.nbi"))
    again = subprocess.run([sys.executable, "-m", "sraf", "demo", "-q"], capture_output=True, text=True,
                           env=dict(env, SRAF_COMPILE_ASIDE="0"), timeout=600)
    assert again.stdout.split("\n")[:18] == proc.stdout.split("\n")[:18]  # the plan (its seconds aside)


def test_a_plan_loads_no_scipy_linalg_and_blas_still_compiles_after():
    """numba's start-up asks scipy.linalg for BLAS (0.2-0.5 s): sraf answers it; a BLAS kernel still imports it."""
    import subprocess
    import sys

    code = ("import sys, numpy as np, numba, sraf\n"
            "sraf.plan(sraf.paper_environment(1), 'column')\n"
            "before = 'scipy.linalg' in sys.modules\n"
            "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
            "print(before, dot(np.arange(3.0), np.arange(3.0)), 'scipy.linalg' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "5.0", "True"]


NESTED = """
import json
from numba.core import event
seen, depth = [], [0]

class Record(event.Listener):
    def on_start(self, ev):
        d = ev.data["dispatcher"]
        seen.append([depth[0], d.py_func.__module__ + "." + d.py_func.__qualname__])
        depth[0] += 1

    def on_end(self, ev):
        depth[0] -= 1

event.register("numba:compile", Record())
import sraf
sraf.plan(sraf.paper_environment(1).harm)  # discrete, default settings: the tie-breaking node search
print(json.dumps(seen))
"""


def test_a_cold_discrete_plan_compiles_only_the_search_loops_not_a_compiled_caller(tmp_path):
    """The discrete search's set-up is Python: what compiles is its loop and the loops it calls (counted, not timed).

    A compiled caller (``search_nodes`` as it was) linked the loops into its own module, optimised and
    compiled them once more, and compiled numba's array code for its allocations: seconds of CPU.
    """
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), SRAF_COMPILE_NOTICE="0")
    proc = subprocess.run([sys.executable, "-c", NESTED], capture_output=True, text=True, env=env, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout)
    kernel = "sraf.search._kernel."
    outer = {name for depth, name in seen if depth == 0 and name.startswith(kernel)}
    assert kernel + "_nodes_loop" in outer and kernel + "search_nodes" not in outer
    i = next(i for i, (depth, name) in enumerate(seen) if depth == 0 and name == kernel + "_nodes_loop")
    inside = []
    for depth, name in seen[i + 1:]:
        if depth == 0:
            break
        inside.append(name)
    assert {kernel + "_nodes_run", kernel + "_nodes_ties"} <= set(inside)
    assert [name for name in inside if not name.startswith(kernel)] == []  # no numba array code
    assert {kernel + name for name in ("_deltas", "_grow")}.isdisjoint(inside)  # no set-up
