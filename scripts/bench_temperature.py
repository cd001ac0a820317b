"""Benchmark: what temperature and the new shim models cost per simulated cycle (issue 9).

Times ``DamperRig(parameters).sine(0.025, 2.0, cycles=10)`` (25 mm at 2 Hz, one discarded start-up
cycle, 200 samples per cycle, CVODES at rtol 1e-6) for every bundled topology in these variants:

- ``seed law``: ``thermal.laminar_flow = 0`` (the seed's turbulent restriction law), linear plates,
  constant temperature: the closest to the model before issue 9;
- ``viscous``: the default (Reynolds-dependent restrictions at a constant temperature);
- ``viscous 80C``: the same at 80 C;
- ``membrane``: every valve on the large-deflection law (``membrane = 1``);
- ``tapered``: the rebound valve's stack tapered (``stack_diameters``), linear;
- ``crossover``: the rebound valve with a 0.05 mm crossover and one ramp shim behind it (the gap
  closes at high speed);
- ``thermal state``: the lumped thermal model (temperature an extra state);
- ``channel``: a measured-temperature replay (``displacement_series`` with a temperature ramp) of
  the same 10 + 1 cycles, against the same replay without the channel.

Build time (graph and integrator) is excluded: the numbers are the CPU time of the process
(``time.process_time``, which a loaded machine disturbs much less than wall time) per cycle of a
call, the best of ``--repeats`` interleaved runs, with the interpreted (not compiled) model; the
instructions of the rates function (one right-hand-side evaluation) are counted too. ``--before REV`` also times the default sets with the code of a
git revision before issue 9 (exported with ``git archive`` to a temporary folder and run in a
subprocess), the exact "today's model". Usage::

    python scripts/bench_temperature.py [--repeats 5] [--json] [--before 31764ee]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

from shockid.core.params import with_values
from shockid.dampers.components import ThermalMass
from shockid.dampers.registry import TOPOLOGIES, default_parameters
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

AMPLITUDE, FREQUENCY, CYCLES, DISCARD = 0.025, 2.0, 10, 1
SETTINGS = SolverSettings(jit=False)
BEFORE_SNIPPET = """
import json, sys, time
import casadi as ca
from shockid.dampers.registry import default_parameters
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings
rig = DamperRig(default_parameters(sys.argv[1]), SolverSettings(rtol=1e-6, atol=1e-8))
rig.sine(%r, %r, cycles=%d)
times = []
for _ in range(int(sys.argv[2])):
    start = time.process_time()
    rig.sine(%r, %r, cycles=%d)
    times.append(time.process_time() - start)
s = rig.symbolic
print(json.dumps([times, ca.Function("f", [s.z, s.v, s.p], [s.zdot]).n_instructions()]))
""" % (AMPLITUDE, FREQUENCY, CYCLES, AMPLITUDE, FREQUENCY, CYCLES)


def valves_of(parameters) -> list[str]:
    return [name for name, value in vars(parameters).items() if hasattr(value, "stack_diameters")]


def with_crossover(valve):
    """``valve`` with a 0.05 mm crossover at 40 % of its annulus and one ramp shim (its face shim's
    thickness) reaching 90 %."""
    b, a = valve.clamp_radius, valve.outer_radius
    return replace(valve, crossover_diameter=(2 * (b + 0.4 * (a - b)),), crossover_thickness=(0.05e-3,),
                   ramp_stack=(valve.stack[0],), ramp_diameters=(2 * (b + 0.9 * (a - b)),))


def variants(topology: str) -> dict:
    base = default_parameters(topology)
    rebound = base.rebound_valve
    taper = tuple(2 * rebound.outer_radius * (1 - 0.08 * i) for i in range(len(rebound.stack)))
    return {
        "seed law": with_values(base, {"thermal.laminar_flow": 0.0}),
        "viscous": base,
        "viscous 80C": with_values(base, {"thermal.temperature": 353.15}),
        "membrane": with_values(base, {f"{v}.membrane": 1.0 for v in valves_of(base)}),
        "tapered": replace(base, rebound_valve=replace(rebound, stack_diameters=taper)),
        "crossover": replace(base, rebound_valve=with_crossover(rebound)),
        "thermal state": replace(base, thermal_mass=ThermalMass(heat_capacity=200.0)),
    }


def cpu_time(run) -> float:
    start = time.process_time()
    run()
    return time.process_time() - start


def instructions(rig: DamperRig) -> int:
    """Instructions of one evaluation of the scaled rates (the integrator's right-hand side)."""
    s = rig.symbolic
    return ca.Function("rates", [s.z, s.v, s.p], [s.zdot]).n_instructions()


def sine_runner(parameters):
    rig = DamperRig(parameters, SETTINGS)
    rig.sine(AMPLITUDE, FREQUENCY, cycles=CYCLES)  # build and warm up
    return lambda: cpu_time(lambda: rig.sine(AMPLITUDE, FREQUENCY, cycles=CYCLES)) / (CYCLES + DISCARD)


def replay_runners(parameters) -> dict:
    """A replay of the same sine as a displacement series, without and with a temperature channel (25-80 C)."""
    rig = DamperRig(parameters, SETTINGS)
    time_s = np.linspace(0.0, (CYCLES + DISCARD) / FREQUENCY, (CYCLES + DISCARD) * 200 + 1)
    stroke = AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * time_s)
    ramp = np.linspace(298.15, 353.15, time_s.size)
    cycles = CYCLES + DISCARD
    runners = {"replay": lambda: cpu_time(lambda: rig.displacement_series(time_s, stroke)) / cycles,
               "replay + channel": lambda: cpu_time(lambda: rig.displacement_series(time_s, stroke, ramp)) / cycles}
    for run in runners.values():
        run()
    return runners


def before_times(revision: str, topology: str, repeats: int) -> tuple[float, int]:
    """Best CPU time per cycle [s] of the default set with the code of ``revision``, and its rates'
    instruction count."""
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as folder:
        archive = subprocess.run(["git", "-C", str(root), "archive", revision, "shockid"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
        out = subprocess.run([sys.executable, "-c", BEFORE_SNIPPET, topology, str(repeats)], check=True,
                             capture_output=True, text=True, cwd=folder, env={**os.environ, "PYTHONPATH": folder})
    times, count = json.loads(out.stdout.strip().splitlines()[-1])
    return min(times) / (CYCLES + DISCARD), count


def best_times(runners: dict, repeats: int) -> dict:
    """Best of ``repeats`` interleaved runs of each runner (seconds per cycle)."""
    times = {name: [] for name in runners}
    for _ in range(repeats):
        for name, run in runners.items():
            times[name].append(run())
    return {name: min(values) for name, values in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--before", metavar="REV", help="also time the default sets with the code of this revision")
    args = parser.parse_args()
    table, counts = variant_table(TOPOLOGIES, args.repeats, args.before)
    if args.json:
        print(json.dumps({"cpu_ms_per_cycle": table, "rates_instructions": counts, "before": args.before}, indent=2))
        return
    print_variant_table(table, counts, args.repeats, args.before)


def variant_table(topologies, repeats: int, before: str | None = None) -> tuple[dict, dict]:
    """CPU ms per cycle and rates instructions of every variant, per topology."""
    table, counts = {}, {}
    for topology in topologies:
        row, count = {}, {}
        if before:
            row["before"], count["before"] = before_times(before, topology, repeats)
        cases = variants(topology)
        row.update(best_times({name: sine_runner(p) for name, p in cases.items()}, repeats))
        count.update({name: instructions(DamperRig(p, SETTINGS)) for name, p in cases.items()})
        row.update(best_times(replay_runners(default_parameters(topology)), max(1, repeats // 2)))
        table[topology] = {name: 1e3 * value for name, value in row.items()}
        counts[topology] = count
    return table, counts


def print_variant_table(table: dict, counts: dict, repeats: int, before: str | None = None) -> None:
    names = list(next(iter(table.values())))
    print(f"CPU ms per cycle (sine 25 mm at 2 Hz, 200 samples per cycle, CVODES rtol 1e-6, interpreted, "
          f"best of {repeats}; 'before' = {before or 'not run'}); ratio to 'seed law' below")
    print(f"{'topology':14s}" + "".join(f"{n:>17s}" for n in names))
    for topology, row in table.items():
        print(f"{topology:14s}" + "".join(f"{row[n]:17.2f}" for n in names))
        print(f"{'':14s}" + "".join(f"{row[n] / row['seed law']:16.2f}x" for n in names))
    print("instructions of one rates evaluation")
    for topology, count in counts.items():
        print(f"{topology:14s}" + "".join(f"{count[n]:17d}" for n in count))


if __name__ == "__main__":
    main()
