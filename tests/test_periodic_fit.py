"""The periodic NLP fit (method "nlp"): constraints met at the solution, recovery of known parameters,
agreement of the discretised periodic loop with CVODES, standard errors comparable with trf's."""

from __future__ import annotations

import numpy as np
import pytest

from shockid.core.params import with_values
from shockid.dampers.registry import default_parameters
from shockid.fitting.loops import SineLoop, prepare_sine_loop
from shockid.fitting.problem import FitProblem, fit
from shockid.fitting.periodic import solve_periodic
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

FREE = ("gas.charge_pressure", "rebound_valve.bleed_area")
TESTS = ((0.05, 2.0), (0.05, 5.0))
STEPS = 256  # collocation steps per cycle in these tests


def _truth():
    return with_values(default_parameters(), {"gas.charge_pressure": 0.45e6, "rebound_valve.bleed_area": 3e-7})


def _start(truth, factor=1.2):
    return with_values(truth, {"gas.charge_pressure": factor * 0.45e6, "rebound_valve.bleed_area": factor * 3e-7})


def _cvodes_loops(parameters, noise=0.0, seed=0, points=64):
    """Rig-like records from CVODES: 3 cycles from rest, ``points`` samples per cycle."""
    rig = DamperRig(parameters, SolverSettings(rtol=1e-9, atol=1e-11))
    rng = np.random.default_rng(seed)
    loops = []
    for amplitude, frequency in TESTS:
        r = rig.sine(amplitude, frequency, cycles=3, points_per_cycle=points, discard_cycles=0)
        force = r.force + noise * np.max(np.abs(r.force)) * rng.standard_normal(r.force.size)
        loops.append(prepare_sine_loop(r.time, r.displacement, force, name=f"{frequency:g}Hz"))
    return loops


def _solve(problem, theta0=None, lower=None, upper=None):
    bounds = problem.theta_bounds()
    lower = bounds[0] if lower is None else lower
    upper = bounds[1] if upper is None else upper
    start = np.zeros(problem.theta_size) if theta0 is None else theta0
    return solve_periodic(problem, [start], lower, upper, steps_per_cycle=STEPS)


@pytest.fixture(scope="module")
def periodic_truth():
    """The discretised periodic loops at the truth (theta pinned by its bounds) and CVODES's loops."""
    truth = _truth()
    loops = _cvodes_loops(truth)
    problem = FitProblem(loops, initial=truth, free=FREE)
    zero = np.zeros(problem.theta_size)
    result, diagnostics = _solve(problem, zero, zero, zero)
    return truth, loops, result, diagnostics


def test_the_periodic_loop_meets_its_continuity_and_periodicity_constraints(periodic_truth):
    _, _, result, diagnostics = periodic_truth
    assert result.converged, result.message
    assert diagnostics["continuity_max"] < 1e-8  # scaled states: below the integrators' 1e-7 tolerance


def test_the_discretised_periodic_loop_matches_cvodes_from_rest(periodic_truth):
    """Two independent computations of the steady loop: Radau collocation of the periodic problem,
    and CVODES from rest with the start-up cycle dropped."""
    _, loops, _, diagnostics = periodic_truth
    model = diagnostics["model_force"]
    measured = np.concatenate([loop.force for loop in loops])
    assert np.sqrt(np.mean((model - measured) ** 2)) / np.max(np.abs(measured)) < 2e-4  # 4e-5 measured at 256 steps


def test_noise_free_data_of_the_discretised_model_recover_the_truth(periodic_truth):
    """Data from the NLP's own loop at the truth: the optimiser must find it again from 20 % off.
    The data come from the fit's own mesh (placed by the start's loop), the truth pinned by bounds."""
    truth, loops, _, _ = periodic_truth
    pinned = np.full(len(FREE), -np.log(1.2))  # both are fitted in log space from 1.2 x the truth
    _, diagnostics = _solve(FitProblem(loops, initial=_start(truth), free=FREE), pinned, pinned, pinned)
    forces = np.split(diagnostics["model_force"], np.cumsum([loop.samples for loop in loops])[:-1])
    exact = [SineLoop(loop.name, loop.amplitude, loop.frequency, loop.phase, force, loop.displacement)
             for loop, force in zip(loops, forces)]
    problem = FitProblem(exact, initial=_start(truth), free=FREE)
    result, _ = _solve(problem)
    assert result.converged, result.message
    assert result.estimates["gas.charge_pressure"].value == pytest.approx(0.45e6, rel=1e-6)
    assert result.estimates["rebound_valve.bleed_area"].value == pytest.approx(3e-7, rel=1e-6)


@pytest.mark.slow
def test_standard_errors_agree_with_trf_on_noisy_data():
    truth = _truth()
    problem = FitProblem(_cvodes_loops(truth, noise=0.01, seed=4), initial=_start(truth), free=FREE)
    trf = fit(problem, method="trf")
    nlp, _ = _solve(problem)
    assert nlp.converged, nlp.message
    for name, estimate in trf.estimates.items():
        assert nlp.estimates[name].stderr == pytest.approx(estimate.stderr, rel=0.1), name
        assert abs(nlp.estimates[name].value - estimate.value) < estimate.stderr, name


def test_nlp_is_a_fit_method():
    truth = _truth()
    loops = _cvodes_loops(truth, points=32)[:1]
    result = fit(FitProblem(loops, initial=truth, free=("gas.charge_pressure",)), method="nlp", max_iterations=3)
    assert result.method == "nlp" and np.isfinite(result.estimates["gas.charge_pressure"].stderr)


def test_known_conditions_and_priors_reach_the_same_optimum_as_trf():
    """Two tests at different known temperatures and a prior on the bleed: the NLP reads each
    test's conditions and the prior's row as trf does (estimates within a fifth of trf's errors)."""
    truth = _truth()
    temperatures = (293.15, 333.15)
    loops = [_cvodes_loops(with_values(truth, {"thermal.temperature": t}), noise=0.01, seed=5)[i]
             for i, t in enumerate(temperatures)]
    problem = FitProblem(loops, initial=_start(truth), free=FREE,
                         conditions=[{"thermal.temperature": t} for t in temperatures],
                         priors={"rebound_valve.bleed_area": (3.1e-7, 0.1e-7)})
    trf = fit(problem, method="trf")
    nlp, _ = _solve(problem)
    assert nlp.converged, nlp.message
    for name, estimate in trf.estimates.items():
        assert abs(nlp.estimates[name].value - estimate.value) < 0.2 * estimate.stderr, name
        assert nlp.estimates[name].stderr == pytest.approx(estimate.stderr, rel=0.1), name


def test_no_cavitation_is_an_nlp_option_on_the_command_line(capsys):
    from shockid.cli.main import main

    assert main(["fit", "nothing.csv", "--no-cavitation"]) == 2
    assert "--method nlp" in capsys.readouterr().err


def test_the_assembled_constraint_jacobian_equals_casadis_automatic_one():
    """The collocation Jacobian assembled step by step (mapped SX Jacobians placed by index) against
    CasADi's AD Jacobian of the whole constraint vector, away from the start (theta != 0), with a
    per-test condition so that the tests' parameter vectors differ."""
    import casadi as ca
    from shockid.fitting.periodic import PeriodicTranscription

    truth = _truth()
    loops = _cvodes_loops(truth, points=32)
    problem = FitProblem(loops, initial=truth, free=FREE,
                         conditions=[{"thermal.temperature": t} for t in (293.15, 323.15)])
    transcription = PeriodicTranscription(problem, steps_per_cycle=64)
    w = transcription.initial_guess(np.array([0.1, -0.2]))
    w = w + 1e-3 * np.random.default_rng(1).standard_normal(w.size)
    assembled = ca.Function("a", [transcription.w], [transcription.jac_g])(w).sparse()
    automatic = ca.Function("b", [transcription.w], [ca.jacobian(transcription.g, transcription.w)])(w).sparse()
    assert assembled.shape == automatic.shape
    assert abs(assembled - automatic).max() <= 1e-12 * abs(automatic).max()


@pytest.mark.slow
def test_compiled_nlp_functions_reach_the_interpreted_solution():
    truth = _truth()
    problem = FitProblem(_cvodes_loops(truth, points=32)[:1], initial=_start(truth), free=FREE)
    lower, upper = problem.theta_bounds()
    start = [np.zeros(problem.theta_size)]
    interpreted, _ = solve_periodic(problem, start, lower, upper, steps_per_cycle=64)
    compiled, _ = solve_periodic(problem, start, lower, upper, steps_per_cycle=64, jit=True)
    assert compiled.converged and interpreted.converged
    for name, estimate in interpreted.estimates.items():
        assert compiled.estimates[name].value == pytest.approx(estimate.value, rel=1e-8), name
