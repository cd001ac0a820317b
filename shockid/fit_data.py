"""Measured sine tests prepared for fitting: phase-averaged force loops on the model's phase grid.

A rig sine test ``x(t) = A sin(2 pi f t + phi) + c`` is reduced to one averaged cycle: the
start-up cycle is dropped, every later sample gets its phase ``f t + phi / 2 pi`` (mod 1), and the
force is averaged in ``points`` phase bins centred on ``k / points``. The model's sine
``A sin(2 pi tau)`` is then compared bin by bin. Averaging over cycles also averages the noise.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class SineLoop:
    """One measured sine test as the fit sees it (SI, compression-positive)."""

    name: str
    amplitude: float  # m
    frequency: float  # Hz
    force: np.ndarray = field(repr=False)  # averaged force [N] at phase k / points
    displacement: np.ndarray = field(repr=False)  # averaged displacement [m] at the same phases
    cycles_used: int = 0
    source: str = ""
    sha256: str = ""
    weight: float = 1.0

    @property
    def points(self) -> int:
        return int(self.force.size)

    @property
    def phase(self) -> np.ndarray:
        return np.arange(self.points) / self.points

    @property
    def velocity(self) -> np.ndarray:
        """Velocity [m/s] of the ideal sine at the bin phases."""
        return 2 * np.pi * self.frequency * self.amplitude * np.cos(2 * np.pi * self.phase)

    @property
    def peak_velocity(self) -> float:
        return 2 * np.pi * self.frequency * self.amplitude


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (recorded in identified models)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fit_sine(time: np.ndarray, displacement: np.ndarray, name: str = "test") -> tuple[float, float, float, float]:
    """Least-squares sine ``(amplitude [m], frequency [Hz], phase [rad], offset [m])`` of a displacement."""
    from scipy.optimize import least_squares

    t = time - time[0]
    x = displacement - displacement.mean()
    dt = np.median(np.diff(t))
    spectrum = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    freqs = np.fft.rfftfreq(x.size, dt)
    k = int(np.argmax(spectrum[1:]) + 1)
    f0 = freqs[k]
    if f0 <= 0:
        raise InputError(f"{name}: no oscillation found in the displacement")

    def linear_fit(f):
        basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
        coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
        return coef, basis @ coef - x

    best = least_squares(lambda p: linear_fit(p[0])[1], [f0], x_scale=[f0 * 0.01], method="lm")
    f = float(best.x[0])
    (a, b, c), residual = linear_fit(f)
    amplitude = float(np.hypot(a, b))
    if amplitude <= 0 or np.sqrt(np.mean(residual ** 2)) > 0.1 * amplitude:
        raise InputError(f"{name}: displacement is not a sine (rms deviation above 10 % of the amplitude)")
    phase = float(np.arctan2(b, a))  # a sin + b cos = A sin(w t + phase)
    return amplitude, f, phase - 2 * np.pi * f * time[0], float(c + displacement.mean())


def prepare_sine_loop(time, displacement, force, *, name: str = "test", points: int = 100,
                      discard_cycles: int = 1, source: str = "", weight: float = 1.0) -> SineLoop:
    """Reduce a sine test's samples to a :class:`SineLoop` (see module docstring)."""
    time = np.asarray(time, dtype=float)
    displacement = np.asarray(displacement, dtype=float)
    force = np.asarray(force, dtype=float)
    amplitude, frequency, phase, offset_x = fit_sine(time, displacement, name)
    cycle_position = frequency * time + phase / (2 * np.pi)
    start = np.floor(cycle_position[0]) + discard_cycles
    keep = cycle_position >= start
    whole_cycles = int(np.floor(cycle_position[-1] - start + 1e-9))
    if whole_cycles < 1:
        raise InputError(f"{name}: fewer than {discard_cycles + 1} whole cycles "
                         f"({cycle_position[-1] - cycle_position[0]:.2f} found at {frequency:.3g} Hz)")
    keep &= cycle_position < start + whole_cycles
    position = (cycle_position[keep] % 1.0) * points
    bins = np.floor(position + 0.5).astype(int) % points
    offset = position - np.round(position)  # phase offset of each sample from its bin centre [bins]
    counts = np.bincount(bins, minlength=points)
    if np.any(counts < 2):
        raise InputError(f"{name}: too few samples per cycle for {points} phase bins "
                         f"({keep.sum() / whole_cycles:.0f} samples per cycle, need {2 * points})")
    mean_force = _bin_centre_values(bins, offset, force[keep], counts, points)
    mean_x = _bin_centre_values(bins, offset, displacement[keep] - offset_x, counts, points)
    sha = file_sha256(source) if source and Path(source).is_file() else ""
    return SineLoop(name=name, amplitude=amplitude, frequency=frequency, force=mean_force,
                    displacement=mean_x, cycles_used=whole_cycles, source=str(source), sha256=sha,
                    weight=weight)


def _bin_centre_values(bins, offset, values, counts, points) -> np.ndarray:
    """Value at each bin centre by a local straight-line fit of the bin's samples (unbiased when the
    samples are not centred in their bin, and averaging their noise)."""
    mean_offset = np.bincount(bins, weights=offset, minlength=points) / counts
    mean_value = np.bincount(bins, weights=values, minlength=points) / counts
    d = offset - mean_offset[bins]
    spread = np.bincount(bins, weights=d * d, minlength=points)
    covariance = np.bincount(bins, weights=d * (values - mean_value[bins]), minlength=points)
    slope = np.divide(covariance, spread, out=np.zeros(points), where=spread > 1e-12)
    return mean_value - slope * mean_offset
