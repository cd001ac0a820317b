"""The rig file's temperature channel as the fit's and the prediction's known condition (issue 9).

A heat-up run (the lumped thermal model takes the twin-tube from 25 C to about 70 C in 40 cycles)
is written as a dyno export with a quantised, noisy temperature channel; ``shockid fit`` cuts it
into runs of cycles of nearly constant temperature, fits the temperature-independent parameters
across them, and the identified model predicts the run at its measured temperatures, while the
same model held at one temperature does not.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from shockid.cli.main import main
from shockid.core.params import with_values
from shockid.dampers.components import ThermalMass
from shockid.dampers.files import parameters_to_toml
from shockid.dampers.registry import default_parameters
from shockid.rigdata.measurement import Measurement
from shockid.rigdata.temperature import TEMPERATURE, temperature_runs, with_measured_temperature
from shockid.simulation.rig import DamperRig

CELSIUS = 273.15
AMPLITUDE, FREQUENCY, CYCLES, POINTS = 0.025, 2.0, 40, 100
FREE = ("rebound_valve.bleed_area", "compression_valve.bleed_area")


@pytest.fixture(scope="module")
def heat_up():
    """``(truth, time [s], displacement [m], force [N], temperature [K])`` of the simulated run."""
    truth = with_values(default_parameters(), {"thermal.temperature": CELSIUS + 25.0})
    heated = replace(truth, thermal_mass=ThermalMass(heat_capacity=44.0, conductance=0.5, ambient=CELSIUS + 25.0))
    run = DamperRig(heated).sine(AMPLITUDE, FREQUENCY, cycles=CYCLES, points_per_cycle=POINTS)
    return truth, run.time, run.displacement, run.force, run.outputs["temperature"]


def dyno_export(path, time, displacement, force, temperature=None, seed=3):
    """Write the run as a dyno would: absolute position in mm, 2 N force noise quantised to 0.5 N,
    the oil temperature in degC with 0.05 C noise quantised to 0.1 C."""
    rng = np.random.default_rng(seed)
    position = 100.0 + 1e3 * displacement + rng.normal(0.0, 0.005, time.size)
    measured = np.round((force + rng.normal(0.0, 2.0, time.size)) / 0.5) * 0.5
    header = "Time (s),Position (mm),Force (N)"
    columns = [time, position, measured]
    if temperature is not None:
        header += ",Oil temp (C)"
        columns.append(np.round((temperature - CELSIUS + rng.normal(0.0, 0.05, time.size)) / 0.1) * 0.1)
    rows = "\n".join(",".join(f"{v:.6f}" for v in row) for row in zip(*columns))
    path.write_text("# Sign: compression-positive\n" + header + "\n" + rows + "\n")
    return path


def test_runs_cover_the_kept_cycles_each_within_the_span(heat_up):
    _, time, displacement, force, temperature = heat_up
    m = Measurement.from_arrays(time, displacement, force, temperature=temperature, source="heat-up")
    for span in (1.0, 4.0):
        runs = temperature_runs(m, span)
        covered = [k for first, last in runs for k in range(first, last + 1)]
        assert covered == list(m.cycles.kept)
        means = {k: np.mean(temperature[slice(*m.cycles.bounds[k])]) for k in m.cycles.kept}
        for first, last in runs:
            inside = [means[k] for k in range(first, last + 1)]
            assert max(inside) - min(inside) <= span
            if last + 1 in means:  # a run ends only where the next cycle would take it past the span
                assert max(inside + [means[last + 1]]) - min(inside + [means[last + 1]]) > span
        assert len(runs) < len(means) or span < 1.5  # cycles warm by about 1.3 K each
    steady = Measurement.from_arrays(time, displacement, force, temperature=np.full(time.size, CELSIUS + 40.0))
    assert temperature_runs(steady) == [(steady.cycles.kept[0], steady.cycles.kept[-1])]


def test_the_runs_share_the_files_weight_and_a_stated_temperature_wins(heat_up):
    _, time, displacement, force, temperature = heat_up
    m = Measurement.from_arrays(time, displacement, force, temperature=temperature, source="heat-up")
    tests = with_measured_temperature([m], [{}], [3.0], span=5.0)
    assert len(tests) > 5 and sum(t.weight for t in tests) == pytest.approx(3.0)
    levels = [t.conditions[TEMPERATURE] for t in tests]
    assert all(b > a for a, b in zip(levels, levels[1:]))  # the fade, run by run
    stated = with_measured_temperature([m], [{TEMPERATURE: CELSIUS + 30.0}], [1.0])
    assert len(stated) == 1 and stated[0].conditions == {TEMPERATURE: CELSIUS + 30.0}
    assert len(with_measured_temperature([m], [{}], [1.0], mode="off")) == 1


@pytest.mark.slow
def test_fit_uses_the_channel_and_predicts_the_fade(heat_up, tmp_path, capsys):
    truth, time, displacement, force, temperature = heat_up
    data = dyno_export(tmp_path / "heat_up.csv", time, displacement, force, temperature)
    start = with_values(truth, {FREE[0]: 1.4 * truth.rebound_valve.bleed_area,
                                FREE[1]: 0.7 * truth.compression_valve.bleed_area})
    (tmp_path / "start.toml").write_text(parameters_to_toml(start))
    out = tmp_path / "fit"
    assert main(["fit", str(data), "--init", str(tmp_path / "start.toml"), "--free", ",".join(FREE),
                 "--temperature-span", "5", "--out", str(out), "--json"]) in (0, 1)
    summary = json.loads(capsys.readouterr().out)
    levels = [t["conditions"][TEMPERATURE] for t in summary["tests"]]
    assert len(levels) >= 6 and levels[-1] - levels[0] > 30.0  # runs from warm-up to hot
    assert all("[cycles " in t["name"] for t in summary["tests"])
    for name, true in zip(FREE, (truth.rebound_valve.bleed_area, truth.compression_valve.bleed_area)):
        fitted = summary["parameters"][name]
        assert fitted["value"] == pytest.approx(true, rel=0.02), name
    assert max(t["nrmse"] for t in summary["tests"]) < 0.01

    model = str(out / "model.json")
    assert main(["validate", model, str(data), "--temperature-span", "5", "--json"]) == 0
    measured = json.loads(capsys.readouterr().out)["tests"]
    assert main(["validate", model, str(data), "--temperature", "model", "--json"]) == 0
    isothermal = json.loads(capsys.readouterr().out)["tests"]
    assert len(isothermal) == 1 and TEMPERATURE not in isothermal[0]["conditions"]
    worst = max(t["nrmse"] for t in measured)
    assert worst < 0.01 and isothermal[0]["nrmse"] > 3 * worst


def test_measured_temperature_needs_a_channel(heat_up, tmp_path, capsys):
    _, time, displacement, force, _ = heat_up
    data = dyno_export(tmp_path / "no_channel.csv", time, displacement, force)
    assert main(["fit", str(data), "--temperature", "measured", "--free", FREE[0],
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no_channel.csv" in err and "temperature" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()
    assert main(["fit", str(data), "--temperature-span", "0", "--free", FREE[0], "--out", str(tmp_path / "o")]) == 2
    assert "--temperature-span" in capsys.readouterr().err
