"""The reduced-space periodic fit (method "periodic"): its Newton-solved collocation loop against the
full-space NLP's equations (CasADi's own Jacobian), its implicit-function Jacobian against finite
differences, recovery of known parameters, and the same optimum as the IPOPT NLP."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from shockid.fitting.loops import SineLoop
from shockid.fitting.periodic import PeriodicTranscription, solve_periodic
from shockid.fitting.periodic_loop import periodic_models
from shockid.fitting.problem import FitProblem, fit

from test_periodic_fit import FREE, _cvodes_loops, _start, _truth

STEPS = 128  # collocation steps per cycle where a test sets the mesh


def _problem(points=32, **kwargs):
    truth = _truth()
    return truth, FitProblem(_cvodes_loops(truth, points=points), initial=_start(truth), free=FREE, **kwargs)


def test_newtons_loop_solves_the_nlps_collocation_equations_and_its_jacobian_is_casadis():
    """At a perturbed state, g and G_z of the reduced-space kernels equal the full-space NLP's
    constraints and CasADi's AD Jacobian of them (G_z^-1 g checked against that matrix); at Newton's
    solution the NLP's constraints hold to the Newton tolerance."""
    truth, problem = _problem(conditions=[{"thermal.temperature": t} for t in (293.15, 323.15)])
    transcription = PeriodicTranscription(problem, steps_per_cycle=STEPS)
    models = periodic_models(problem, steps_per_cycle=STEPS)
    theta = np.array([0.1, -0.2])
    w = transcription.initial_guess(theta)
    w[theta.size:] += 1e-3 * np.random.default_rng(1).standard_normal(w.size - theta.size)  # states only
    constraints = ca.Function("g", [transcription.w], [transcription.g])
    g_nlp = np.asarray(constraints(w)).ravel()
    G_nlp = ca.Function("G", [transcription.w], [ca.jacobian(transcription.g, transcription.w)])(w).sparse()
    first, row = theta.size, 0
    for i, (model, loop) in enumerate(zip(models, problem.loops)):
        p, _ = model.kernels.parameters(problem.bases[i], theta)
        z = w[first:first + model.pattern["size"]]
        g, g_z = model.kernels.linearise(model.pattern, z, p, loop.amplitude, loop.frequency,
                                         model.starts, model.lengths, model.phase)
        rows = slice(row, row + z.size)  # the tests' meshes differ: each is placed by its own loop
        assert np.max(np.abs(g - g_nlp[rows])) <= 1e-12 * np.max(np.abs(g_nlp[rows]))
        g_z.factor()
        x = g_z.solve(g)
        block = G_nlp[rows, first:first + z.size]
        assert np.max(np.abs(block @ x - g)) <= 1e-9 * np.max(np.abs(g))
        model.evaluate(theta, problem.bases[i], loop.amplitude, loop.frequency)
        w_solved = w.copy()
        w_solved[first:first + z.size] = model.last[1]
        g_solved = np.asarray(constraints(w_solved)).ravel()
        assert np.max(np.abs(g_solved[rows])) < 1e-10  # scaled states: Newton converges quadratically
        first, row = first + z.size, row + z.size


def test_the_force_jacobian_by_the_implicit_function_theorem_matches_finite_differences():
    _, problem = _problem()
    model = periodic_models(problem, steps_per_cycle=STEPS)[0]
    loop = problem.loops[0]
    theta = np.array([0.05, -0.1])
    _, jacobian = model.evaluate(theta, problem.bases[0], loop.amplitude, loop.frequency)
    for j in range(theta.size):
        step = np.zeros_like(theta)
        step[j] = 1e-5
        up, _ = model.evaluate(theta + step, problem.bases[0], loop.amplitude, loop.frequency)
        down, _ = model.evaluate(theta - step, problem.bases[0], loop.amplitude, loop.frequency)
        difference = (up - down) / 2e-5
        assert np.max(np.abs(jacobian[:, j] - difference)) <= 1e-5 * np.max(np.abs(difference))


def test_noise_free_data_of_the_discretised_model_recover_the_truth():
    """Data from the periodic loop itself at the truth, on the fit's own mesh (placed by the start's
    loop): the fit must find the truth again from 20 % off."""
    truth = _truth()
    loops = _cvodes_loops(truth, points=32)
    start_problem = FitProblem(loops, initial=_start(truth), free=FREE)
    models = periodic_models(start_problem)
    pinned = np.full(len(FREE), -np.log(1.2))  # the truth: both are fitted in log space
    exact = []
    for i, (loop, model) in enumerate(zip(loops, models)):
        force, _ = model.evaluate(pinned, start_problem.bases[i], loop.amplitude, loop.frequency)
        exact.append(SineLoop(loop.name, loop.amplitude, loop.frequency, loop.phase,
                              force[loop.model_grid()[1]], loop.displacement))
    result = fit(FitProblem(exact, initial=_start(truth), free=FREE), method="periodic")
    assert result.converged and result.method == "periodic", result.message
    assert result.estimates["gas.charge_pressure"].value == pytest.approx(0.45e6, rel=1e-6)
    assert result.estimates["rebound_valve.bleed_area"].value == pytest.approx(3e-7, rel=1e-6)


def test_the_reduced_space_fit_reaches_the_ipopt_nlps_optimum():
    """The same discretised problem solved two ways (IPOPT on states and parameters; Newton per test
    and trf on the parameters): the same estimates and standard errors."""
    truth = _truth()
    problem = FitProblem(_cvodes_loops(truth, noise=0.01, seed=4, points=32), initial=_start(truth), free=FREE)
    lower, upper = problem.theta_bounds()
    nlp, _ = solve_periodic(problem, [np.zeros(problem.theta_size)], lower, upper)
    periodic = fit(problem, method="periodic")
    assert periodic.converged and nlp.converged
    for name, estimate in nlp.estimates.items():
        assert abs(periodic.estimates[name].value - estimate.value) < 1e-3 * estimate.stderr, name
        assert periodic.estimates[name].stderr == pytest.approx(estimate.stderr, rel=1e-3), name


def test_periodic_is_a_fit_method_on_the_command_line(capsys):
    from shockid.cli.main import main

    assert main(["fit", "nothing.csv", "--method", "periodic"]) == 2
    error = capsys.readouterr().err
    assert "nothing.csv" in error and "invalid choice" not in error


def test_the_default_method_is_periodic_except_with_a_thermal_state():
    """A lumped temperature drifts from cycle to cycle: its loop is not periodic, so trf fits it."""
    from dataclasses import replace

    from shockid.dampers.components import ThermalMass
    from shockid.fitting.problem import default_method

    truth, problem = _problem()
    assert default_method(problem) == "periodic"
    warming = replace(truth, thermal_mass=ThermalMass())
    assert default_method(FitProblem(problem.loops, initial=warming, free=FREE)) == "trf"


def test_the_collocation_polynomial_between_nodes_reproduces_a_cubic():
    """The weights that give the states at samples inside a step are the Lagrange basis of the step's
    start and its three Radau points: exact for any cubic, and they sum to 1."""
    from shockid.fitting.periodic_loop import _sample_interpolation

    offsets = np.array([0.0, 0.03, 0.37, 0.5, 0.91, 0.999])
    columns, weights = _sample_interpolation(np.array([0, 1, 1, 2, 5, 7]), offsets, ny=3, degree=3)
    nodes = np.concatenate([[0.0], np.asarray(ca.collocation_points(3, "radau"))])
    cubic = np.polynomial.Polynomial([0.3, -1.2, 2.5, 4.0])
    np.testing.assert_allclose(weights @ cubic(nodes), cubic(offsets), rtol=0, atol=1e-13)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    assert columns.shape == (6, 4, 3)
    np.testing.assert_array_equal(columns[0, 0], [0, 1, 2])  # the first step starts at y(phi_0)
    np.testing.assert_array_equal(columns[1, 0], columns[0, 3])  # a step starts where the last one ended


def test_a_test_with_more_phases_than_steps_interpolates_inside_steps():
    """2000 sample phases per cycle, more than FREE_MESH_FACTOR x 256 steps: the samples fall inside the
    512 steps, the loop there (the collocation polynomial) matches CVODES's steady loop (rtol 1e-10,
    8 cycles dropped) within 5e-6 NRMSE (measured 6.9e-7), and the force Jacobian still matches
    finite differences."""
    from shockid.fitting.periodic_loop import FREE_MESH_FACTOR
    from shockid.fitting.loop_model import loop_forces
    from shockid.simulation.settings import SolverSettings

    truth = _truth()
    loop = _cvodes_loops(truth, points=2000)[0]
    problem = FitProblem([loop], initial=truth, free=FREE)
    model = periodic_models(problem, steps_per_cycle=256)[0]
    assert model.starts.size == FREE_MESH_FACTOR * 256 and np.count_nonzero(model.sample_offsets) > 1500
    theta = np.zeros(len(FREE))
    force, jacobian = model.evaluate(theta, problem.bases[0], loop.amplitude, loop.frequency)
    reference = loop_forces(truth, [loop], SolverSettings(rtol=1e-10, atol=1e-12, max_steps=10 ** 6),
                            discard_cycles=8)[0]
    at_samples = force[loop.model_grid()[1]]
    assert np.sqrt(np.mean((at_samples - reference) ** 2) / np.mean(reference ** 2)) < 5e-6
    step = np.array([1e-5, 0.0])
    up, _ = model.evaluate(theta + step, problem.bases[0], loop.amplitude, loop.frequency)
    down, _ = model.evaluate(theta - step, problem.bases[0], loop.amplitude, loop.frequency)
    difference = (up - down) / 2e-5
    assert np.max(np.abs(jacobian[:, 0] - difference)) <= 1e-5 * np.max(np.abs(difference))
