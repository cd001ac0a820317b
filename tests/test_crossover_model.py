"""Crossover shim stacks in the damper model (issue 9).

The valve law (``dampers.parts.disc_deflection`` evaluated as a CasADi Function over the flat
parameter vector) against the closed-form stack compliances in both limits of the gap; the knee
of the lift (slope ratio ``c_post / c_pre``, smooth); the twin-tube's compression valve with a
crossover in a velocity sweep against its exact pre-contact tapered stack; the parameter checks;
the parameter-file round trip and ``shockid simulate --params``; recovery of the gap by a fit.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from shockid.cli.main import main
from shockid.core.errors import ParameterError
from shockid.core.params import flatten, with_values
from shockid.dampers.base import ParameterView
from shockid.dampers.files import load_parameters, parameters_to_dict, parameters_to_toml
from shockid.dampers.parts import disc_deflection, disc_lift
from shockid.dampers.registry import default_parameters
from shockid.fitting.loops import prepare_sine_loop
from shockid.fitting.problem import FitProblem, fit
from shockid.physics import stack
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings

VALVE = "compression_valve"
TIGHT = SolverSettings(rtol=1e-9, atol=1e-11)
# behind the twin-tube's compression stack (2 x 0.2 mm at 17 mm, clamp 9 mm): a 9.3 mm crossover of
# 0.05 mm and a 16 mm ramp shim of 0.25 mm; the gap closes at q* = 6.0e5 Pa on the stack (1.0 MPa
# across the valve), between 0.2 and 0.6 m/s in a 50 mm sweep
CROSSOVER = {"crossover_diameter": (9.3e-3,), "crossover_thickness": (5e-5,), "ramp_stack": (2.5e-4,),
             "ramp_diameters": (16e-3,)}


def with_crossover(parameters=None, **changes):
    """The bundled twin-tube (or ``parameters``) whose compression valve has :data:`CROSSOVER` (and ``changes``)."""
    parameters = parameters or default_parameters()
    valve = replace(getattr(parameters, VALVE), **{**CROSSOVER, **changes})
    return replace(parameters, **{VALVE: valve})


def shims_of(parameters):
    """``(clamp radius, front, crossover, rear, E, nu)`` of the compression valve, as :mod:`stack` takes them."""
    v, m = getattr(parameters, VALVE), parameters.shim_material
    front = [(v.outer_radius, t) for t in v.stack]
    rear = [(d / 2, t) for d, t in zip(v.ramp_diameters, v.ramp_stack)]
    return (v.clamp_radius, front, (v.crossover_diameter[0] / 2, v.crossover_thickness[0]), rear,
            m.youngs_modulus, m.poisson_ratio)


def pre_contact_tapered(parameters):
    """The same valve as a tapered stack in full contact: face shims, then the ramp shims and the
    crossover cut at the crossover diameter (what the crossover stack is before its gap closes)."""
    v = getattr(parameters, VALVE)
    stack_ = v.stack + v.ramp_stack + v.crossover_thickness
    diameters = (2 * v.outer_radius,) * len(v.stack) + v.crossover_diameter * (len(v.ramp_stack) + 1)
    plain = replace(v, crossover_diameter=(), crossover_thickness=(), ramp_stack=(), ramp_diameters=(),
                    stack=stack_, stack_diameters=diameters)
    return replace(parameters, **{VALVE: plain})


def law(parameters, what=disc_deflection):
    """CasADi Function ``(pressure, flat parameter vector) -> (value, d/dpressure, d2/dpressure2)`` of
    ``what(view, VALVE, pressure)``, and the numeric vector."""
    flat = flatten(parameters)
    p, q = ca.SX.sym("p", len(flat)), ca.SX.sym("q")
    value = what(ParameterView(tuple(flat), p), VALVE, q)
    slope = ca.jacobian(value, q)
    f = ca.Function("law", [q, p], [value, slope, ca.jacobian(slope, q)])
    vector = np.array(list(flat.values()))
    return lambda pressure: tuple(float(x) for x in f(pressure, vector))


def test_a_wide_gap_is_the_pre_contact_stack_and_a_closed_gap_the_full_contact_stack():
    wide = with_crossover(crossover_thickness=(5e-3,))  # q* = 6e7 Pa: never reached
    b, front, cross, rear, e, nu = shims_of(wide)
    pre = stack.stack_compliance(b, front + [(cross[0], t) for _, t in rear] + [cross], e, nu)
    for q in (1e4, 3e5, 1e6):
        assert law(wide)(q)[0] == pytest.approx(pre * q, rel=1e-8)
        assert law(wide)(q)[0] == pytest.approx(law(pre_contact_tapered(wide))(q)[0], rel=1e-8)

    closed = with_crossover(crossover_thickness=(1e-6,))  # q* = 1.2e4 Pa
    b, front, cross, rear, e, nu = shims_of(closed)
    post = stack.stack_compliance(b, front + rear + [cross], e, nu)
    c_pre, c_post, contact = stack.crossover_law(b, front, cross, rear, e, nu)
    assert c_post == pytest.approx(post, rel=1e-12) and c_post < 0.6 * c_pre
    width = closed.smoothing.switch_pressure
    for q in (5e5, 2e6):
        w, slope, _ = law(closed)(q)
        assert slope == pytest.approx(post, rel=1e-5)
        assert abs(w - post * q) <= (c_pre - c_post) * (contact + width)  # the gap's offset only
    assert law(closed)(0.0)[0] == 0.0


def test_the_law_takes_every_radius_and_thickness_as_a_symbol():
    """With the whole parameter vector symbolic the deflection equals the numeric law, and its
    gradient over the parameters is finite and matches central differences."""
    parameters = with_crossover()
    flat = flatten(parameters)
    p = ca.SX.sym("p", len(flat))
    w = disc_deflection(ParameterView(tuple(flat), p), VALVE, 8e5)
    f = ca.Function("w", [p], [w, ca.gradient(w, p)])
    vector = np.array(list(flat.values()))
    value, gradient = (np.array(x).ravel() for x in f(vector))
    b, front, cross, rear, e, nu = shims_of(parameters)
    width = parameters.smoothing.switch_pressure
    assert value[0] == pytest.approx(stack.crossover_stack_deflection(8e5, b, front, cross, rear, e, nu, width),
                                     rel=1e-12)
    assert np.all(np.isfinite(gradient))
    names = list(flat)
    for name in (f"{VALVE}.crossover_thickness[0]", f"{VALVE}.crossover_diameter[0]", f"{VALVE}.ramp_stack[0]",
                 f"{VALVE}.ramp_diameters[0]", f"{VALVE}.stack[1]", f"{VALVE}.clamp_radius"):
        i, step = names.index(name), 1e-6 * vector[names.index(name)]
        shifted = [vector.copy(), vector.copy()]
        shifted[0][i] += step
        shifted[1][i] -= step
        central = (float(f(shifted[0])[0]) - float(f(shifted[1])[0])) / (2 * step)
        assert gradient[i] == pytest.approx(central, rel=1e-5), name
    assert gradient[names.index(f"{VALVE}.crossover_thickness[0]")] > 0  # a wider gap closes later: more lift


def test_the_lift_has_a_smooth_knee_where_the_gap_closes():
    """d lift / d dp falls from ``c_pre`` to ``c_post`` (times the loading factor) across the contact
    pressure, passes their mean exactly at it, and stays finite and continuous (CVODES needs it)."""
    parameters = with_crossover()
    b, front, cross, rear, e, nu = shims_of(parameters)
    c_pre, c_post, contact = stack.crossover_law(b, front, cross, rear, e, nu)
    factor, width = parameters.compression_valve.loading_factor, parameters.smoothing.switch_pressure
    knee = contact / factor  # across the valve
    deflection, lift = law(parameters), law(parameters, disc_lift)
    slopes = np.array([deflection(q)[1] for q in (0.5 * contact, 2.0 * contact)])
    assert slopes[0] == pytest.approx(c_pre, rel=1e-4)
    assert slopes[1] == pytest.approx(c_post, rel=1e-4)
    lift_slopes = np.array([lift(dp)[1] for dp in (0.7 * knee, 2.0 * knee)]) / factor
    # the lift's own smoothing (smoothing.lift_width past the preload) costs 0.4 % at 0.7 q*
    assert lift_slopes[1] / lift_slopes[0] == pytest.approx(c_post / c_pre, rel=1e-2)
    assert law(parameters)(contact)[1] == pytest.approx((c_pre + c_post) / 2, rel=1e-9)
    grid = knee + np.linspace(-20, 20, 401) * width / factor  # steps of width / 10 on the stack
    assert np.all(np.isfinite([lift(dp) for dp in grid]))
    curve = np.array([deflection(factor * dp) for dp in grid])
    assert np.all(np.diff(curve[:, 1]) <= 0)  # the compliance only falls
    assert np.max(np.abs(np.diff(curve[:, 1]))) < 0.06 * (c_pre - c_post)
    assert np.max(np.abs(curve[:, 2])) * width == pytest.approx(0.5 * (c_pre - c_post), rel=1e-6)


def test_sweep_follows_the_pre_contact_stack_below_the_knee_and_is_stiffer_above():
    """Twin-tube, 50 mm sweep: the crossover valve gives the forces of its pre-contact tapered stack
    below the knee (0.05-0.2 m/s), and more compression force above it (0.6-1.2 m/s); rebound (the
    compression valve closed) is unchanged. Against the face stack alone the rear shims stiffen the
    valve already before contact (they bend inside the crossover radius: c_pre = 0.93 c_face)."""
    velocities = [0.05, 0.1, 0.2, 0.6, 0.9, 1.2]
    crossover = with_crossover()
    sweeps = {name: DamperRig(p, TIGHT).velocity_sweep(velocities)
              for name, p in (("crossover", crossover), ("pre", pre_contact_tapered(crossover)),
                              ("face", default_parameters()))}
    below, above = slice(0, 3), slice(3, None)
    cross, pre, face = sweeps["crossover"], sweeps["pre"], sweeps["face"]
    # the knee's smoothing tail, (c_pre - c_post) width^2 / (4 |q - q*|): 7e-5 at 0.2 m/s
    np.testing.assert_allclose(cross.compression_force[below], pre.compression_force[below], rtol=3e-4)
    np.testing.assert_allclose(cross.rebound_force, pre.rebound_force, rtol=1e-5)
    gain = cross.compression_force[above] / pre.compression_force[above] - 1
    assert np.all(gain > 0.1) and np.all(np.diff(gain) > 0)  # measured +14.4, +19.0, +21.2 %
    assert np.all(cross.compression_force[below] > face.compression_force[below])
    assert np.all(cross.compression_force[below] < 1.05 * face.compression_force[below])  # +3.2 .. +3.5 %


@pytest.mark.parametrize("changes, match", [
    ({"crossover_thickness": ()}, "crossover_thickness holds 0 values"),
    ({"crossover_diameter": (9.3e-3, 9.5e-3)}, "crossover_diameter holds 2 values"),
    ({"ramp_stack": (), "ramp_diameters": ()}, "ramp_stack is empty: a crossover needs at least one ramp shim"),
    ({"ramp_diameters": (16e-3, 15e-3)}, "ramp_diameters holds 2 diameters for the 1 shims"),
    ({"membrane": 0.5}, "membrane = 0.5 with a crossover"),
    ({"crossover_diameter": (8.5e-3,)}, r"crossover_diameter\[0\] = 8.5 mm must exceed the clamp diameter 9 mm"),
    ({"ramp_diameters": (9e-3,)}, r"ramp_diameters\[0\] = 9 mm must be larger than .*crossover_diameter\[0\]"),
    ({"ramp_stack": (2e-4, 2e-4), "ramp_diameters": (14e-3, 15e-3)},
     r"ramp_diameters\[1\] = 15 mm .*ramp diameters must not increase"),
    ({"ramp_diameters": (18e-3,)}, r"ramp_diameters\[0\] = 18 mm is larger than the smallest face shim"),
])
def test_crossover_parameters_are_checked(changes, match):
    with pytest.raises(ParameterError, match="^compression_valve." + match):
        with_crossover(**changes)


def test_ramp_shims_must_stay_within_a_tapered_face_stack():
    base = default_parameters()
    tapered = replace(base, compression_valve=replace(base.compression_valve, stack_diameters=(17e-3, 15e-3)))
    with pytest.raises(ParameterError, match=r"ramp_diameters\[0\] = 16 mm is larger than the smallest face shim"):
        with_crossover(tapered)
    with_crossover(tapered, ramp_diameters=(15e-3,))


def test_no_crossover_adds_no_parameter_names():
    base = default_parameters()
    assert not any("crossover" in n or "ramp_" in n for n in flatten(base))
    names = set(flatten(with_crossover())) - set(flatten(base))
    assert names == {f"{VALVE}.{n}[0]" for n in CROSSOVER}


def test_parameter_file_round_trip_and_simulate(tmp_path, capsys):
    """A crossover written by ``parameters_to_toml`` (and as JSON) reads back equal, and
    ``shockid simulate --params`` runs it and gives the library's sweep."""
    parameters = with_crossover()
    path = tmp_path / "crossover.toml"
    path.write_text(parameters_to_toml(parameters))
    assert "crossover_thickness = [5e-05]" in path.read_text()
    assert load_parameters(path) == parameters
    json_path = tmp_path / "crossover.json"
    json_path.write_text(json.dumps(parameters_to_dict(parameters)))
    assert load_parameters(json_path) == parameters
    snippet = tmp_path / "snippet.toml"
    snippet.write_text('topology = "twin-tube"\n[compression_valve]\ncrossover_diameter = ["9.3 mm"]\n'
                       'crossover_thickness = ["0.05 mm"]\nramp_stack = ["0.25 mm"]\nramp_diameters = ["16 mm"]\n')
    assert flatten(load_parameters(snippet)) == pytest.approx(flatten(parameters), rel=1e-12)

    assert main(["simulate", "damper", "--velocity-sweep", "0.2,0.9", "--params", str(path), "--no-jit",
                 "--json"]) == 0
    printed = [point["compression_force_N"] for point in json.loads(capsys.readouterr().out)["points"]]
    expected = DamperRig(parameters, SolverSettings(jit=False)).velocity_sweep([0.2, 0.9]).compression_force
    np.testing.assert_allclose(printed, expected, rtol=1e-9)
    plain = DamperRig(default_parameters(), SolverSettings(jit=False)).velocity_sweep([0.9]).compression_force
    assert printed[1] > plain[0]  # the crossover is in the simulated valve


def test_a_fit_recovers_the_crossover_gap():
    """A noise-free 1 m/s loop of the crossover damper (the gap closes at 0.3 m/s) fitted from a gap
    40 % too wide and a bleed 20 % too small recovers both."""
    truth = with_crossover()
    amplitude, velocity = 0.025, 1.0
    run = DamperRig(truth, TIGHT).sine(amplitude, velocity / (2 * math.pi * amplitude), cycles=2)
    loop = prepare_sine_loop(run.time, run.displacement, run.force, name="crossover", reduce_above=None)
    gap, bleed = f"{VALVE}.crossover_thickness[0]", f"{VALVE}.bleed_area"
    start = with_values(truth, {gap: 1.4 * truth.compression_valve.crossover_thickness[0],
                                bleed: 0.8 * truth.compression_valve.bleed_area})
    result = fit(FitProblem([loop], initial=start, free=(gap, bleed), settings=TIGHT))
    assert result.parameters.compression_valve.crossover_thickness[0] == pytest.approx(
        truth.compression_valve.crossover_thickness[0], rel=1e-4)
    assert result.parameters.compression_valve.bleed_area == pytest.approx(truth.compression_valve.bleed_area,
                                                                           rel=1e-4)
