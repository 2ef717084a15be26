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


def _run_on_a_terminal(cmd, env):
    """Run ``cmd`` with stderr on a pseudo-terminal; (exit code, stdout, stderr)."""
    import os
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
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    cmd = [sys.executable, "-m", "sraf.cli", "plan", "--map", "examples/field.csv", "-q"]
    rc, out, err = _run_on_a_terminal(cmd, env)
    rc2, out2, err2 = _run_on_a_terminal(cmd, env)
    assert rc == rc2 == 0
    assert err.count("compiling the search kernel") == 1
    assert "compiling" not in err2
    assert out.split("steps")[0] == out2.split("steps")[0]  # the same plan (timings differ)
    # not on a terminal (a pipe, a log): the plan's output only
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cold")
    piped = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert piped.returncode == 0 and piped.stderr == ""


def test_a_new_kind_of_plan_reuses_the_compiled_search(tmp_path):
    """A rotating wedge has more moves a layer than a rigid column: it must not compile the search again."""
    import os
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
