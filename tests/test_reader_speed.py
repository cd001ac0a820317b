"""The linear-time cycle analysis of the reader gives the Measurement of a straightforward reference
(the per-cycle loops, per-peak polynomial fits, full-record SVD sine fits and direct Savitzky-Golay
filter the reader used before) on a noisy rig file with jitter, an offset and amplitude ramps."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.signal import savgol_filter

from shockid.core.threads import THREADS_ENV
from shockid.rigdata import signals
from shockid.rigdata.measurement import cycle_work
from shockid.rigdata.reader import read_rig_file

FREQUENCY, AMPLITUDE, RATE, CYCLES = 2.0, 0.04, 2000.0, 280  # Hz, m, Hz: 1000 samples a cycle
RTOL = 1e-12  # of each quantity's scale: float sums in another order, nothing else


def rig_file(path, seed=3):
    """A 2 Hz sine test with a start-up and a ramp-down cycle, 1 % time jitter, an offset, load-cell
    and stroke noise, and a damper-like force (compression-positive)."""
    rng = np.random.default_rng(seed)
    n = int(CYCLES * RATE / FREQUENCY)
    t = (np.arange(n) + np.clip(rng.normal(0, 0.01, n), -0.3, 0.3)) / RATE
    t[0] = 0.0
    phase = 2 * np.pi * FREQUENCY * t + 0.3
    envelope = np.clip(FREQUENCY * t, 0.0, 1.0) * np.clip(CYCLES - FREQUENCY * t, 0.0, 1.0)
    x = 0.003 + AMPLITUDE * envelope * np.sin(phase) + rng.normal(0, 2e-6, n)
    v = 2 * np.pi * FREQUENCY * AMPLITUDE * envelope * np.cos(phase)
    force = 1500 * np.tanh(v / 0.1) + 3000 * v + 200 * (x - 0.003) / AMPLITUDE + rng.normal(0, 5.0, n)
    lines = [f"{a:.10g},{b * 1e3:.10g},{c:.10g}" for a, b, c in zip(t, x, force)]
    path.write_text("# sign: compression-positive\nTime [s],Position [mm],Force [N]\n" + "\n".join(lines) + "\n")
    return path


# --- the reference: the reader's analysis as it was, loop by loop ------------------------------
def linear_sine_fit(time, x, frequency, t0):
    """Least-squares ``(a, b, offset)`` of a sine of ``frequency`` by an SVD of the n x 3 basis, and its RSS."""
    omega = 2 * np.pi * frequency
    basis = np.column_stack([np.sin(omega * (time - t0)), np.cos(omega * (time - t0)), np.ones_like(time)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return coef, float(np.sum((x - basis @ coef) ** 2))


def brent_frequency(time, x, guess, t0):
    """The bounded Brent search on the RSS the reader used before (as precise as sqrt(eps) allows)."""
    half_width = 0.5 / (time[-1] - time[0])
    stride = max(1, time.size // signals.MAX_REFINE_SAMPLES)
    best = minimize_scalar(lambda f: linear_sine_fit(time[::stride], x[::stride], f, t0)[1],
                           bounds=(max(guess - half_width, 0.5 * guess), guess + half_width),
                           method="bounded", options={"xatol": 1e-10 * guess})
    return float(best.x)


def reference_sine(time, x, guess, t0):
    """The sine the reader should find: the frequency of :func:`signals.refine_frequency` (checked
    against the Brent search on its own), amplitude, phase and offset by SVD of every sample."""
    frequency = signals.refine_frequency(time, x, guess, t0)
    (a, b, offset), rss = linear_sine_fit(time, x, frequency, t0)
    amplitude = float(np.hypot(a, b))
    return frequency, amplitude, float(np.arctan2(b, a)), float(offset), float(np.sqrt(rss / x.size) / amplitude)


def reference_cycles(time, x, discard=1):
    grid = np.linspace(time[0], time[-1], time.size)
    frequency = reference_sine(time, x, signals.dominant_frequency(time, x), time[0])[0]
    dt = float(np.median(np.diff(time)))
    for refinement in range(3):
        period = 1 / frequency
        count = int(np.floor((time[-1] - time[0] + 1.5 * dt) / period))
        edges = np.searchsorted(time, time[0] + period * np.arange(count + 1) - 0.5 * dt)
        bounds = [(int(edges[k]), int(edges[k + 1])) for k in range(count)]
        strokes = [float(np.ptp(x[a:b]) / 2) for a, b in bounds]
        steady = np.median(strokes[discard:])
        passing = [k for k in range(discard, count) if strokes[k] >= 0.98 * steady]
        kept = list(range(passing[0], passing[-1] + 1))
        if refinement < 2:
            steady_range = slice(bounds[kept[0]][0], bounds[kept[-1]][1])
            sine = reference_sine(time[steady_range], x[steady_range], frequency, time[0])
            frequency = sine[0]
    assert grid.size == time.size
    return sine, bounds, kept, strokes


def reference_smooth(time, values, frequency, deriv=0):
    grid = np.linspace(time[0], time[-1], time.size)
    dt = (grid[-1] - grid[0]) / (grid.size - 1)
    window = signals.window_samples(dt, frequency)
    return np.interp(time, grid, savgol_filter(np.interp(grid, time, values), window, 3, deriv=deriv, delta=dt,
                                               mode="interp"))


def reference_peaks(time, velocity, force, sine, bounds, kept):
    frequency, _, phase, _, _ = sine
    period = 1 / frequency
    smoothed = reference_smooth(time, force, frequency)

    def local(values, at):
        near = slice(np.searchsorted(time, at - period / 40, "left"), np.searchsorted(time, at + period / 40, "right"))
        return float(np.polyfit(time[near] - at, values[near], 2)[-1])

    points = []
    for k in kept:
        start = (2 * np.pi * frequency * (time[bounds[k][0]] - time[0]) + phase) / (2 * np.pi)
        for centre, extreme in ((0.0, np.max), (0.5, np.min)):
            at = time[bounds[k][0]] + (np.ceil(start - centre - 0.01) + centre - start) * period
            half = slice(np.searchsorted(time, at - period / 4, "right"), np.searchsorted(time, at + period / 4, "left"))
            points.append((local(velocity, at), local(force, at), float(extreme(smoothed[half]))))
    return np.array(points)


# --- the comparison ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def path(tmp_path_factory):
    return rig_file(tmp_path_factory.mktemp("rig") / "noisy.csv")


@pytest.fixture(scope="module")
def measured(path):
    return read_rig_file(path)


@pytest.fixture(scope="module")
def samples(path):
    """Time [s], displacement [m] and force [N] of the file, parsed by numpy."""
    time, x_mm, force = np.loadtxt(path, delimiter=",", skiprows=2, unpack=True)
    return time, x_mm * 1e-3, force


def close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, what
    np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * np.max(np.abs(b)), err_msg=what)


def test_the_file_exercises_the_long_record_paths(measured):
    window = signals.window_samples(1 / measured.sample_rate, measured.frequency)
    assert window > signals.FFT_WINDOW and measured.time.size > signals.FFT_CHUNK  # FFT in several chunks
    assert measured.kept.start > 0 and measured.kept.stop < measured.time.size  # start-up and ramp dropped


def test_fast_analysis_gives_the_reference_measurement(measured, samples):
    time, raw_x, force = samples
    np.testing.assert_array_equal(measured.time, time)
    np.testing.assert_array_equal(measured.force, force)
    sine, bounds, kept, strokes = reference_cycles(time, raw_x)
    assert measured.cycles.bounds == bounds and measured.cycles.kept == kept
    close(measured.cycles.strokes, strokes, "strokes")
    frequency, amplitude, phase, offset, residual = sine
    assert measured.frequency == frequency  # the same refinement on the same samples: the same float
    close(measured.amplitude, amplitude, "amplitude")
    close(measured.cycles.sine.phase, phase, "phase")
    close(measured.displacement_offset, offset, "offset")
    assert abs(measured.cycles.sine.residual - residual) <= RTOL
    close(measured.displacement, raw_x - offset, "displacement")
    velocity = reference_smooth(time, raw_x - offset, frequency, deriv=1)
    close(measured.velocity, velocity, "velocity")
    reference = reference_peaks(time, velocity, force, sine, bounds, kept)
    found = np.array([(p.velocity, p.force_at_peak_velocity, p.peak_force) for p in measured.peaks])
    close(found[:, 0], reference[:, 0], "peak velocity")
    close(found[:, 1:], reference[:, 1:], "peak forces")
    assert [p.direction for p in measured.peaks] == ["compression", "rebound"] * len(kept)


def test_frequency_refinement_is_the_least_squares_frequency(samples):
    """Gauss-Newton lands where the Brent search does, to the search's own precision (sqrt(eps)
    relative), with a residual no larger; on a noise-free sine it gives the frequency to 1e-12."""
    time, x, _ = samples
    t0 = float(time[0])
    guess = signals.dominant_frequency(time, x)
    for part in (slice(None), slice(time.size // 7, time.size // 3)):
        found, searched = (refine(time[part], x[part], guess, t0) for refine in (signals.refine_frequency,
                                                                               brent_frequency))
        assert abs(found - searched) <= 3e-8 * searched
        stride = max(1, time[part].size // signals.MAX_REFINE_SAMPLES)  # the samples both looked at
        rss = [linear_sine_fit(time[part][::stride], x[part][::stride], f, t0)[1] for f in (found, searched)]
        assert rss[0] <= rss[1] * (1 + 1e-12)
    clean = 0.04 * np.sin(2 * np.pi * 2.0137 * time + 0.3) + 0.003
    assert abs(signals.refine_frequency(time, clean, 2.0137 * (1 + 1e-3), t0) - 2.0137) <= 1e-12 * 2.0137


def test_where_newton_gives_up_the_brent_search_decides(samples, monkeypatch):
    time, x, _ = samples
    t0, calls = float(time[0]), []
    newton = signals._projected_newton
    monkeypatch.setattr(signals, "_projected_newton", lambda *a: calls.append(newton(*a)))  # always None
    guess = signals.dominant_frequency(time, x)
    stride = max(1, time.size // signals.MAX_REFINE_SAMPLES)
    half_width = 0.5 / (time[-1] - time[0])
    search = minimize_scalar(lambda f: signals._linear_sine_rss(time[::stride] - t0, x[::stride], f),
                             bounds=(guess - half_width, guess + half_width), method="bounded",
                             options={"xatol": 1e-10 * guess})
    assert signals.refine_frequency(time, x, guess, t0) == float(search.x)
    assert calls[0] is not None and calls[0] != float(search.x)  # Newton would have converged elsewhere


def test_the_force_smoothed_beside_the_velocity_gives_the_serial_measurement(path, monkeypatch):
    """On a second thread (two allowed) or first on the calling one (``SHOCKID_THREADS=1``): the same floats."""
    monkeypatch.setenv(THREADS_ENV, "2")
    threaded = read_rig_file(path)
    monkeypatch.setenv(THREADS_ENV, "1")
    serial = read_rig_file(path)
    np.testing.assert_array_equal(threaded.velocity, serial.velocity)
    assert threaded.peaks == serial.peaks


def test_cycle_work_is_the_closed_trapezoid_of_each_cycle(measured):
    bounds = [measured.cycles.bounds[k] for k in measured.cycles.kept]
    x, f = measured.displacement, measured.force
    reference = [np.trapezoid(np.r_[f[a:b], f[a]], np.r_[x[a:b], x[a]]) for a, b in bounds]
    close(cycle_work(x, f, bounds), reference, "work per cycle")
    assert measured.energy_per_cycle > 0  # a damper dissipates


@pytest.mark.parametrize("size", [4097, 300_001])
def test_savgol_and_the_decimated_grid_match_scipy_and_numpy(size):
    rng = np.random.default_rng(size)
    values = np.cumsum(rng.normal(size=size))
    for window, deriv in ((5, 0), (31, 1), (41, 1), (125, 0), (301, 1)):  # direct, then FFT convolution
        expected = savgol_filter(values, window, 3, deriv=deriv, delta=1e-3, mode="interp")
        close(signals.savgol(values, window, deriv, 1e-3), expected, f"window {window}, deriv {deriv}")
    for window in (5, 41):  # a record one window long: edges only, and one interior sample
        expected = savgol_filter(values[:window], window, 3, deriv=1, delta=1e-3, mode="interp")
        close(signals.savgol(values[:window], window, 1, 1e-3), expected, f"{window} samples")
    start, stop = 0.125, 7.3 + rng.random()
    indices = np.arange(0, size, 16)
    np.testing.assert_array_equal(signals.linspace_at(start, stop, size, indices),
                                  np.linspace(start, stop, size)[indices])
