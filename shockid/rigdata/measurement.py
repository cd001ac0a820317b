"""One rig test in SI units and shockid's sign convention, checked and segmented into cycles.

Inside shockid, displacement, velocity and force are compression-positive: a passive damper's
force then has the sign of its velocity, and the work ``integral F dx`` over a cycle is the energy
it dissipates (positive). :meth:`Measurement.from_arrays` takes arrays already in SI and in that
convention (the rig-file reader :func:`shockid.rigdata.reader.read_rig_file` converts to it), re-centres
the displacement, derives the velocity if it is missing (:func:`shockid.rigdata.signals.smooth`), finds
the cycles (:mod:`shockid.rigdata.cycles`) and checks the force polarity.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from shockid.rigdata.cycles import CycleAnalysis, PeakPoint, analyse_cycles, peak_points
from shockid.core.errors import InputError
from shockid.core.threads import beside
from shockid.rigdata.signals import smooth, uniform_grid

SIGN_CONVENTIONS = ("compression-positive", "extension-positive")
DEFAULT_SIGN = "compression-positive"
MIN_SAMPLES = 20
MIN_STROKE = 1e-6  # m, peak-to-peak; below it the displacement is taken as constant
MIN_CORRELATION = 0.2  # force-velocity correlation below which the force barely follows the velocity
REVERSED_WORK_SHARE = 0.05  # work per cycle below -this x (pi amplitude half force range): polarity reversed


@dataclass
class Measurement:
    """A rig test: SI arrays (s, m, m/s, N, K), compression-positive, and what the reader found.

    ``sign_convention`` is the file's convention (arrays are always converted to
    compression-positive); ``sign_source`` says whether it was ``given`` (``--sign``), read from
    the ``file`` or ``assumed`` (the project default). ``displacement_offset`` [m] is what was
    subtracted to re-centre the stroke; ``velocity_source`` is ``file`` or ``derived``.
    """

    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    temperature: np.ndarray | None
    cycles: CycleAnalysis
    source: str = ""
    sign_convention: str = DEFAULT_SIGN
    sign_source: str = "assumed"
    velocity_source: str = "file"
    displacement_offset: float = 0.0
    columns: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @classmethod
    def from_arrays(cls, time, displacement, force, velocity=None, temperature=None, *, source: str = "data",
                    discard_cycles: int = 1, recenter: bool = True, **metadata) -> "Measurement":
        """Build and check a measurement from SI, compression-positive arrays.

        ``velocity=None`` derives it from displacement; ``recenter`` subtracts the mean stroke of
        the whole cycles; ``metadata`` fills the remaining fields (``sign_convention``, ...).
        """
        time, displacement, force = (_vector(a, name, source) for a, name in
                                     ((time, "time"), (displacement, "displacement"), (force, "force")))
        velocity = None if velocity is None else _vector(velocity, "velocity", source)
        temperature = None if temperature is None else _vector(temperature, "temperature", source)
        for name, a in (("displacement", displacement), ("force", force), ("velocity", velocity),
                        ("temperature", temperature)):
            if a is not None and a.shape != time.shape:
                raise InputError(f"{source}: {name} has {a.size} samples, time has {time.size}")
        if time.size < MIN_SAMPLES:
            raise InputError(f"{source}: {time.size} samples; need at least {MIN_SAMPLES}")
        steps = np.diff(time)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0]) + 1
            what = "repeats" if steps[i - 1] == 0 else "goes back"
            raise InputError(f"{source}: time {what} at sample {i} ({time[i]:.9g} s after {time[i - 1]:.9g} s); "
                             "expected strictly increasing time")
        del steps
        stroke = float(np.ptp(displacement))
        if stroke < MIN_STROKE:
            raise InputError(f"{source}: zero stroke (displacement varies by {stroke:.3g} m); "
                             "expected a sine test with a stroke of at least 1 um")
        cycles = analyse_cycles(time, displacement, discard_cycles, source)
        offset = cycles.sine.offset if recenter else 0.0
        displacement = displacement - offset
        cycles.sine = replace(cycles.sine, offset=cycles.sine.offset - offset)  # describes the stored stroke
        grid = uniform_grid(time)  # shared by the velocity and the force smoothing
        # numpy leaves the GIL: the force is smoothed on another core while the velocity is derived
        with beside(smooth, time, force, cycles.frequency, grid=grid) as smoothed_force:
            if velocity is None:
                velocity, velocity_source = smooth(time, displacement, cycles.frequency, deriv=1, grid=grid), "derived"
            else:
                velocity_source = "file"
            cycles.peaks = peak_points(time, velocity, force, cycles, grid=grid, smoothed_force=smoothed_force())
        del grid, smoothed_force
        measurement = cls(time, displacement, velocity, force, temperature, cycles, source=source,
                          velocity_source=velocity_source, displacement_offset=offset, **metadata)
        measurement.warnings.extend(measurement._polarity_warnings())
        if cycles.sine.residual > 0.05:
            measurement.warnings.append(
                f"the displacement is not a clean sine (RMS misfit {cycles.sine.residual:.0%} of the "
                "amplitude): frequency, amplitude and cycles are approximate")
        return measurement

    # what the reader found
    @property
    def sample_rate(self) -> float:
        """Mean sample rate [Hz]."""
        return float((self.time.size - 1) / (self.time[-1] - self.time[0]))

    @property
    def frequency(self) -> float:
        """Test frequency [Hz], estimated from the displacement."""
        return self.cycles.frequency

    @property
    def amplitude(self) -> float:
        """Displacement amplitude [m] of the kept cycles (least-squares sine)."""
        return self.cycles.amplitude

    @property
    def kept(self) -> slice:
        """Samples of the kept cycles (start-up and amplitude-ramp cycles dropped)."""
        return self.cycles.kept_range

    @property
    def peaks(self) -> list[PeakPoint]:
        return self.cycles.peaks

    @property
    def peak_velocity(self) -> float:
        """Mean magnitude of the per-cycle peak velocities [m/s]."""
        return float(np.mean([abs(p.velocity) for p in self.peaks]))

    @property
    def energy_per_cycle(self) -> float:
        """Work ``integral F dx`` per kept cycle [J], each cycle closed on its first sample (trapezoids);
        a passive damper dissipates (positive)."""
        return float(np.mean(cycle_work(self.displacement, self.force,
                                        [self.cycles.bounds[i] for i in self.cycles.kept])))

    def _polarity_warnings(self) -> list[str]:
        k = self.kept
        r = correlation(self.velocity[k], self.force[k]) if np.ptp(self.force[k]) > 0 else 0.0
        energy = self.energy_per_cycle
        # the work of a force of this range in phase with the velocity; a spring force does ~0 work
        in_phase_work = np.pi * self.amplitude * np.ptp(self.force[k]) / 2
        if r < -MIN_CORRELATION or energy < -REVERSED_WORK_SHARE * in_phase_work:
            return [f"force and velocity are anti-correlated (r = {r:.2f}, work {energy:.3g} J per cycle): a "
                    f"passive damper's force opposes its motion, so under the declared {self.sign_convention} "
                    "convention they should share sign. The load-cell or displacement polarity is likely "
                    "reversed (a sign option flips both and cannot fix that: reverse one column, e.g. "
                    "--columns force=<column>:-N); do not fit this file as it is"]
        if r < MIN_CORRELATION:
            return [f"force barely correlates with velocity (r = {r:.2f}): is this a damper test, and is the "
                    "velocity right?"]
        return []

    def summary(self) -> dict:
        """The ``shockid inspect --json`` record of this test (SI, compression-positive).

        ``cycles`` counts the kept cycles (``cycles_found`` all complete ones); forces, peak
        velocity and energy are over the kept cycles; ``peaks`` lists every :class:`PeakPoint`.
        """
        k = self.kept
        return {
            "file": self.source,
            "sample_rate_Hz": self.sample_rate,
            "frequency_Hz": self.frequency,
            "amplitude_m": self.amplitude,
            "peak_velocity_m_s": self.peak_velocity,
            "cycles": len(self.cycles.kept),
            "force_min_N": float(np.min(self.force[k])),
            "force_max_N": float(np.max(self.force[k])),
            "sign_convention": self.sign_convention,
            "sign_source": self.sign_source,
            "warnings": list(self.warnings),
            "cycles_found": len(self.cycles.bounds),
            "kept_cycles": [int(c) for c in self.cycles.kept],
            "displacement_offset_m": self.displacement_offset,
            "velocity_source": self.velocity_source,
            "energy_per_cycle_J": self.energy_per_cycle,
            "columns": list(self.columns),
            "peaks": [vars(p) for p in self.peaks],
        }

    def to_pandas(self):
        """DataFrame with ``name [unit]`` columns and a boolean ``kept`` column."""
        import pandas as pd

        kept = np.zeros(self.time.size, dtype=bool)
        kept[self.kept] = True
        columns = {"time [s]": self.time, "displacement [m]": self.displacement,
                   "velocity [m/s]": self.velocity, "force [N]": self.force}
        if self.temperature is not None:
            columns["temperature [K]"] = self.temperature
        columns["kept"] = kept
        return pd.DataFrame(columns)


def cycle_work(x: np.ndarray, force: np.ndarray, bounds: list[tuple[int, int]]) -> np.ndarray:
    """Work ``integral F dx`` [J] over each of consecutive cycles ``bounds`` (sample ranges, each
    ending where the next starts), each closed on its first sample: trapezoids, in one pass."""
    starts = np.array([a for a, _ in bounds])
    first, end = int(starts[0]), bounds[-1][1]
    x, force = x[first:end], force[first:end]
    starts -= first
    ends = np.r_[starts[1:], x.size]
    terms = np.empty(x.size)
    np.add(force[1:], force[:-1], out=terms[:-1])
    terms[:-1] *= np.diff(x)
    terms[:-1] /= 2.0
    last = ends - 1  # the segment from a cycle's last sample back to its first closes it
    terms[last] = (x[starts] - x[last]) * (force[starts] + force[last]) / 2.0
    return np.add.reduceat(terms, starts)


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation coefficient of ``a`` and ``b`` (as ``numpy.corrcoef``, without its copies)."""
    a, b = a - a.mean(), b - b.mean()
    r = np.einsum("i,i", a, b) / np.sqrt(np.einsum("i,i", a, a) * np.einsum("i,i", b, b))
    return float(np.clip(r, -1.0, 1.0))


def _vector(values, name: str, source: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{source}: {name} must be numbers") from None
    if a.ndim != 1:
        raise InputError(f"{source}: {name} must be a 1-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{source}: {name} has a non-finite value at sample {int(np.flatnonzero(~np.isfinite(a))[0])}")
    return a
