"""The damper's scaled rate and output functions, built once per model structure and cached.

The model is built as CasADi SX expressions with the parameter vector as a symbolic input, so
one integrator serves every parameter value (and every fit iteration). Sine tests are integrated
in normalised time (cycles), which makes one integrator serve every frequency and amplitude; a
measured displacement series is replayed with the velocity piecewise constant between samples,
and optionally a measured temperature, linear between samples (it replaces ``thermal.temperature``
and its rate expands the oil). A structure is ``(topology, flat parameter names)``: the names carry the stack lengths and the
optional groups present.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from shockid.core.params import flatten
from shockid.dampers.registry import model_class, topology_of
from shockid.simulation.compiled import build_integrator
from shockid.simulation.settings import SolverSettings

WORK_SCALE = 100.0  # J: scale of the work state that carries the integral of F v dt


def structure_of(parameters) -> tuple[str, tuple[str, ...]]:
    """The cache key of a parameter set's symbolic model: its topology and flat names."""
    return topology_of(parameters), tuple(flatten(parameters))


class SymbolicRig:
    """The damper's scaled rate (``zdot``), output and initial-state functions for one structure.

    ``z`` are the states divided by the model's scales; the outputs are in SI, in the order of the
    model's ``outputs``; the force is output 0.
    """

    def __init__(self, topology: str, parameter_names: tuple[str, ...]):
        self.model = model_class(topology)(parameter_names)
        self.output_names = tuple(self.model.outputs)
        scales = self.model.state_scales
        self.z = ca.SX.sym("z", len(scales))
        self.v = ca.SX.sym("v")
        self.p = ca.SX.sym("p", len(parameter_names))
        state = [self.z[i] * s for i, s in enumerate(scales)]
        rates, outputs = self.model.equations(state, self.v, self.p)
        self.zdot = ca.vertcat(*[r / s for r, s in zip(rates, scales)])
        self.power = outputs["force"] * self.v
        self.outputs = ca.Function("outputs", [self.z, self.v, self.p],
                                   [ca.vertcat(*[outputs[k] for k in self.output_names])])
        z0 = self.model.initial_state(self.p)
        self.initial = ca.Function("z0", [self.p], [ca.vertcat(*[q / s for q, s in zip(z0, scales)])])
        self.oil_mass = ca.Function("oil_mass", [self.z, self.p],
                                    [self.model.oil_mass(state, self.p)])
        self.temperature_index = parameter_names.index("thermal.temperature")

    def prescribed_temperature_rates(self, temperature, temperature_rate):
        """Scaled rates and power with ``thermal.temperature`` replaced by the symbol ``temperature``
        [K] changing at ``temperature_rate`` [K/s] (a measured temperature channel)."""
        p = ca.vertcat(*[temperature if i == self.temperature_index else self.p[i] for i in range(self.p.shape[0])])
        state = [self.z[i] * s for i, s in enumerate(self.model.state_scales)]
        rates, outputs = self.model.equations(state, self.v, p, temperature_rate)
        return ca.vertcat(*[r / s for r, s in zip(rates, self.model.state_scales)]), outputs["force"] * self.v

    def sine_states(self, cycles: int, points_per_cycle: int,
                    settings: SolverSettings) -> tuple[ca.Function, ca.Function]:
        """The CVODES/IDAS integrator of ``[z; work / WORK_SCALE]`` over ``cycles`` periods in normalised time,
        sampled ``points_per_cycle`` times per cycle, and the function of its constants: its parameter vector is
        ``[p; amplitude; frequency; constants([p; amplitude; frequency])]``. Its ``stats()`` after a call are the
        solver's counts (steps, right-hand sides, Jacobians); :meth:`sine_integrator` wraps it."""
        tau = ca.SX.sym("tau")
        amplitude, frequency = ca.SX.sym("amplitude"), ca.SX.sym("frequency")
        velocity = 2 * np.pi * frequency * amplitude * ca.cos(2 * np.pi * tau)
        rates = ca.vertcat(ca.substitute(self.zdot, self.v, velocity),
                           ca.substitute(self.power, self.v, velocity) / WORK_SCALE) / frequency
        grid = np.linspace(0.0, cycles, cycles * points_per_cycle + 1)
        parameters = ca.vertcat(self.p, amplitude, frequency)
        return self._states_integrator("sine", settings, rates, parameters, ca.SX(0, 1), grid, tau)

    def sine_integrator(self, cycles: int, points_per_cycle: int, settings: SolverSettings) -> ca.Function:
        """Integrator over ``cycles`` periods in normalised time; parameters ``[p; amplitude; frequency]``."""
        integrator, constants_of = self.sine_states(cycles, points_per_cycle, settings)
        x0, p = ca.MX.sym("x0", self.z.shape[0]), ca.MX.sym("p", constants_of.size1_in(0))
        states = integrator(x0=ca.vertcat(x0, 0), p=ca.vertcat(p, constants_of(p)))["xf"]
        return self._integrator_layout("sine", [x0, p], ["x0", "p"], states)

    def series_integrator(self, grid: tuple[float, ...], settings: SolverSettings,
                          temperature: bool = False) -> ca.Function:
        """Integrator on a sample grid with the velocity piecewise constant: column ``k`` of the control
        ``u`` is the velocity on ``(t[k-1], t[k]]`` (column 0 is not used). With ``temperature``, ``u``
        has a second row, the temperature [K] at the samples, linear in between (it replaces
        ``thermal.temperature``; the model may not have a thermal state).

        Each sample interval is integrated from a fresh start (a one-interval integrator in normalised
        time, folded over the grid), so the solver never steps across a velocity jump with its history:
        tight tolerances work, and the displacement is reproduced at the samples to rounding.
        """
        duration = ca.SX.sym("duration")
        if temperature:
            tau, t_start, t_end = ca.SX.sym("tau"), ca.SX.sym("t_start"), ca.SX.sym("t_end")
            zdot, power = self.prescribed_temperature_rates(t_start + (t_end - t_start) * tau,
                                                            (t_end - t_start) / duration)
            varying_symbols, time = ca.vertcat(duration, self.v, t_start, t_end), tau
        else:
            zdot, power, varying_symbols, time = self.zdot, self.power, ca.vertcat(duration, self.v), None
        rates = ca.vertcat(zdot, power / WORK_SCALE) * duration
        interval, constants_of = self._states_integrator("series", settings, rates, self.p,
                                                         varying_symbols, [1.0], time)
        start, inputs = ca.MX.sym("start", interval.size1_in(0)), ca.MX.sym("inputs", interval.size1_in(2))
        step = ca.Function("series_interval", [start, inputs], [interval(x0=start, p=inputs)["xf"]])
        count = len(grid) - 1
        rows = 2 if temperature else 1
        x0, p, u = ca.MX.sym("x0", self.z.shape[0]), ca.MX.sym("p", self.p.shape[0]), ca.MX.sym("u", rows, len(grid))
        fixed = ca.repmat(ca.vertcat(p, constants_of(p)), 1, count)
        varying = ca.vertcat(ca.DM(np.diff(grid)).T, u[0, 1:])
        if temperature:
            varying = ca.vertcat(varying, u[1, :-1], u[1, 1:])
        initial = ca.vertcat(x0, 0)
        states = ca.horzcat(initial, step.mapaccum("series", count)(initial, ca.vertcat(fixed, varying)))
        return self._integrator_layout("series", [x0, p, u], ["x0", "p", "u"], states)

    def _states_integrator(self, name, settings, rates, parameters, varying, grid, time=None):
        """CasADi integrator of ``[z; work]`` from 0 over ``grid``, and the function of its constants.

        Its parameter vector is ``[parameters; constants(parameters); varying]``. Repeated
        subexpressions of ``rates`` are merged, and subexpressions of ``parameters`` alone (plate
        coefficients, rigidities, areas) become the ``constants``, computed once per call instead
        of at every step. The work rides along as a fifth state (of scale :data:`WORK_SCALE`) rather
        than a quadrature: one model call per step fewer.
        """
        rates, constants, definitions = ca.extract_parametric(ca.cse(rates), parameters)
        constants_of = ca.Function(f"{name}_constants", [parameters], [ca.vertcat(ca.SX(0, 1), *definitions)])
        dae = {"x": ca.vertcat(self.z, ca.SX.sym("work")), "p": ca.vertcat(parameters, *constants, varying),
               "ode": rates}
        if time is not None:
            dae["t"] = time
        integrator = build_integrator(f"{name}_states", settings, dae, 0.0, grid)
        return integrator, constants_of

    def _integrator_layout(self, name, inputs, input_names, states) -> ca.Function:
        """``name(x0, p[, u]) -> (xf, qf)``: the layout of a CasADi integrator with the work as quadrature."""
        n = self.z.shape[0]
        return ca.Function(name, inputs, [states[:n, :], states[n, :] * WORK_SCALE], input_names, ["xf", "qf"])


@lru_cache(maxsize=16)
def symbolic_rig(topology: str, parameter_names: tuple[str, ...]) -> SymbolicRig:
    """The cached :class:`SymbolicRig` of a structure (see :func:`structure_of`)."""
    return SymbolicRig(topology, parameter_names)


@lru_cache(maxsize=32)
def sine_integrator(structure, cycles: int, points_per_cycle: int, settings: SolverSettings) -> ca.Function:
    return symbolic_rig(*structure).sine_integrator(cycles, points_per_cycle, settings)


@lru_cache(maxsize=8)
def series_integrator(structure, grid: tuple[float, ...], settings: SolverSettings,
                      temperature: bool = False) -> ca.Function:
    return symbolic_rig(*structure).series_integrator(grid, settings, temperature)
