"""Regenerate measurements/reference_damper/: a synthetic rig series of a damper with known parameters.

The "true" damper is the bundled default with the changes in ``TRUE_CHANGES``. It is simulated on
the seed's rig programme (sine tests at 50 mm amplitude, 1-6 Hz) and on a peak-velocity sweep at
50 mm stroke, then written as a rig would export it: absolute actuator position in mm, time in ms
at jittered sample instants, load-cell noise, quantisation and zero offset, a temperature channel
and a raw LVDT voltage. Every random draw comes from ``numpy.random.default_rng(SEED + test)``, so
a rerun writes byte-identical files. Run: ``python scripts/make_reference_measurements.py``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shockid.dampers.registry import default_parameters
from shockid.core.files import atomic_write_text
from shockid.core.params import to_toml, with_values
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

OUT = Path(__file__).resolve().parent.parent / "measurements" / "reference_damper"
SEED = 20251114
CYCLES = 3  # per test; the first is the start-up cycle
OIL_TEMPERATURE_START = 24.0  # degC at the start of every test
OIL_TEMPERATURE_RISE = 0.15  # degC per cycle
_DEFAULT = default_parameters()
TRUE_CHANGES = {
    # K: the temperature the channel shows over the kept cycles (their mean), held in the simulation
    "thermal.temperature": 273.15 + OIL_TEMPERATURE_START + OIL_TEMPERATURE_RISE * (1 + CYCLES) / 2,
    "rebound_valve.stack": tuple(1.1 * t for t in _DEFAULT.rebound_valve.stack),  # 10 % thicker shims
    "rebound_valve.bleed_area": 3e-7,  # m^2, default 2e-7
    "compression_valve.bleed_area": 1.5e-7,  # m^2, default 2e-7
    "gas.charge_pressure": 0.45e6,  # Pa gauge, default 0.5e6
    "friction.coulomb_force": 40.0,  # N, default 0
}
SINE_AMPLITUDE = 0.05  # m
SINE_FREQUENCIES = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)  # Hz
SWEEP_STROKE = 0.05  # m peak to peak
SWEEP_VELOCITIES = (0.05, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5)  # m/s peak
SAMPLES_PER_CYCLE = 256  # the rig samples on a crank-angle encoder
FINE_POINTS_PER_CYCLE = 4096  # simulation grid, interpolated (PCHIP) to the sample instants
# tolerances far below the 0.5 N quantisation, so that a change in how the rig integrates (not in
# the physics) leaves the files byte-identical
SOLVER = SolverSettings(rtol=1e-10, atol=1e-12, max_steps=200000)


@dataclass(frozen=True)
class RigExport:
    """How the synthetic rig measures and writes (SI unless stated)."""

    mid_stroke_position: float = 0.095  # m, absolute actuator position at mid-stroke
    displacement_noise: float = 10e-6  # m RMS
    displacement_step: float = 5e-6  # m, quantisation
    force_noise: float = 3.0  # N RMS
    force_step: float = 0.5  # N, quantisation (16 bit over +-16 kN)
    force_offset: float = 8.0  # N, load-cell zero offset
    jitter: float = 0.01  # RMS sample-time jitter as a share of the sample interval
    temperature_start: float = OIL_TEMPERATURE_START  # degC
    temperature_rise_per_cycle: float = OIL_TEMPERATURE_RISE  # degC
    lvdt_volts_per_m: float = 50.0  # V/m, raw channel the reader must ignore


def true_parameters():
    """The damper the reference data come from."""
    return with_values(_DEFAULT, TRUE_CHANGES)


def sample_test(rig: DamperRig, amplitude: float, frequency: float, rng: np.random.Generator,
                export: RigExport) -> dict[str, np.ndarray]:
    """Simulate one sine test and sample it as the rig does: dict of exported columns."""
    from scipy.interpolate import PchipInterpolator

    result = rig.sine(amplitude, frequency, cycles=CYCLES, points_per_cycle=FINE_POINTS_PER_CYCLE,
                      discard_cycles=0)
    n = CYCLES * SAMPLES_PER_CYCLE
    dt = 1 / (frequency * SAMPLES_PER_CYCLE)
    jitter = np.clip(rng.normal(0.0, export.jitter * dt, n), -0.3 * dt, 0.3 * dt)
    jitter[0] = 0.0
    t = np.arange(n) * dt + jitter
    force = PchipInterpolator(result.time, result.force)(t)
    x = amplitude * np.sin(2 * np.pi * frequency * t) + rng.normal(0.0, export.displacement_noise, n)
    position = export.mid_stroke_position + x
    measured = force + export.force_offset + rng.normal(0.0, export.force_noise, n)
    cycles_done = t * frequency
    temperature = export.temperature_start + export.temperature_rise_per_cycle * cycles_done \
        + rng.normal(0.0, 0.03, n)
    return {
        "time_ms": np.round(t * 1e3, 3),
        "position_mm": np.round(position / export.displacement_step) * export.displacement_step * 1e3,
        "force_N": np.round(measured / export.force_step) * export.force_step,
        "temperature_C": temperature,
        "lvdt_V": position * export.lvdt_volts_per_m,
    }


def export_text(columns: dict[str, np.ndarray], title: str, export: RigExport) -> str:
    """The CSV text of one test, with the preamble a dyno program writes."""
    lines = [
        "# Damper dyno export - SYNTHETIC data made by shockid scripts/make_reference_measurements.py",
        f"# Test: {title}",
        "# Sign: compression-positive (position rises as the damper compresses; force > 0 resists compression)",
        f"# Position: absolute actuator position, mid-stroke at {export.mid_stroke_position * 1e3:.3f} mm",
        f"# Sampling: {SAMPLES_PER_CYCLE} samples per cycle (encoder), {CYCLES} cycles, first is start-up",
        "Time (ms),Position (mm),Force (N),Oil temp (C),LVDT (V)",
    ]
    rows = zip(columns["time_ms"], columns["position_mm"], columns["force_N"], columns["temperature_C"],
               columns["lvdt_V"])
    lines += [f"{t:.3f},{x:.3f},{f:.1f},{c:.2f},{v:.4f}" for t, x, f, c, v in rows]
    return "\n".join(lines) + "\n"


def programme() -> list[tuple[str, str, float, float]]:
    """``(relative file name, title, amplitude [m], frequency [Hz])`` of every test, in order."""
    tests = [(f"sine/sine_50mm_{f:g}Hz.csv", f"sine, 50 mm amplitude, {f:g} Hz", SINE_AMPLITUDE, f)
             for f in SINE_FREQUENCIES]
    amplitude = SWEEP_STROKE / 2
    tests += [(f"velocity_sweep/sweep_50mm_{v:.2f}ms.csv",
               f"velocity sweep, 50 mm stroke, peak velocity {v:.2f} m/s", amplitude, v / (2 * np.pi * amplitude))
              for v in SWEEP_VELOCITIES]
    return tests


def write_all(out: Path = OUT, only: str | None = None) -> list[Path]:
    """Write every test (or only the one named ``only``) and ``truth.toml`` under ``out``."""
    rig = DamperRig(true_parameters(), SOLVER)
    export = RigExport()
    written = []
    for index, (name, title, amplitude, frequency) in enumerate(programme()):
        if only is not None and name != only:
            continue
        rng = np.random.default_rng(SEED + index)
        columns = sample_test(rig, amplitude, frequency, rng, export)
        written.append(atomic_write_text(out / name, export_text(columns, title, export)))
    if only is None:
        header = "# True parameters of measurements/reference_damper (synthetic); changes from the default:\n" + \
            "".join(f"#   {k} = {v}\n" for k, v in TRUE_CHANGES.items())
        written.append(atomic_write_text(out / "truth.toml", header + to_toml(true_parameters())))
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="output folder (default: %(default)s)")
    parser.add_argument("--only", help="write only this test, e.g. sine/sine_50mm_3Hz.csv")
    args = parser.parse_args()
    for path in write_all(args.out, args.only):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
