"""Ctrl-C stops a long search within a fraction of a second (compiled code cannot see signals)."""

import os
import signal
import threading
import time

import numpy as np
import pytest
from numba import njit

import sraf
from sraf import interrupt
from sraf.model.lattice import build_lattice
from sraf.model.moves import move_model
from sraf.search import pipeline
from sraf.search._kernel import CHECK_EVERY, search_edges, search_nodes


@pytest.fixture(scope="module")
def big():
    tmap = sraf.ThreatMap(np.random.default_rng(0).uniform(0.01, 0.5, (200, 200)))
    lat = build_lattice(tmap, sraf.make_formation("column", robots=1))
    return tmap, lat


def _args(lat, weights, stop_value):
    h, w = lat.shape
    dst, dr, dc = lat.move_arrays()
    pred = np.empty(lat.n_poses, dtype=np.int32)
    src = np.array([(h - 1) * w + w // 2])
    goal = np.zeros(lat.n_poses, dtype=bool)
    goal[w // 2] = True
    stop = np.array([stop_value], dtype=np.uint8)
    return h, w, dst, dr, dc, pred, src, goal, stop


@pytest.mark.parametrize("stop_value", [0, 1])
def test_kernels_stop_at_their_first_check_when_the_flag_is_up(big, stop_value):
    tmap, lat = big
    nw = move_model("discrete").weights(lat, tmap, "tspr")
    h, w, dst, dr, dc, pred, src, goal, stop = _args(lat, nw, stop_value)
    goal_bit = nw.legal.dtype.type(1) << nw.legal.dtype.type(lat.moves_per_layer)
    flags = nw.legal.copy()
    flags[goal] |= goal_bit
    node, _, settled = search_nodes(nw.node_cost, flags, dst, dr, dc, lat.layer_start, h, w, src,
                                    nw.node_cost[src], False, np.inf, pred, lat.travel, None, stop)
    ew = move_model("continuous").weights(lat, tmap, "tspr")
    node_e, _, settled_e = search_edges(ew.cost, dst, dr, dc, lat.layer_start, src, np.zeros(1), goal, False,
                                        np.inf, pred, lat.travel, None, stop)
    if stop_value:
        assert (node, settled) == (-2, CHECK_EVERY + 1)
        assert (node_e, settled_e) == (-2, CHECK_EVERY + 1)
    else:  # the goal is 199 rows away: far more than one check's worth of nodes settle first
        assert node == node_e == w // 2 and settled > CHECK_EVERY + 1 and settled_e > CHECK_EVERY + 1


def test_ctrl_c_reaches_the_caller_while_a_kernel_runs_in_its_worker(monkeypatch):
    seen = {}

    def kernel(a, b, stop):  # stands in for compiled code: it only sees the stop flag
        t0 = time.monotonic()
        while not stop[0]:
            if time.monotonic() - t0 > 30:  # far above the 0.3 s it waits for (its latency: bench B12)
                return "ran to the end"
            time.sleep(0.001)
        seen["stopped_at"] = time.monotonic()
        return -2, np.inf, 0

    def ctrl_c():
        seen["sent_at"] = time.monotonic()
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(interrupt, "WORKER_ABOVE", 0)
    # Python's own Ctrl-C handler, as a terminal gives it: a process started in the background by a
    # shell without job control inherits SIGINT ignored, and would never see the signal
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer = threading.Timer(0.3, ctrl_c)
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            interrupt.interruptible(kernel, 10, None, None)
    finally:
        signal.signal(signal.SIGINT, previous)
    # the kernel was stopped by its flag, raised after the signal, not by running out
    assert "stopped_at" in seen and seen["stopped_at"] >= seen["sent_at"]


def test_a_kernel_error_in_the_worker_is_raised_in_the_caller(monkeypatch):
    def kernel(stop):
        raise ZeroDivisionError("from the worker")

    monkeypatch.setattr(interrupt, "WORKER_ABOVE", 0)
    with pytest.raises(ZeroDivisionError, match="from the worker"):
        interrupt.interruptible(kernel, 10)


def test_threaded_and_inline_searches_give_the_same_plan(monkeypatch):
    harm = sraf.paper_environment(2)
    inline = sraf.plan(harm, "wedge", rotation_step=90, model="continuous", path="pmm")
    monkeypatch.setattr(interrupt, "WORKER_ABOVE", 0)
    threaded = sraf.plan(harm, "wedge", rotation_step=90, model="continuous", path="pmm")
    assert threaded == inline


@njit(nogil=True, cache=False)
def _spin(release, scratch):
    """Stands in for a long compiled phase before the search (the weights' loops): it never sees a signal.

    It runs until ``release[0]`` is set; the store into ``scratch`` (which could alias it) makes the
    loop read the flag each time round.
    """
    i = 0
    while release[0] == 0:
        scratch[i % scratch.shape[0]] += 1
        i += 1
    return i


def test_ctrl_c_is_raised_while_the_phase_before_the_search_still_runs(monkeypatch):
    # the weights of a 1500 x 1500 continuous plan are 13 s of compiled loops: Ctrl-C waited for them
    # (12.6 s).  Now they run in a worker and the caller raises at once, the phase still running.
    release = np.zeros(1, dtype=np.uint8)
    scratch = np.zeros(64, dtype=np.uint8)
    _spin(np.ones(1, dtype=np.uint8), scratch)  # compiled before the signal is sent
    state = {}
    real = pipeline.build_lattice

    def slow_lattice(*args, **kwargs):
        state["ran"] = _spin(release, scratch)  # until the test releases it
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "build_lattice", slow_lattice)
    monkeypatch.setattr(interrupt, "WORKER_ABOVE", 0)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    guard = threading.Timer(15.0, lambda: release.__setitem__(0, 1))  # ends the phase if nothing else does
    try:
        timer.start()
        guard.start()
        with pytest.raises(KeyboardInterrupt):
            sraf.plan(np.full((6, 6), 0.1), "column", robots=1)
        # raised while the phase still ran (nothing had released it): it did not wait for its end
        assert release[0] == 0 and "ran" not in state
    finally:
        release[0] = 1  # the phase ends in its daemon thread
        timer.cancel()
        guard.cancel()
        signal.signal(signal.SIGINT, previous)


def test_a_phase_in_the_worker_gives_its_value_and_its_errors(monkeypatch):
    monkeypatch.setattr(interrupt, "WORKER_ABOVE", 0)
    assert interrupt.in_worker(lambda a, b=0: a + b, 2, b=3) == 5
    with pytest.raises(MemoryError, match="in the worker"):
        interrupt.in_worker(lambda: (_ for _ in ()).throw(MemoryError("in the worker")))
    seen = []
    threading.Thread(target=lambda: seen.append(interrupt.in_worker(threading.current_thread))).start()
    time.sleep(0.2)
    assert seen and seen[0] is not threading.main_thread()  # off the main thread it runs inline
