"""Start values read from the data, the free-set chooser and fits that never crash, on synthetic
loops from a known truth (the bundled twin-tube with its gas, friction, bleeds and stack moved)."""

from __future__ import annotations

import numpy as np
import pytest

from shockid.core.params import with_values
from shockid.dampers.registry import default_parameters
from shockid.fitting.loops import prepare_sine_loop
from shockid.fitting.problem import FitProblem, fit
from shockid.fitting.identifiability import choose_free_set, identifiable_combinations
from shockid.fitting.start import data_derived_start, fit_with_restarts, noise_level, start_theta
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

TIGHT = SolverSettings(rtol=1e-9, atol=1e-11)
TESTS = ((0.02, 0.5), (0.02, 1.5), (0.025, 3.0), (0.025, 5.0))
OFFSET = 50.0  # N, an unzeroed load cell


def _truth():
    base = default_parameters()
    truth = with_values(base, {"gas.charge_pressure": 0.4e6, "friction.coulomb_force": 40.0,
                               "rebound_valve.bleed_area": 3.1e-7, "compression_valve.bleed_area": 1.5e-7,
                               "rebound_valve.preload": 4.3e-5})
    return with_values(truth, {"rebound_valve.stack": tuple(1.1 * t for t in truth.rebound_valve.stack)})


def _loops(parameters, tests=TESTS, noise=0.005, offset=OFFSET, seed=0):
    rig = DamperRig(parameters, TIGHT)
    rng = np.random.default_rng(seed)
    loops = []
    for amplitude, frequency in tests:
        r = rig.sine(amplitude, frequency, cycles=3, points_per_cycle=300, discard_cycles=0)
        force = r.force + offset + noise * np.max(np.abs(r.force)) * rng.standard_normal(r.force.size)
        loops.append(prepare_sine_loop(r.time, r.displacement, force, name=f"{amplitude * 1e3:g}mm_{frequency:g}Hz"))
    return loops


@pytest.fixture(scope="module")
def truth():
    return _truth()


@pytest.fixture(scope="module")
def loops(truth):
    return _loops(truth)


@pytest.fixture(scope="module")
def derived_start(truth, loops):
    """From the bundled set (friction 0, bleeds and preloads off), the gas charge stated."""
    start = with_values(default_parameters(), {"gas.charge_pressure": truth.gas.charge_pressure})
    return data_derived_start(loops, start, known=("gas.charge_pressure",))


def test_the_start_read_from_the_data_is_within_a_factor_two_of_the_truth(truth, derived_start):
    start, derived = derived_start
    for name, true, got in (
            ("friction.coulomb_force", truth.friction.coulomb_force, start.friction.coulomb_force),
            ("rebound_valve.bleed_area", truth.rebound_valve.bleed_area, start.rebound_valve.bleed_area),
            ("compression_valve.bleed_area", truth.compression_valve.bleed_area, start.compression_valve.bleed_area),
            ("rebound_valve.preload", truth.rebound_valve.preload, start.rebound_valve.preload),
            ("rebound_valve.stack", truth.rebound_valve.stack[0], start.rebound_valve.stack[0])):
        assert 0.5 < got / true < 2.0, (name, got, true)
        assert derived[name]["from"], name
    # the stated charge is kept, so the mean force left over is the load-cell offset
    assert start.gas.charge_pressure == truth.gas.charge_pressure
    assert derived["rig.force_offset"]["value"] == pytest.approx(OFFSET, abs=15.0)


def test_without_a_stated_charge_the_gas_force_absorbs_the_offset(truth, loops):
    start, derived = data_derived_start(loops, default_parameters())
    rod_area = np.pi / 4 * truth.geometry.rod ** 2
    static = truth.gas.charge_pressure * rod_area + OFFSET  # one charge: only their sum is seen
    assert start.gas.charge_pressure * rod_area == pytest.approx(static, rel=0.1)
    assert derived["rig.force_offset"]["value"] == 0.0


def test_tests_at_two_stated_charges_separate_the_offset_from_the_gas_force(truth):
    charges = (0.3e6, 0.6e6)
    loops = []
    for i, charge in enumerate(charges):
        loops += _loops(with_values(truth, {"gas.charge_pressure": charge}), tests=TESTS[:2], seed=i)
    loops = [prepare_sine_loop(*_samples(loop), name=f"{i}") for i, loop in enumerate(loops)]
    conditions = [{"gas.charge_pressure": c} for c in charges for _ in TESTS[:2]]
    start = with_values(default_parameters(), {"geometry.rod": 0.016})
    _, derived = data_derived_start(loops, start, conditions=conditions)
    assert derived["geometry.rod"]["value"] == pytest.approx(truth.geometry.rod, rel=0.05)
    assert derived["rig.force_offset"]["value"] == pytest.approx(OFFSET, abs=15.0)


def _samples(loop):
    """Time, displacement, force of a loop again (one cycle at its phases), to rename it."""
    order = np.argsort(loop.phase)
    t = loop.phase[order] / loop.frequency
    t = np.concatenate([t, t + 1 / loop.frequency, t + 2 / loop.frequency])
    x = np.tile(loop.displacement[order], 3)
    f = np.tile(loop.force[order], 3)
    return t, x, f


@pytest.mark.slow
def test_the_fit_from_the_derived_start_converges_to_the_truth(truth, loops, derived_start):
    start, derived = derived_start
    free = ("friction.coulomb_force", "rebound_valve.bleed_area", "rebound_valve.stack", "rebound_valve.preload",
            "compression_valve.bleed_area", "compression_valve.preload", "rig.force_offset")
    problem = FitProblem(loops, initial=start, free=free)
    result, report = fit_with_restarts(problem, theta0=start_theta(problem, derived))
    assert result.converged, result.message
    for name, true in (("friction.coulomb_force", 40.0), ("rebound_valve.bleed_area", 3.1e-7),
                       ("compression_valve.bleed_area", 1.5e-7), ("rig.force_offset", OFFSET)):
        e = result.estimates[name]
        assert abs(e.value - true) < 4 * e.stderr + 1e-3 * abs(true), (name, e.value, true, e.stderr)
    assert result.parameters.rebound_valve.stack[0] == pytest.approx(truth.rebound_valve.stack[0], rel=0.02)
    assert result.parameters.rebound_valve.preload == pytest.approx(truth.rebound_valve.preload, rel=0.05)
    # it ends at the noise level, so no restart was needed
    assert report["first_nrmse"] == pytest.approx(report["noise_nrmse"], rel=0.3)
    assert not report["restarted"]


def test_the_noise_level_is_the_scatter_about_the_phase_average(loops):
    assert noise_level(loops) == pytest.approx(0.005 * _peak_ratio(loops), rel=0.2)


def _peak_ratio(loops) -> float:
    """RMS over loops of max|F without offset and noise| / max|F measured| (about 1)."""
    return float(np.sqrt(np.mean([(np.max(np.abs(lp.force - OFFSET)) / np.max(np.abs(lp.force))) ** 2
                                  for lp in loops])))


# --- the free-set chooser and the identifiable combinations ---------------------------------
def test_the_chooser_fixes_a_bleed_in_parallel_with_another_at_low_speed(truth):
    """At 5 mm the discs stay shut: the rebound and by-pass bleeds on the piston pass the same flow
    side by side, so only their sum counts; cd still acts through the fixed ports in series."""
    loops = _loops(truth, tests=((0.005, 1.0), (0.005, 2.0)), offset=0.0)
    candidates = ("cd", "rebound_valve.bleed_area", "compression_valve.bleed_area", "bypass_valve.bleed_area")
    free, report = choose_free_set(loops, truth, candidates)
    assert len(free) == 3 and set(report["fixed"]) <= {"rebound_valve.bleed_area", "bypass_valve.bleed_area"}
    fixed = next(iter(report["fixed"]))
    other = ({"rebound_valve.bleed_area", "bypass_valve.bleed_area"} - {fixed}).pop()
    assert other in report["fixed"][fixed]  # the reason names its partner
    assert all(report["parameters"][n]["relative_stderr"] < 0.5 for n in free)


def test_the_chooser_fixes_the_offset_when_the_gas_spring_is_too_soft_to_tell_it_from_the_gas_force(truth):
    soft = with_values(truth, {"geometry.gas_volume": 5e-3})  # 50x the gas: the gas force barely changes with x
    loops = _loops(soft, tests=((0.02, 0.5), (0.025, 3.0)))
    free, report = choose_free_set(loops, soft, ("gas.charge_pressure", "friction.coulomb_force", "rig.force_offset"))
    assert free == ("gas.charge_pressure", "friction.coulomb_force")
    assert "gas.charge_pressure" in report["fixed"]["rig.force_offset"]


def test_identifiable_combinations_name_the_flow_through_parallel_bleeds(truth):
    """Fitted at low speed, cd and the two piston bleeds reach the force as cd (A_rebound + A_bypass):
    one direction (their ratio) is undetermined and the product is determined."""
    loops = _loops(truth, tests=((0.005, 1.0), (0.005, 2.0)), offset=0.0)
    free = ("cd", "rebound_valve.bleed_area", "bypass_valve.bleed_area")
    start = with_values(truth, {"cd": 0.75, "rebound_valve.bleed_area": 2.7e-7})
    # where along the undetermined direction a fit stops depends on the solver's path, and with it
    # the rounded exponents of that direction (A_r dA_b = A_b dA_r): trf's path from this start
    combinations = identifiable_combinations(fit(FitProblem(loops, initial=start, free=free), method="trf"))
    worst = combinations[-1]
    assert not worst["identifiable"]
    assert worst["exponents"] == {"rebound_valve.bleed_area": 1.0, "bypass_valve.bleed_area": -1.0} or \
        worst["exponents"] == {"rebound_valve.bleed_area": -1.0, "bypass_valve.bleed_area": 1.0}
    best = combinations[0]
    assert best["identifiable"] and best["exponents"]["cd"] > 0 and best["exponents"]["rebound_valve.bleed_area"] > 0
    # with the others at their start, cd alone would carry the product: close to the truth's
    assert best["implied"]["cd"] == pytest.approx(truth.cd * (2.7e-7 / 3.1e-7) ** -0.5, rel=0.1)


# --- robustness --------------------------------------------------------------------------
@pytest.mark.slow
def test_fits_from_random_starts_within_the_bounds_never_crash(truth, loops):
    free = ("gas.charge_pressure", "friction.coulomb_force", "rebound_valve.bleed_area")
    problem = FitProblem(loops[:1], initial=truth, free=free)
    lower, upper = problem.theta_bounds()
    rng = np.random.default_rng(11)
    for _ in range(8):
        theta0 = rng.uniform(np.maximum(lower, -8.0), np.minimum(upper, 8.0))
        result = fit(problem, theta0=theta0, max_iterations=15)
        assert np.all(np.isfinite(result.theta))
        assert result.failed_evaluations >= 0
        assert (result.failed_evaluations > 0) == any("penalised" in w for w in result.warnings)


def test_an_integrator_failure_is_a_counted_penalty_not_a_crash(truth, loops):
    starved = SolverSettings(rtol=1e-7, atol=1e-9, max_steps=3)  # CVODES gives up on every call
    problem = FitProblem(loops[:1], initial=truth, free=("friction.coulomb_force",), settings=starved)
    result = fit(problem, max_iterations=3)
    assert result.failed_evaluations == result.evaluations > 0
    assert not result.converged or result.failed_evaluations
    assert any("penalised" in w for w in result.warnings)
