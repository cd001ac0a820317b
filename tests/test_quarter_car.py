"""The quarter car: linear cross-check with scipy.signal, static equilibrium, energy balance, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from shockid.cli.main import main
from shockid.vehicle.damper_laws import LinearDamper, NonlinearDamper
from shockid.core.errors import InputError, ParameterError
from shockid.core.params import load, to_toml, with_values
from shockid.vehicle.quarter_car import QuarterCar, linear_quarter_car
from shockid.vehicle.metrics import rms
from shockid.vehicle.road import Bump, Step, iso8608, sample_lines
from shockid.simulation.settings import SolverSettings
from shockid.vehicle.parameters import VehicleParameters, bundled_vehicle, load_vehicle

TIGHT = SolverSettings(rtol=1e-11, atol=1e-11, max_steps=100000)


def _state_space(v: VehicleParameters, c: float):
    """x = [x1, v1, x2, v2], u = [xo, xo'], y = x."""
    ms, mu, ks, kt, ct = v.sprung_mass, v.unsprung_mass, v.spring_stiffness, v.tyre_stiffness, v.tyre_damping
    a = np.array([[0, 1, 0, 0],
                  [-(ks + kt) / mu, -(c + ct) / mu, ks / mu, c / mu],
                  [0, 0, 0, 1],
                  [ks / ms, c / ms, -ks / ms, -c / ms]])
    b = np.array([[0, 0], [kt / mu, ct / mu], [0, 0], [0, 0]])
    return signal.StateSpace(a, b, np.eye(4), np.zeros((4, 2)))


@pytest.mark.parametrize("road", [Step(0.05, ramp=0.02), Bump(0.05, 0.2, 2.5)], ids=["step", "bump"])
def test_linear_car_matches_the_state_space_solution(road):
    vehicle = VehicleParameters(tyre_damping=300.0)  # a tyre damping that matters
    result = linear_quarter_car(1270.0, vehicle=vehicle, settings=TIGHT).simulate(road, duration=2.0)
    # lsim interpolates the road linearly: sample it finely, in two pieces split at the end of the
    # input (the bump's velocity jumps there)
    system, pieces, x0 = _state_space(vehicle, 1270.0), [], None
    for t_piece in (np.linspace(0.0, road.end, 40001), np.linspace(road.end, 2.0, 200001)):
        height, velocity = road.sample(t_piece)
        if x0 is not None:  # just after the end of the input
            height, velocity = road.sample(t_piece + 1e-12)
        _, y_piece, x_piece = signal.lsim(system, np.column_stack([height, velocity]), t_piece - t_piece[0], X0=x0)
        pieces.append((t_piece, y_piece))
        x0 = x_piece[-1]
    t_all = np.concatenate([pieces[0][0][:-1], pieces[1][0]])
    y_all = np.vstack([pieces[0][1][:-1], pieces[1][1]])
    y = np.column_stack([np.interp(result.time, t_all, y_all[:, i]) for i in range(4)])
    for i, name in enumerate(("unsprung_displacement", "unsprung_velocity", "sprung_displacement", "sprung_velocity")):
        error = np.max(np.abs(result[name] - y[:, i])) / np.max(np.abs(y[:, i]))
        assert error < 1e-6, name


@pytest.mark.parametrize("lift_off", [False, True], ids=["attached", "lift-off"])
def test_the_car_stays_at_rest_in_static_equilibrium_with_the_gas_force(lift_off):
    car = QuarterCar(damper=NonlinearDamper(), tyre_lift_off=lift_off)
    result = car.simulate(Step(0.0), duration=2.0)
    assert result["damper_force"][0] == pytest.approx(157.08, abs=0.01)  # gas rod force at rest
    for name in ("unsprung_displacement", "sprung_displacement", "sprung_acceleration", "suspension_travel"):
        assert np.max(np.abs(result[name])) < 1e-12, name
    assert np.ptp(result["p2"]) < 1e-6 and np.ptp(result["p3"]) < 1e-6


def test_energy_balance_over_a_bump_with_the_nonlinear_damper():
    settings = SolverSettings(rtol=1e-9, atol=1e-10, max_steps=100000)
    result = QuarterCar(damper=NonlinearDamper(), settings=settings).simulate(Bump(0.05, 0.2, 2.5), duration=1.5)
    balance = result.energy_balance()
    assert balance["road_work_J"] > 100
    assert abs(balance["residual_J"]) < 1e-5 * balance["road_work_J"]
    # at the end nearly everything the road put in has been dissipated (damper and tyre)
    assert balance["stored_J"] < 1e-3 * balance["road_work_J"]
    assert balance["damper_work_J"] > 0.9 * balance["road_work_J"]
    assert result.metrics()["min_absolute_pressure_Pa"] > 0


def test_with_lift_off_the_tyre_never_pulls_on_the_road():
    attached = linear_quarter_car(1270.0).simulate(Bump(0.05, 0.2, 2.5)).metrics()
    free = QuarterCar(damper=LinearDamper(1270.0), tyre_lift_off=True).simulate(Bump(0.05, 0.2, 2.5)).metrics()
    assert attached["tyre_load_ratio_min"] < -0.5 and attached["tyre_lift_off"]
    assert -1e-3 < free["tyre_load_ratio_min"] < 1e-3 and free["tyre_lift_off"]
    assert free["tyre_off_road_time_s"] > 0.02 and free["energy"] is None
    assert free["sprung"]["peak_m"] > attached["sprung"]["peak_m"]  # nothing pulls the wheel back down


def test_nonlinear_bump_response_is_plausible_and_asymmetric_linear_law_is_used():
    result = QuarterCar().simulate(Bump(0.05, 0.2, 2.5))
    m = result.metrics()
    assert 0.005 < m["sprung"]["peak_m"] < 0.03
    assert 1.0 < m["bump"]["unsprung_peak_ratio"] < 1.6
    assert m["bump"]["unsprung_phase_deg"] < 0
    law = LinearDamper(800.0, 2400.0)
    assert float(law.force_and_rates(0.0, 0.1, [], law.values)[0]) == pytest.approx(80.0)
    assert float(law.force_and_rates(0.0, -0.1, [], law.values)[0]) == pytest.approx(-240.0)
    # on a step up the body overshoots while the suspension extends: rebound damping restrains it
    asymmetric = linear_quarter_car(800.0, 2400.0).simulate(Step(0.05)).metrics()["sprung"]["overshoot_pct"]
    soft = linear_quarter_car(800.0).simulate(Step(0.05)).metrics()["sprung"]["overshoot_pct"]
    assert asymmetric < soft


def test_bundled_vehicles_and_parameter_files(tmp_path):
    seed = bundled_vehicle("seed")
    assert seed == VehicleParameters() == load_vehicle(None)
    assert seed.tyre_damping == 13.2
    megane = load_vehicle("megane")
    assert (megane.sprung_mass, megane.unsprung_mass, megane.spring_stiffness, megane.tyre_stiffness) == \
        (315.0, 37.5, 29.5e3, 210e3)
    path = tmp_path / "car.toml"
    path.write_text(to_toml(megane))
    assert load(VehicleParameters, path) == megane
    with pytest.raises(ParameterError, match="sprung_mass"):
        VehicleParameters(sprung_mass=-1.0)
    with pytest.raises(ParameterError, match="unknown bundled vehicle"):
        bundled_vehicle("bus")
    with pytest.raises(ParameterError, match=r"vehicle 'bus': no such file, and not a bundled set \(seed, megane\)"):
        load_vehicle("bus")
    with pytest.raises(ParameterError, match="non-negative"):
        LinearDamper(-5.0)


def test_cli_quarter_car_json_and_files(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "quarter-car", "--linear-damping", "1270", "--vehicle", "megane",
                 "--road", "bump:height=0.05,length=0.2,speed=2.5", "--out", str(out), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    for mass in ("sprung", "unsprung"):
        assert set(data[mass]) >= {"peak_m", "overshoot_pct", "rise_time_s", "peak_time_s",
                                   "settling_time_2pct_s", "settling_time_5pct_s"}
    for key in ("body_acceleration_rms_m_s2", "weighted_acceleration_rms_m_s2", "comfort_band",
                "suspension_travel_max_m", "tyre_load_ratio_rms", "wall_time_s"):
        assert key in data
    assert {p.name for p in out.iterdir()} >= {"quarter_car.csv", "summary.json", "response.png"}
    header = (out / "quarter_car.csv").read_text().splitlines()[0]
    assert header.startswith("time [s],road_height [m]")


def test_cli_quarter_car_errors_name_the_option(capsys, tmp_path):
    assert main(["simulate", "quarter-car", "--road", "bump:height=0.05"]) == 2
    assert "missing length, speed" in capsys.readouterr().err
    assert main(["simulate", "quarter-car", "--rebound-damping", "2000", "--road", "step:height=0.05"]) == 2
    assert "--linear-damping" in capsys.readouterr().err
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert main(["simulate", "quarter-car", "--linear-damping", "1000", "--road", "step:height=0.05",
                 "--duration", "0.1", "--out", str(blocker / "run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("shockid: error: --out ") and "cannot write the results" in err
    assert main(["simulate", "quarter-car", "--linear-damping", "1000", "--road", "step:height=0.05",
                 "--sample-rate", "1e-3"]) == 2
    assert "gives no output sample" in capsys.readouterr().err


def test_cli_quarter_car_reads_an_identified_model(tmp_path, capsys):
    from shockid.dampers.registry import default_parameters
    from shockid.fitting.model_file import IdentifiedModel
    from shockid.core.params import with_values

    path = tmp_path / "model.json"
    parameters = with_values(default_parameters(), {"friction.coulomb_force": 40.0})
    IdentifiedModel(parameters=parameters, theta_names=["friction.coulomb_force"],
                    theta_covariance=np.zeros((1, 1))).save(path)
    assert main(["simulate", "quarter-car", "--model", str(path), "--road", "step:height=0.05", "--json"]) == 0
    with_friction = json.loads(capsys.readouterr().out)
    assert main(["simulate", "quarter-car", "--road", "step:height=0.05", "--json"]) == 0
    bundled = json.loads(capsys.readouterr().out)
    assert with_friction["damper"] == bundled["damper"] == "nonlinear twin-tube damper"
    assert with_friction["sprung"]["peak_m"] != pytest.approx(bundled["sprung"]["peak_m"], rel=1e-6)


def test_a_step_through_soft_end_stops_fails_with_a_hint():
    from shockid.core.errors import IntegratorError
    from shockid.dampers.registry import default_parameters

    soft = with_values(default_parameters(), {"end_stops.bump_stiffness": 1e2, "end_stops.rebound_stiffness": 1e2})
    with pytest.raises(IntegratorError, match="left its travel"):
        QuarterCar(damper=soft).simulate(Step(0.12), duration=0.5)
    frame = linear_quarter_car(1000.0).simulate(Step(0.05), duration=0.5).to_pandas()
    assert frame.index.name == "time" and "sprung_acceleration" in frame


def test_the_quarter_car_takes_parameters_models_and_coefficients_as_dampers():
    from shockid.dampers.registry import default_parameters

    assert isinstance(QuarterCar(damper=default_parameters()).damper, NonlinearDamper)
    assert isinstance(QuarterCar().damper, NonlinearDamper)
    linear = QuarterCar(damper=1270.0).damper
    assert isinstance(linear, LinearDamper) and list(linear.values) == [1270.0, 1270.0]
    with pytest.raises(ParameterError, match="cannot use str"):
        QuarterCar(damper="soft")


@pytest.mark.parametrize("road, late", [(Bump(0.05, 0.2, 2.5), Bump(0.05, 0.2, 2.5, start=0.5)),
                                        (Step(0.05), Step(0.05, start=0.5))], ids=["bump", "step"])
def test_a_late_road_input_is_not_stepped_over(road, late):
    car = QuarterCar()
    early = car.simulate(road, duration=2.0)["sprung_displacement"]
    delayed = car.simulate(late, duration=2.5)["sprung_displacement"][500:]
    np.testing.assert_allclose(delayed, early, atol=1e-5 * np.max(np.abs(early)))


def test_the_megane_benchmark_oscillates_at_its_undamped_modes_when_lightly_damped():
    vehicle = bundled_vehicle("megane")
    mass = np.diag([vehicle.sprung_mass, vehicle.unsprung_mass])
    ks, kt = vehicle.spring_stiffness, vehicle.tyre_stiffness
    modes = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(mass, [[ks, -ks], [-ks, ks + kt]])).real))
    m = linear_quarter_car(50.0, vehicle=vehicle).simulate(Step(0.01), duration=5.0).metrics()
    assert m["sprung"]["damped_frequency_rad_s"] == pytest.approx(modes[0], rel=5e-3)  # 9.05 rad/s
    assert m["unsprung"]["damped_frequency_rad_s"] == pytest.approx(modes[1], rel=2e-2)  # 80 rad/s


def test_cvodes_and_idas_agree_on_the_nonlinear_bump():
    bump = Bump(0.05, 0.2, 2.5)
    cvodes = QuarterCar(settings=SolverSettings("cvodes", rtol=1e-8, atol=1e-9)).simulate(bump, duration=1.0)
    idas = QuarterCar(settings=SolverSettings("idas", rtol=1e-8, atol=1e-9)).simulate(bump, duration=1.0)
    for name in ("sprung_displacement", "unsprung_displacement", "damper_force"):
        scale = np.max(np.abs(cvodes[name]))
        np.testing.assert_allclose(idas[name], cvodes[name], atol=1e-5 * scale, err_msg=name)


def test_a_twelve_cm_step_runs_into_the_bump_stop_and_says_how_far(capsys):
    """Without end stops the damper left its travel on this step; now the bump stop catches it."""
    from shockid.dampers.registry import default_parameters

    assert main(["simulate", "quarter-car", "--road", "step:height=0.12", "--duration", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    stops = default_parameters().end_stops
    assert 0 < summary["end_stop_max_m"] < 3 * stops.bump_length
    assert summary["suspension_compression_max_m"] == pytest.approx(stops.bump_clearance + summary["end_stop_max_m"],
                                                                    rel=1e-9)


def test_the_sampled_iso8608_road_gives_the_response_of_its_exact_lines():
    """The spline road (12 knots per period of the highest line) against every line summed at every
    step: the ride statistics agree to far better than 0.1 %."""
    lines = iso8608("C", 20, 150, seed=5, components=60, sampled=False)
    car = QuarterCar()
    exact, sampled = car.simulate(lines), car.simulate(sample_lines(lines))
    window = exact.stationary_window()
    for name in ("sprung_acceleration", "tyre_force_dynamic", "suspension_travel"):
        a, b = exact[name][window], sampled[name][window]
        assert rms(b) == pytest.approx(rms(a), rel=1e-4), name
        assert np.max(np.abs(b - a)) < 1e-3 * rms(a), name
    exact_metrics, sampled_metrics = exact.metrics(), sampled.metrics()
    for key in ("body_acceleration_rms_m_s2", "weighted_acceleration_rms_m_s2", "tyre_load_ratio_rms"):
        assert sampled_metrics[key] == pytest.approx(exact_metrics[key], rel=1e-4), key


def test_sampled_roads_of_one_grid_size_share_an_integrator_and_end_where_sampled():
    car = QuarterCar()
    one, other = iso8608("C", 20, 100, seed=1), iso8608("B", 20, 100, seed=2)
    assert one.structure == other.structure and car.symbolic(one) is car.symbolic(other)
    with pytest.raises(InputError, match="sampled until 5 s"):
        car.simulate(one, duration=6.0)
