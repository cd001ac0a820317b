"""Benchmark: milliseconds per simulated cycle of a sine rig test, CasADi (CVODES, IDAS) vs scipy BDF,
for every registered topology.

The twin-tube test is the CLI's ``shockid simulate damper --sine 50mm 2Hz`` (peak velocity
0.63 m/s); the smaller FSAE dampers run the same peak velocity at an amplitude of 60 % of their
travel. One discarded start-up cycle and two kept ones, 200 samples per cycle, rtol 1e-6 and atol
1e-8 on the scaled states. scipy's ``solve_ivp(method="BDF")`` integrates the same equations (the
topology's ``equations`` evaluated with numpy floats), on the same scaled states, with the same
tolerances and its own finite-difference Jacobian. Build time (graph, integrator, compilation) is
measured apart from integration time; CasADi timings are the best of ``--repeats`` interleaved
runs (the median is printed too): wall time of the integrator call (the goal's measure) and the
process CPU time (``time.process_time``) of the whole ``DamperRig.sine`` call, steadier than wall
time on a machine shared with other work. Each case also reports the solver's counts per cycle
(steps, right-hand sides, Jacobians) and its error against a reference integrated at rtol 1e-10,
atol 1e-12: the largest force difference over the kept loop relative to the peak force, the
relative error of either peak force, and of the energy per cycle. The machinery's floor: the same
CVODES through CasADi on a trivial 5-state ODE, its time per step (:func:`machinery_floor`). Usage::

    python scripts/bench_simulate.py [--json] [--repeats 20] [--topology NAME]
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

import numpy as np

from shockid.core.params import flatten
from shockid.dampers.registry import TOPOLOGIES, default_parameters, model_for
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings
from shockid.simulation.symbolic import WORK_SCALE, SymbolicRig

RTOL, ATOL = 1e-6, 1e-8
REFERENCE_RTOL, REFERENCE_ATOL = 1e-10, 1e-12
KEPT, DISCARD, POINTS = 2, 1, 200
GOAL_MS_PER_CYCLE, GOAL_SPEEDUP = 0.6, 150.0  # issue 13: at most 0.6 ms per cycle, 150 x scipy BDF
PEAK_VELOCITY, LARGEST_AMPLITUDE = 2 * math.pi * 0.05 * 2.0, 0.05  # m/s, m: the CLI's 50 mm at 2 Hz
CASADI_CASES = (("cvodes", False), ("cvodes", True), ("idas", False), ("idas", True))


def sine(rig: DamperRig, amplitude: float, frequency: float):
    return rig.sine(amplitude, frequency, cycles=KEPT, discard_cycles=DISCARD, points_per_cycle=POINTS)


def sine_test(params) -> tuple[float, float]:
    """Amplitude [m] and frequency [Hz] of the benchmark sine for a parameter set."""
    travel = model_for(params).travel(params)
    amplitude = min(LARGEST_AMPLITUDE, 0.6 * min(travel.compression, travel.rebound))
    return amplitude, PEAK_VELOCITY / (2 * math.pi * amplitude)


def timed_sine(rig: DamperRig, amplitude: float, frequency: float):
    """The sine result and the process CPU time [s] of the whole call."""
    start = time.process_time()
    result = sine(rig, amplitude, frequency)
    return result, time.process_time() - start


def solver_counts(rig: DamperRig, amplitude: float, frequency: float) -> dict:
    """CVODES/IDAS counts per simulated cycle of one run of the benchmark sine."""
    cycles = KEPT + DISCARD
    integrator, constants_of = rig.symbolic.sine_states(cycles, POINTS, rig.settings)
    p = np.concatenate([rig.values, [amplitude, frequency]])
    x0 = np.append(np.asarray(rig.symbolic.initial(rig.values)).ravel(), 0.0)
    integrator(x0=x0, p=np.concatenate([p, np.asarray(constants_of(p)).ravel()]))
    stats = integrator.stats()
    return {"steps_per_cycle": stats["nsteps"] / cycles, "rhs_per_cycle": stats["nfevals"] / cycles,
            "jacobians_per_cycle": stats.get("n_call_jacF", stats["nlinsetups"]) / cycles,
            "error_test_failures_per_cycle": stats["netfails"] / cycles}


def errors(result, reference) -> dict:
    """Errors of a sine result against the tight-tolerance reference (same sample times)."""
    scale = np.max(np.abs(reference.force))
    return {"loop_error": float(np.max(np.abs(result.force - reference.force)) / scale),
            "peak_error": max(abs(result.peak_compression_force / reference.peak_compression_force - 1),
                              abs(result.peak_rebound_force / reference.peak_rebound_force - 1)),
            "energy_error": abs(result.energy_per_cycle / reference.energy_per_cycle - 1)}


def casadi_cases(params, amplitude: float, frequency: float, repeats: int, reference) -> list[dict]:
    """Build each case once (timed), then integrate in ``repeats`` rounds through the public
    :class:`DamperRig`, one run per case and round, so that machine load affects all cases alike."""
    rigs = [DamperRig(params, SolverSettings(method=method, rtol=RTOL, atol=ATOL, jit=jit))
            for method, jit in CASADI_CASES]
    firsts = [sine(rig, amplitude, frequency) for rig in rigs]
    runs = [[timed_sine(rig, amplitude, frequency) for rig in rigs] for _ in range(repeats)]
    walls = np.array([[result.wall_time_s for result, _ in round_] for round_ in runs])
    cpus = np.array([[cpu for _, cpu in round_] for round_ in runs])
    cycles = KEPT + DISCARD
    return [{
        "name": f"casadi {method}" + (" jit" if jit else ""),
        "build_s": first.build_time_s,
        "ms_per_cycle": float(walls[:, i].min()) / cycles * 1e3,
        "ms_per_cycle_median": float(np.median(walls[:, i])) / cycles * 1e3,
        "cpu_ms_per_cycle": float(cpus[:, i].min()) / cycles * 1e3,
        "cpu_ms_per_cycle_median": float(np.median(cpus[:, i])) / cycles * 1e3,
        "peak_compression_force_N": first.peak_compression_force,
        "peak_rebound_force_N": first.peak_rebound_force,
        "energy_per_cycle_J": first.energy_per_cycle,
        **solver_counts(rig, amplitude, frequency),
        **errors(first, reference),
    } for i, ((method, jit), first, rig) in enumerate(zip(CASADI_CASES, firsts, rigs))]


def scipy_bdf_case(params, amplitude: float, frequency: float) -> dict:
    """The same scaled equations (states and the work state) with a numpy right-hand side."""
    from scipy.integrate import solve_ivp

    model, values = model_for(params), np.array(list(flatten(params).values()))
    scales = np.array(model.state_scales)
    n = scales.size
    omega = 2 * math.pi * frequency * amplitude

    def rhs(tau, y):
        velocity = omega * math.cos(2 * math.pi * tau)
        rates, outputs = model.equations(list(y[:n] * scales), velocity, values)
        return np.append(np.array(rates, dtype=float) / scales, outputs["force"] * velocity / WORK_SCALE) / frequency

    cycles = KEPT + DISCARD
    grid = np.linspace(0.0, cycles, cycles * POINTS + 1)
    y0 = np.append(np.array(model.initial_state(values), dtype=float) / scales, 0.0)
    start, cpu_start = time.perf_counter(), time.process_time()
    sol = solve_ivp(rhs, (0.0, cycles), y0, method="BDF", t_eval=grid, rtol=RTOL, atol=ATOL)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    if not sol.success:
        raise RuntimeError(f"scipy BDF failed: {sol.message}")
    keep = grid >= DISCARD - 1e-12
    force = np.array([model.equations(list(y[:n] * scales), omega * math.cos(2 * math.pi * tau), values)[1]["force"]
                      for tau, y in zip(grid[keep], sol.y.T[keep])])
    work = sol.y[n, keep] * WORK_SCALE
    return {
        "name": "scipy BDF (numpy rhs)",
        "build_s": 0.0,
        "ms_per_cycle": wall / cycles * 1e3,
        "ms_per_cycle_median": wall / cycles * 1e3,
        "cpu_ms_per_cycle": cpu / cycles * 1e3,
        "cpu_ms_per_cycle_median": cpu / cycles * 1e3,
        "peak_compression_force_N": float(max(force.max(), 0.0)),
        "peak_rebound_force_N": float(max(-force.min(), 0.0)),
        "energy_per_cycle_J": float((work[-1] - work[0]) / KEPT),
        "rhs_evaluations": int(sol.nfev),
        "jacobian_evaluations": int(sol.njev),
    }


def machinery_floor(repeats: int, jit: bool) -> dict:
    """CasADi's CVODES on a trivial ODE at the benchmark's tolerances: five decoupled stiff linear
    states (rates 1 to 1e4 per cycle) forced by cosines of 1 to 200 per cycle, output at the benchmark's
    600 points. Its time per step is what the solver and CasADi's call of the right-hand side cost
    before any model work: the floor under the twin-tube's time per step."""
    import casadi as ca

    from shockid.simulation.compiled import build_integrator

    x, tau = ca.SX.sym("x", 5), ca.SX.sym("tau")
    rates = np.array([1.0, 10.0, 100.0, 1e3, 1e4])
    forcing = ca.vertcat(*[ca.cos(2 * np.pi * k * tau) for k in (1, 3, 7, 50, 200)])
    dae = {"x": x, "t": tau, "p": ca.SX.sym("p"), "ode": -ca.DM(rates) * x + 1e3 * forcing}
    cycles = KEPT + DISCARD
    integrator = build_integrator("floor", SolverSettings(rtol=RTOL, atol=ATOL, jit=jit), dae, 0.0,
                                  list(np.linspace(0.0, cycles, cycles * POINTS + 1)))
    integrator(x0=np.zeros(5), p=0.0)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        integrator(x0=np.zeros(5), p=0.0)
        walls.append(time.perf_counter() - start)
    stats = integrator.stats()
    return {"name": "trivial ODE" + (" jit" if jit else ""), "us_per_step": min(walls) / stats["nsteps"] * 1e6,
            "steps": int(stats["nsteps"]), "rhs_per_step": stats["nfevals"] / stats["nsteps"],
            "us_per_rhs_call_inside_casadi": stats.get("t_proc_daeF", float("nan")) / stats["nfevals"] * 1e6}


def peak_agreement(cases: list[dict]) -> float:
    """Largest relative difference of either peak force from the CVODES case."""
    reference = cases[0]
    keys = ("peak_compression_force_N", "peak_rebound_force_N")
    return max(abs(c[k] / reference[k] - 1) for c in cases for k in keys)


def graph_build_time(params) -> float:
    """Seconds to build the symbolic model (SX graph, rate and output functions), shared by all cases."""
    start = time.perf_counter()
    SymbolicRig(model_for(params).name, tuple(flatten(params)))
    return time.perf_counter() - start


def run(topology: str, repeats: int) -> dict:
    params = default_parameters(topology)
    amplitude, frequency = sine_test(params)
    graph = graph_build_time(params)
    reference = sine(DamperRig(params, SolverSettings(rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL)), amplitude, frequency)
    cases = casadi_cases(params, amplitude, frequency, repeats, reference)
    cases.append(scipy_bdf_case(params, amplitude, frequency))
    baseline, cpu_baseline = cases[-1]["ms_per_cycle"], cases[-1]["cpu_ms_per_cycle"]
    for case in cases:
        case["speedup_vs_scipy_bdf"] = baseline / case["ms_per_cycle"]
        case["cpu_speedup_vs_scipy_bdf"] = cpu_baseline / case["cpu_ms_per_cycle"]
        case["meets_goal"] = case["ms_per_cycle"] <= GOAL_MS_PER_CYCLE and case["speedup_vs_scipy_bdf"] >= GOAL_SPEEDUP
    difference = peak_agreement(cases)
    return {
        "topology": topology,
        "test": {"amplitude_m": amplitude, "frequency_Hz": frequency, "cycles_simulated": KEPT + DISCARD,
                 "points_per_cycle": POINTS, "rtol": RTOL, "atol": ATOL, "repeats": repeats,
                 "reference_rtol": REFERENCE_RTOL, "reference_atol": REFERENCE_ATOL},
        "model_graph_build_s": graph,
        "cases": cases,
        "max_peak_force_relative_difference": difference,
        "peaks_agree": difference < 1e-3,
    }


def print_floor(floors: list[dict], reports: list[dict]) -> None:
    """The machinery's time per step against the topologies' (wall time of their CVODES case)."""
    for floor in floors:
        print(f"{floor['name']}: {floor['us_per_step']:.1f} us per step ({floor['steps']} steps, "
              f"{floor['rhs_per_step']:.2f} right-hand sides per step, {floor['us_per_rhs_call_inside_casadi']:.1f} us "
              "per right-hand side as CasADi times it)")
    floor_of = {floor["name"].replace("trivial ODE", "casadi cvodes"): floor for floor in floors}
    for report in reports:
        for case in report["cases"]:
            if case["name"] in floor_of:
                per_step = case["ms_per_cycle"] * 1e3 / case["steps_per_cycle"]
                print(f"{report['topology']} {case['name']}: {per_step:.1f} us per step; at {case['steps_per_cycle']:.0f} "
                      f"steps per cycle the trivial ODE's time per step alone is "
                      f"{floor_of[case['name']]['us_per_step'] * case['steps_per_cycle'] / 1e3:.2f} ms per cycle")


def print_table(report: dict) -> None:
    test = report["test"]
    print(f"{report['topology']}: sine {test['amplitude_m'] * 1e3:g} mm at {test['frequency_Hz']:g} Hz, {test['cycles_simulated']} cycles "
          f"simulated, rtol {test['rtol']:g}, best of {test['repeats']} (scipy: one run)")
    print(f"model graph build (once, shared): {report['model_graph_build_s'] * 1e3:.0f} ms; "
          "build s below: integrator construction (and C compilation with jit)")
    print(f"{'case':<22}{'build s':>8}{'ms/cycle':>10}{'median':>10}{'cpu ms':>10}{'x BDF':>7}{'cpu x':>7}"
          f"{'steps':>6}{'rhs':>6}{'jac':>5}{'loop err':>9}{'peak err':>9}{'F_comp N':>9}{'F_reb N':>9}")
    for c in report["cases"]:
        counts = (f"{c['steps_per_cycle']:>6.0f}{c['rhs_per_cycle']:>6.0f}{c['jacobians_per_cycle']:>5.0f}"
                  f"{c['loop_error']:>9.1e}{c['peak_error']:>9.1e}" if "loop_error" in c else f"{'':>35}")
        print(f"{c['name']:<22}{c['build_s']:>8.3f}{c['ms_per_cycle']:>10.3f}{c['ms_per_cycle_median']:>10.3f}"
              f"{c['cpu_ms_per_cycle']:>10.3f}{c['speedup_vs_scipy_bdf']:>7.0f}{c['cpu_speedup_vs_scipy_bdf']:>7.0f}"
              f"{counts}{c['peak_compression_force_N']:>9.2f}{c['peak_rebound_force_N']:>9.2f}")
    print(f"ms/cycle, median: wall time of the integrator call; cpu ms: process CPU time of the whole sine call; "
          f"steps, rhs, jac: per cycle; errors against rtol {test['reference_rtol']:g}")
    meeting = [c["name"] for c in report["cases"] if c["meets_goal"]]
    print(f"goal (<= {GOAL_MS_PER_CYCLE:g} ms per cycle and >= {GOAL_SPEEDUP:g} x scipy BDF) met by: "
          + (", ".join(meeting) if meeting else "none"))
    verdict = "agree" if report["peaks_agree"] else "DISAGREE"
    print(f"peak forces {verdict}: largest relative difference {report['max_peak_force_relative_difference']:.1e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--repeats", type=int, default=20, help="CasADi runs per case (best is reported)")
    parser.add_argument("--topology", choices=tuple(TOPOLOGIES), help="one topology (default: every one)")
    parser.add_argument("--model-variants", action="store_true",
                        help="also the cost per cycle of temperature and the shim models (bench_temperature.py's table)")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", category=FutureWarning)  # CasADi's numpy-mode notice
    reports = [run(name, args.repeats) for name in ([args.topology] if args.topology else TOPOLOGIES)]
    floors = [machinery_floor(args.repeats, jit) for jit in (False, True)]
    if args.json:
        print(json.dumps({"topologies": reports, "machinery_floor": floors}, indent=2))
        return
    for report in reports:
        print_table(report)
        print()
    print_floor(floors, reports)
    if args.model_variants:
        from bench_temperature import print_variant_table, variant_table

        repeats = max(1, args.repeats // 4)
        print_variant_table(*variant_table([args.topology] if args.topology else TOPOLOGIES, repeats), repeats)


if __name__ == "__main__":
    main()
