"""Threads for independent integrations: same numbers as serial, order kept, errors raised, the
thread count checked; CasADi runs without Python's GIL, so threads really overlap."""

from __future__ import annotations

import threading
import time

import casadi as ca
import numpy as np
import pytest

from shockid.core.errors import InputError
from shockid.core.threads import THREADS_ENV, beside, thread_count
from shockid.dampers.registry import default_parameters
from shockid.fitting.loops import prepare_sine_loop
from shockid.fitting.problem import FitProblem
from shockid.simulation.parallel import parallel_map
from shockid.simulation.rig import DamperRig


def test_order_kept_and_the_first_error_raised(monkeypatch):
    monkeypatch.setenv(THREADS_ENV, "2")
    assert parallel_map(lambda k: k * k, range(7)) == [k * k for k in range(7)]

    def failing(k):
        if k == 3:
            raise RuntimeError("integrator failed")
        return k

    with pytest.raises(RuntimeError, match="integrator failed"):
        parallel_map(failing, range(5))


@pytest.mark.parametrize("text", ["0", "two", "-1"])
def test_a_bad_thread_count_is_named(monkeypatch, text):
    monkeypatch.setenv(THREADS_ENV, text)
    with pytest.raises(InputError, match=THREADS_ENV):
        thread_count()


def test_casadi_releases_the_gil_while_it_integrates():
    """A pure-Python thread runs in the middle of one long CVODES call (with the GIL held for the
    whole call it could not run at all between the call's start and end)."""
    x = ca.SX.sym("x", 2)
    f = ca.integrator("f", "cvodes", {"x": x, "ode": ca.vertcat(x[1], -x[0])}, 0.0, 300.0,
                      {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 10 ** 7})
    stamps, stop = [], threading.Event()

    def spin():  # sleeping between stamps: the GIL is free whenever CasADi's thread asks for it back
        while not stop.is_set():
            stamps.append(time.perf_counter())
            time.sleep(0.001)

    spinner = threading.Thread(target=spin)
    spinner.start()
    time.sleep(0.05)
    start = time.perf_counter()
    f(x0=[1.0, 0.0])
    end = time.perf_counter()
    stop.set()
    spinner.join()
    margin = 0.25 * (end - start)
    assert end - start > 0.05  # long enough for the switch interval (5 ms) not to matter
    assert any(start + margin < t < end - margin for t in stamps)


def test_threaded_fit_evaluations_equal_serial_ones(monkeypatch):
    """Four tests, two on the same phase grid (one shared CasADi function called from two threads)."""
    truth = default_parameters()
    rig = DamperRig(truth)
    loops = []
    for amplitude, frequency in ((0.05, 1.0), (0.05, 2.0), (0.03, 2.0), (0.05, 3.0)):
        r = rig.sine(amplitude, frequency, cycles=2, points_per_cycle=64, discard_cycles=0)
        loops.append(prepare_sine_loop(r.time, r.displacement, r.force, name=f"{amplitude}/{frequency}"))
    problem = FitProblem(loops, initial=truth, free=("gas.charge_pressure", "rebound_valve.bleed_area"))
    theta = np.array([0.05, -0.1])
    results = {}
    for threads in ("1", "2"):
        monkeypatch.setenv(THREADS_ENV, threads)
        results[threads] = [problem.model_forces(theta) for _ in range(3)]
    for serial, threaded in zip(results["1"], results["2"]):
        for (f1, j1), (f2, j2) in zip(serial, threaded):
            assert np.array_equal(f1, f2) and np.array_equal(j1, j2)


def test_a_threaded_velocity_sweep_equals_serial_sines_and_leaves_the_streams_alone(monkeypatch):
    import sys

    monkeypatch.setenv(THREADS_ENV, "2")
    streams = (sys.stdout, sys.stderr)
    rig = DamperRig(default_parameters())
    velocities = [0.1, 0.3, 0.6, 1.0]
    sweep = rig.velocity_sweep(velocities, stroke=0.05, points_per_cycle=100)
    assert (sys.stdout, sys.stderr) == streams
    for v, force in zip(velocities, sweep.rebound_force):
        single = rig.sine(0.025, v / (2 * np.pi * 0.025), cycles=1, points_per_cycle=100)
        assert force == single.peak_rebound_force


@pytest.mark.parametrize("threads", ["1", "2"])
def test_a_task_beside_runs_on_a_second_thread_only_where_threads_are_allowed(monkeypatch, threads):
    monkeypatch.setenv(THREADS_ENV, threads)
    started = threading.Event()

    def task():
        started.set()
        return threading.current_thread()

    with beside(task) as result:
        if threads == "2":
            assert started.wait(5)  # running while the block runs
        else:
            assert started.is_set()  # done before the block
    assert (result() is threading.current_thread()) == (threads == "1")
