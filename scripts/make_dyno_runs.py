"""Regenerate measurements/synthetic_dyno/: FSAE dyno runs of a known damper, with real-rig artifacts.

The "true" damper is the bundled through-flow set with the changes in ``TRUE_CHANGES`` (entrained
air rounds the loop corners at the reversals). Each test is a sine from rest at mid-stroke, sampled
at exactly 300 Hz (the frequency is rounded so that a cycle holds a whole number of samples), at
its own gas charge and clicker settings (``TESTS``), and written as a crank dyno exports it
(``RigExport``): ISO timestamps, extension-positive, absolute position 30 mm from mid-stroke, a load
cell that was not zeroed (about 100 N, a new zero per session) with noise and 0.1 N quantisation,
its raw voltage beside it, and a temperature channel. One session had the load cell wired the
other way round: its plan entry reverses the force column. The script also writes ``truth.toml``
and ``plan.toml``. Every random draw comes from ``numpy.random.default_rng(SEED + test)``.
Run: ``python scripts/make_dyno_runs.py``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from shockid.core.files import atomic_write_text
from shockid.core.params import with_values
from shockid.dampers.files import parameters_to_toml
from shockid.dampers.registry import default_parameters
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

OUT = Path(__file__).resolve().parent.parent / "measurements" / "synthetic_dyno"
SEED = 20260314
SAMPLE_RATE = 300.0  # Hz
AMPLITUDE = 0.0125  # m (25 mm stroke)
CYCLES = 8  # per run; the first is the start-up cycle
PSI = 6894.757293168  # Pa
TRUE_CHANGES = {
    "oil.entrained_air": 0.01,  # bundled 0
    "rebound_valve.bleed_area": 8e-8,  # m^2, bundled 5e-8
    "compression_valve.bleed_area": 3.5e-8,  # m^2, bundled 5e-8
    "rebound_valve.preload": 6e-5,  # m, bundled 8e-5
    "compression_valve.preload": 1.0e-4,  # m, bundled 8e-5
    "friction.coulomb_force": 25.0,  # N, bundled 15
}
FREE = ("rebound_valve.bleed_area", "compression_valve.bleed_area", "rebound_valve.preload",
        "compression_valve.preload", "oil.entrained_air", "friction.coulomb_force", "rig.force_offset")
SOLVER = SolverSettings(rtol=1e-10, atol=1e-12, max_steps=200000)


@dataclass(frozen=True)
class DynoTest:
    """One run: peak velocity [m/s], gas charge [psi], clicks (rebound, compression), session."""

    velocity: float
    charge_psi: float
    rebound_clicks: int
    compression_clicks: int
    session: int  # a new load-cell zero per session
    reversed_load_cell: bool = False

    @property
    def name(self) -> str:
        return (f"v{round(self.velocity * 100):02d}_r{self.rebound_clicks}_c{self.compression_clicks}_"
                f"{self.charge_psi:g}psi")


TESTS = (
    DynoTest(0.10, 100, 10, 6, 1), DynoTest(0.20, 100, 10, 6, 1), DynoTest(0.30, 100, 10, 6, 1),
    DynoTest(0.20, 100, 4, 12, 2), DynoTest(0.20, 100, 16, 2, 2),
    DynoTest(0.20, 150, 10, 6, 3, reversed_load_cell=True),
)


@dataclass(frozen=True)
class RigExport:
    """How the synthetic dyno measures and writes (SI unless stated)."""

    position_offset: float = 0.030  # m, absolute position at mid-stroke
    force_offsets: tuple[float, ...] = (96.0, 112.0, 88.0)  # N, load-cell zero of each session
    force_noise: float = 2.0  # N RMS
    force_step: float = 0.1  # N
    volts_per_newton: float = 1e-3  # raw channel
    displacement_noise: float = 5e-6  # m RMS
    temperature_start: float = 25.0  # degC
    start: datetime = datetime(2026, 3, 14, 10, 0, 0)


def oil_temperature(index: int, time, rig: "RigExport"):
    """The temperature channel [degC] of run ``index`` at ``time`` [s]: each run starts 0.4 C warmer
    than the one before and warms by 0.05 C/s."""
    return rig.temperature_start + 0.4 * index + 0.05 * time


def simulate(test: DynoTest, index: int, truth, rig: "RigExport") -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Time [s], displacement [m], force [N] (compression-positive) at 300 Hz, and the frequency [Hz].

    The damper is held at the mean of the temperature channel over the kept cycles (1 to the last),
    the temperature a fit at the measured temperature gives the run."""
    samples = int(round(SAMPLE_RATE * 2 * np.pi * AMPLITUDE / test.velocity))  # per cycle
    frequency = SAMPLE_RATE / samples
    kept_mean_time = (1 + CYCLES) / 2 / frequency
    parameters = with_values(truth, {"gas.charge_pressure": test.charge_psi * PSI,
                                     "rebound_valve.clicks": test.rebound_clicks,
                                     "compression_valve.clicks": test.compression_clicks,
                                     "thermal.temperature": 273.15 + oil_temperature(index, kept_mean_time, rig)})
    result = DamperRig(parameters, SOLVER).sine(AMPLITUDE, frequency, cycles=CYCLES, points_per_cycle=samples,
                                                discard_cycles=0)
    return result.time, result.displacement, result.force, frequency


def export(test: DynoTest, index: int, truth, rig: RigExport) -> str:
    """The CSV text of one run as the dyno writes it."""
    rng = np.random.default_rng(SEED + index)
    time, x, force, frequency = simulate(test, index, truth, rig)
    extension_force = -force + rig.force_noise * rng.standard_normal(force.size)
    cell = (-extension_force if test.reversed_load_cell else extension_force) + rig.force_offsets[test.session - 1]
    cell = np.round(cell / rig.force_step) * rig.force_step
    position = rig.position_offset - x + rig.displacement_noise * rng.standard_normal(x.size)
    temperature = oil_temperature(index, time, rig)
    start = rig.start + timedelta(minutes=5 * index)
    lines = [f"# FSAE dyno export, session {test.session}, run {test.name}",
             f"# {frequency:.5f} Hz sine, {2 * AMPLITUDE * 1e3:g} mm stroke, gas {test.charge_psi:g} psi, "
             f"clicks rebound {test.rebound_clicks} compression {test.compression_clicks}",
             "# sign: extension-positive",
             "Time,Force (V),Force (N),Temperature (C),Position (mm)"]
    for t, f, temp, pos in zip(time, cell, temperature, position):
        stamp = (start + timedelta(seconds=float(t))).isoformat(timespec="milliseconds")
        lines.append(f"{stamp},{f * rig.volts_per_newton:.5f},{f:.1f},{temp:.2f},{pos * 1e3:.3f}")
    return "\n".join(lines) + "\n"


def plan_text() -> str:
    """The test plan of the runs: the conditions of each test, the free set, the reversed session."""
    lines = ['# Test plan of the synthetic dyno runs (scripts/make_dyno_runs.py); see README.md',
             'topology = "through-flow"',
             f"free = [{', '.join(repr(n).replace(chr(39), chr(34)) for n in FREE)}]",
             'per_test = ["rig.force_offset"]  # a new load-cell zero per session', "",
             "[defaults]", 'sign = "extension-positive"',
             'columns = "time=0:iso,displacement=4:mm,force=2:N,temperature=3:C"', "cycles = \"1-7\"", ""]
    for test in TESTS:
        lines += ["[[tests]]", f'file = "runs/{test.name}.csv"']
        if test.reversed_load_cell:
            lines.append('columns = "time=0:iso,displacement=4:mm,force=2:-N,temperature=3:C"  # load cell reversed')
        lines += ["[tests.set]", f'"gas.charge_pressure" = "{test.charge_psi:g} psi"',
                  f'"rebound_valve.clicks" = {test.rebound_clicks}',
                  f'"compression_valve.clicks" = {test.compression_clicks}', ""]
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    truth = with_values(default_parameters("through-flow"), TRUE_CHANGES)
    rig = RigExport()
    for index, test in enumerate(TESTS):
        path = atomic_write_text(args.out / "runs" / f"{test.name}.csv", export(test, index, truth, rig))
        print(f"wrote {path}")
    atomic_write_text(args.out / "truth.toml", "# the damper the runs were simulated from (before the test's "
                      "gas charge and clicks)\n" + parameters_to_toml(truth))
    atomic_write_text(args.out / "plan.toml", plan_text())
    print(f"wrote {args.out / 'truth.toml'}, {args.out / 'plan.toml'}")


if __name__ == "__main__":
    main()
