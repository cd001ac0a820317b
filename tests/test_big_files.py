"""Big rig files: the fast reader gives the careful reader's Measurement, warnings and errors; the
phase-averaged fit of a long test gives the sample-by-sample estimates and standard errors."""

from __future__ import annotations

import numpy as np
import pytest

from shockid.core.errors import InputError
from shockid.rigdata.measurement import Measurement
from shockid.rigdata.reader import read_rig_file
from shockid.rigdata.text import HEAD_BYTES, fast_table
from shockid.simulation.rig import DamperRig

FIELDS = ("source", "sign_convention", "sign_source", "velocity_source", "displacement_offset", "columns", "warnings")


@pytest.fixture(scope="module")
def sim():
    """A 2 Hz, 50 mm sine test of the bundled damper, 3 kept cycles of 1500 samples (~300 KB as text)."""
    return DamperRig().sine(0.05, 2.0, cycles=3, points_per_cycle=1500)


@pytest.fixture(scope="module")
def small_sim():
    """The same test with 100 samples per cycle (~20 KB as text: head and tail overlap)."""
    return DamperRig().sine(0.05, 2.0, cycles=3, points_per_cycle=100)


def assert_identical(a: Measurement, b: Measurement) -> None:
    for name in ("time", "displacement", "velocity", "force"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    if a.temperature is None:
        assert b.temperature is None
    else:
        np.testing.assert_array_equal(a.temperature, b.temperature)
    for name in FIELDS:
        assert getattr(a, name) == getattr(b, name), name
    assert a.cycles.bounds == b.cycles.bounds and a.cycles.kept == b.cycles.kept
    assert a.cycles.sine == b.cycles.sine and a.peaks == b.peaks


def write(path, lines, newline="\n", encoding="utf-8"):
    path.write_bytes((newline.join(lines) + newline).encode(encoding))
    return path


def body(sim, sep=",", rows=None, fmt="{:.17g}", extra=None, stroke_unit=1e-3):
    """Data lines: time [s], displacement [mm, or ``stroke_unit`` m], force [N] (+ ``extra(i)`` cells)."""
    n = sim.time.size if rows is None else rows
    lines = []
    for i in range(n):
        cells = [fmt.format(sim.time[i]), fmt.format(sim.displacement[i] / stroke_unit), fmt.format(sim.force[i])]
        lines.append(sep.join(cells + ([] if extra is None else extra(i))))
    return lines


HEADER = "Time [s],Position [mm],Force [N]"
LAYOUTS = {
    "comma": lambda s: [HEADER, *body(s)],
    "units row and preamble": lambda s: ["Test: damper 17", "Operator: someone, somewhere",
                                         "# sign: compression-positive", "", "Time,Displacement,Force", "s,mm,N",
                                         *body(s)],
    "semicolons": lambda s: ["Zeit [s];Weg [mm];Kraft [N]", *body(s, sep=";")],
    "tabs with a trailing tab": lambda s: ["Time (s)\tStroke (mm)\tLoad (N)\t", *[r + "\t" for r in body(s, sep="\t")]],
    "trailing commas": lambda s: ["time [s],displacement [mm],force [N],", *[r + "," for r in body(s)]],
    "unused text and integer columns": lambda s: ["Time [s],Position [mm],Force [N],Status,Counts",
                                                  *body(s, extra=lambda i: ["OK" if i % 7 else "HOLD", str(i)])],
    "headerless with a short header line": lambda s: ["time [s],force [N]", *body(s, fmt="{:.6e}", stroke_unit=1)],
    "non-ASCII header": lambda s: ["# Prüfstand 3, 23 °C", "Zeit [s],Weg [mm],Kraft [N],Temp [°C]",
                                   *body(s, extra=lambda i: [f"{23 + i * 1e-4:.4f}"])],
}


@pytest.mark.parametrize("big", [True, False], ids=["300 KB", "20 KB"])
@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_fast_path_gives_the_careful_measurement(sim, small_sim, tmp_path, layout, big):
    lines = LAYOUTS[layout](sim if big else small_sim)
    for newline, encoding in (("\n", "utf-8"), ("\r\n", "cp1252")):
        path = write(tmp_path / "test.csv", lines, newline, encoding)
        assert (path.stat().st_size > 2 * HEAD_BYTES) == big
        assert fast_table(path) is not None
        assert_identical(read_rig_file(path), read_rig_file(path, parser="careful"))


def test_fast_path_numbers_are_bit_identical_to_python_floats(tmp_path):
    rng = np.random.default_rng(7)
    t = np.arange(4000) * 1e-3 + rng.uniform(0, 1e-4, 4000)
    x = 0.05 * np.sin(2 * np.pi * 2 * t) * (1 + rng.normal(0, 1e-9, t.size))
    f = 1e3 * np.cos(2 * np.pi * 2 * t) + rng.normal(0, 1, t.size) * 10.0 ** rng.integers(-12, 6, t.size)
    lines = ["t [s],x [m],F [N]", *[f"{float(a)!r},{b:.20e},{c:.17g}" for a, b, c in zip(t, x, f)]]
    path = write(tmp_path / "digits.csv", lines)
    table = fast_table(path)
    np.testing.assert_array_equal(table.numbers(2), np.array([float(line.split(",")[2]) for line in lines[1:]]))
    assert_identical(read_rig_file(path), read_rig_file(path, parser="careful"))


ODD_LAYOUTS = {
    "decimal commas": lambda s: ["Zeit [s];Weg [mm];Kraft [N]",
                                 *[r.replace(",", ";").replace(".", ",") for r in body(s)]],
    "whitespace": lambda s: ["Time [s]  Position [mm]  Force [N]", *body(s, sep="  ")],
    "iso timestamps": lambda s: ["Time,Position [mm],Force [N]",
                                 *[f"2025-11-14 20:{7 + int(t // 60):02d}:{t % 60:09.6f}," + r.split(",", 1)[1]
                                   for t, r in zip(s.time, body(s))]],
    "comment among the data": lambda s: [HEADER, *body(s)[:100], "# pause", *body(s)[100:]],
    "comment at the end": lambda s: [HEADER, *body(s), "// end of test"],
    "quoted numbers": lambda s: [HEADER, *['"' + r.replace(",", '","') + '"' for r in body(s)]],
    "a form feed in the data": lambda s: [HEADER, *body(s)[:50], "\f", *body(s)[50:]],
}


@pytest.mark.parametrize("layout", list(ODD_LAYOUTS))
def test_odd_files_take_the_careful_parser(sim, tmp_path, layout):
    path = write(tmp_path / "odd.csv", ODD_LAYOUTS[layout](sim))
    assert fast_table(path) is None
    assert_identical(read_rig_file(path), read_rig_file(path, parser="careful"))


def test_utf16_takes_the_careful_parser(sim, tmp_path):
    lines = [HEADER.replace(",", "\t"), *body(sim, sep="\t")]
    path = write(tmp_path / "unicode.txt", lines, "\r\n", "utf-16")
    assert fast_table(path) is None
    assert read_rig_file(path).time.size == sim.time.size


BAD_FILES = {
    "a word": (lambda L: L[:2000] + [L[2000].rsplit(",", 1)[0] + ",abc"] + L[2001:], "line 2001, column 2"),
    "a NaN": (lambda L: L[:2000] + [L[2000].rsplit(",", 1)[0] + ",NaN"] + L[2001:], "expected a finite number"),
    "an infinity": (lambda L: L[:9] + [L[9].rsplit(",", 1)[0] + ",inf"] + L[10:], "line 10, column 2"),
    "True": (lambda L: L[:9] + [L[9].rsplit(",", 1)[0] + ",True"] + L[10:], "expected a number, found 'True'"),
    "an empty cell": (lambda L: L[:3000] + [L[3000].split(",")[0] + ",," + L[3000].split(",")[2]] + L[3001:],
                      "line 3001, column 1 .*expected a number, found an empty cell"),
    "a missing cell": (lambda L: L[:3000] + [L[3000].rsplit(",", 1)[0]] + L[3001:], "line 3001: expected 3 cells"),
    "an extra cell": (lambda L: L[:3000] + [L[3000] + ",1"] + L[3001:], "line 3001: expected 3 cells"),
    "time going back": (lambda L: L[:4000] + [L[4001], L[4000]] + L[4002:], "line 4002, column 0 .*time goes back"),
    "no force column": (lambda L: ["time [s],stroke [mm],volts [V]"] + L[1:], "no force column"),
}


@pytest.mark.parametrize("damage", list(BAD_FILES))
def test_bad_files_give_the_careful_parsers_error(sim, tmp_path, damage):
    change, message = BAD_FILES[damage]
    path = write(tmp_path / "bad.csv", change([HEADER, *body(sim)]))
    errors = []
    for parser in ("auto", "careful"):
        with pytest.raises(InputError, match=message) as err:
            read_rig_file(path, parser=parser)
        errors.append(str(err.value))
    assert errors[0] == errors[1]


def test_unknown_parser_is_named(sim, tmp_path):
    path = write(tmp_path / "ok.csv", [HEADER, *body(sim, rows=100)])
    with pytest.raises(InputError, match="parser 'pandas': expected auto or careful"):
        read_rig_file(path, parser="pandas")


# --- phase-averaged fits ------------------------------------------------------------------------
def test_phase_average_is_exact_for_a_quadratic_within_each_bin():
    from shockid.fitting.loops import phase_average

    rng = np.random.default_rng(3)
    phase = rng.uniform(0, 1, 30000)
    force = 1e3 * np.sin(2 * np.pi * phase) + rng.normal(0, 5, phase.size)
    points, mean_force, _, counts, scatter = phase_average(phase, force, phase, bins=1000)
    assert points.size == 2000 and counts.sum() == phase.size and np.ptp(counts) <= 0.5
    quadratic = 3e3 * phase ** 2 - 1e3 * phase + 500.0
    _, bin_means, _, _, _ = phase_average(phase, quadratic, phase, bins=1000)
    at_points = 3e3 * points ** 2 - 1e3 * points + 500.0
    np.testing.assert_allclose(at_points.reshape(-1, 2).mean(axis=1), bin_means.reshape(-1, 2).mean(axis=1),
                               rtol=0, atol=1e-9)  # the two points' mean is the bin mean of the samples
    assert np.sqrt(np.sum(counts * scatter ** 2) / np.sum(counts - 1)) == pytest.approx(5.0, rel=0.02)


def test_count_weighted_points_give_the_sample_least_squares_for_a_model_straight_within_each_bin():
    """For a model force that is a straight line in phase within every bin, the samples' sum of
    squares equals the points' sum weighted by the samples each stands for plus the within-bin
    scatter (a constant): the count-weighted fit is the sample-by-sample fit, even where the bins'
    counts differ (here: runs of unequal length cut at gaps in the phase coverage)."""
    from shockid.fitting.loops import SineLoop, phase_average
    from shockid.fitting.problem import FitProblem

    rng = np.random.default_rng(8)
    phase = np.concatenate([rng.uniform(0.0, 0.3, 7001), rng.uniform(0.35, 1.0, 2999)])  # gap: unequal bins
    force = 1e3 * np.sin(2 * np.pi * phase) + rng.normal(0, 5, phase.size)
    points, mean_force, _, counts, scatter = phase_average(phase, force, phase, bins=1000)
    assert np.ptp(counts) > 0.5  # the bins' counts differ
    order = np.argsort(phase)
    edges = np.concatenate([[0], np.cumsum(counts.reshape(-1, 2).sum(axis=1)).astype(int)])
    slopes, offsets = rng.normal(0, 1e4, edges.size - 1), rng.normal(0, 1e3, edges.size - 1)
    sample_bin = np.repeat(np.arange(edges.size - 1), np.diff(edges))
    model_samples = offsets[sample_bin] + slopes[sample_bin] * phase[order]
    point_bin = np.repeat(np.arange(edges.size - 1), 2)
    model_points = offsets[point_bin] + slopes[point_bin] * points
    samples_sse = np.sum((force[order] - model_samples) ** 2)
    points_sse = np.sum(counts * (mean_force - model_points) ** 2) + np.sum(counts * scatter ** 2)
    assert points_sse == pytest.approx(samples_sse, rel=1e-9)

    loop = SineLoop("uneven", 0.05, 2.0, points % 1.0, mean_force, points, counts=counts, scatter=scatter)
    weights = FitProblem([loop], initial=DamperRig().parameters, free=("gas.charge_pressure",)).residual_weights()[0]
    np.testing.assert_allclose(weights ** 2, counts / phase.size / np.max(np.abs(mean_force)) ** 2, rtol=1e-12)


def test_no_bin_straddles_the_phase_clusters_of_a_coarsely_sampled_test():
    from shockid.fitting.loops import phase_average

    phase = (np.arange(20000) / 50 + np.random.default_rng(1).normal(0, 1e-5, 20000)) % 1.0  # 50 per cycle
    points, _, _, counts, _ = phase_average(phase, np.sin(2 * np.pi * phase), phase)
    assert np.max(np.abs(points * 50 - np.round(points * 50))) < 0.01  # every point sits on its cluster
    assert np.ptp(counts) <= 0.1 * np.mean(counts)  # (the cluster at phase 0 is cut in two by the wrap)


def synthetic_test(samples: int, cycles: int, noise: float, seed: int = 0, amplitude: float = 0.05,
                   frequency: float = 2.0, parameters=None) -> Measurement:
    """A sine of a damper (default: the bundled one, 2 Hz, 50 mm) sampled ``samples`` times over
    ``cycles``, with 1 % sample-time jitter, 2 um of stroke noise and ``noise`` [N] on the force."""
    from scipy.interpolate import PchipInterpolator

    steady = DamperRig(parameters).sine(amplitude, frequency, cycles=1, points_per_cycle=4096)
    shape = PchipInterpolator((steady.time - steady.time[0]) * frequency, steady.force)
    rng = np.random.default_rng(seed)
    dt = cycles / frequency / samples
    t = np.arange(samples) * dt + np.clip(rng.normal(0, 0.01 * dt, samples), -0.3 * dt, 0.3 * dt)
    t[0] = 0.0
    x = amplitude * np.sin(2 * np.pi * frequency * t) + rng.normal(0, 2e-6, samples)
    return Measurement.from_arrays(t, x, shape((frequency * t) % 1.0) + rng.normal(0, noise, samples),
                                   source="synthetic")


def reduced_and_sample_fits(measurement):
    """Reduced and sample-by-sample fits of ``measurement`` (3 parameters from a start 20-50 % off)."""
    from shockid.core.params import with_values
    from shockid.fitting.loops import loops_from_measurements
    from shockid.fitting.problem import FitProblem, fit

    start = with_values(DamperRig().parameters, {"gas.charge_pressure": 0.6e6, "friction.coulomb_force": 20.0,
                                                 "rebound_valve.bleed_area": 2.5e-7})
    free = ("gas.charge_pressure", "friction.coulomb_force", "rebound_valve.bleed_area")
    results = {}
    for label, reduce_above in (("reduced", 4000), ("samples", None)):
        loops = loops_from_measurements([measurement], reduce_above=reduce_above)
        results[label] = (loops[0], fit(FitProblem(loops, initial=start, free=free)))
    return results


@pytest.fixture(scope="module")
def fits_of_a_20k_test():
    """Reduced and sample-by-sample fits of a 20,000-sample, 400-cycle test (50 samples per cycle)."""
    return reduced_and_sample_fits(synthetic_test(20000, 400, noise=5.0))


@pytest.mark.slow
def test_reduced_fit_agrees_with_the_sample_by_sample_fit_within_a_tenth_of_a_standard_error(fits_of_a_20k_test):
    (reduced_loop, reduced), (loop, full) = fits_of_a_20k_test["reduced"], fits_of_a_20k_test["samples"]
    assert reduced_loop.samples <= loop.samples / 4 and reduced_loop.raw_samples == loop.samples
    assert reduced.converged and full.converged
    for name, estimate in full.estimates.items():
        assert abs(reduced.estimates[name].value - estimate.value) < 0.1 * estimate.stderr, name


@pytest.mark.slow
def test_reduced_fit_reports_the_same_standard_errors_noise_and_nrmse(fits_of_a_20k_test):
    (reduced_loop, reduced), (_, full) = fits_of_a_20k_test["reduced"], fits_of_a_20k_test["samples"]
    for name, estimate in full.estimates.items():
        assert reduced.estimates[name].stderr == pytest.approx(estimate.stderr, rel=0.05), name
    assert reduced_loop.force_noise == pytest.approx(5.0, rel=0.03)
    # the RMS over the samples, noise included (measured 0.6 % apart: the samples' largest |force|, the
    # normaliser, carries their noise; without the bins' scatter the reduced figure was 46 % of it)
    assert reduced.tests[0].nrmse == pytest.approx(full.tests[0].nrmse, rel=0.01)


@pytest.mark.slow
def test_a_fast_test_keeps_its_reversals_resolved_when_reduced():
    """At 1.26 m/s peak (5 Hz, 40 mm), sampled off the cycle (49.875 samples per cycle, so the phases
    fill it), the friction and the valves switch within 1/1000 cycle of the stroke reversals: 1000
    equal bins put the reduced fit 0.84 standard errors from the sample-by-sample one; bins spanning
    2 mm/s, four times narrower at the reversals, keep it within a tenth (measured 0.006)."""
    from shockid.core.params import with_values
    from shockid.fitting.loops import loops_from_measurements
    from shockid.fitting.problem import FitProblem, fit

    base = DamperRig().parameters
    truth = with_values(base, {"gas.charge_pressure": 0.45e6, "friction.coulomb_force": 40.0,
                               "rebound_valve.bleed_area": 3e-7, "compression_valve.bleed_area": 1.5e-7})
    start = with_values(base, {"gas.charge_pressure": 0.55e6, "friction.coulomb_force": 30.0,
                               "rebound_valve.bleed_area": 2.5e-7, "compression_valve.bleed_area": 1.8e-7})
    measurement = synthetic_test(20000, 401, noise=5.0, seed=2, amplitude=0.04, frequency=5.0, parameters=truth)
    free = ("gas.charge_pressure", "friction.coulomb_force", "rebound_valve.bleed_area", "compression_valve.bleed_area")
    reduced_loop, full_loop = (loops_from_measurements([measurement], reduce_above=r)[0] for r in (4000, None))
    reduced, full = (fit(FitProblem([loop], initial=start, free=free)) for loop in (reduced_loop, full_loop))
    assert reduced_loop.samples <= full_loop.samples / 4 and reduced.converged and full.converged
    for name in free:
        assert abs(reduced.estimates[name].value - full.estimates[name].value) < 0.1 * full.estimates[name].stderr, name


def test_bins_are_narrower_where_the_stroke_reverses():
    from shockid.fitting.loops import REVERSAL_REFINEMENT, phase_average, reversal_density

    phase = np.random.default_rng(5).uniform(0.0, 1.0, 200000)
    density = reversal_density(phase, peak_velocity=1.0)
    points, _, _, counts, _ = phase_average(phase, np.sin(2 * np.pi * phase), phase, bins=2000, density=density)
    slow = np.abs(np.cos(2 * np.pi * points)) < 0.04  # well inside the 50 mm/s band
    fast = np.abs(np.cos(2 * np.pi * points)) > 0.06
    assert np.median(counts[fast]) / np.median(counts[slow]) == pytest.approx(REVERSAL_REFINEMENT, rel=0.05)


def test_short_tests_are_not_reduced():
    from shockid.fitting.loops import REDUCE_ABOVE, loops_from_measurements

    measurement = synthetic_test(2000, 4, noise=1.0)
    loop = loops_from_measurements([measurement])[0]
    assert loop.counts is None and loop.samples == loop.raw_samples <= REDUCE_ABOVE
    np.testing.assert_array_equal(loop.force, measurement.force[measurement.kept])
