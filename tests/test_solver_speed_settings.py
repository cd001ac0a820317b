"""The integrators' speed settings keep the accuracy: the compiled solver functions (daeF and its exact
Jacobian jacF) are the ones CVODES calls and give the interpreted results, and the default settings
reproduce a tight-tolerance reference loop to the accuracy stated in scripts/bench_simulate.py."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from shockid.core.params import flatten
from shockid.dampers.registry import TOPOLOGIES, default_parameters, model_for
from shockid.fitting.loop_model import LoopSensitivity
from shockid.fitting.free import resolve_free
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings
from shockid.simulation.symbolic import structure_of

needs_compiler = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                    reason="the JIT needs a C compiler")

# measured on the bundled sets at rtol 1e-6, atol 1e-8: loop error at most 1.1e-5 of the peak force, peak forces
# 2.4e-6, energy 3.5e-6 (twin tube; monotube and through-flow lower); at rtol 1e-5 the loop error is 5e-5 to
# 1.2e-4 and the energy error 3e-5 to 5e-5, so these bounds fail on a tenfold looser tolerance; they leave a
# factor of about 3.5 for other machines' rounding
LOOP_ERROR, PEAK_ERROR, ENERGY_ERROR = 4e-5, 1e-5, 2e-5


def _benchmark_sine(params):
    """The benchmark's sine: 60 % of the travel (at most 50 mm) at a peak velocity of 0.63 m/s."""
    travel = model_for(params).travel(params)
    amplitude = min(0.05, 0.6 * min(travel.compression, travel.rebound))
    return amplitude, 2 * np.pi * 0.05 * 2.0 / (2 * np.pi * amplitude)


@needs_compiler
def test_jit_integrator_calls_the_compiled_rates_and_jacobian_and_matches_interpreted():
    params = default_parameters()
    compiled_rig = DamperRig(params, SolverSettings(jit=True))
    interpreted_rig = DamperRig(params, SolverSettings(jit=False))
    integrator, _ = compiled_rig.symbolic.sine_states(3, 200, compiled_rig.settings)
    assert integrator.get_function("daeF").class_name() == "External"
    assert integrator.get_function("jacF").class_name() == "External"
    compiled, interpreted = compiled_rig.sine(0.05, 2.0), interpreted_rig.sine(0.05, 2.0)
    scale = np.max(np.abs(interpreted.force))
    assert np.max(np.abs(compiled.force - interpreted.force)) / scale < 1e-9  # same functions, same steps
    assert compiled.energy_per_cycle == pytest.approx(interpreted.energy_per_cycle, rel=1e-9)


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_default_settings_reproduce_a_tight_reference_loop(topology):
    params = default_parameters(topology)
    amplitude, frequency = _benchmark_sine(params)
    reference = DamperRig(params, SolverSettings(rtol=1e-10, atol=1e-12)).sine(amplitude, frequency)
    result = DamperRig(params, SolverSettings()).sine(amplitude, frequency)
    scale = np.max(np.abs(reference.force))
    assert np.max(np.abs(result.force - reference.force)) / scale < LOOP_ERROR
    assert result.peak_compression_force == pytest.approx(reference.peak_compression_force, rel=PEAK_ERROR)
    assert result.peak_rebound_force == pytest.approx(reference.peak_rebound_force, rel=PEAK_ERROR)
    assert result.energy_per_cycle == pytest.approx(reference.energy_per_cycle, rel=ENERGY_ERROR)


@needs_compiler
def test_compiled_sensitivities_equal_the_interpreted_ones():
    """The fit's loop forces and their Jacobian from the compiled sensitivity system equal the interpreted ones."""
    params = default_parameters()
    free = ("gas.charge_pressure", "rebound_valve.bleed_area")
    transforms = tuple(f.transform() for f in resolve_free(params, free, ()))
    phases = tuple(np.linspace(0.0, 1.0, 64, endpoint=False))
    base = np.array(list(flatten(params).values()))
    theta = np.zeros(len(transforms))
    results = []
    for jit in (True, False):
        settings = SolverSettings(rtol=1e-7, atol=1e-9, jit=jit)
        model = LoopSensitivity(structure_of(params), transforms, phases, 1, settings)
        force, jacobian = model.evaluate(theta, base, 0.05, 2.0)
        results.append((np.asarray(force).ravel(), np.asarray(jacobian)))
    (force_c, jac_c), (force_i, jac_i) = results
    assert np.max(np.abs(force_c - force_i)) < 1e-9 * np.max(np.abs(force_i))
    assert np.max(np.abs(jac_c - jac_i)) < 1e-9 * np.max(np.abs(jac_i))
    assert np.all(np.abs(jac_i).max(axis=0) > 0)  # each free parameter moves the loop


@needs_compiler
def test_derivatives_of_a_compiled_integrator_equal_the_interpreted_ones():
    """Forward and adjoint sensitivities through the JIT sine integrator (built from the symbolic DAE, the
    compiled functions having no derivatives) equal those of the interpreted integrator."""
    import casadi as ca

    rig = DamperRig(default_parameters(), SolverSettings(jit=False))
    n, cd = len(rig.names), rig.names.index("cd")
    direction = np.zeros(n + 2)
    direction[cd] = 1.0
    slopes = []
    for jit in (True, False):
        settings = SolverSettings(rtol=1e-8, atol=1e-10, jit=jit)
        sine = rig.symbolic.sine_integrator(1, 50, settings)
        s, p = ca.MX.sym("s"), ca.MX.sym("p", n + 2)
        energy = ca.Function("energy", [p], [sine(x0=rig.symbolic.initial(p[:n]), p=p)["qf"][-1]])
        forward = ca.Function("forward", [s, p], [ca.jacobian(energy(p + s * ca.DM(direction)), s)], {"ad_weight": 0})
        adjoint = ca.Function("adjoint", [p], [ca.gradient(energy(p), p)], {"ad_weight": 1})
        values = np.concatenate([rig.values, [0.025, 2.0]])
        slopes.append((float(forward(0.0, values)), float(adjoint(values)[cd])))
    (forward_c, adjoint_c), (forward_i, adjoint_i) = slopes
    assert forward_i < 0 and forward_c == pytest.approx(forward_i, rel=1e-8)  # more cd dissipates less
    assert adjoint_c == pytest.approx(adjoint_i, rel=1e-8) and adjoint_i == pytest.approx(forward_i, rel=1e-4)
