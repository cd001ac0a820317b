"""Roads, ISO 8608 spectra, ISO 2631-1 Wk weighting and response metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from shockid.core.errors import InputError
from shockid.vehicle.iso2631 import comfort_band, weighted_acceleration, wk_magnitude
from shockid.vehicle.metrics import damped_frequency, peak, rms, settling_time, transient_metrics
from shockid.vehicle.quarter_car import linear_quarter_car
from shockid.vehicle.road import (ISO8608_BAND, ISO8608_GD0, Bump, Road, SampledProfile, SplineRoad, Step, iso8608,
                                  iso8608_psd, sample_lines, sine)
from shockid.vehicle.road_spec import parse_road, read_road_csv
from shockid.vehicle.parameters import VehicleParameters

WK_CHECK = {1.0: 0.482, 2.0: 0.531, 4.0: 0.967, 6.3: 1.054, 12.5: 0.902, 31.5: 0.405, 80.0: 0.132}


@pytest.mark.parametrize("frequency, expected", sorted(WK_CHECK.items()))
def test_wk_magnitude_matches_the_check_values(frequency, expected):
    assert wk_magnitude(frequency) == pytest.approx(expected, abs=1e-3)


def test_weighted_rms_of_a_sine_is_its_rms_times_wk():
    t = np.arange(0, 20, 1e-3)
    a = np.sin(2 * np.pi * 4.0 * t)
    weighted = weighted_acceleration(t, a)[t > 5]
    assert rms(weighted) == pytest.approx(rms(a[t > 5]) * wk_magnitude(4.0), rel=2e-3)


@pytest.mark.parametrize("aw, label", [(0.2, "not uncomfortable"), (0.4, "a little uncomfortable"),
                                       (0.55, "a little uncomfortable / fairly uncomfortable"),
                                       (3.0, "extremely uncomfortable")])
def test_comfort_band(aw, label):
    assert comfort_band(aw) == label


def test_bump_follows_corrected_eq27():
    bump = Bump(0.05, 0.2, 2.5, start=0.1)
    assert bump.omega == pytest.approx(39.27, abs=5e-3)
    assert bump.crossing_time == pytest.approx(0.08)
    t = np.array([0.05, 0.1, 0.14, 0.18, 0.3])
    h, v = bump.sample(t)
    np.testing.assert_allclose(h, [0, 0, 0.05, 0, 0], atol=1e-12)
    np.testing.assert_allclose(v, [0, 0.05 * bump.omega, 0, -0.05 * bump.omega, 0], atol=1e-9)


@pytest.mark.parametrize("road", [Step(0.05, ramp=0.01, start=0.1), Bump(0.05, 0.2, 2.5, start=0.1),
                                  sine(0.01, 2.0), iso8608("C", 20, 100, seed=3),
                                  SampledProfile([0, 0.5, 1.0, 2.0], [0.0, 0.01, -0.02, 0.0])])
def test_road_velocity_is_the_derivative_of_its_height(road):
    t = np.linspace(0.013, 1.9, 400)
    dt = 1e-6
    (h_plus, _), (h_minus, _) = road.sample(t + dt), road.sample(t - dt)
    _, v = road.sample(t)
    np.testing.assert_allclose(v, (h_plus - h_minus) / (2 * dt), atol=1e-5 * max(1.0, np.max(np.abs(v))))


@pytest.mark.parametrize("sampled", [False, True], ids=["lines", "spline"])
def test_symbolic_and_numeric_road_agree(sampled):
    import casadi as ca

    road = iso8608("B", 15, 200, seed=7, sampled=sampled)
    t = road.symbol.sym("t")
    p = road.symbol.sym("p", road.values.size)
    f = ca.Function("road", [t, p], list(road.profile(t, p)))
    for ti in (0.0, 0.3, 1.7, 9.2, road.end, road.end + 1.0):
        h, v = f(ti, road.values)
        h_np, v_np = road.sample(np.array([ti]))
        assert float(h) == pytest.approx(h_np[0], abs=1e-12)
        assert float(v) == pytest.approx(v_np[0], abs=1e-10)


def test_iso8608_lines_carry_the_band_power_and_are_seeded():
    sampled = iso8608("D", 20, 500, seed=1)
    road = sampled.source
    np.testing.assert_array_equal(road.values, iso8608("D", 20, 500, seed=1, sampled=False).values)
    assert road.n == 300 and isinstance(sampled, SplineRoad) and sampled.kind == "iso8608"
    n = road.n
    variance = np.sum(road.values[n + 1:2 * n + 1] ** 2) / 2
    expected = ISO8608_GD0["D"] * 0.1 ** 2 * (1 / ISO8608_BAND[0] - 1 / ISO8608_BAND[1])
    assert variance == pytest.approx(expected, rel=1e-12)
    assert iso8608_psd(0.1, "D") == pytest.approx(1024e-6)
    np.testing.assert_array_equal(sampled.values, iso8608("D", 20, 500, seed=1).values)
    assert not np.array_equal(road.values, iso8608("D", 20, 500, seed=2).source.values)
    with pytest.raises(InputError, match="class 'Z'"):
        iso8608("Z", 20, 500, seed=1)


def _body_acceleration_response(vehicle: VehicleParameters, damping: float, omega):
    """Frequency response body acceleration / road height of the linear quarter car."""
    s = 1j * np.asarray(omega)
    ms, mu, ks, kt, ct = (vehicle.sprung_mass, vehicle.unsprung_mass, vehicle.spring_stiffness,
                          vehicle.tyre_stiffness, vehicle.tyre_damping)
    a11, a12 = ms * s ** 2 + damping * s + ks, -(damping * s + ks)
    a22 = mu * s ** 2 + (damping + ct) * s + ks + kt
    return s ** 2 * (-a12 * (kt + ct * s) / (a11 * a22 - a12 ** 2))


def test_iso8608_body_acceleration_rms_matches_the_spectral_integral():
    vehicle, damping, speed = VehicleParameters(), 1270.0, 20.0
    road = iso8608("C", speed, 500, seed=1)
    result = linear_quarter_car(damping, vehicle=vehicle).simulate(road)
    window = result.stationary_window()
    simulated = rms(result["sprung_acceleration"][window])
    n = np.geomspace(*ISO8608_BAND, 20001)
    h = _body_acceleration_response(vehicle, damping, 2 * np.pi * n * speed)
    spectral = math.sqrt(np.trapezoid(np.abs(h) ** 2 * iso8608_psd(n, "C"), n))
    assert simulated == pytest.approx(spectral, rel=0.04)  # one 500 m realisation
    # the same realisation in closed form (steady state of each exact line): the integration of the
    # sampled road itself
    lines = road.source
    k = lines.n
    omega, amp, phase = lines.values[1:k + 1], lines.values[k + 1:2 * k + 1], lines.values[2 * k + 1:]
    hk = _body_acceleration_response(vehicle, damping, omega)
    t = result.time[window]
    steady = np.sin(np.outer(t, omega) + phase + np.angle(hk)) @ (amp * np.abs(hk))
    assert simulated == pytest.approx(rms(steady), rel=1e-4)


class _Cubic(Road):
    """``xo = a + b t + c t^2 + d t^3``: a clamped cubic spline reproduces it exactly."""

    def __init__(self, coefficients):
        super().__init__(coefficients, 1.0, 0.0, 2.0, 0.0)

    def profile(self, t, vector):
        a, b, c, d = (vector[i] for i in range(4))
        return a + t * (b + t * (c + t * d)), b + t * (2 * c + 3 * t * d)


def test_a_spline_road_reproduces_a_cubic_exactly():
    source = _Cubic([1e-3, -2e-2, 3e-2, -1e-2])
    road = SplineRoad(source, 2.0, 0.07)
    assert road.knot_step <= 0.07 and road.defined_until == 2.0
    t = np.linspace(0.0, 2.0, 1001)
    for got, expected in zip(road.sample(t), source.sample(t)):
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    height, velocity = road.sample(np.array([-0.5, 2.5]))  # held outside the knots, at rest
    np.testing.assert_allclose(height, source.sample(np.array([0.0, 2.0]))[0], atol=1e-14)
    np.testing.assert_array_equal(velocity, [0.0, 0.0])


def _fourth_derivative_bound(lines) -> float:
    """Bound on the fourth time derivative [m/s^4] of ``w(t) sum a_k sin(omega_k t + phi_k)``: Leibniz's
    rule with the quintic fade-in's largest derivatives (1, 15/8, 10/sqrt(3), 60, 360 over fade^j)
    and ``|g^(m)| <= sum a_k omega_k^m``."""
    k, fade = lines.n, lines.values[0]
    omega, amp = np.abs(lines.values[1:k + 1]), np.abs(lines.values[k + 1:2 * k + 1])
    fade_bounds = [1.0, 15 / 8, 10 / math.sqrt(3), 60.0, 360.0]
    return sum(math.comb(4, j) * fade_bounds[j] / fade ** j * np.sum(amp * omega ** (4 - j)) for j in range(5))


@pytest.mark.parametrize("knots_per_period", [6, 12])
def test_the_sampled_road_keeps_to_the_spline_error_bounds(knots_per_period):
    lines = iso8608("C", 20, 40, seed=4, sampled=False)
    road = sample_lines(lines, knots_per_period)
    h = road.knot_step
    assert h <= 2 * math.pi / lines.highest_omega / knots_per_period
    d4 = _fourth_derivative_bound(lines)
    t = np.linspace(0.0, road.end, 24001)  # about 15 points per knot interval
    (height, velocity), (height_exact, velocity_exact) = road.sample(t), lines.sample(t)
    height_bound, velocity_bound = 5 / 384 * h ** 4 * d4, h ** 3 / 24 * d4  # Hall & Meyer 1976
    assert np.max(np.abs(height - height_exact)) <= height_bound
    assert np.max(np.abs(velocity - velocity_exact)) <= velocity_bound
    if knots_per_period == 12:  # the default: small beside the road's own RMS
        assert height_bound < 2e-4 * rms(height_exact) and velocity_bound < 2e-2 * rms(velocity_exact)


def _band_powers(road, speed: float, edges) -> np.ndarray:
    """Displacement variance [m^2] of ``road`` in spatial-frequency bands ``edges`` [cycle/m], from the
    Welch estimate of its height after the fade-in (100 m segments)."""
    from scipy.signal import welch

    dt = 2.5e-4
    t = np.arange(road.stationary_from, road.end, dt)
    n, psd = welch(road.sample(t)[0], fs=1 / (speed * dt), nperseg=int(100 / (speed * dt)))
    return np.array([np.trapezoid(psd[(n >= lo) & (n <= hi)], n[(n >= lo) & (n <= hi)])
                     for lo, hi in zip(edges[:-1], edges[1:])])


def test_the_sampled_iso8608_road_keeps_the_class_spectrum():
    speed, edges = 20.0, np.array([0.1, 0.2, 0.4, 0.8, 1.6, 2.6])  # the segments resolve 0.01 cycle/m
    road = iso8608("C", speed, 500, seed=2)
    sampled, exact = _band_powers(road, speed, edges), _band_powers(road.source, speed, edges)
    np.testing.assert_allclose(sampled, exact, rtol=1e-4)  # the same spectrum as the lines
    band = [np.trapezoid(iso8608_psd(n, "C"), n) for n in (np.geomspace(lo, hi, 201)
                                                          for lo, hi in zip(edges[:-1], edges[1:]))]
    np.testing.assert_allclose(sampled, band, rtol=0.15)  # one 500 m realisation


def test_metrics_of_an_analytic_second_order_step():
    zeta, wn = 0.3, 8.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = np.linspace(0, 6, 60001)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    road = np.ones_like(t)
    m = transient_metrics(t, y, road, 1.0, 0.0, 0.0, step=True)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-6)
    assert m["peak_time_s"] == pytest.approx(math.pi / wd, rel=1e-5)
    assert m["damped_frequency_rad_s"] == pytest.approx(wd, rel=1e-4)
    assert m["pi_over_peak_time_rad_s"] == pytest.approx(wd, rel=1e-5)
    # settling: the envelope bound 4/(zeta wn) is an upper estimate; check the definition directly
    ts = m["settling_time_2pct_s"]
    assert np.all(np.abs(y[t > ts + 1e-3] - 1) <= 0.02)
    assert abs(np.interp(ts, t, y) - 1) == pytest.approx(0.02, abs=1e-4)
    assert m["settling_time_5pct_s"] < ts
    def response(time):
        return 1 - math.exp(-zeta * wn * time) * (math.cos(wd * time)
                                                  + zeta / math.sqrt(1 - zeta ** 2) * math.sin(wd * time))

    first_peak = math.pi / wd  # the response rises monotonically up to its first peak
    t10, t90 = (brentq(lambda time: response(time) - level, 0.0, first_peak, xtol=1e-12) for level in (0.1, 0.9))
    assert m["rise_time_s"] == pytest.approx(t90 - t10, rel=1e-5)
    assert settling_time(t, np.ones(5), 1.0, 0.02, 0.0) == 0.0
    assert settling_time(t[:5], np.arange(5.0), 0.0, 0.02, 0.0) is None
    assert peak(t, y)[0] == pytest.approx(1 + m["overshoot_pct"] / 100, rel=1e-8)
    assert damped_frequency(t, np.zeros_like(t), 0.0, 0.0) is None


def test_road_specs_parse_and_name_their_errors(tmp_path):
    assert isinstance(parse_road("step:height=5cm"), Step)
    bump = parse_road("bump:height=50mm,length=0.2,speed=2.5")
    assert bump.omega == pytest.approx(math.pi * 2.5 / 0.2)
    road = parse_road("iso8608:class=c,speed=20,length=500,seed=1")
    np.testing.assert_array_equal(road.values, iso8608("C", 20, 500, seed=1).values)
    assert parse_road("sine:amplitude=1cm,frequency=2Hz").kind == "sine"
    for spec, message in [("bump:height=0.05", "missing length, speed"), ("step:hieght=0.05", "unknown key"),
                          ("ramp:height=1", "unknown road"), ("iso8608:class=C,speed=20,length=500,seed=x", "integer")]:
        with pytest.raises(InputError, match=message):
            parse_road(spec)
    csv = tmp_path / "road.csv"
    csv.write_text("# measured\ndistance [m],height [mm]\n0,1\n1,3\n2,1\n")
    profile = parse_road(f"file:{csv},speed=2")
    np.testing.assert_allclose(profile.sample(np.array([0.0, 0.5, 1.0]))[0], [0, 0.002, 0])
    with pytest.raises(InputError, match="add the speed"):
        read_road_csv(csv)
    for speed in ("0", "-2"):
        with pytest.raises(InputError, match="speed = .* must be positive"):
            parse_road(f"file:{csv},speed={speed}")
    for spec in ("step:height=0.05,start=-1", "bump:height=0.05,length=0.2,speed=2.5,start=-0.02"):
        with pytest.raises(InputError, match="must be 0 or later"):  # the car would not start at rest
            parse_road(spec)
    for spec in ("bump:height=0,length=0.2,speed=2.5", "sine:amplitude=0,frequency=1"):
        with pytest.raises(InputError, match="= 0 m: give a non-zero"):  # metrics are relative to it
            parse_road(spec)
    (tmp_path / "bad.csv").write_text("t,z\n0,1\n1,2\n")
    with pytest.raises(InputError, match="'height' column"):
        read_road_csv(tmp_path / "bad.csv")


def test_road_files_take_the_rig_file_layouts_and_name_their_errors(tmp_path):
    european = tmp_path / "road_de.csv"
    european.write_text("Zeit;x\ntime;height\nms;mm\n0;0,0\n500;2,5\n1000;0,0\n")  # units row, decimal commas
    profile = read_road_csv(european)
    np.testing.assert_allclose(profile.sample(np.array([0.25, 0.5, 2.0]))[0], [1.25e-3, 2.5e-3, 0.0])
    cases = [(bytes(range(256)), "binary file"),
             (b"time [s],height [furlong]\n0,0\n1,1\n", r"road.csv: column 'height \[furlong\]': unknown unit"),
             (b"time [s],height [mm]\n0,0\n1,abc\n", r"road.csv, line 3, column 1 .*expected a number, found 'abc'"),
             (b"time [s],height [mm]\n0,0\n", "at least two rows"),
             (b"0,0\n1,1\n2,0\n", "found 2 unnamed columns")]
    for content, message in cases:
        (tmp_path / "road.csv").write_bytes(content)
        with pytest.raises(InputError, match=message) as err:
            read_road_csv(tmp_path / "road.csv")
        assert str(err.value).count("road.csv") == 1


@pytest.mark.parametrize("frequency", [1.2, 4.0, 13.0])
def test_sine_transmissibility_matches_the_frequency_response(frequency):
    vehicle, damping = VehicleParameters(), 1270.0
    road = sine(0.01, frequency, duration=8.0)
    m = linear_quarter_car(damping, vehicle=vehicle).simulate(road).metrics()["sine"]
    omega = 2 * math.pi * frequency
    h_body = _body_acceleration_response(vehicle, damping, omega) / (1j * omega) ** 2
    assert m["sprung_amplitude_ratio"] == pytest.approx(abs(h_body), rel=1e-3)  # start transient left
    assert m["sprung_phase_deg"] == pytest.approx(math.degrees(np.angle(h_body)), abs=0.1)
