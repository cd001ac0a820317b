"""Signal processing of rig samples: dominant frequency, sine fits and a smoothing differentiator.

Velocity from displacement uses a Savitzky-Golay filter (a cubic fitted by least squares in a
sliding window, ``scipy.signal.savgol_filter``). The window is centred, so the derivative has no
phase lag; it spans about 1/20 of the test period (at least 5 samples), over which a cubic follows
a sine to within O((pi/20)^4), so the amplitude at the test frequency is kept to better than
0.1 %, while noise far above it is suppressed. Samples with time jitter are resampled to a
uniform grid (linear interpolation) before filtering and the result is interpolated back. In the
first and last half window the cubic is evaluated off-centre (``mode='interp'``): no lag there
either, but more noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

WINDOW_PER_PERIOD = 1 / 20  # smoothing window as a share of the test period
DERIVATIVE_METHOD = "Savitzky-Golay cubic over 1/20 period, centred: no lag"
POLYORDER = 3
MAX_REFINE_SAMPLES = 8000  # samples the frequency refinement looks at (every n-th of a long record)


@dataclass(frozen=True)
class SineFit:
    """``x(t) = offset + amplitude * sin(2 pi frequency (t - t0) + phase)`` fitted by least squares.

    ``residual`` is the RMS misfit as a share of the amplitude (0 for a clean sine).
    """

    frequency: float  # Hz
    amplitude: float  # units of x
    phase: float  # rad, at t0
    offset: float
    t0: float  # s
    residual: float

    def phase_at(self, time: np.ndarray) -> np.ndarray:
        """Unwrapped phase [rad] of the fitted sine at ``time``."""
        return 2 * np.pi * self.frequency * (np.asarray(time) - self.t0) + self.phase


def uniform_grid(time: np.ndarray) -> np.ndarray:
    """A uniform grid of as many samples as ``time`` over the same span (``numpy.linspace``)."""
    return np.linspace(time[0], time[-1], time.size)


def linspace_at(start: float, stop: float, num: int, indices: np.ndarray) -> np.ndarray:
    """``numpy.linspace(start, stop, num)[indices]`` (the same floats) without the other points."""
    step = (stop - start) / (num - 1)
    points = indices.astype(float) * step + start
    points[indices == num - 1] = stop
    return points


SPECTRUM_POINTS = 65536  # samples the spectral frequency estimate looks at


def dominant_frequency(time: np.ndarray, x: np.ndarray) -> float:
    """Frequency [Hz] of the largest non-zero spectral peak (Hann window, 2x zero padding: within a
    quarter of the record's frequency resolution, inside the bracket of :func:`refine_frequency`).

    A long record is decimated to at most :data:`SPECTRUM_POINTS` samples of its uniform grid first
    (only those points are interpolated): the stroke of a rig test is far below the decimated
    Nyquist frequency, and this estimate only starts the sine fit that refines it."""
    step = -(-time.size // SPECTRUM_POINTS)
    grid = linspace_at(float(time[0]), float(time[-1]), time.size, np.arange(0, time.size, step))
    xu = np.interp(grid, time, x)
    dt = (grid[-1] - grid[0]) / (grid.size - 1)
    n_fft = 2 * grid.size
    spectrum = np.abs(np.fft.rfft((xu - xu.mean()) * np.hanning(xu.size), n_fft))
    frequencies = np.fft.rfftfreq(n_fft, dt)
    spectrum[frequencies < 0.5 / (grid[-1] - grid[0])] = 0.0  # below half a cycle per record
    return float(frequencies[int(np.argmax(spectrum))])


def _linear_sine_rss(elapsed: np.ndarray, x: np.ndarray, frequency: float) -> float:
    """Residual sum of squares of the least-squares sine of ``frequency`` through ``x`` at ``elapsed``
    times since ``t0`` [s] (the refinement's objective)."""
    phase = (2 * np.pi * frequency) * elapsed
    return _sine_least_squares(np.sin(phase), np.cos(phase), x)[3]


def _sine_least_squares(sin: np.ndarray, cos: np.ndarray, x: np.ndarray) -> tuple[float, float, float, float]:
    """``(a, b, offset, rss)`` of ``x ~ a sin + b cos + offset`` by the 3 x 3 normal equations (the
    basis is nearly orthogonal over whole cycles, so as accurate as an SVD, and an order of magnitude
    cheaper) with the residual summed explicitly; ``sin`` and ``cos`` are overwritten."""
    dot = lambda u, v: np.einsum("i,i", u, v)  # noqa: E731 (no BLAS threads for one pass)
    ss, sc, cc, s1, c1 = dot(sin, sin), dot(sin, cos), dot(cos, cos), sin.sum(), cos.sum()
    gram = np.array([[ss, sc, s1], [sc, cc, c1], [s1, c1, float(x.size)]])
    a, b, offset = np.linalg.solve(gram, np.array([dot(sin, x), dot(cos, x), x.sum()]))
    sin *= a
    cos *= b
    sin += cos
    sin += offset
    np.subtract(x, sin, out=sin)
    return float(a), float(b), float(offset), float(dot(sin, sin))


def refine_frequency(time: np.ndarray, x: np.ndarray, guess: float, t0: float) -> float:
    """The frequency [Hz] within +-0.5/duration of ``guess`` whose least-squares sine fits ``(time, x)``
    best, on every n-th sample of a long record (at most ~MAX_REFINE_SAMPLES).

    Variable-projection Gauss-Newton from ``guess`` (:func:`_projected_newton`); where it does not
    settle inside that bracket, the bounded Brent search on the residual sum of squares."""
    half_width = 0.5 / (time[-1] - time[0])
    low, high = max(guess - half_width, 0.5 * guess), guess + half_width
    stride = max(1, time.size // MAX_REFINE_SAMPLES)  # long records: refine on every n-th sample
    elapsed, x = time[::stride] - t0, np.ascontiguousarray(x[::stride])  # once, not per evaluation
    found = _projected_newton(elapsed - 0.5 * (elapsed[0] + elapsed[-1]), x, guess, low, high)
    if found is not None:
        return found
    from scipy.optimize import minimize_scalar

    best = minimize_scalar(lambda f: _linear_sine_rss(elapsed, x, f), bounds=(low, high),
                           method="bounded", options={"xatol": 1e-10 * guess})
    return float(best.x)


NEWTON_ITERATIONS = 20  # Gauss-Newton steps before the frequency search falls back to Brent
NEWTON_TOLERANCE = 1e-13  # relative frequency step at which Gauss-Newton has converged
RSS_ROUNDING = 1e-12  # relative rise of the residual sum of squares taken as rounding, not a worse fit


def _projected_newton(tau: np.ndarray, x: np.ndarray, frequency: float, low: float, high: float) -> float | None:
    """Gauss-Newton on the frequency of ``x ~ a sin + b cos + offset`` at times ``tau`` [s] (centred on
    the record for conditioning), the linear coefficients projected out (Kaufman's variable
    projection): each step is the least-squares fit of the residual by the frequency derivative of
    the sine, made orthogonal to the linear basis. A step that raises the residual is halved.
    ``None`` if it leaves ``[low, high]`` or does not converge."""
    dot = lambda u, v: np.einsum("i,i", u, v)  # noqa: E731 (no BLAS threads for one pass)
    x_sum = x.sum()

    def fit(f: float):
        phase = (2 * np.pi * f) * tau
        sin, cos = np.sin(phase), np.cos(phase)
        sc, s1, c1 = dot(sin, cos), sin.sum(), cos.sum()
        gram = np.array([[dot(sin, sin), sc, s1], [sc, dot(cos, cos), c1], [s1, c1, float(x.size)]])
        a, b, offset = np.linalg.solve(gram, np.array([dot(sin, x), dot(cos, x), x_sum]))
        residual = x - a * sin - b * cos - offset
        return sin, cos, gram, a, b, residual, dot(residual, residual)

    sin, cos, gram, a, b, residual, rss = fit(frequency)
    for _ in range(NEWTON_ITERATIONS):
        derivative = (2 * np.pi) * tau * (a * cos - b * sin)  # d(a sin + b cos)/d frequency
        along = np.array([dot(sin, derivative), dot(cos, derivative), derivative.sum()])
        curvature = dot(derivative, derivative) - float(along @ np.linalg.solve(gram, along))
        if not curvature > 0:
            return None
        step = dot(derivative, residual) / curvature
        for _halving in range(8):
            trial = frequency + step
            if not low <= trial <= high:
                return None
            found = fit(trial)
            if found[-1] <= rss * (1 + RSS_ROUNDING):
                break
            step *= 0.5
        else:
            return None
        frequency = trial
        sin, cos, gram, a, b, residual, rss = found
        if abs(step) <= NEWTON_TOLERANCE * frequency:
            return float(frequency)
    return None


def linear_sine(time: np.ndarray, x: np.ndarray, frequency: float, t0: float) -> SineFit:
    """Least-squares amplitude, phase and offset of a sine of fixed ``frequency`` through every sample.

    Solved by the 3 x 3 normal equations of the basis ``sin, cos, 1`` (:func:`_sine_least_squares`),
    without building an ``n x 3`` matrix."""
    phase = (2 * np.pi * frequency) * (time - t0)
    sin, cos = np.sin(phase), np.cos(phase)
    del phase
    a, b, offset, rss = _sine_least_squares(sin, cos, x)
    del sin, cos
    amplitude = float(np.hypot(a, b))
    residual = float(np.sqrt(rss / x.size) / amplitude) if amplitude > 0 else float("inf")
    return SineFit(frequency, amplitude, float(np.arctan2(b, a)), float(offset), t0, residual)


def window_samples(sample_interval: float, frequency: float, share: float = WINDOW_PER_PERIOD) -> int:
    """Odd window length [samples] spanning ``share`` of a period, at least ``POLYORDER + 2``."""
    n = int(round(share / (frequency * sample_interval)))
    n = max(n, POLYORDER + 2)
    return n if n % 2 else n + 1


FFT_WINDOW = 32  # windows of more samples are convolved by FFT (direct cost ~ samples x window)
FFT_CHUNK = 1 << 18  # samples convolved at a time


def savgol(values: np.ndarray, window: int, deriv: int, delta: float) -> np.ndarray:
    """``scipy.signal.savgol_filter(values, window, POLYORDER, deriv, delta, mode='interp')``, for
    ``window <= values.size``.

    The interior is the convolution with scipy's coefficients: direct up to :data:`FFT_WINDOW`
    samples, by FFT overlap-add in chunks above (the same sums to rounding, ~1e-14 of the signal's
    scale, in O(n log window) instead of O(n window)). The first and last half windows evaluate
    the cubic fitted to the first and last window, as scipy's ``mode='interp'`` does, through
    matrices made once per window and derivative (:func:`_edge_matrices`)."""
    from scipy.signal import oaconvolve, savgol_coeffs

    coeffs = savgol_coeffs(window, POLYORDER, deriv=deriv, delta=delta, use="conv")
    half = window // 2
    out = np.empty_like(values)
    if window <= FFT_WINDOW:
        out[half:values.size - half] = np.convolve(values, coeffs, mode="valid")
    else:
        for start in range(half, values.size - half, FFT_CHUNK):  # in chunks: a few chunks' memory at a time
            stop = min(start + FFT_CHUNK, values.size - half)
            out[start:stop] = oaconvolve(values[start - half:stop + half], coeffs, mode="valid")
    first, last = _edge_matrices(window, deriv)
    out[:half] = first @ values[:window] / delta ** deriv
    out[values.size - half:] = last @ values[values.size - window:] / delta ** deriv
    return out


@lru_cache(maxsize=32)
def _edge_matrices(window: int, deriv: int) -> tuple[np.ndarray, np.ndarray]:
    """``(half x window)`` matrices that give the ``deriv``-th derivative [per sample^deriv] of the
    least-squares cubic through ``window`` samples at its first and at its last ``window // 2``
    samples. The cubic is in the window's position scaled to [-1, 1] (a well-conditioned basis)."""
    half, centre = window // 2, (window - 1) / 2
    u = (np.arange(window) - centre) / centre
    powers = np.arange(POLYORDER + 1)
    fit = np.linalg.pinv(u[:, None] ** powers)  # polynomial coefficients from the window's samples
    factor = np.prod([powers - j for j in range(deriv)], axis=0) if deriv else np.ones(powers.size)

    def derivative_at(points: np.ndarray) -> np.ndarray:
        return factor * points[:, None] ** np.maximum(powers - deriv, 0) / centre ** deriv

    return derivative_at(u[:half]) @ fit, derivative_at(u[window - half:]) @ fit


def smooth(time: np.ndarray, values: np.ndarray, frequency: float, deriv: int = 0,
           grid: np.ndarray | None = None) -> np.ndarray:
    """Savitzky-Golay smoothed ``values`` (``deriv=0``) or their time derivative (``deriv=1``).

    Centred window of about 1/20 period (no phase lag); see the module docstring. ``grid`` is
    :func:`uniform_grid` of ``time``, if the caller has it already.
    """
    grid = uniform_grid(time) if grid is None else grid
    dt = (grid[-1] - grid[0]) / (grid.size - 1)
    window = min(window_samples(dt, frequency), grid.size if grid.size % 2 else grid.size - 1)
    if window <= POLYORDER:
        raise ValueError("too few samples to smooth")  # callers check the sample count first
    filtered = savgol(np.interp(grid, time, values), window, deriv, dt)  # the resampled values are freed
    return np.interp(time, grid, filtered)
