"""Benchmark: the periodic NLP (``method="nlp"``) against single shooting with ``trf``.

Cases (each a function returning table rows, so that ``bench_fit.py`` can import them):

- :func:`benchmark_rows`: 4 synthetic sine tests (0.5 % force noise) x 5 free parameters from a
  30 % perturbed start, as in ``bench_fit.py``;
- :func:`reference_rows`: the shipped reference data (``measurements/reference_damper/``, 13 tests,
  the default free set and the load-cell offset) (``--reference``);
- :func:`real_rows`: the shipped real MR damper, trf and periodic (``--real``);
- :func:`random_start_rows`: the share of seeded random starts (each parameter x1/3 to x3) that
  reach the best cost (``--starts N``), for trf, periodic and nlp.

Each row: method, CPU time of this process (the C compiler's is not counted) and wall time,
iterations, model evaluations, cost, converged, the largest difference of the estimates from trf's
in units of trf's standard errors; for the NLP the build time and IPOPT's CPU split into the NLP's
functions and IPOPT itself (MUMPS). ``nlp jit (compile)`` is the first fit with the NLP's functions
compiled (a cache miss compiles: build_s is wall time), ``nlp jit`` a second one (cache hit).

Measured (issue 11, shared 2-core machine, OMP_NUM_THREADS=1; trf runs the tests' sensitivities on
2 threads, hence its CPU above wall):

==========================  =====================  ==============================================
case                        before (IPOPT inertia)  after
==========================  =====================  ==============================================
4 tests x 5, nlp            42 it, 470 s CPU         17 it, 8.0 s CPU / 7.7 s wall (functions 3.5,
                            (functions 41 s)         IPOPT 3.1, build 0.6)
4 tests x 5, nlp jit        --                       17 it, 5.6 s CPU / 5.3 s wall (functions 0.6,
                                                     IPOPT 2.4, build 1.7; first compile ~30 s)
4 tests x 5, trf            9 it, 5.5 s CPU / 2.6 s wall
13 reference tests, nlp     --                       11 it, 53 s CPU / 52 s wall (functions 16,
                                                     IPOPT 27, build 6.4); jit: 48 s (functions
                                                     3.2, IPOPT 31, first compile 87 s wall)
13 reference tests, trf     14 it, 25 s CPU / 12 s wall
==========================  =====================  ==============================================

``periodic`` (the reduced-space form, fit()'s default: Newton per test on the same collocation
equations, trf on the parameters; :mod:`shockid.fitting.periodic_loop`). After it, the oil-mass
row was corrected (it used stroke 0 instead of the stroke at ``phi_0``) and the mesh placed by
curvature, which moved every periodic estimate; one run of ``--reference --starts 20`` on the
nearly idle machine then gave:

==========================  ==================  =================  ==========================
case                        periodic            trf                nlp
==========================  ==================  =================  ==========================
4 tests x 5 parameters      11 it, 1.4 s wall   9 it, 2.7 s        29 it, 12.8 s (jit 7.4 s)
13 reference tests          12 it, 5.3 s        14 it, 13.4 s      13 it, 42 s (jit 39 s)
estimates vs trf            0.0005 / 0.007 SE   --                 as periodic
20 random starts            20 of 20, 82 s      20 of 20, 78 s     20 of 20, 297 s
==========================  ==================  =================  ==========================

Issue 13 then cut the periodic loop's steps to 256 per cycle at rtol 1e-7 (more for a tighter one),
started Newton from the mesh's own CVODES cycle, and let a densely sampled test keep its samples
inside steps; ``--reference --real --starts 20``, one run on a host whose second core came and went:

==========================  ==================  =================  ==========================
case                        periodic            trf                nlp
==========================  ==================  =================  ==========================
4 tests x 5 parameters      11 it, 1.1 s wall   9 it, 3.7 s        18 it, 4.8 s (jit 3.6 s)
13 reference tests          12 it, 6.4 s        13 it, 13.7 s      14 it, 42 s (jit 30 s)
estimates vs trf            0.001 / 0.002 SE    --                 as periodic
real MR damper (3 tests)    29 it, 4.1 s        24 it, 5.8 s       --
20 random starts            20 of 20, 67 s      20 of 20, 116 s    20 of 20, 204 s
==========================  ==================  =================  ==========================

The older figures below are from before the mass-row and mesh changes.

Same optimum: 4 tests within 0.01 trf standard errors (stderr within 0.05 %); the 13 reference
tests within 0.86 (the stroke-0 mass row and equal steps, both since fixed; stderr 0.3 %).
20 random starts (x1/3 to x3): trf and nlp both reach their best optimum (estimates within 0.1
standard errors) from 20 of 20 starts (1e-6 of the best cost: 7 and 1 of 20, the CVODES scatter);
trf 100 s wall / 163 s CPU, nlp (interpreted, one NLP built per start) 357 s wall / 341 s CPU.
The full-space NLP was 2 times slower than trf on 4 tests (wall) and 4 times on 13. On 13 tests (94699 variables) most of IPOPT's own time was MUMPS's analysis (once
per solve: 25.7 s with the automatic METIS ordering); with AMD (now the default) 8.8 s, and the
whole nlp fit measured 53 s CPU again (IPOPT 20 s, functions 20 s on a more loaded machine), so the
13-test figures above are still the ones to beat. Usage::

    python scripts/bench_nlp.py [--json] [--reference] [--real] [--starts 20]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shockid.dampers.registry import default_parameters, model_class, topology_of
from shockid.fitting.free import FORCE_OFFSET
from shockid.fitting.loops import loops_from_measurements
from shockid.fitting.periodic import solve_periodic
from shockid.fitting.problem import FitProblem, fit

from bench_fit import FREE, start_point, synthetic_loops, truth  # the same benchmark problem (scripts/)

REFERENCE = Path(__file__).resolve().parent.parent / "measurements" / "reference_damper"
COST_MATCH = 1e-6  # relative cost (reported only: below the CVODES recomputation's scatter, ~7e-7)
SAME_OPTIMUM = 0.1  # a start reaches the best optimum when every estimate is within this many standard errors


def _row(case: str, result, cpu: float, reference=None, diagnostics=None) -> dict:
    row = {"case": case, "method": result.method, "cpu_time_s": cpu, "wall_time_s": result.wall_time_s,
           "iterations": result.iterations, "evaluations": result.evaluations, "converged": result.converged,
           "cost": float(sum(t.weight * x.nrmse ** 2 for t, x in zip(result.problem.loops, result.tests)))}
    if diagnostics is not None:
        row.update({k: diagnostics[k] for k in ("build_s", "function_cpu_s", "ipopt_cpu_s")})
    if reference is not None:
        row["max_shift_in_stderr"] = max(abs(e.value - reference.estimates[k].value) / reference.estimates[k].stderr
                                         for k, e in result.estimates.items())
        row["stderr_ratio_max"] = max(abs(e.stderr / reference.estimates[k].stderr - 1)
                                      for k, e in result.estimates.items())
    return row


def _timed(call):
    t0 = time.process_time()
    value = call()
    return value, time.process_time() - t0


def compare(case: str, problem: FitProblem, max_iterations: int = 100, jit: bool = True, nlp: bool = True) -> list[dict]:
    """trf, periodic and (with ``nlp``) nlp on one problem, each from the problem's start; with ``jit``
    also the nlp with its functions compiled (``nlp jit (compile)``: the first call, which compiles on a
    cache miss; ``nlp jit``: a second call, loading the library). CPU is this process's time (the C
    compiler's is not)."""
    lower, upper = problem.theta_bounds()
    start = [np.zeros(problem.theta_size)]
    trf, cpu = _timed(lambda: fit(problem, method="trf", max_iterations=max_iterations))
    rows = [_row(case, trf, cpu)]
    for label in ("periodic (compile)", "periodic"):
        periodic, cpu = _timed(lambda: fit(problem, method="periodic", max_iterations=max_iterations))
        rows.append({**_row(case, periodic, cpu, trf), "method": label})
    variants = ([("nlp", False)] + ([("nlp jit (compile)", True), ("nlp jit", True)] if jit else [])) if nlp else []
    for label, compiled in variants:
        (nlp, diagnostics), cpu = _timed(lambda: solve_periodic(problem, start, lower, upper, max_iterations,
                                                                jit=compiled))
        rows.append({**_row(case, nlp, cpu, trf, diagnostics), "method": label})
    return rows


def benchmark_rows() -> list[dict]:
    t = truth()
    return compare("4 tests x 5 parameters", FitProblem(synthetic_loops(t), initial=start_point(t), free=FREE))


def reference_problem() -> FitProblem:
    from shockid.rigdata.reader import read_rig_series

    loops = loops_from_measurements(read_rig_series([str(REFERENCE / "sine"), str(REFERENCE / "velocity_sweep")],
                                                    None, None))
    initial = default_parameters()
    free = (*model_class(topology_of(initial)).default_free, FORCE_OFFSET)
    return FitProblem(loops, initial=initial, free=free)


def reference_rows() -> list[dict]:
    return compare("reference data (13 tests)", reference_problem())


def real_rows() -> list[dict]:
    """The shipped real MR damper (``measurements/utfsm_mr_damper/``: 3 tests of 2000-3138 sample phases),
    as ``scripts/fit_real_damper.py`` fits it; trf and periodic (the full-space NLP would hold a step per
    sample interval)."""
    from shockid.rigdata.reader import read_rig_series

    from fit_real_damper import COLUMNS, DATA, SIGN

    loops = loops_from_measurements(read_rig_series(DATA, COLUMNS, SIGN))
    initial = default_parameters()
    free = (*model_class(topology_of(initial)).default_free, FORCE_OFFSET)
    return compare("real MR damper (3 tests)", FitProblem(loops, initial=initial, free=free), nlp=False)


def random_start_rows(count: int = 20, seed: int = 0, methods=("trf", "periodic", "nlp")) -> list[dict]:
    """Per method: the share of ``count`` seeded starts (each parameter x1/3 to x3) reaching the
    method's best optimum: every estimate within ``SAME_OPTIMUM`` standard errors of the best-cost
    fit's (the NLP's discretised optimum differs slightly from single shooting's, so each method is
    judged against its own best). The share within 1e-6 of the best cost is reported too: the test
    errors are recomputed by CVODES, whose scatter between fits at the same optimum is ~7e-7."""
    t = truth()
    problem = FitProblem(synthetic_loops(t), initial=start_point(t), free=FREE)
    rng = np.random.default_rng(seed)
    lower, upper = problem.theta_bounds()
    margin = 0.02 * (upper - lower)
    starts = [np.clip(rng.uniform(-np.log(3), np.log(3), problem.theta_size), lower + margin, upper - margin)
              for _ in range(count)]
    rows = []
    for method in methods:
        t0, c0 = time.perf_counter(), time.process_time()
        results = [fit(problem, method=method, theta0=s) for s in starts]
        costs = [float(sum(x.nrmse ** 2 for x in result.tests)) for result in results]
        best = results[int(np.argmin(costs))]
        same = [max(abs(e.value - best.estimates[k].value) / best.estimates[k].stderr
                    for k, e in result.estimates.items()) <= SAME_OPTIMUM for result in results]
        rows.append({"case": f"{count} random starts", "method": method, "share_reaching_best": float(np.mean(same)),
                     "share_within_cost_1e-6": float(np.mean([c <= min(costs) * (1 + COST_MATCH) for c in costs])),
                     "best_cost": min(costs), "wall_time_s": time.perf_counter() - t0,
                     "cpu_time_s": time.process_time() - c0})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--reference", action="store_true", help="also the 13 shipped reference tests")
    parser.add_argument("--starts", type=int, default=0, help="seeded random starts (each parameter x1/3 to x3)")
    parser.add_argument("--real", action="store_true", help="also the shipped real MR damper (trf and periodic)")
    args = parser.parse_args()
    rows = benchmark_rows()
    if args.reference:
        rows += reference_rows()
    if args.real:
        rows += real_rows()
    if args.starts:
        rows += random_start_rows(args.starts)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for row in rows:
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))


if __name__ == "__main__":
    main()
