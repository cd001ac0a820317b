"""Benchmark: the quarter car with the nonlinear twin-tube damper, shockid (CasADi CVODES) vs scipy.

Two cases, the bundled damper on the seed's Table 1 vehicle: a 3 s run over the seed's bump
(5 cm x 0.2 m at 2.5 m/s) and a 500 m ISO 8608 class C road at 20 m/s (25 s). scipy's
``solve_ivp(method="BDF")`` integrates the same equations (:func:`quarter_car_equations` with
the damper model's ``equations`` and the very same road ``profile`` evaluated on numpy floats), on the
same scaled states with the same work states, the same tolerances and its own finite-difference
Jacobian, with output on the same 1 kHz grid. shockid's time is the integration of a cached
integrator (best of ``--repeats``); its one-off build and the road's one-off sampling are printed
apart. Wall times and, less sensitive to a shared machine, process (CPU) times are compared.
Usage::

    python scripts/bench_quarter_car.py [--json] [--repeats 5] [--road-length 500] [--components 300]
                                        [--exact-lines]

The random road (``--components`` sine lines, the road's default 300) is by default sampled once
on a spline (:func:`shockid.vehicle.road.sample_lines`): its cost no longer grows with the lines.
``--exact-lines`` integrates the sum of sines itself (every line at every step, in both solvers) and
reports how far the sampled road's response is from it.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from shockid.vehicle.quarter_car import WORK_SCALE, QuarterCar, quarter_car_equations, static_damper_force
from shockid.vehicle.metrics import rms
from shockid.vehicle.road import ISO8608_COMPONENTS, Bump, iso8608, sample_lines

GOAL_SPEEDUP = 30.0  # issue 5: at least 30 times faster than scipy solve_ivp


def scipy_run(car: QuarterCar, road, duration: float) -> tuple[float, float, np.ndarray, object]:
    """Wall and process time [s], sprung displacement on the grid and the solve_ivp solution."""
    from scipy.integrate import solve_ivp

    law = car.damper
    scales = np.array(car.symbolic(road).scales)
    vehicle, damper = car.vehicle_values, law.values
    static = float(static_damper_force(law, damper))
    n = scales.size

    def rhs(t, y):
        state = list(y[:n] * scales)
        xo, vo = road.profile(t, road.values)
        rates, _, powers = quarter_car_equations(state, xo, vo, vehicle, law, damper, static)
        return np.concatenate([np.array(rates, dtype=float) / scales, np.array(powers, dtype=float) / WORK_SCALE])

    y0 = np.concatenate([np.asarray(car.symbolic(road).initial(car.parameter_vector(road))).ravel()])
    grid = np.linspace(0.0, duration, int(round(duration * 1000)) + 1)
    t0, c0 = time.perf_counter(), time.process_time()
    sol = solve_ivp(rhs, (0.0, duration), y0, method="BDF", t_eval=grid,
                    rtol=car.settings.rtol, atol=car.settings.atol)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return wall, cpu, sol.y[2] * scales[2], sol


def casadi_run(car: QuarterCar, road, duration: float, repeats: int) -> dict:
    """The first run (with the build) and the best wall and process times [s] of ``repeats`` more
    (the process time spans the whole ``simulate`` call: the integration and the output map)."""
    first = car.simulate(road, duration=duration)
    walls, cpus = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        walls.append(car.simulate(road, duration=duration).wall_time_s)
        cpus.append(time.process_time() - c0)
    return {"result": first, "build_s": first.build_time_s, "wall_s": min(walls), "median_s": float(np.median(walls)),
            "cpu_s": min(cpus)}


def case(name: str, road, duration: float, repeats: int, sampling_s: float | None = None) -> dict:
    car = QuarterCar()
    shockid = casadi_run(car, road, duration, repeats)
    scipy_wall, scipy_cpu, scipy_sprung, sol = scipy_run(car, road, duration)
    sprung = shockid["result"]["sprung_displacement"]
    return {
        "case": name, "simulated_s": duration, "road_sampling_s": sampling_s,
        "shockid_wall_s": shockid["wall_s"], "shockid_median_s": shockid["median_s"],
        "shockid_cpu_s": shockid["cpu_s"], "shockid_build_s": shockid["build_s"],
        "scipy_bdf_wall_s": scipy_wall, "scipy_bdf_cpu_s": scipy_cpu,
        "scipy_rhs_evaluations": int(sol.nfev), "scipy_jacobians": int(sol.njev),
        "speedup": scipy_wall / shockid["wall_s"], "speedup_cpu": scipy_cpu / shockid["cpu_s"],
        "sprung_max_difference_rel": float(np.max(np.abs(sprung - scipy_sprung)) / np.max(np.abs(sprung))),
        "result": shockid["result"],
    }


def sampled_against_exact(sampled, exact) -> dict:
    """Relative deviation of the sampled road's response from the exact lines' (RMS and largest
    difference over the stationary window, relative to the exact RMS)."""
    window = exact.stationary_window()
    out = {}
    for signal in ("sprung_acceleration", "tyre_force_dynamic"):
        a, b = exact[signal][window], sampled[signal][window]
        out[signal] = {"rms_rel": abs(rms(b) / rms(a) - 1), "max_rel": float(np.max(np.abs(b - a)) / rms(a))}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--repeats", type=int, default=5, help="shockid runs per case (best is kept)")
    parser.add_argument("--road-length", type=float, default=500.0, help="ISO 8608 road length [m]")
    parser.add_argument("--components", type=int, default=ISO8608_COMPONENTS, help="sine lines of the ISO 8608 road")
    parser.add_argument("--exact-lines", action="store_true",
                        help="integrate the ISO 8608 road's sum of sines itself (not sampled on a spline)")
    args = parser.parse_args(argv)
    speed = 20.0
    duration = args.road_length / speed
    lines = iso8608("C", speed, args.road_length, seed=1, components=args.components, sampled=False)
    t0 = time.perf_counter()
    sampled = sample_lines(lines)
    sampling = time.perf_counter() - t0
    name = f"ISO 8608 class C, {args.road_length:g} m at {speed:g} m/s, {args.components} lines"
    iso = (case(f"{name}, exact lines", lines, duration, max(1, args.repeats // 2)) if args.exact_lines else
           case(f"{name}, sampled ({sampled.values.size - 5} knots)", sampled, duration,
                max(1, args.repeats // 2), sampling))
    rows = [case("bump 5 cm x 0.2 m at 2.5 m/s, 3 s", Bump(0.05, 0.2, 2.5), 3.0, args.repeats), iso]
    deviation = (sampled_against_exact(QuarterCar().simulate(sampled, duration=duration), iso["result"])
                 if args.exact_lines else None)
    for r in rows:
        r.pop("result")
    if args.json:
        print(json.dumps({"goal_speedup": GOAL_SPEEDUP, "cases": rows, "sampled_vs_exact": deviation}, indent=2))
        return 0
    for r in rows:
        verdict = "meets" if r["speedup"] >= GOAL_SPEEDUP else "misses"
        sampling = f", road sampled once in {r['road_sampling_s'] * 1e3:.0f} ms" if r["road_sampling_s"] else ""
        print(f"{r['case']}: shockid {r['shockid_wall_s'] * 1e3:.1f} ms (build {r['shockid_build_s'] * 1e3:.0f} ms"
              f"{sampling}), scipy BDF {r['scipy_bdf_wall_s']:.2f} s ({r['scipy_rhs_evaluations']} evaluations): "
              f"{r['speedup']:.0f} x faster ({verdict} the {GOAL_SPEEDUP:.0f} x goal; {r['speedup_cpu']:.0f} x in "
              f"process time); sprung difference {r['sprung_max_difference_rel']:.1e} of its peak")
    if deviation:
        print("sampled road against the exact lines: " + "; ".join(
            f"{k} RMS {v['rms_rel']:.1e}, largest difference {v['max_rel']:.1e} of the RMS" for k, v in deviation.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
