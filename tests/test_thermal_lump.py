"""The lumped thermal model fitted to a run's temperature rise (issue 9, ``shockid thermal``).

Synthetic heat-up runs come from the damper's own thermal state: a 25 mm stage heats it, a 10 mm
stage (less power) follows, written as a rig file with a time offset, an absolute stroke, a
load-cell offset, noise and a temperature channel in degC quantised to 0.1 C.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from shockid.cli.main import main
from shockid.core.errors import InputError
from shockid.core.params import with_values
from shockid.dampers.components import ThermalMass
from shockid.dampers.files import load_parameters, parameters_to_toml
from shockid.dampers.registry import default_parameters
from shockid.fitting.model_file import IdentifiedModel, load_model
from shockid.fitting.thermal_lump import fit_thermal_lump, heat_run
from shockid.physics.thermal import HeatRun, UndeterminedLump, fit_lump, lump_temperature
from shockid.rigdata.reader import read_rig_file
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

CELSIUS = 273.15
TRUTH = ThermalMass(heat_capacity=150.0, conductance=3.0, ambient=CELSIUS + 20.0)
TIGHT = SolverSettings(rtol=1e-8, atol=1e-10)
POINTS = 200


@pytest.fixture(scope="module")
def heat_up():
    """A two-stage run (time, displacement, force, temperature, exact work): 60 cycles of 25 mm at
    2 Hz from 24 C, then 60 cycles of 10 mm from where the first stage ended."""
    base = replace(with_values(default_parameters(), {"thermal.temperature": CELSIUS + 24.0}), thermal_mass=TRUTH)
    first = DamperRig(base, TIGHT).sine(0.025, 2.0, cycles=60, points_per_cycle=POINTS)
    second_start = with_values(base, {"thermal.temperature": float(first.outputs["temperature"][-1])})
    second = DamperRig(second_start, TIGHT).sine(0.010, 2.0, cycles=60, points_per_cycle=POINTS, discard_cycles=0)
    join = lambda a, b: np.concatenate([a, b[1:]])  # noqa: E731 - the second stage starts where the first ends
    return {"time": join(first.time, second.time + first.time[-1]),
            "displacement": join(first.displacement, second.displacement),
            "force": join(first.force, second.force),
            "temperature": join(first.outputs["temperature"], second.outputs["temperature"]),
            "work": join(first.work, second.work - second.work[0] + first.work[-1])}


def write_rig_csv(path, run, seed=None, force_noise=0.0, stroke_noise=0.0, temperature_noise=0.0, step=None,
                  temperature=True):
    """A rig export: seconds from 1000 s, stroke in mm about 30 mm, force in N with a 40 N load-cell
    offset, temperature in degC (noise, then quantised to ``step`` C)."""
    rng = np.random.default_rng(seed)
    n = run["time"].size
    x = 30.0 + 1e3 * (run["displacement"] + rng.normal(0.0, stroke_noise, n))
    force = 40.0 + run["force"] + rng.normal(0.0, force_noise, n)
    celsius = run["temperature"] - CELSIUS + rng.normal(0.0, temperature_noise, n)
    if step:
        celsius = np.round(celsius / step) * step
    columns = [1000.0 + run["time"], x, force] + ([celsius] if temperature else [])
    header = "Time [s],Position [mm],Force [N]" + (",Temperature [C]" if temperature else "")
    np.savetxt(path, np.column_stack(columns), delimiter=",", fmt="%.10g", comments="",
               header="# heat-up run, sign: compression-positive\n" + header)
    return path


def test_the_closed_form_lump_follows_the_simulated_thermal_state(heat_up):
    """Two implementations: the exact step integration with the solver's work against CVODES."""
    model = lump_temperature(heat_up["time"], heat_up["work"], TRUTH.heat_capacity, TRUTH.conductance,
                             TRUTH.ambient, heat_up["temperature"][0])
    assert np.max(np.abs(model - heat_up["temperature"])) < 2e-3  # K, of a 25 K rise


def test_noise_free_run_returns_the_lump(heat_up, tmp_path):
    measurement = read_rig_file(write_rig_csv(tmp_path / "clean.csv", heat_up))
    free = fit_thermal_lump([measurement]).estimate
    assert free.heat_capacity == pytest.approx(TRUTH.heat_capacity, rel=1e-3)
    assert free.conductance == pytest.approx(TRUTH.conductance, rel=1e-3)
    assert free.ambient == pytest.approx(TRUTH.ambient, rel=1e-3)
    assert abs(free.ambient - TRUTH.ambient) < 0.05
    assert free.initial_temperatures[0] == pytest.approx(heat_up["temperature"][0], abs=0.05)
    given = fit_thermal_lump([measurement], ambient=TRUTH.ambient).estimate
    assert given.heat_capacity == pytest.approx(TRUTH.heat_capacity, rel=1e-3)
    assert given.conductance == pytest.approx(TRUTH.conductance, rel=1e-3)
    assert given.ambient_given and given.stderr[2] == 0.0


def test_the_energy_balance_closes_with_the_estimates(heat_up, tmp_path):
    """Heat stored C (T - T0) plus heat lost G integral (T - T_amb) dt equals the work F v dt, on the data."""
    run = heat_run(read_rig_file(write_rig_csv(tmp_path / "clean.csv", heat_up)))
    e = fit_lump([run])
    stored = e.heat_capacity * (run.temperature[-1] - e.initial_temperatures[0])
    lost = e.conductance * np.trapezoid(run.temperature - e.ambient, run.time)
    work = run.work[-1] - run.work[0]
    assert stored > 0.2 * work and lost > 0.2 * work  # both terms matter
    assert stored + lost == pytest.approx(work, rel=1e-3)


def test_noisy_quantised_run_holds_the_truth_within_three_standard_errors(heat_up, tmp_path):
    path = write_rig_csv(tmp_path / "noisy.csv", heat_up, seed=11, force_noise=3.0, stroke_noise=2e-6,
                         temperature_noise=0.1, step=0.1)
    measurement = read_rig_file(path)
    assert measurement.velocity_source == "derived"
    for ambient in (None, TRUTH.ambient):
        e = fit_thermal_lump([measurement], ambient).estimate
        for value, stderr, truth in zip((e.heat_capacity, e.conductance, e.ambient), e.stderr,
                                        (TRUTH.heat_capacity, TRUTH.conductance, TRUTH.ambient)):
            assert abs(value - truth) <= 3 * stderr + 1e-12 * truth
        assert 0 < e.stderr[0] < 0.01 * TRUTH.heat_capacity
        assert e.rms_temperature < 0.2  # K: the channel's noise and quantisation, no model error


def test_one_constant_power_run_does_not_fix_the_ambient_but_two_speeds_do(heat_up):
    """At constant power only C/G and T_amb + P/G show; the second stage's lower power separates them."""
    first = slice(0, 61 * POINTS + 1)
    noisy = heat_up["temperature"] + np.random.default_rng(3).normal(0.0, 0.1, heat_up["time"].size)
    stage = HeatRun(heat_up["time"][first], noisy[first], heat_up["work"][first], "first stage", POINTS)
    whole = HeatRun(heat_up["time"], noisy, heat_up["work"], "two stages", POINTS)
    try:
        alone = fit_lump([stage])
        assert alone.stderr[2] > 30 * fit_lump([whole]).stderr[2]
    except UndeterminedLump as err:
        assert "first stage" in str(err)
    assert fit_lump([stage], TRUTH.ambient).heat_capacity == pytest.approx(TRUTH.heat_capacity, rel=0.02)


def test_cli_prints_the_estimates_and_writes_a_heated_damper(heat_up, tmp_path, capsys):
    rig = write_rig_csv(tmp_path / "run.csv", heat_up)
    params = tmp_path / "damper.toml"
    params.write_text(parameters_to_toml(default_parameters()))
    assert main(["thermal", str(rig), "--params", str(params), "--out", str(tmp_path / "p"), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)["estimate"]
    assert printed["heat_capacity_J_K"] == pytest.approx(TRUTH.heat_capacity, rel=1e-3)
    assert printed["time_constant_s"] == pytest.approx(TRUTH.heat_capacity / TRUTH.conductance, rel=2e-3)
    heated = load_parameters(tmp_path / "p" / "thermal_params.toml").thermal_mass
    assert heated.heat_capacity == pytest.approx(printed["heat_capacity_J_K"], rel=1e-5)
    assert heated.ambient == pytest.approx(printed["ambient_K"], rel=1e-5)
    assert json.loads((tmp_path / "p" / "thermal.json").read_text())["estimate"] == printed
    assert (tmp_path / "p" / "thermal.png").stat().st_size > 10_000

    model = tmp_path / "model.json"
    IdentifiedModel(parameters=default_parameters()).save(model)
    assert main(["thermal", str(rig), "--model", str(model), "--ambient", "20C", "--out", str(tmp_path / "m")]) == 0
    text = capsys.readouterr().out
    assert "C = 150" in text and "T_amb = 20.00 C (given)" in text and "C/G = 50" in text
    loaded = load_model(tmp_path / "m" / "thermal_model.json")
    assert loaded.parameters.thermal_mass.conductance == pytest.approx(TRUTH.conductance, rel=1e-3)
    assert loaded.rig().structure != IdentifiedModel(parameters=default_parameters()).rig().structure


def test_several_files_are_fitted_each_and_jointly(heat_up, tmp_path, capsys):
    """The two stages as two files: alone the slow one needs the ambient; jointly they share the lump."""
    split = 61 * POINTS
    first = {k: v[:split + 1] for k, v in heat_up.items()}
    second = {k: v[split:] for k, v in heat_up.items()}
    paths = [write_rig_csv(tmp_path / "a.csv", first), write_rig_csv(tmp_path / "b.csv", second)]
    assert main(["thermal", *map(str, paths), "--json"]) == 0
    joint = json.loads(capsys.readouterr().out)["joint"]
    assert joint["heat_capacity_J_K"] == pytest.approx(TRUTH.heat_capacity, rel=1e-3)
    assert joint["ambient_K"] == pytest.approx(TRUTH.ambient, abs=0.05)
    assert joint["files"] == [str(p) for p in paths]


@pytest.mark.parametrize("case", ["no temperature", "no rise", "missing"])
def test_bad_input_is_one_clear_error_and_writes_nothing(heat_up, tmp_path, capsys, case):
    path = tmp_path / "bad.csv"
    if case == "no temperature":
        write_rig_csv(path, heat_up, temperature=False)
    elif case == "no rise":
        write_rig_csv(path, {**heat_up, "temperature": np.full(heat_up["time"].size, CELSIUS + 25.0)})
    out = tmp_path / "out"
    assert main(["thermal", str(path), "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert len(message.splitlines()) == 1 and str(path) in message
    assert {"no temperature": "temperature channel", "no rise": "at least 1 K", "missing": "cannot read"}[case] in message
    assert not out.exists()


def test_a_reversed_polarity_run_is_refused():
    time = np.linspace(0.0, 10.0, 2001)
    run = HeatRun(time, CELSIUS + 20 + time, -time, "reversed.csv", 20)
    with pytest.raises(InputError, match="reversed.csv.*net work"):
        fit_lump([run])
