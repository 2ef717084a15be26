"""The compile watcher sees real compiles (not cache loads) and calls the notice once per compile."""

from numba import njit

from sraf.search import compiling


def test_watch_times_a_compile_and_the_notice_fires_once(monkeypatch):
    calls = []
    compiling.set_notice(lambda: calls.append(1))
    try:
        @njit(cache=False)
        def helper(x):
            return x + 1

        @njit(cache=False)
        def outer(x):  # compiling it compiles helper too: one notice, one outermost compile
            return helper(x) * 2

        with compiling.watch() as first:
            assert outer(1) == 4
        with compiling.watch() as again:  # compiled already: nothing to do
            assert outer(2) == 6
    finally:
        compiling.set_notice(None)
    assert first.seconds > 0.0
    assert again.seconds == 0.0
    assert calls == [1]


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


def test_the_cli_says_once_when_it_compiles_and_not_when_cached(tmp_path):
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    cmd = [sys.executable, "-m", "sraf.cli", "plan", "--map", "examples/field.csv", "-q"]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert first.returncode == again.returncode == 0
    assert first.stderr.count("compiling the search kernel") == 1
    assert "compiling" not in again.stderr
    assert first.stdout.split("steps")[0] == again.stdout.split("steps")[0]  # the same plan (timings differ)
