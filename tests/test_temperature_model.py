"""Temperature and real shim stacks wired into every topology (issue 9).

Gas charge against absolute temperature in the full model, the lumped thermal model's energy
balance, a heat-up run whose fade a fit at known temperature predicts (and an isothermal model
does not), the topology invariants with temperature on, the measured temperature channel, the
large-deflection and tapered shim options, and the CLI's ``--temperature``.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from shockid.cli.main import main
from shockid.core.errors import InputError, ParameterError
from shockid.core.params import with_values
from shockid.core.units import parse_quantity
from shockid.dampers.base import ParameterView
from shockid.dampers.components import P_ATM, ThermalMass
from shockid.dampers.parts import disc_deflection, disc_lift
from shockid.dampers.registry import TOPOLOGIES, default_parameters
from shockid.fitting.loops import prepare_sine_loop
from shockid.fitting.problem import FitProblem, fit
from shockid.physics.disc import edge_deflection, stack_rigidity
from shockid.physics.thermal import identify_lump
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

TIGHT = SolverSettings(rtol=1e-9, atol=1e-11)
NAMES = list(TOPOLOGIES)
CELSIUS = 273.15
WARM = CELSIUS + 80.0


def rod_area(parameters) -> float:
    return math.pi / 4 * parameters.geometry.rod ** 2


def sine_of(parameters, settings=TIGHT, cycles=2, points=200):
    amplitude, peak_velocity = 0.02, 0.5
    return DamperRig(parameters, settings).sine(amplitude, peak_velocity / (2 * math.pi * amplitude),
                                                cycles=cycles, points_per_cycle=points)


def test_units_read_celsius_kelvin_and_centistokes():
    assert parse_quantity("60C", "temperature") == pytest.approx(333.15)
    assert parse_quantity("333.15 K", "temperature") == 333.15
    assert parse_quantity("15 mm^2/s", "kinematic_viscosity") == pytest.approx(15e-6)
    with pytest.raises(InputError, match="60C"):
        parse_quantity("hot", "temperature", "--temperature")


@pytest.mark.parametrize("name", NAMES)
def test_gas_pressure_is_proportional_to_absolute_temperature_at_fixed_volume(name):
    """Without oil expansion the gas volume at rest stays put: the absolute gas pressure, read from the
    static force ``(p - p_atm) A_rod``, scales with T. With expansion the oil squeezes the gas further."""
    base = with_values(default_parameters(name), {"oil.thermal_expansion": 0.0})
    area = rod_area(base)

    def absolute_gas_pressure(parameters, temperature):
        return DamperRig(with_values(parameters, {"thermal.temperature": temperature})).static_force() / area + P_ATM

    cold, warm = absolute_gas_pressure(base, CELSIUS + 20.0), absolute_gas_pressure(base, WARM)
    assert warm / cold == pytest.approx(WARM / (CELSIUS + 20.0), rel=1e-12)
    assert cold == pytest.approx(base.gas.charge_pressure + P_ATM, rel=1e-12)  # reference = 20 C
    expanding = default_parameters(name)
    assert absolute_gas_pressure(expanding, WARM) > 1.01 * warm


@pytest.mark.parametrize("name", NAMES)
def test_invariants_hold_at_temperature(name):
    """At 80 C: the oil mass is conserved and the loop is periodic, as at the reference temperature."""
    parameters = with_values(default_parameters(name), {"thermal.temperature": WARM})
    rig = DamperRig(parameters, TIGHT)
    result = sine_of(parameters)
    mass = rig.oil_mass(result)
    assert np.max(np.abs(mass - mass[0])) < 1e-7 * mass[0]
    n = 200
    force = result.force
    assert np.max(np.abs(force[n:2 * n] - force[:n])) < 1e-5 * np.max(np.abs(force))
    assert result.loop_area() == pytest.approx(result.energy_per_cycle, rel=3e-4)
    assert np.all(result.outputs["temperature"] == WARM)


@pytest.mark.parametrize("name", NAMES)
def test_warm_oil_fades_the_low_speed_force(name):
    """Thinner oil passes more flow through the bleeds: the rebound force at 0.1 m/s falls at 80 C."""
    base = default_parameters(name)
    cold = DamperRig(base).velocity_sweep([0.1]).rebound_force[0]
    warm = DamperRig(with_values(base, {"thermal.temperature": WARM})).velocity_sweep([0.1]).rebound_force[0]
    assert warm < 0.95 * cold


def test_the_seed_turbulent_law_is_the_zero_laminar_limit():
    """``thermal.laminar_flow = 0`` is the seed's law exactly: temperature then moves only the gas."""
    base = with_values(default_parameters(), {"thermal.laminar_flow": 0.0, "oil.thermal_expansion": 0.0,
                                              "oil.bulk_modulus_decay": 0.0})
    cold = DamperRig(base).sine(0.025, 2.0, cycles=1)
    warm = DamperRig(with_values(base, {"thermal.temperature": WARM})).sine(0.025, 2.0, cycles=1)
    gas_shift = (WARM / (CELSIUS + 20.0) - 1) * (base.gas.charge_pressure + P_ATM) * rod_area(base)
    # warmer oil is thinner only in density here: the loops differ by the gas force and a little density
    assert np.mean(warm.force - cold.force) == pytest.approx(gas_shift, rel=0.05)


@pytest.mark.parametrize("conductance", [0.0, 2.0])
def test_thermal_model_stores_and_loses_the_work_of_the_loop(conductance):
    """``C (T - T0) + integral G (T - T_amb) dt = integral F v dt`` along the run."""
    thermal = ThermalMass(heat_capacity=100.0, conductance=conductance, ambient=CELSIUS + 20.0)
    parameters = replace(default_parameters(), thermal_mass=thermal)
    result = DamperRig(parameters, TIGHT).sine(0.025, 2.0, cycles=4, points_per_cycle=400)
    temperature, work = result.outputs["temperature"], result.work - result.work[0]
    lost = np.concatenate([[0.0], np.cumsum(np.diff(result.time) * 0.5 * conductance
                                            * (temperature[1:] + temperature[:-1] - 2 * thermal.ambient))])
    stored = thermal.heat_capacity * (temperature - temperature[0])
    assert stored[-1] > 1.0 * thermal.heat_capacity  # it heats by kelvins
    assert np.max(np.abs(stored + lost - work)) < 1e-6 * work[-1] + 1e-4


def test_the_lumps_parameters_are_identified_from_a_runs_temperature_rise():
    """C and G back from the simulated temperature and work of a run with the lumped model."""
    thermal = ThermalMass(heat_capacity=150.0, conductance=3.0, ambient=CELSIUS + 20.0)
    parameters = replace(with_values(default_parameters(), {"thermal.temperature": CELSIUS + 30.0}),
                         thermal_mass=thermal)
    result = DamperRig(parameters).sine(0.025, 2.0, cycles=20, points_per_cycle=100)
    capacity, conductance = identify_lump(result.time, result.outputs["temperature"], result.work, thermal.ambient)
    assert capacity == pytest.approx(thermal.heat_capacity, rel=1e-3)
    assert conductance == pytest.approx(thermal.conductance, rel=1e-2)


@pytest.mark.parametrize("name", NAMES)
def test_thermal_state_conserves_oil_as_it_expands(name):
    parameters = replace(default_parameters(name), thermal_mass=ThermalMass(heat_capacity=30.0))
    rig = DamperRig(parameters, TIGHT)
    result = sine_of(parameters, cycles=3)
    assert result.outputs["temperature"][-1] > result.outputs["temperature"][0] + 2.0
    mass = rig.oil_mass(result)
    assert np.max(np.abs(mass - mass[0])) < 1e-7 * mass[0]
    assert rig.symbolic.model.state_names[-1] == "temperature"


@pytest.mark.parametrize("name", NAMES)
def test_temperature_channel_replays_sample_by_sample(name):
    """A constant channel equals the constant parameter; a ramp conserves the oil and lowers the
    rebound force against the same stroke at constant temperature."""
    parameters = default_parameters(name)
    rig = DamperRig(parameters)
    time = np.linspace(0.0, 1.0, 201)
    stroke = 0.02 * np.sin(2 * np.pi * 2.0 * time)
    constant = rig.displacement_series(time, stroke)
    channel = rig.displacement_series(time, stroke, np.full(time.size, parameters.thermal.temperature))
    assert np.max(np.abs(channel.force - constant.force)) == 0.0
    ramp = CELSIUS + 25.0 + 55.0 * time
    warming = rig.displacement_series(time, stroke, ramp)
    assert warming.outputs["temperature"] == pytest.approx(ramp, rel=1e-12)
    mass = rig.oil_mass(warming)
    assert np.max(np.abs(mass - mass[0])) < 1e-6 * mass[0]
    second = time >= 0.5
    assert np.min(warming.force[second]) > np.min(constant.force[second])  # less rebound force when warm


def test_temperature_channel_and_thermal_state_exclude_each_other():
    parameters = replace(default_parameters(), thermal_mass=ThermalMass())
    time = np.linspace(0.0, 0.1, 11)
    with pytest.raises(InputError, match="thermal_mass"):
        DamperRig(parameters).displacement_series(time, 0.01 * time, np.full(time.size, 300.0))


def _cycle(result, k: int, points: int):
    return slice(k * points, (k + 1) * points)


@pytest.mark.slow
def test_a_fit_at_known_temperature_predicts_the_fade_of_a_heat_up_run():
    """100 cycles heat the twin-tube from 25 to about 80 C (lumped model). A fit of two early cycles
    at their temperature, run at the temperature of the last cycle, predicts it; the same fit held
    at the early temperature (an isothermal model) does not."""
    points, amplitude, frequency = 100, 0.025, 2.0
    truth = with_values(default_parameters(), {"thermal.temperature": CELSIUS + 25.0})
    heated = replace(truth, thermal_mass=ThermalMass(heat_capacity=110.0, conductance=0.5, ambient=CELSIUS + 25.0))
    run = DamperRig(heated).sine(amplitude, frequency, cycles=100, points_per_cycle=points)
    temperature = run.outputs["temperature"]
    assert temperature[0] < CELSIUS + 27.0 and CELSIUS + 75.0 < temperature[-1] < CELSIUS + 85.0

    early = slice(0, 3 * points + 1)  # the first cycle is the fit's start-up, two are fitted
    loop = prepare_sine_loop(run.time[early], run.displacement[early], run.force[early], name="early",
                             reduce_above=None)
    start = with_values(truth, {"rebound_valve.bleed_area": 1.5 * truth.rebound_valve.bleed_area,
                                "compression_valve.bleed_area": 0.7 * truth.compression_valve.bleed_area})
    early_temperature = float(np.mean(temperature[_cycle(run, 1, points)]) + np.mean(temperature[_cycle(run, 2, points)])) / 2
    problem = FitProblem([loop], initial=start, free=("rebound_valve.bleed_area", "compression_valve.bleed_area"),
                         fixed={"thermal.temperature": early_temperature})
    identified = fit(problem).parameters
    assert identified.rebound_valve.bleed_area == pytest.approx(truth.rebound_valve.bleed_area, rel=0.05)

    last = run.force[_cycle(run, 99, points)]
    last_temperature = float(np.mean(temperature[_cycle(run, 99, points)]))

    def prediction_error(at_temperature):
        model = with_values(identified, {"thermal.temperature": at_temperature})
        predicted = DamperRig(model).sine(amplitude, frequency, cycles=1, points_per_cycle=points).force[:points]
        return np.sqrt(np.mean((predicted - last) ** 2)) / (np.max(last) - np.min(last))

    with_temperature, isothermal = prediction_error(last_temperature), prediction_error(early_temperature)
    assert with_temperature < 0.01
    assert isothermal > 4 * with_temperature


def _view(parameters):
    rig = DamperRig(parameters)
    return ParameterView(rig.names, rig.values)


def test_equal_explicit_diameters_are_the_uniform_stack():
    base = default_parameters()
    valve = base.rebound_valve
    explicit = replace(base, rebound_valve=replace(valve, stack_diameters=(2 * valve.outer_radius,) * len(valve.stack)))
    for dp in (1e4, 3e5, 2e6):
        today, stacked = disc_lift(_view(base), "rebound_valve", dp), disc_lift(_view(explicit), "rebound_valve", dp)
        assert stacked == pytest.approx(today, rel=1e-9)
    loops = [DamperRig(p, TIGHT).sine(0.025, 2.0, cycles=1).force for p in (base, explicit)]
    assert np.max(np.abs(loops[1] - loops[0])) < 1e-6 * np.max(np.abs(loops[0]))


def test_a_tapered_stack_is_softer_than_the_full_stack():
    base = default_parameters()
    valve = base.rebound_valve
    diameters = (21e-3, 21e-3, 19e-3, 17e-3, 15e-3, 13e-3)
    tapered = replace(base, rebound_valve=replace(valve, stack_diameters=diameters))
    today, pyramid = disc_lift(_view(base), "rebound_valve", 1e6), disc_lift(_view(tapered), "rebound_valve", 1e6)
    assert pyramid > 1.2 * today
    assert sine_of(tapered).peak_rebound_force < sine_of(base).peak_rebound_force


def test_stack_diameters_are_checked():
    valve = default_parameters().rebound_valve
    with pytest.raises(ParameterError, match="stack_diameters holds 2 diameters"):
        replace(default_parameters(), rebound_valve=replace(valve, stack_diameters=(21e-3, 20e-3)))
    with pytest.raises(ParameterError, match=r"stack_diameters\[2\] = 20 mm is larger .*write a crossover stack "
                                              r"with rebound_valve\.crossover_diameter"):
        replace(default_parameters(), rebound_valve=replace(valve, stack_diameters=(21e-3, 18e-3, 20e-3, 17e-3,
                                                                                    16e-3, 15e-3)))
    with pytest.raises(ParameterError, match="membrane"):
        replace(default_parameters(), rebound_valve=replace(valve, membrane=1.0, stack_diameters=(21e-3,) * 6))


def test_membrane_stiffening_reduces_lift_at_high_speed_only():
    """The bypass shim (0.1 mm) lifts several thicknesses at speed: membrane stiffening lowers its lift
    there, while at small deflection the large-deflection law is the linear plate."""
    base = default_parameters()
    stiff = with_values(base, {"bypass_valve.membrane": 1.0})
    small = 100.0  # Pa: w/t ~ 0.002, where the cubic term is 1e-7 of the linear one
    assert disc_deflection(_view(stiff), "bypass_valve", small) == pytest.approx(
        disc_deflection(_view(base), "bypass_valve", small), rel=1e-6)
    linear, membrane = sine_of(base), sine_of(stiff)
    assert np.max(membrane.outputs["bypass_lift"]) < 0.9 * np.max(linear.outputs["bypass_lift"])
    high = 4e5  # Pa: the linear plate bends the 0.1 mm shim by 12 thicknesses, the membrane law by 4
    assert disc_deflection(_view(stiff), "bypass_valve", high) < 0.7 * disc_deflection(_view(base), "bypass_valve", high)
    nu, e, g = base.shim_material.poisson_ratio, base.shim_material.youngs_modulus, base.bypass_valve
    w = edge_deflection(g.loading_factor * small, g.outer_radius, g.clamp_radius, stack_rigidity(e, nu, g.stack), nu)
    assert w < 0.003 * g.stack[0]


def test_long_bleed_passage_adds_hagen_poiseuille_and_fades_more():
    """A 5 mm long bleed passes less than the sharp hole of the same area when cold, and its flow
    (viscous) rises more as the oil warms."""
    base = default_parameters()
    long_bleed = replace(base, rebound_valve=replace(base.rebound_valve, bleed_length=(5e-3,)))

    def rebound_at(parameters, temperature):
        rig = DamperRig(with_values(parameters, {"thermal.temperature": temperature}))
        return rig.velocity_sweep([0.05]).rebound_force[0]

    sharp_cold, long_cold = rebound_at(base, CELSIUS + 20.0), rebound_at(long_bleed, CELSIUS + 20.0)
    assert long_cold > sharp_cold
    fade_sharp = 1 - rebound_at(base, WARM) / sharp_cold
    fade_long = 1 - rebound_at(long_bleed, WARM) / long_cold
    assert fade_long > fade_sharp


def test_simulate_cli_takes_a_temperature(capsys):
    assert main(["simulate", "damper", "--sine", "25mm", "2Hz", "--cycles", "1", "--temperature", "80C",
                 "--json"]) == 0
    warm = json.loads(capsys.readouterr().out)
    assert warm["temperature_K"] == pytest.approx(WARM)
    assert main(["simulate", "damper", "--sine", "25mm", "2Hz", "--cycles", "1", "--json"]) == 0
    cold = json.loads(capsys.readouterr().out)
    assert warm["static_force_N"] > cold["static_force_N"]
    assert warm["peak_rebound_force_N"] < cold["peak_rebound_force_N"]


@pytest.mark.slow
def test_tests_at_two_temperatures_share_the_temperature_independent_parameters():
    """Two sine tests, at 20 and 80 C (each test's temperature a known condition, as a test plan's
    ``set``), fitted together recover the shared bleeds."""
    truth = default_parameters()
    loops = []
    for name, temperature in (("cold", CELSIUS + 20.0), ("warm", WARM)):
        run = DamperRig(with_values(truth, {"thermal.temperature": temperature})).sine(0.025, 1.0, cycles=3)
        loops.append(prepare_sine_loop(run.time, run.displacement, run.force, name=name, reduce_above=None))
    start = with_values(truth, {"rebound_valve.bleed_area": 1.4 * truth.rebound_valve.bleed_area,
                                "compression_valve.bleed_area": 0.7 * truth.compression_valve.bleed_area})
    free = ("rebound_valve.bleed_area", "compression_valve.bleed_area")
    known = [{"thermal.temperature": CELSIUS + 20.0}, {"thermal.temperature": WARM}]
    result = fit(FitProblem(loops, initial=start, free=free, conditions=known))
    assert result.parameters.rebound_valve.bleed_area == pytest.approx(truth.rebound_valve.bleed_area, rel=1e-3)
    assert result.parameters.compression_valve.bleed_area == pytest.approx(truth.compression_valve.bleed_area,
                                                                           rel=1e-3)
    assert max(t.nrmse for t in result.tests) < 1e-3


@pytest.mark.slow
def test_fit_and_validate_take_a_temperature(tmp_path, capsys):
    warm = DamperRig(with_values(default_parameters(), {"thermal.temperature": CELSIUS + 60.0}))
    warm.sine(0.025, 2.0, cycles=3).to_csv(tmp_path / "warm.csv")
    out = tmp_path / "fit"
    assert main(["fit", str(tmp_path / "warm.csv"), "--temperature", "60C", "--free", "rebound_valve.bleed_area",
                 "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    model = json.loads((out / "model.json").read_text())
    assert "333.15" in json.dumps(model)
    errors = {}
    for temperature in ("60C", "20C"):
        assert main(["validate", str(out / "model.json"), str(tmp_path / "warm.csv"), "--temperature", temperature,
                     "--json"]) == 0
        errors[temperature] = json.loads(capsys.readouterr().out)["tests"][0]["nrmse"]
    assert errors["60C"] < 1e-3 < errors["20C"]
