"""Road profiles under the tyre: height ``xo(t)`` [m] and vertical velocity ``dxo/dt`` [m/s].

Every road is a closed-form function of time and of its own parameter vector, written once for
numbers (numpy) and CasADi symbols alike, so the integrator takes the road as a symbolic
parameter input and a numpy baseline evaluates the very same profile. Roads start at height 0
(the car is at rest in static equilibrium at t = 0).

- :class:`Step`: height ``H`` reached through a quintic smooth ramp of duration ``ramp``.
- :class:`Bump`: the seed's eq 27, corrected: ``xo = A sin(omega_b (t - t_bs))`` on
  ``[t_bs, t_bs + L/V]`` with ``omega_b = pi V / L`` (an angular frequency, not a width).
- :class:`SumOfSines`: ``xo = w(t) sum a_k sin(omega_k t + phi_k)`` with a smooth fade-in ``w``;
  a sine road and the exact-line ISO 8608 random road (:func:`iso8608` with ``sampled=False``) are instances.
- :class:`SplineRoad`: a smooth road sampled once on a fine uniform time grid and interpolated by a
  clamped cubic spline (the ISO 8608 road by default: its hundreds of lines are summed once per
  knot instead of at every integrator step).
- :class:`SampledProfile`: piecewise-linear heights at given times (a road from a CSV file).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from shockid.core.errors import InputError

ISO8608_N0 = 0.1  # cycle/m, reference spatial frequency
ISO8608_GD0 = {  # m^3, displacement PSD Gd(n0) of the class (geometric mean of the class band)
    "A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6,
    "E": 4096e-6, "F": 16384e-6, "G": 65536e-6, "H": 262144e-6,
}
ISO8608_BAND = (0.011, 2.83)  # cycle/m, spatial frequency range of the standard
ISO8608_COMPONENTS = 300  # default lines of a random road: 1.9 % apart, ~30 per suspension mode
MAX_COMPONENTS = 5000  # lines of a random road (the cost of sampling it grows with them)
SPLINE_KNOTS_PER_PERIOD = 12  # knots of a sampled road per period of its highest line (response within 1e-5)


def _is_symbolic(x) -> bool:
    return isinstance(x, (ca.SX, ca.MX, ca.DM))


def _clip(x, lo, hi):
    if _is_symbolic(x):
        return ca.fmin(ca.fmax(x, lo), hi)
    return np.clip(x, lo, hi)


def _clip01(u):
    return _clip(u, 0.0, 1.0)


def _sin(x):
    return ca.sin(x) if _is_symbolic(x) else np.sin(x)


def _cos(x):
    return ca.cos(x) if _is_symbolic(x) else np.cos(x)


def _floor(x):
    return ca.floor(x) if _is_symbolic(x) else np.floor(x)


def _take(values, index):
    """``values[index]`` for an integer-valued ``index`` (a CasADi MX symbol, or numbers)."""
    if _is_symbolic(index):
        return values[index]
    return np.asarray(values)[np.asarray(index).astype(int)]


def _sum_lines(weights, lines):
    """``sum_k weights_k lines_k``; numpy ``lines`` may carry times in a leading axis."""
    if _is_symbolic(weights) or _is_symbolic(lines):
        return ca.dot(weights, lines)
    return np.asarray(lines) @ np.asarray(weights)


def _check_start(kind: str, start: float) -> None:
    if not start >= 0:
        raise InputError(f"{kind} start = {start:g} s must be 0 or later "
                         "(the car starts at rest on level road at t = 0)")


def smooth_ramp(t, start, duration):
    """Quintic ramp 0 -> 1 on ``[start, start + duration]`` and its time derivative [1/s] (C2)."""
    u = _clip01((t - start) / duration)
    return u ** 3 * (10 - 15 * u + 6 * u ** 2), 30 * u ** 2 * (1 - u) ** 2 / duration


class Road:
    """A road input: ``profile(t, vector) -> (height, velocity)`` with ``vector`` = :attr:`values`.

    ``kind`` and the length of ``values`` fix the structure (one cached integrator per structure).
    ``amplitude`` [m] is the reference height of the metrics (step height, bump height, sine or
    random-road RMS; 1 m for a level road), ``start`` [s] the time the input begins, ``end`` [s] the
    end of the input's natural duration and ``stationary_from`` [s] the time after which ride
    statistics are taken.
    """

    kind = "road"
    symbol = ca.SX  # the CasADi symbol type the profile takes (MX for a look-up by symbolic index)
    defined_until = math.inf  # s: the profile is the road's up to this time
    transient = False  # a step or a bump: overshoot, rise and settling metrics apply
    max_step = None  # s: largest integrator step, so that a short input after a quiet start is not stepped over

    def __init__(self, values, amplitude: float, start: float, end: float, stationary_from: float):
        self.values = np.asarray(values, dtype=float)
        self.amplitude = float(amplitude)
        self.start = float(start)
        self.end = float(end)
        self.stationary_from = float(stationary_from)

    @property
    def structure(self) -> tuple:
        return (self.kind, self.values.size)

    def profile(self, t, vector):
        raise NotImplementedError

    def profile_at(self, t, vector, offset: int):
        """:meth:`profile` with the road's values at ``vector[offset:]`` (the integrator's parameter input)."""
        return self.profile(t, vector[offset:offset + self.values.size])

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height [m] and velocity [m/s] at the times ``t`` [s] (numpy, vectorised)."""
        t = np.asarray(t, dtype=float)
        height, velocity = self.profile(t, self.values)
        return np.broadcast_to(height, t.shape).astype(float), np.broadcast_to(velocity, t.shape).astype(float)


class Step(Road):
    """Step of ``height`` [m] at ``start`` [s] through a smooth ramp of ``ramp`` [s]."""

    kind = "step"
    transient = True

    def __init__(self, height: float, ramp: float = 5e-3, start: float = 0.0):
        if ramp <= 0:
            raise InputError(f"step ramp = {ramp:g} s must be positive (a short smooth ramp, e.g. 5ms)")
        _check_start("step", start)
        super().__init__([height, ramp, start], abs(height) or 1.0, start, start + ramp, start)
        self.height = float(height)
        self.max_step = ramp / 2

    def profile(self, t, vector):
        height, ramp, start = vector[0], vector[1], vector[2]
        s, ds = smooth_ramp(t, start, ramp)
        return height * s, height * ds


class Bump(Road):
    """Half-sine bump (seed eq 27): ``height`` [m], ``length`` [m] crossed at ``speed`` [m/s] from ``start`` [s]."""

    kind = "bump"
    transient = True

    def __init__(self, height: float, length: float, speed: float, start: float = 0.0):
        if length <= 0 or speed <= 0:
            raise InputError(f"bump length ({length:g} m) and speed ({speed:g} m/s) must be positive")
        if height == 0:
            raise InputError("bump height = 0 m: give a non-zero height (negative for a pothole)")
        _check_start("bump", start)
        self.height, self.length, self.speed = float(height), float(length), float(speed)
        self.omega = math.pi * speed / length  # rad/s, seed omega_b
        self.crossing_time = length / speed
        super().__init__([height, self.omega, start], abs(height) or 1.0, start, start + self.crossing_time, start)
        self.max_step = self.crossing_time / 4

    @property
    def peak_time(self) -> float:
        """Time [s] of the bump's crest."""
        return self.start + self.crossing_time / 2

    def profile(self, t, vector):
        height, omega, start = vector[0], vector[1], vector[2]
        theta = math.pi * _clip01(omega * (t - start) / math.pi)
        inside = (t >= start) * (t <= start + math.pi / omega)
        return height * _sin(theta), inside * height * omega * _cos(theta)


class SumOfSines(Road):
    """``w(t) sum a_k sin(omega_k t + phi_k)``: amplitudes [m], angular frequencies [rad/s], phases [rad].

    ``w`` is a quintic fade-in over ``fade`` [s] so that the car starts at rest on level road.
    """

    kind = "sines"

    def __init__(self, amplitudes, omegas, phases, fade: float, end: float, settle: float = 2.0):
        a, w, phi = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (amplitudes, omegas, phases))
        if not a.size or a.shape != w.shape or a.shape != phi.shape:
            raise InputError("sum of sines: amplitudes, frequencies and phases must be equal-length, non-empty")
        if fade <= 0:
            raise InputError(f"fade-in = {fade:g} s must be positive")
        rms = math.sqrt(float(np.sum(a ** 2)) / 2)
        super().__init__(np.concatenate([[fade], w, a, phi]), rms, 0.0, end, fade + settle)
        self.n = a.size

    @property
    def highest_omega(self) -> float:
        """The highest line's angular frequency [rad/s]."""
        return float(np.max(np.abs(self.values[1:self.n + 1])))

    def profile(self, t, vector):
        n = (vector.shape[0] if hasattr(vector, "shape") else len(vector)) // 3
        fade, omega, amp, phase = vector[0], vector[1:n + 1], vector[n + 1:2 * n + 1], vector[2 * n + 1:3 * n + 1]
        w, dw = smooth_ramp(t, 0.0, fade)
        arg = (omega * t if _is_symbolic(t) or _is_symbolic(vector) else np.multiply.outer(t, omega)) + phase
        height = _sum_lines(amp, _sin(arg))
        return w * height, dw * height + w * _sum_lines(amp * omega, _cos(arg))


def sine(amplitude: float, frequency: float, duration: float = 5.0, fade: float = 0.5) -> SumOfSines:
    """Sine road ``amplitude`` [m] at ``frequency`` [Hz] (as felt by the tyre), faded in over ``fade`` [s]."""
    if frequency <= 0:
        raise InputError(f"sine frequency = {frequency:g} Hz must be positive")
    if amplitude == 0:
        raise InputError("sine amplitude = 0 m: give a non-zero amplitude (the response is taken relative to it)")
    road = SumOfSines([amplitude], [2 * math.pi * frequency], [0.0], fade, duration)
    road.kind, road.omega = "sine", 2 * math.pi * frequency
    return road


def iso8608_psd(n, road_class: str):
    """ISO 8608 displacement PSD ``Gd(n) = Gd(n0) (n / n0)^-2`` [m^3] at spatial frequency ``n`` [cycle/m]."""
    return ISO8608_GD0[road_class] * (np.asarray(n, dtype=float) / ISO8608_N0) ** -2


def iso8608(road_class: str, speed: float, length: float, seed: int, components: int = ISO8608_COMPONENTS,
            fade: float = 1.0, band: tuple[float, float] = ISO8608_BAND, sampled: bool = True) -> Road:
    """ISO 8608 random road of class A-H: ``length`` [m] at ``speed`` [m/s], phases drawn with ``seed``.

    Sum of ``components`` sines: the band (cycle/m) is cut into geometrically equal sub-bands, each
    represented by a line at its geometric centre carrying the sub-band's exact PSD power
    ``Gd(n0) n0^2 (1/n_lo - 1/n_hi)``, with a uniform random phase. Geometric lines do not make the
    profile repeat; their relative spacing (1.9 % for the default 300 lines, 5.7 % for 100) is far
    finer than the half-power bandwidth of a suspension mode (about 2 zeta, 50-60 %).

    ``sampled`` (default): the lines are summed once at knots :data:`SPLINE_KNOTS_PER_PERIOD` per
    period of the highest line apart, up to the road's end ``length / speed``, and interpolated by a
    clamped cubic spline (:func:`sample_lines`; the exact lines are its ``source``); otherwise the
    :class:`SumOfSines` itself (every line summed at every integrator step).
    """
    road_class = str(road_class).upper()
    if road_class not in ISO8608_GD0:
        raise InputError(f"ISO 8608 class '{road_class}' unknown (choose one of {', '.join(ISO8608_GD0)})")
    if speed <= 0 or length <= 0:
        raise InputError(f"ISO 8608 road: speed ({speed:g} m/s) and length ({length:g} m) must be positive")
    if components < 2:
        raise InputError(f"ISO 8608 road: components = {components} must be at least 2")
    if components > MAX_COMPONENTS:
        raise InputError(f"ISO 8608 road: components = {components} is above the limit of {MAX_COMPONENTS}")
    edges = np.geomspace(band[0], band[1], components + 1)
    n = np.sqrt(edges[:-1] * edges[1:])
    power = ISO8608_GD0[road_class] * ISO8608_N0 ** 2 * (1 / edges[:-1] - 1 / edges[1:])  # m^2 per sub-band
    rng = np.random.default_rng(seed)
    road = SumOfSines(np.sqrt(2 * power), 2 * math.pi * n * speed, rng.uniform(0, 2 * math.pi, n.size),
                      fade, length / speed)
    road.kind = "iso8608"
    return sample_lines(road) if sampled else road


def sample_lines(road: SumOfSines, knots_per_period: int = SPLINE_KNOTS_PER_PERIOD,
                 end: float | None = None) -> SplineRoad:
    """``road`` as a :class:`SplineRoad` on ``[0, end]`` [s] (default: the road's end) with knots at most
    ``1 / knots_per_period`` of the highest line's period apart."""
    if knots_per_period < 4:
        raise InputError(f"sampled road: knots_per_period = {knots_per_period} must be at least 4")
    return SplineRoad(road, road.end if end is None else end, 2 * math.pi / road.highest_omega / knots_per_period)


class SplineRoad(Road):
    """A smooth ``source`` road sampled once at knots ``0, h, ..., end`` (``h <= max_knot_step`` [s]) and
    interpolated by the clamped cubic spline (the source's heights at the knots, its velocities at
    both ends); the velocity is the spline's derivative, so height and velocity stay consistent.

    ``values = [t0, h, c_0 .. c_(N+2)]``: the first knot [s], the knot step [s] and the uniform cubic
    B-spline coefficients [m] of the ``N`` intervals. An evaluation looks 4 coefficients up by index
    (a CasADi MX look-up, whatever ``N``). Interpolation error (Hall & Meyer 1976), with ``D4`` the
    largest fourth time derivative of the source: height ``<= 5/384 h^4 D4``, velocity
    ``<= 1/24 h^3 D4``. Before the first and after the last knot the height is held and the
    velocity is zero: the road is :attr:`defined_until` its last knot. The structure (one cached
    and compiled integrator) depends on ``N`` only, rounded up to 3 significant binary digits
    (:func:`coarse_count`) so that roads of similar durations share it.
    """

    symbol = ca.MX

    def __init__(self, source: Road, end: float, max_knot_step: float):
        if not end > 0 or not max_knot_step > 0:
            raise InputError(f"sampled road: end ({end:g} s) and knot step ({max_knot_step:g} s) must be positive")
        intervals = coarse_count(math.ceil(end / max_knot_step - 1e-9))
        step = end / intervals
        heights, velocities = source.sample(np.linspace(0.0, end, intervals + 1))
        coefficients = clamped_spline_coefficients(heights, velocities[0], velocities[-1], step)
        super().__init__(np.concatenate([[0.0, step], coefficients]), source.amplitude, source.start,
                         source.end, source.stationary_from)
        self.source, self.kind, self.knot_step, self.defined_until = source, source.kind, step, float(end)
        self.max_step = source.max_step

    @property
    def structure(self) -> tuple:
        return ("spline", self.values.size)

    def profile(self, t, vector):
        return self.profile_at(t, vector, 0)

    def profile_at(self, t, vector, offset: int):
        """The coefficients are looked up in ``vector`` in place: an MX slice would copy all of them
        at every evaluation."""
        intervals = self.values.size - 5
        t0, step = vector[offset], vector[offset + 1]
        s = (t - t0) / step
        inside = (s >= 0) * (s <= intervals)
        s = _clip(s, 0, intervals)
        i = _clip(_floor(s), 0, intervals - 1)
        u, v = s - i, 1 - (s - i)
        c0, c1, c2, c3 = (_take(vector, i + (offset + 2 + k)) for k in range(4))
        height = (v ** 3 * c0 + (3 * u ** 3 - 6 * u ** 2 + 4) * c1 + (3 * v ** 3 - 6 * v ** 2 + 4) * c2
                  + u ** 3 * c3) / 6
        slope = (-v ** 2 * c0 + (3 * u ** 2 - 4 * u) * c1 - (3 * v ** 2 - 4 * v) * c2 + u ** 2 * c3) / 2
        return height, inside * slope / step


def coarse_count(n: int) -> int:
    """``n`` rounded up to at most 3 significant binary digits (at most 25 % more), and at least 2."""
    n = max(2, int(n))
    unit = 2 ** max(0, n.bit_length() - 3)
    return -(-n // unit) * unit


def clamped_spline_coefficients(heights, start_slope: float, end_slope: float, step: float) -> np.ndarray:
    """Uniform cubic B-spline coefficients ``c_0 .. c_(N+2)`` [m] through ``N + 1`` ``heights`` [m] at
    knots ``step`` [s] apart with the end slopes [m/s] given: the complete cubic spline interpolant.

    Rows: ``c_2 - c_0 = 2 h f'_0``; ``c_k + 4 c_(k+1) + c_(k+2) = 6 f_k`` for each knot;
    ``c_(N+2) - c_N = 2 h f'_N``.
    """
    from scipy.linalg import solve_banded

    f = np.asarray(heights, dtype=float)
    size = f.size + 2
    bands = np.zeros((5, size))  # solve_banded layout: bands[2 + i - j, j] = a[i, j]

    def put(i, j, value):
        bands[2 + np.asarray(i) - np.asarray(j), j] = value

    rows = np.arange(1, size - 1)
    put(rows, rows - 1, 1.0)
    put(rows, rows, 4.0)
    put(rows, rows + 1, 1.0)
    put(0, 0, -1.0)
    put(0, 2, 1.0)
    put(size - 1, size - 3, -1.0)
    put(size - 1, size - 1, 1.0)
    rhs = np.concatenate([[2 * step * start_slope], 6 * f, [2 * step * end_slope]])
    return solve_banded((2, 2), bands, rhs)


class SampledProfile(Road):
    """Piecewise-linear road through ``heights`` [m] at increasing ``times`` [s], relative to the first.

    Every model evaluation looks the height up through all samples (``casadi.pw_lin``): resample
    long profiles to a few hundred to a thousand points (about 50 us per evaluation for 500 samples).
    """

    kind = "profile"

    def __init__(self, times, heights):
        t, h = np.asarray(times, dtype=float), np.asarray(heights, dtype=float)
        if t.ndim != 1 or t.shape != h.shape or t.size < 2:
            raise InputError("road profile: times and heights must be 1-D and of equal length (at least 2)")
        if np.any(np.diff(t) <= 0):
            raise InputError("road profile: times (or distances) must increase strictly")
        if not np.all(np.isfinite(h)):
            raise InputError("road profile: heights must be finite numbers")
        h = h - h[0]
        super().__init__(np.concatenate([t, h]), float(np.max(np.abs(h))) or 1.0, t[0], t[-1], t[0])
        self.max_step = float(np.min(np.diff(t)))

    def profile(self, t, vector):
        n = (vector.shape[0] if hasattr(vector, "shape") else len(vector)) // 2
        times, heights = vector[:n], vector[n:2 * n]
        slopes = [(heights[i + 1] - heights[i]) / (times[i + 1] - times[i]) for i in range(n - 1)]
        if _is_symbolic(t) or _is_symbolic(vector):
            tc = ca.fmin(ca.fmax(t, times[0]), times[n - 1])
            return ca.pw_lin(tc, times, heights), ca.pw_const(t, times, ca.vertcat(0, *slopes, 0))
        index = np.searchsorted(times, t, side="right")
        return np.interp(t, times, heights), np.concatenate([[0.0], slopes, [0.0]])[index]
