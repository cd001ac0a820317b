"""Measured sine tests prepared for fitting: every sample placed at its phase of the ideal sine.

A rig sine test ``x(t) = A sin(2 pi f t + phi) + c`` is fitted by least squares; the start-up
cycle is dropped, and every later sample gets its phase ``f t + phi / 2 pi`` (mod 1). The model's
sine ``A sin(2 pi tau)`` is evaluated at exactly those phases (its output grid), so the fit compares
sample by sample, with no interpolation or binning bias at the steep force reversals.
Phase-binned averages are computed for plots and peak-force statistics only.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class SineLoop:
    """One measured sine test as the fit sees it (SI, compression-positive).

    ``phase`` [cycles, 0-1), ``force`` [N] and ``displacement`` [m, re-centred] are the kept samples.
    """

    name: str
    amplitude: float  # m
    frequency: float  # Hz
    phase: np.ndarray = field(repr=False)
    force: np.ndarray = field(repr=False)
    displacement: np.ndarray = field(repr=False)
    cycles_used: int = 0
    source: str = ""
    sha256: str = ""
    weight: float = 1.0

    @property
    def samples(self) -> int:
        return int(self.force.size)

    @property
    def peak_velocity(self) -> float:
        return 2 * np.pi * self.frequency * self.amplitude

    def model_grid(self) -> tuple[tuple[float, ...], np.ndarray]:
        """Distinct sample phases (sorted, the model's output grid) and each sample's index into them."""
        grid, inverse = np.unique(np.round(self.phase, 12), return_inverse=True)
        return tuple(float(g) for g in grid), inverse

    def averaged(self, points: int = 100, values: np.ndarray | None = None) -> np.ndarray:
        """Phase-binned mean of ``values`` (default: the measured force) at phases ``k / points``."""
        values = self.force if values is None else values
        bins = np.floor(self.phase * points + 0.5).astype(int) % points
        counts = np.bincount(bins, minlength=points)
        sums = np.bincount(bins, weights=values, minlength=points)
        return np.divide(sums, counts, out=np.full(points, np.nan), where=counts > 0)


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


def prepare_sine_loop(time, displacement, force, *, name: str = "test",
                      discard_cycles: int = 1, source: str = "", weight: float = 1.0) -> SineLoop:
    """Reduce a sine test's samples to a :class:`SineLoop` (see module docstring)."""
    time = np.asarray(time, dtype=float)
    displacement = np.asarray(displacement, dtype=float)
    force = np.asarray(force, dtype=float)
    amplitude, frequency, phase, offset_x = fit_sine(time, displacement, name)
    cycle_position = frequency * time + phase / (2 * np.pi)
    step = frequency * float(np.median(np.diff(time)))  # cycles per sample
    # a record that starts within 5 % of a cycle counts that cycle as whole; so does one that ends
    # within two samples of a cycle end
    start = np.floor(cycle_position[0] + 0.05) + discard_cycles
    keep = cycle_position >= start
    whole_cycles = int(np.floor(cycle_position[-1] - start + 2 * step))
    if whole_cycles < 1:
        raise InputError(f"{name}: fewer than {discard_cycles + 1} whole cycles "
                         f"({cycle_position[-1] - cycle_position[0]:.2f} found at {frequency:.3g} Hz)")
    keep &= cycle_position < start + whole_cycles
    if keep.sum() < 20 * whole_cycles:
        raise InputError(f"{name}: too few samples per cycle ({keep.sum() / whole_cycles:.0f}; need 20)")
    sha = file_sha256(source) if source and Path(source).is_file() else ""
    return SineLoop(name=name, amplitude=amplitude, frequency=frequency, phase=cycle_position[keep] % 1.0,
                    force=force[keep], displacement=displacement[keep] - offset_x, cycles_used=whole_cycles,
                    source=str(source), sha256=sha, weight=weight)



def loops_from_measurements(measurements, weights=None) -> list[SineLoop]:
    """Sine loops of rig measurements (objects with ``time, displacement, force, source``)."""
    weights = [1.0] * len(measurements) if weights is None else weights
    return [prepare_sine_loop(m.time, m.displacement, m.force, name=Path(m.source).name or f"test {i + 1}",
                              source=m.source, weight=w)
            for i, (m, w) in enumerate(zip(measurements, weights))]
