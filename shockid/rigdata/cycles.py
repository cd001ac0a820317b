"""Cycles of a sine rig test: frequency, amplitude, start-up and ramp cycles, peak force-velocity points.

Cycle ``k`` spans ``[t0 + k T, t0 + (k + 1) T)`` from the first sample ``t0``, with the period
``T`` estimated from the displacement (spectral peak, then a least-squares sine fit), never from
the file name. The first ``discard`` complete cycles are the start-up (dropped); after them,
cycles whose half peak-to-peak stroke falls more than 2 % below the steady stroke (the median)
are amplitude ramps at the start or end of the run, and are dropped too. The kept cycles are the
contiguous run between the first and last cycle that pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shockid.core.errors import InputError
from shockid.rigdata.signals import SineFit, dominant_frequency, linear_sine, refine_frequency, smooth

RAMP_TOLERANCE = 0.02  # cycles below (1 - this) x the steady stroke are ramps
MIN_SAMPLES_PER_CYCLE = 16
PEAK_WINDOW = 1 / 40  # local fit around a velocity peak, +- this share of a period


@dataclass
class PeakPoint:
    """One half cycle as a dyno reports it (compression-positive: rebound values are negative); a
    plain dataclass, four times cheaper to build than a frozen one (a long test has thousands).

    ``velocity`` is the peak velocity [m/s], ``force_at_peak_velocity`` the force there [N], and
    ``peak_force`` the extreme (smoothed) force of the half cycle [N].
    """

    cycle: int
    direction: str  # "compression" or "rebound"
    velocity: float
    force_at_peak_velocity: float
    peak_force: float


@dataclass
class CycleAnalysis:
    """Frequency, amplitude and cycle bounds of a sine test (sample indices, end exclusive)."""

    sine: SineFit
    bounds: list[tuple[int, int]]  # every complete cycle
    kept: list[int]  # indices into bounds
    strokes: list[float]  # half peak-to-peak displacement of every complete cycle [m]
    peaks: list[PeakPoint] = field(default_factory=list)

    @property
    def frequency(self) -> float:
        return self.sine.frequency

    @property
    def amplitude(self) -> float:
        return self.sine.amplitude

    @property
    def kept_range(self) -> slice:
        """Samples of the kept cycles."""
        return slice(self.bounds[self.kept[0]][0], self.bounds[self.kept[-1]][1])


def _cycle_edges(time: np.ndarray, period: float, dt: float) -> np.ndarray:
    """Sample indices where the complete cycles from ``time[0]`` start, and where the last ends;
    ``dt`` is the median sample interval (half of it is the tolerance)."""
    count = int(np.floor((time[-1] - time[0] + 1.5 * dt) / period))
    return np.searchsorted(time, time[0] + period * np.arange(count + 1) - 0.5 * dt)


def _strokes(x: np.ndarray, edges: np.ndarray) -> list[float]:
    """Half peak-to-peak ``x`` of every cycle between consecutive ``edges`` (one pass over the samples)."""
    if edges.size < 2:
        return []
    inside = x[:edges[-1]]
    return ((np.maximum.reduceat(inside, edges[:-1]) - np.minimum.reduceat(inside, edges[:-1])) / 2).tolist()


def _kept(strokes: list[float], discard: int) -> list[int]:
    candidates = list(range(discard, len(strokes)))
    steady = float(np.median([strokes[k] for k in candidates]))
    passing = [k for k in candidates if strokes[k] >= (1 - RAMP_TOLERANCE) * steady]
    return list(range(passing[0], passing[-1] + 1))


def analyse_cycles(time: np.ndarray, x: np.ndarray, discard: int = 1, source: str = "data") -> CycleAnalysis:
    """Segment a sine test; raises :class:`InputError` if there are too few cycles or samples.

    The frequency is refined on the whole record first, then twice more on the kept cycles only, so
    that start-up and amplitude ramps do not bias it; amplitude, phase and offset are the
    least-squares sine of that frequency through the kept cycles.
    """
    if isinstance(discard, bool) or not isinstance(discard, (int, np.integer)) or discard < 0:
        raise InputError(f"{source}: discard_cycles (--discard-cycles) = {discard!r}: expected a whole number of "
                         "start-up cycles, 0 or more")
    t0 = float(time[0])
    frequency = refine_frequency(time, x, dominant_frequency(time, x), t0)
    duration = float(time[-1] - t0)
    dt = duration / (time.size - 1)
    per_cycle = 1 / (frequency * dt)
    if per_cycle < MIN_SAMPLES_PER_CYCLE:
        raise InputError(f"{source}: {1 / dt:.4g} Hz sampling gives {per_cycle:.1f} samples per cycle of the "
                         f"{frequency:.4g} Hz test; need at least {MIN_SAMPLES_PER_CYCLE}")
    median_dt = float(np.median(np.diff(time)))
    for refinement in range(3):
        edges = _cycle_edges(time, 1 / frequency, median_dt)
        if edges.size - 1 < discard + 1:
            raise InputError(f"{source}: {duration * frequency:.2f} cycles of the {frequency:.4g} Hz "
                             f"displacement; need at least {discard + 1} complete cycles (the first "
                             f"{discard} start-up cycle{'s are' if discard != 1 else ' is'} dropped)")
        strokes = _strokes(x, edges)
        kept = _kept(strokes, discard)
        if refinement < 2:
            steady = slice(int(edges[kept[0]]), int(edges[kept[-1] + 1]))
            frequency = refine_frequency(time[steady], x[steady], frequency, t0)
            if refinement == 1:  # the sine of the last steady cycles describes the test
                sine = linear_sine(time[steady], x[steady], frequency, t0)
    bounds = [(int(a), int(b)) for a, b in zip(edges[:-1].tolist(), edges[1:].tolist())]
    return CycleAnalysis(sine, bounds, kept, strokes)


def _local_values(time: np.ndarray, series: tuple[np.ndarray, ...], at: np.ndarray,
                  half_width: float) -> list[np.ndarray]:
    """Quadratic least-squares fit of each of ``series`` within ``at +- half_width``, evaluated at ``at``.

    ``time`` is increasing (the windows are found by bisection); all windows are solved at once,
    padded to the longest with zero rows (which leave a least-squares solution unchanged), by
    QR of the scaled Vandermonde matrix as ``numpy.polyfit`` does; windows of fewer than 3
    samples take linear interpolation."""
    lo = np.searchsorted(time, at - half_width, "left")
    hi = np.searchsorted(time, at + half_width, "right")
    width = int(np.max(hi - lo, initial=0))
    fitted = hi - lo >= 3
    out = [np.interp(at, time, values) for values in series]
    if width < 3 or not fitted.any():
        return out
    rows = lo[fitted, None] + np.arange(width)
    inside = rows < hi[fitted, None]
    rows = np.minimum(rows, time.size - 1)
    u = np.where(inside, (time[rows] - at[fitted, None]) / half_width, 0.0)
    vander = np.stack([u * u, u, inside.astype(float)], axis=-1)
    q, r = np.linalg.qr(vander)
    for values, result in zip(series, out):
        y = np.where(inside, values[rows], 0.0)
        rhs = np.einsum("pwk,pw->pk", q, y)
        result[fitted] = rhs[:, 2] / r[:, 2, 2]  # back substitution, last row: the constant term
    return out


def peak_points(time: np.ndarray, velocity: np.ndarray, force: np.ndarray, analysis: CycleAnalysis,
                grid: np.ndarray | None = None, smoothed_force: np.ndarray | None = None) -> list[PeakPoint]:
    """Compression and rebound :class:`PeakPoint` of every kept cycle.

    The velocity peaks where the fitted displacement sine crosses its mean (phase 0 and pi); a
    cycle owns the peaks from its start (less 1 % of a period) to its end. Velocity and force at a
    peak come from a local quadratic fit over +-1/40 period; the peak force is the extreme of the
    smoothed force over the half cycle centred on the velocity peak. ``grid`` is the uniform grid
    of ``time`` (:func:`shockid.rigdata.signals.uniform_grid`) and ``smoothed_force`` is
    :func:`shockid.rigdata.signals.smooth` of ``force``, if the caller has them.
    """
    period = 1 / analysis.frequency
    kept = np.asarray(analysis.kept, dtype=int)
    first = time[np.array([analysis.bounds[k][0] for k in analysis.kept], dtype=int)]
    start = analysis.sine.phase_at(first) / (2 * np.pi)  # in cycles
    centres = np.array([0.0, 0.5])  # compression, rebound
    at = (first[:, None] + (np.ceil(start[:, None] - centres - 0.01) + centres - start[:, None]) * period).ravel()
    peak_velocity, force_at_peak = _local_values(time, (velocity, force), at, PEAK_WINDOW * period)
    smoothed = smooth(time, force, analysis.frequency, grid=grid) if smoothed_force is None else smoothed_force
    lo = np.searchsorted(time, at - period / 4, "right")
    hi = np.searchsorted(time, at + period / 4, "left")
    peak_force = np.where(np.arange(at.size) % 2 == 0, _window_extremes(np.maximum, smoothed, lo, hi),
                          _window_extremes(np.minimum, smoothed, lo, hi))
    directions = ("compression", "rebound") * kept.size
    return [PeakPoint(k, d, v, f, p) for k, d, v, f, p in zip(np.repeat(kept, 2).tolist(), directions,
                                                             peak_velocity.tolist(), force_at_peak.tolist(),
                                                             peak_force.tolist())]


def _window_extremes(extreme: np.ufunc, values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``extreme`` (``np.maximum`` or ``np.minimum``) of ``values[lo[i]:hi[i]]`` for every window, NaN
    for an empty one; ``lo`` increasing, windows ending at most at the next one's end."""
    if lo.size == 0:
        return np.empty(0)
    edges = np.column_stack([np.minimum(lo, values.size - 1), np.minimum(hi, values.size - 1)]).ravel()
    if hi[-1] >= values.size:
        edges = edges[:-1]  # the last window runs to the end of the record
    found = extreme.reduceat(values, edges)[::2]
    return np.where(hi > lo, found, np.nan)
