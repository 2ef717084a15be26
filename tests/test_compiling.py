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
