"""Measured sine tests prepared for fitting: every sample placed at its phase of the ideal sine.

A rig sine test ``x(t) = A sin(2 pi f t + phi) + c`` is fitted by least squares; the start-up
cycle is dropped, and every later sample gets its phase ``f t + phi / 2 pi`` (mod 1). The model's
sine ``A sin(2 pi tau)`` is evaluated at exactly those phases (its output grid), so the fit compares
sample by sample, with no interpolation or binning bias at the steep force reversals.

Long tests (more than ``REDUCE_ABOVE`` kept samples) are phase-averaged first, so that the cost of
a fit does not grow with the sampling rate. The samples, sorted by phase, are cut into about
:func:`phase_bins` bins (1/1000 cycle wide or narrower, and four times narrower where the stroke
reverses, :func:`reversal_density`; see :func:`phase_average`), and each bin becomes two points at its mean phase -+ the RMS phase offset of its samples, with the forces
of the straight line fitted through the bin's samples there. For a model that is quadratic
within a bin, the two points give exactly its mean over the samples (no bias at the steep
reversals, where a single point at the bin centre, or even at the mean phase, is biased by the
curvature) and keep the first moment of the data (a single mean loses what the samples say about
the slope). Each point's residual is weighted by the square root of the samples it stands for
(:meth:`shockid.fitting.problem.FitProblem.residual_weights`), so the points give the
sample-by-sample estimate and covariance even where the bins' counts differ (narrower bins at the
reversals, a run cut at a gap in the phase coverage): the weighted residual variance per point is the sample noise, which the
covariance (:mod:`shockid.fitting.result`) estimates from the residuals as before. The RMS deviation of each bin's forces from its straight line is kept as the
noise estimate (:attr:`SineLoop.force_noise`). Phase-binned averages at 100 points are computed
for plots and peak-force statistics.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shockid.core.errors import InputError

REDUCE_ABOVE = 4000  # kept samples of a test above which it is phase-averaged for the fit
MIN_BIN_SAMPLES = 3  # samples the densest phase bins hold at least
MIN_PHASE_BINS = 1000  # phase bins of a phase-averaged test (two points each), at least
BIN_VELOCITY = 2e-3  # m/s: a bin spans at most this change of velocity at the stroke reversals
REVERSAL_VELOCITY, REVERSAL_REFINEMENT = 0.05, 4.0  # m/s, and how many times narrower the bins are below it
HASH_CHUNK = 1 << 20  # bytes


@dataclass(frozen=True)
class SineLoop:
    """One measured sine test as the fit sees it (SI, compression-positive).

    ``phase`` [cycles, 0-1), ``force`` [N] and ``displacement`` [m, re-centred] are the kept samples,
    or for a phase-averaged test two points per bin, each standing for ``counts`` samples, whose RMS
    deviation from their bin's straight line is ``scatter`` [N] (``None`` when every point is a sample).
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
    counts: np.ndarray | None = field(default=None, repr=False)
    scatter: np.ndarray | None = field(default=None, repr=False)

    @property
    def samples(self) -> int:
        """Points the fit compares (one residual each)."""
        return int(self.force.size)

    @property
    def raw_samples(self) -> int:
        """Kept samples of the test, averaged or not."""
        return self.samples if self.counts is None else int(self.counts.sum())

    @property
    def point_counts(self) -> np.ndarray:
        """Samples each compared point stands for (ones unless phase-averaged)."""
        return np.ones(self.samples) if self.counts is None else np.asarray(self.counts, dtype=float)

    @property
    def force_noise(self) -> float:
        """RMS noise [N] of one force sample, pooled from the scatter within the bins of a phase-averaged
        test (``n - 2`` degrees of freedom per bin of ``n``); NaN if its points are single samples."""
        if self.counts is None:
            return float("nan")
        return float(np.sqrt(np.sum(self.counts * self.scatter ** 2) / np.sum(np.maximum(self.counts - 1, 0))))

    @property
    def peak_velocity(self) -> float:
        return 2 * np.pi * self.frequency * self.amplitude

    def model_grid(self) -> tuple[tuple[float, ...], np.ndarray]:
        """Distinct sample phases (sorted, the model's output grid) and each sample's index into them."""
        grid, inverse = np.unique(np.round(self.phase, 12), return_inverse=True)
        return tuple(float(g) for g in grid), inverse

    def averaged(self, points: int = 100, values: np.ndarray | None = None) -> np.ndarray:
        """Phase-binned mean of ``values`` (default: the measured force) at phases ``k / points``, over
        the samples (each point of a phase-averaged test counts for its samples)."""
        values = self.force if values is None else values
        bins = np.floor(self.phase * points + 0.5).astype(int) % points
        if self.counts is None:
            counts = np.bincount(bins, minlength=points)
            sums = np.bincount(bins, weights=values, minlength=points)
        else:
            counts = np.bincount(bins, weights=self.counts, minlength=points)
            sums = np.bincount(bins, weights=values * self.counts, minlength=points)
        return np.divide(sums, counts, out=np.full(points, np.nan), where=counts > 0)


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (recorded in identified models), read in 1 MB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def phase_bins(amplitude: float, frequency: float) -> int:
    """Phase bins of a test of ``amplitude`` [m] and ``frequency`` [Hz]: at least ``MIN_PHASE_BINS``, and
    enough that a bin spans at most ``BIN_VELOCITY`` of velocity where the stroke reverses (velocity
    ``2 pi f A`` times ``2 pi`` per cycle of phase there), so that the seal friction's switch (the
    bundled one goes from -90 % to +90 % over +-7.4 mm/s) and the valves' opening stay resolved.
    Measured on 20,000-sample, 400-cycle synthetic tests sampled off the cycle, the reduced fit's
    largest difference from the sample-by-sample one (trf, 4 parameters), with equal bins at 1000 /
    2000 / 4000 bins: 0.23 / 0.03 / 0.04 standard errors at 0.63 m/s peak, 0.44 / 0.085 / 0.009 at
    1.26 m/s, 0.017 / 0.019 / 0.014 at 0.13 m/s (the difference moves by up to 0.16 with the bin
    count at 0.63 m/s: it depends on where a sharp switch falls in its bin); with these bins and
    :func:`reversal_density`: 0.010, 0.001 and 0.005."""
    peak_velocity = 2 * np.pi * frequency * amplitude
    return max(MIN_PHASE_BINS, int(np.ceil(2 * np.pi * peak_velocity / BIN_VELOCITY)))


def reversal_density(phase: np.ndarray, peak_velocity: float) -> np.ndarray:
    """Relative bin density at each sample: ``REVERSAL_REFINEMENT`` where the stroke reverses (speed below
    ``REVERSAL_VELOCITY``: the friction, the check valves and the valves' closing switch there, over a
    few mm/s), 1 elsewhere; ``phase`` [cycles] of ``x = A sin(2 pi phase)``, ``peak_velocity`` [m/s]."""
    slow = peak_velocity * np.abs(np.cos(2 * np.pi * phase)) < REVERSAL_VELOCITY
    return np.where(slow, REVERSAL_REFINEMENT, 1.0)


def phase_average(phase: np.ndarray, force: np.ndarray, displacement: np.ndarray, bins: int = MIN_PHASE_BINS,
                  density: np.ndarray | None = None):
    """Two points per phase bin (see the module docstring): ``(phase [cycles], force [N], displacement
    [m], samples each point stands for, RMS deviation of its bin's forces from their straight line [N])``.

    The samples, sorted by phase, are cut at every gap wider than ``1 / bins`` cycle (a test with fewer
    samples per cycle than ``bins`` has its samples in clusters, and no bin may straddle two), and
    each run into the whole number of bins closest to ``size / bins`` samples each (at least 3).
    """
    order = np.argsort(phase, kind="stable")
    sorted_phase = phase[order]
    edges = _bin_edges(sorted_phase, bins, None if density is None else density[order])
    counts = np.diff(edges)

    def mean(values):
        return np.add.reduceat(values, edges[:-1]) / counts

    def spread(values):
        return values - np.repeat(mean(values), counts)

    offset = spread(sorted_phase)
    width = np.sqrt(mean(offset ** 2))  # RMS phase offset in each bin
    slope = np.zeros(counts.size)  # force per cycle of phase, straight line through each bin

    def two_points(values, centre):
        """``values`` of the bin's straight line at ``centre -+ width``, interleaved."""
        step = np.divide(mean(offset * spread(values)), width, out=np.zeros(counts.size), where=width > 0)
        return np.column_stack([centre - step, centre + step]).ravel(), step

    sorted_force = force[order]
    forces, step = two_points(sorted_force, mean(sorted_force))
    np.divide(step, width, out=slope, where=width > 0)
    scatter = np.sqrt(mean((spread(sorted_force) - np.repeat(slope, counts) * offset) ** 2))
    sorted_displacement = displacement[order]
    displacements, _ = two_points(sorted_displacement, mean(sorted_displacement))
    phases = np.column_stack([mean(sorted_phase) - width, mean(sorted_phase) + width]).ravel() % 1.0
    return phases, forces, displacements, np.repeat(counts / 2, 2), np.repeat(scatter, 2)


def _bin_edges(sorted_phase: np.ndarray, bins: int, density: np.ndarray | None = None) -> np.ndarray:
    """Indices where the bins of :func:`phase_average` start, and the sample count at the end: runs cut
    at gaps, each into bins of nearly equal summed ``density`` (per sample; equal counts without it),
    fewer bins where that would leave the densest ones under ``MIN_BIN_SAMPLES`` samples."""
    density = np.ones(sorted_phase.size) if density is None else density
    cumulative = np.concatenate([[0.0], np.cumsum(density)])
    target = max(cumulative[-1] / bins, MIN_BIN_SAMPLES * float(np.max(density, initial=1.0)))
    runs = np.concatenate([[0], np.flatnonzero(np.diff(sorted_phase) > 1.0 / bins) + 1, [sorted_phase.size]])
    edges = []
    for a, b in zip(runs[:-1], runs[1:]):
        count = max(1, round((cumulative[b] - cumulative[a]) / target))
        levels = cumulative[a] + (cumulative[b] - cumulative[a]) * np.arange(count) / count
        edges.append(np.unique(np.searchsorted(cumulative[a:b], levels, side="right") - 1 + a))
    return np.concatenate([*edges, [sorted_phase.size]])


def prepare_sine_loop(time, displacement, force, *, name: str = "test", discard_cycles: int = 1,
                      source: str = "", weight: float = 1.0, sine=None, keep: slice | None = None,
                      reduce_above: int | None = REDUCE_ABOVE) -> SineLoop:
    """Reduce a sine test's samples to a :class:`SineLoop` (see module docstring).

    ``sine`` (a :class:`shockid.rigdata.signals.SineFit`) and ``keep`` (the samples of the steady cycles)
    come from the rig reader's cycle analysis; without them the same analysis
    (:func:`shockid.rigdata.cycles.analyse_cycles`) runs here, dropping ``discard_cycles`` start-up cycles.
    A test of more than ``reduce_above`` kept samples is phase-averaged to two points per phase bin
    (:func:`phase_bins`; ``None``: never).
    """
    from shockid.rigdata.cycles import analyse_cycles

    time = np.asarray(time, dtype=float)
    displacement = np.asarray(displacement, dtype=float)
    force = np.asarray(force, dtype=float)
    if not (np.isfinite(weight) and weight > 0):
        raise InputError(f"{name}: weight {weight!r} must be a positive number")
    if sine is None or keep is None:
        analysis = analyse_cycles(time, displacement, discard_cycles, name)
        sine, keep = analysis.sine, analysis.kept_range
    if not sine.amplitude > 0 or sine.residual > 0.1:
        raise InputError(f"{name}: displacement is not a sine (rms deviation {100 * sine.residual:.0f} % "
                         "of the amplitude, above 10 %)")
    cycle_position = sine.phase_at(time[keep]) / (2 * np.pi)
    cycles = int(round(cycle_position[-1] - cycle_position[0] + sine.frequency * float(np.median(np.diff(time)))))
    if not np.max(np.abs(force[keep])) > 0:
        raise InputError(f"{name}: the force is zero in every kept sample (is the force column right?)")
    sha = file_sha256(source) if source and Path(source).is_file() else ""
    points = {"phase": cycle_position % 1.0, "force": force[keep], "displacement": displacement[keep] - sine.offset}
    if reduce_above is not None and points["force"].size > reduce_above:
        names = ("phase", "force", "displacement", "counts", "scatter")
        density = reversal_density(points["phase"], 2 * np.pi * sine.frequency * sine.amplitude)
        points = dict(zip(names, phase_average(points["phase"], points["force"], points["displacement"],
                                               phase_bins(sine.amplitude, sine.frequency), density)))
    return SineLoop(name=name, amplitude=sine.amplitude, frequency=sine.frequency, cycles_used=cycles,
                    source=str(source), sha256=sha, weight=weight, **points)


def loops_from_measurements(measurements, weights=None, reduce_above: int | None = REDUCE_ABOVE) -> list[SineLoop]:
    """Sine loops of rig measurements (objects with ``time, displacement, force, source``); long tests
    phase-averaged as in :func:`prepare_sine_loop`."""
    weights = [1.0] * len(measurements) if weights is None else weights
    names = _test_names([m.source for m in measurements])
    return [prepare_sine_loop(m.time, m.displacement, m.force, name=name, source=m.source, weight=w,
                              sine=m.cycles.sine, keep=m.cycles.kept_range, reduce_above=reduce_above)
            for m, w, name in zip(measurements, weights, names)]


def _test_names(sources: list[str]) -> list[str]:
    """Short unique test names: file names, with as many parent folders as it takes to tell them apart."""
    paths = [Path(s) if s else Path(f"test {i + 1}") for i, s in enumerate(sources)]
    depth = 1
    while True:
        names = ["/".join(p.parts[-depth:]) for p in paths]
        if len(set(names)) == len(names) or depth >= max(len(p.parts) for p in paths):
            return names
        depth += 1
