"""Benchmark: fit 4 sine tests with 5 free parameters from a 30 % perturbed start.

Compares, in one run and on the same seeded synthetic data (0.5 % force noise), shockid's
trust-region least squares (exact forward sensitivities), shockid's IPOPT with the
Gauss-Newton Hessian, the periodic method (fit()'s default: the periodic collocation loops solved
by Newton per test, trf on the parameters; its time is the one the 1 s goal is judged by), and the
baseline a user might write: scipy ``least_squares`` with a
finite-difference Jacobian over ``solve_ivp`` (BDF) with a numpy right-hand side of the same
equations. Prints wall time, process CPU time (``time.process_time``, all threads: steadier than
wall time on a shared machine), iterations and the ratios. The trf fit runs three times: with the
default settings (the compiled right-hand side and Jacobian, the tests on threads), interpreted
(``jit=False``), the in-run baseline of the compiled path, and on one thread (``SHOCKID_THREADS=1``),
the baseline of the threads per test; ``--accuracy`` adds a trf fit at rtol 1e-10 and prints how far
the default fit's estimates are from it. Usage::

    python scripts/bench_fit.py [--json] [--skip-baseline] [--skip-ipopt] [--accuracy]

The baseline takes a few minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import math
import time

import numpy as np

from shockid.dampers.registry import default_parameters, model_for
from shockid.fitting.loops import prepare_sine_loop
from shockid.fitting.problem import FitProblem, fit
from shockid.core.params import flatten, with_values
from shockid.simulation.rig import DamperRig
from shockid.core.threads import THREADS_ENV, thread_count
from shockid.simulation.settings import SolverSettings

FREE = ("gas.charge_pressure", "friction.coulomb_force", "rebound_valve.bleed_area", "rebound_valve.stack",
        "compression_valve.bleed_area")
TESTS = ((0.05, 1.0), (0.05, 2.0), (0.05, 4.0), (0.05, 6.0))
SAMPLES_PER_CYCLE = 128
GOAL_SECONDS, GOAL_SPEEDUP = 1.0, 20.0  # issue 13: at most 1 s; issue 2: 20 x the baseline
FIT_TOLERANCES = {"rtol": 1e-7, "atol": 1e-9}  # FitProblem's default settings


def truth():
    t = with_values(default_parameters(), {"gas.charge_pressure": 0.45e6, "friction.coulomb_force": 40.0,
                                       "rebound_valve.bleed_area": 3e-7, "compression_valve.bleed_area": 1.5e-7})
    return with_values(t, {"rebound_valve.stack": tuple(1.1 * x for x in t.rebound_valve.stack)})


def synthetic_loops(parameters, seed: int = 3):
    rig = DamperRig(parameters, SolverSettings(rtol=1e-9, atol=1e-11))
    rng = np.random.default_rng(seed)
    loops = []
    for amplitude, frequency in TESTS:
        r = rig.sine(amplitude, frequency, cycles=2, points_per_cycle=SAMPLES_PER_CYCLE, discard_cycles=0)
        force = r.force + 0.005 * np.max(np.abs(r.force)) * rng.standard_normal(r.force.size)
        loops.append(prepare_sine_loop(r.time, r.displacement, force, name=f"{frequency:g}Hz"))
    return loops


def start_point(t, factor: float = 1.3):
    """The truth ``t`` with every free parameter ``factor`` off."""
    values = {"gas.charge_pressure": factor * t.gas.charge_pressure,
              "friction.coulomb_force": factor * t.friction.coulomb_force,
              "rebound_valve.bleed_area": factor * t.rebound_valve.bleed_area,
              "rebound_valve.stack": tuple(factor * x for x in t.rebound_valve.stack),
              "compression_valve.bleed_area": factor * t.compression_valve.bleed_area}
    return with_values(t, values)


def shockid_case(loops, start, method: str, settings: SolverSettings | None = None, label: str = "") -> dict:
    settings = settings or SolverSettings(**FIT_TOLERANCES)
    problem = FitProblem(loops, initial=start, free=FREE, settings=settings)
    t0 = time.perf_counter()
    fit(FitProblem(loops[:1], initial=start, free=FREE, settings=settings), max_iterations=1, method=method)  # build
    build = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    result = fit(problem, method=method)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"name": f"shockid {method}{label}", "wall_time_s": wall, "cpu_time_s": cpu, "build_s": build,
            "iterations": result.iterations, "evaluations": result.evaluations, "converged": result.converged,
            "cost": float(sum(t.nrmse ** 2 for t in result.tests)),
            "gas.charge_pressure": result.estimates["gas.charge_pressure"].value,
            "estimates": {name: (result.estimates[name].value, result.estimates[name].stderr)
                          for name in FREE if name in result.estimates}}


def one_thread(run):
    """``run()`` with the tests integrated one after another (``SHOCKID_THREADS=1``), the baseline
    of the threads per test."""
    saved = os.environ.get(THREADS_ENV)
    os.environ[THREADS_ENV] = "1"
    try:
        return run()
    finally:
        if saved is None:
            os.environ.pop(THREADS_ENV)
        else:
            os.environ[THREADS_ENV] = saved


def baseline_case(loops, start) -> dict:
    """scipy least_squares (2-point finite differences) over solve_ivp BDF with a numpy RHS."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import least_squares

    problem = FitProblem(loops, initial=start, free=FREE)  # only for the parameter mapping and weights
    model = model_for(start)
    scales = np.array(model.state_scales)
    weights = problem.residual_weights()

    def loop_force(values, loop):
        omega = 2 * math.pi * loop.frequency * loop.amplitude

        def rhs(tau, y):
            rates, _ = model.equations(list(y * scales), omega * math.cos(2 * math.pi * tau), values)
            return np.array(rates, dtype=float) / scales / loop.frequency

        grid, inverse = loop.model_grid()
        t_eval = 1.0 + np.array(grid)
        y0 = np.array(model.initial_state(values), dtype=float) / scales
        sol = solve_ivp(rhs, (0.0, t_eval[-1]), y0, method="BDF", t_eval=t_eval, rtol=1e-7, atol=1e-9)
        if not sol.success:
            return np.full(loop.samples, 1e6)
        force = [model.equations(list(y * scales), omega * math.cos(2 * math.pi * tau), values)[1]["force"]
                 for tau, y in zip(sol.t, sol.y.T)]
        return np.asarray(force)[inverse]

    def residual(theta):
        values = np.array(list(flatten(problem.parameters_at(theta)).values()))
        return np.concatenate([(loop_force(values, loop) - loop.force) * w for loop, w in zip(loops, weights)])

    lower, upper = problem.theta_bounds()
    t0, c0 = time.perf_counter(), time.process_time()
    sol = least_squares(residual, np.zeros(len(FREE)), jac="2-point", bounds=(lower, upper), method="trf",
                        x_scale=1.0, ftol=1e-10, xtol=1e-8, max_nfev=60)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    gas = problem.free_parameters[0].value(sol.x[0])
    return {"name": "baseline scipy least_squares + solve_ivp BDF", "wall_time_s": wall, "cpu_time_s": cpu,
            "iterations": int(sol.nfev), "evaluations": int(sol.nfev * (1 + len(FREE))),
            "converged": bool(sol.success), "cost": float(2 * sol.cost / len(loops)), "gas.charge_pressure": gas}


def estimate_differences(case: dict, reference: dict) -> dict:
    """Per free parameter: |estimate - reference estimate| in the reference's standard errors."""
    return {name: abs(value - reference["estimates"][name][0]) / reference["estimates"][name][1]
            for name, (value, _) in case["estimates"].items()
            if isinstance(value, float) and reference["estimates"][name][1]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--skip-baseline", action="store_true", help="no scipy baseline (it takes minutes)")
    parser.add_argument("--skip-ipopt", action="store_true", help="no IPOPT case")
    parser.add_argument("--accuracy", action="store_true",
                        help="also a trf fit at rtol 1e-10, the estimates' reference")
    args = parser.parse_args()
    t = truth()
    loops = synthetic_loops(t)
    start = start_point(t)
    cases = [shockid_case(loops, start, "trf"),
             shockid_case(loops, start, "trf", SolverSettings(**FIT_TOLERANCES, jit=False), " interpreted"),
             one_thread(lambda: shockid_case(loops, start, "trf", label=" one thread")),
             shockid_case(loops, start, "periodic")]
    if not args.skip_ipopt:
        cases.append(shockid_case(loops, start, "ipopt"))
    if not args.skip_baseline:
        cases.append(baseline_case(loops, start))
    reference, cpu_reference = cases[0]["wall_time_s"], cases[0]["cpu_time_s"]
    for case in cases:
        case["time_ratio_to_trf"] = case["wall_time_s"] / reference
        case["cpu_ratio_to_trf"] = case["cpu_time_s"] / cpu_reference
    default = cases[3]["wall_time_s"]  # the periodic method, fit()'s default
    summary = {"tests": len(loops), "free": list(FREE), "cases": cases,
               "goal": {"seconds": GOAL_SECONDS, "speedup_vs_baseline": GOAL_SPEEDUP},
               "goal_met_seconds": default <= GOAL_SECONDS}
    if args.accuracy:
        tight = shockid_case(loops, start, "trf", SolverSettings(rtol=1e-10, atol=1e-12), " rtol 1e-10")
        summary["tight_reference"] = tight
        summary["estimate_difference_in_standard_errors"] = estimate_differences(cases[0], tight)
    if not args.skip_baseline:
        summary["speedup_vs_baseline"] = cases[-1]["wall_time_s"] / default
        summary["goal_met_speedup"] = summary["speedup_vs_baseline"] >= GOAL_SPEEDUP
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    print(f"{len(loops)} sine tests, {len(FREE)} free parameters, start 30 % off (truth gas charge 450 kPa)")
    for case in cases:
        print(f"  {case['name']:46s} {case['wall_time_s']:7.2f} s wall {case['cpu_time_s']:7.2f} s cpu  "
              f"{case['iterations']:4d} iterations {case['evaluations']:5d} model runs  "
              f"x{case['time_ratio_to_trf']:.1f} "
              f"(cpu x{case['cpu_ratio_to_trf']:.1f})  gas {case['gas.charge_pressure'] / 1e3:.1f} kPa  "
              f"{'converged' if case['converged'] else 'NOT converged'}")
    print(f"threads per test: {thread_count()} (SHOCKID_THREADS); the one-thread trf takes "
          f"{cases[2]['wall_time_s'] / cases[0]['wall_time_s']:.2f} x the wall time of the threaded one")
    print(f"trf build (integrators, compilation on a cache miss) {cases[0]['build_s']:.2f} s; the default "
          f"(periodic) {default:.2f} s, goal: at most {GOAL_SECONDS:g} s wall: "
          f"{'met' if summary['goal_met_seconds'] else 'not met'}")
    if args.accuracy:
        worst = max(summary["estimate_difference_in_standard_errors"].values())
        print(f"default-settings estimates vs a fit at rtol 1e-10: at most {worst:.2e} standard errors apart")
    if "speedup_vs_baseline" in summary:
        print(f"shockid (periodic, the default) is {summary['speedup_vs_baseline']:.0f} x faster than the baseline "
              f"(goal {GOAL_SPEEDUP:.0f} x)")


if __name__ == "__main__":
    main()
