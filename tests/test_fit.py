"""Parameter identification: recovery of known parameters from seeded synthetic rig data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shockid.dampers.registry import default_parameters
from shockid.core.errors import InputError, ParameterError
from shockid.fitting.loop_model import loop_forces
from shockid.fitting.problem import FitProblem, fit
from shockid.fitting.loops import prepare_sine_loop
from shockid.fitting.model_file import IdentifiedModel, load_model
from shockid.core.params import with_values
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

FREE = ("gas.charge_pressure", "friction.coulomb_force", "rebound_valve.bleed_area", "rebound_valve.stack",
        "compression_valve.bleed_area")
TIGHT = SolverSettings(rtol=1e-9, atol=1e-11)


def _truth():
    truth = with_values(default_parameters(), {"gas.charge_pressure": 0.45e6, "friction.coulomb_force": 40.0,
                                           "rebound_valve.bleed_area": 3e-7, "compression_valve.bleed_area": 1.5e-7})
    return with_values(truth, {"rebound_valve.stack": tuple(1.1 * t for t in truth.rebound_valve.stack)})


def _true_values(parameters) -> dict[str, float]:
    """The free quantities of a parameter set (the stack as its first shim's thickness)."""
    return {"gas.charge_pressure": parameters.gas.charge_pressure,
            "friction.coulomb_force": parameters.friction.coulomb_force,
            "rebound_valve.bleed_area": parameters.rebound_valve.bleed_area,
            "rebound_valve.stack": parameters.rebound_valve.stack[0],
            "compression_valve.bleed_area": parameters.compression_valve.bleed_area}


def _relative_stderr(result, name: str) -> float:
    e = result.estimates[name]
    return e.stderr / abs(e.value)


def _loops(parameters, tests=((0.05, 1.0), (0.05, 3.0), (0.025, 2.0), (0.05, 5.0)), noise=0.0, seed=0):
    """Rig-like records: 3 cycles from rest, 300 samples per cycle, optional relative force noise."""
    rig = DamperRig(parameters, TIGHT)
    rng = np.random.default_rng(seed)
    loops = []
    for amplitude, frequency in tests:
        r = rig.sine(amplitude, frequency, cycles=3, points_per_cycle=300, discard_cycles=0)
        force = r.force + noise * np.max(np.abs(r.force)) * rng.standard_normal(r.force.size)
        loops.append(prepare_sine_loop(r.time, r.displacement, force, name=f"{amplitude * 1e3:g}mm_{frequency:g}Hz"))
    return loops


def _start(truth, factor=1.3, names=FREE):
    """The truth with the ``names`` parameters ``factor`` off (a tuple: every entry)."""
    values = {k: v * factor for k, v in _true_values(truth).items() if k in names and k != "rebound_valve.stack"}
    if "rebound_valve.stack" in names:
        values["rebound_valve.stack"] = tuple(factor * t for t in truth.rebound_valve.stack)
    return with_values(truth, values)


@pytest.fixture(scope="module")
def exact_fit():
    truth = _truth()
    loops = _loops(truth)
    problem = FitProblem(loops, initial=_start(truth), free=FREE, settings=SolverSettings(rtol=1e-9, atol=1e-11))
    return truth, loops, fit(problem)


def test_noise_free_data_recovers_the_truth_from_a_start_30_percent_off(exact_fit):
    truth, _, result = exact_fit
    assert result.converged, result.message
    for name, value in _true_values(truth).items():
        assert _true_values(result.parameters)[name] == pytest.approx(value, rel=1e-4), name
    assert max(t.nrmse for t in result.tests) < 1e-5
    assert not result.warnings


def test_saved_model_reproduces_its_fit(exact_fit, tmp_path):
    _, loops, result = exact_fit
    path = IdentifiedModel.from_fit(result).save(tmp_path / "model.json")
    model = load_model(path)
    assert model.parameters == result.parameters
    for force, test in zip(loop_forces(model.parameters, loops, model.settings), result.tests):
        np.testing.assert_allclose(force, test.model_force, rtol=1e-9, atol=1e-9)
    document = json.loads(path.read_text())
    assert document["schema_version"] == 1
    assert document["parameters"]["gas.charge_pressure"]["unit"] == "Pa"
    assert "stderr" in document["parameters"]["gas.charge_pressure"]


def test_with_one_percent_noise_the_truth_lies_within_three_standard_errors():
    truth = _truth()
    loops = _loops(truth, noise=0.01, seed=7)
    result = fit(FitProblem(loops, initial=_start(truth), free=FREE))
    assert result.converged, result.message
    fitted = _true_values(result.parameters)
    for name, value in _true_values(truth).items():
        stderr = _relative_stderr(result, name) * abs(fitted[name])
        assert abs(fitted[name] - value) < 3 * stderr, (name, fitted[name], value, stderr)
        assert stderr < 0.1 * abs(value), name  # identifiable: well below 10 %
    assert np.mean([t.nrmse for t in result.tests]) == pytest.approx(0.01, rel=0.15)  # the noise level


def test_discharge_coefficient_with_the_bleed_areas_is_flagged_as_not_identifiable():
    """At low speed the discs stay shut: the flow depends on cd x (every bleed area) only."""
    truth = _truth()
    loops = _loops(truth, tests=((0.005, 1.0), (0.005, 2.0)))
    free = ("cd", "rebound_valve.bleed_area", "compression_valve.bleed_area", "bypass_valve.bleed_area")
    start = with_values(truth, {"cd": 0.75, "rebound_valve.bleed_area": 2.7e-7})
    result = fit(FitProblem(loops, initial=start, free=free))
    assert any("cd and rebound_valve.bleed_area are correlated" in w for w in result.warnings), result.warnings


def test_the_ipopt_gauss_newton_path_reaches_the_same_optimum(exact_fit):
    truth, loops, _ = exact_fit
    result = fit(FitProblem(loops[:1], initial=_start(truth, 1.1, FREE[:2]), free=FREE[:2]), method="ipopt")
    assert result.converged, result.message
    for name in FREE[:2]:
        assert result.estimates[name].value == pytest.approx(_true_values(truth)[name], rel=1e-3)


def test_an_integrator_failure_is_a_penalty_not_a_crash(monkeypatch):
    truth = _truth()
    loops = _loops(truth, tests=((0.05, 2.0),))
    problem = FitProblem(loops, initial=_start(truth, 1.05, ("rebound_valve.bleed_area",)),
                         free=("rebound_valve.bleed_area",))
    original = problem.model_forces
    calls = []

    def sometimes_failing(theta, models=None):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("CVODES: too much work")
        return original(theta, models)

    monkeypatch.setattr(problem, "model_forces", sometimes_failing)
    result = fit(problem)
    assert result.failed_evaluations == 1
    assert any("failed at 1 trial point" in w for w in result.warnings)
    assert result.estimates["rebound_valve.bleed_area"].value == pytest.approx(3e-7, rel=1e-3)


def test_per_test_gas_charge_is_fitted_for_each_test():
    truth = _truth()
    warm = with_values(truth, {"gas.charge_pressure": 0.55e6})
    loops = _loops(truth, tests=((0.05, 2.0),)) + _loops(warm, tests=((0.05, 3.0),))
    free = ("gas.charge_pressure", "rebound_valve.bleed_area")
    problem = FitProblem(loops, initial=_start(truth, 1.1, free), free=free, per_test=("gas.charge_pressure",))
    result = fit(problem)
    names = list(result.estimates)
    assert names[:2] == [f"gas.charge_pressure@{loops[0].name}", f"gas.charge_pressure@{loops[1].name}"]
    assert result.estimates[names[0]].value == pytest.approx(0.45e6, rel=1e-3)
    assert result.estimates[names[1]].value == pytest.approx(0.55e6, rel=1e-3)


def test_bad_free_parameters_are_named():
    loops = _loops(_truth(), tests=((0.05, 2.0),))
    with pytest.raises(ParameterError, match="unknown free parameter 'rebound_valve.shim'"):
        FitProblem(loops, free=("rebound_valve.shim",))
    with pytest.raises(ParameterError, match="check_valve.bleed_area = 0"):
        FitProblem(loops, free=("check_valve.bleed_area",))


def test_prediction_band_is_the_linear_propagation_of_the_fit_covariance(exact_fit):
    """One free parameter: the band is |dF/dp| x stderr, checked against a finite difference."""
    truth, loops, _ = exact_fit
    noisy = _loops(truth, tests=((0.05, 2.0),), noise=0.01, seed=3)
    result = fit(FitProblem(noisy, initial=truth, free=("rebound_valve.bleed_area",)))
    model = IdentifiedModel.from_fit(result)
    phase, force, band = model.predicted_band(0.05, 2.0, points=50)
    stderr = result.estimates["rebound_valve.bleed_area"].stderr
    assert stderr > 0
    rig = DamperRig(with_values(model.parameters, {"rebound_valve.bleed_area":
                                                   model.parameters.rebound_valve.bleed_area + stderr}),
                    model.settings)
    shifted = rig.sine(0.05, 2.0, cycles=1, points_per_cycle=50).force[:50]
    np.testing.assert_allclose(force, model.simulate_sine(0.05, 2.0).force[::4][:50], rtol=1e-4, atol=0.5)
    np.testing.assert_allclose(band, np.abs(shifted - force), rtol=0.05, atol=0.05)


def test_a_parameter_cannot_be_both_fixed_and_free():
    loops = _loops(_truth(), tests=((0.05, 2.0),))
    with pytest.raises(ParameterError, match="gas.charge_pressure is both fixed and free"):
        FitProblem(loops, free=("gas.charge_pressure",), fixed={"gas.charge_pressure": 3e5})
    with pytest.raises(ParameterError, match="overlap"):
        FitProblem(loops, free=("rebound_valve.stack", "rebound_valve.stack[0]"))


def test_inputs_that_cannot_be_fitted_are_named():
    truth = _truth()
    loops = _loops(truth, tests=((0.05, 2.0),))
    with pytest.raises(InputError, match="no free parameters"):
        FitProblem(loops, free=())
    with pytest.raises(InputError, match="both named"):
        FitProblem(loops + loops, free=("cd",))
    r = DamperRig(truth).sine(0.05, 2.0, cycles=2, discard_cycles=0)
    with pytest.raises(InputError, match="force is zero"):
        prepare_sine_loop(r.time, r.displacement, 0 * r.force, name="dead load cell")
    with pytest.raises(InputError, match="travel"):
        FitProblem(_loops(truth, tests=((0.05, 2.0),)), initial=with_values(truth, {"geometry.compression_volume": 2e-5}),
                   free=("cd",))


def test_a_damaged_model_file_is_an_error_naming_it(exact_fit, tmp_path):
    path = IdentifiedModel.from_fit(exact_fit[2]).save(tmp_path / "model.json")
    document = json.loads(path.read_text())
    del document["parameter_tree"]
    path.write_text(json.dumps(document))
    with pytest.raises(InputError, match="model.json: damaged model file"):
        load_model(path)
    bare = IdentifiedModel(default_parameters()).save(tmp_path / "bare.json")
    assert load_model(bare).parameters == default_parameters()


def test_stack_factor_stderr_is_written_per_shim_in_metres(exact_fit, tmp_path):
    result = exact_fit[2]
    document = json.loads(IdentifiedModel.from_fit(result).to_json())
    entry = document["parameters"]["rebound_valve.stack"]
    factor = result.estimates["rebound_valve.stack"]
    assert entry["stderr"] == pytest.approx([factor.stderr / factor.value * t for t in entry["value"]])
