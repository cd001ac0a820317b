"""Virtual test rig: sine tests, dyno velocity sweeps and replay of a measured stroke, for any topology.

The integrators come from :mod:`shockid.simulation.symbolic` (built once per structure); this
module turns parameter sets and test programmes into their inputs, and their outputs into
:class:`~shockid.simulation.results.SimulationResult` objects.
"""

from __future__ import annotations

import time as _time

import casadi as ca
import numpy as np

from shockid.core.errors import InputError, IntegratorError
from shockid.core.params import flatten
from shockid.dampers.registry import default_parameters, model_class, topology_of
from shockid.simulation.parallel import parallel_map
from shockid.simulation.results import SimulationResult, VelocitySweepResult
from shockid.simulation.settings import SolverSettings, call_quietly, failure_reason
from shockid.simulation.symbolic import SymbolicRig, series_integrator, sine_integrator, symbolic_rig


class DamperRig:
    """Simulates rig tests of one damper parameter set."""

    def __init__(self, parameters=None, settings: SolverSettings | None = None):
        self.parameters = parameters if parameters is not None else default_parameters()
        self.settings = settings if settings is not None else SolverSettings()
        self.topology = topology_of(self.parameters)
        flat = flatten(self.parameters)
        self.names = tuple(flat)
        self.values = np.array(list(flat.values()))
        self.structure = (self.topology, self.names)

    @property
    def symbolic(self) -> SymbolicRig:
        return symbolic_rig(*self.structure)

    def check_stroke(self, x_min: float, x_max: float) -> None:
        """Raise :class:`InputError` if the stroke range leaves the travel set by the chamber volumes."""
        travel = model_class(self.topology).travel(self.parameters)
        if x_max >= travel.compression:
            raise InputError(f"stroke reaches {x_max * 1e3:.1f} mm in compression, beyond the "
                             f"{travel.compression * 1e3:.1f} mm travel set by {travel.compression_reason}")
        if -x_min >= travel.rebound:
            raise InputError(f"stroke reaches {-x_min * 1e3:.1f} mm in rebound, beyond the "
                             f"{travel.rebound * 1e3:.1f} mm travel set by {travel.rebound_reason}")

    def static_force(self) -> float:
        """Force [N] at rest at mid-stroke (the gas force)."""
        z0 = self.symbolic.initial(self.values)
        return float(self.symbolic.outputs(z0, 0.0, self.values)[0])

    def sine(self, amplitude: float, frequency: float, cycles: int = 2, points_per_cycle: int = 200,
             discard_cycles: int = 1) -> SimulationResult:
        """Sine test ``x = A sin(2 pi f t)`` from rest at mid-stroke [m, Hz]: ``discard_cycles`` start-up
        cycles are simulated and dropped, ``cycles`` are kept."""
        if amplitude <= 0 or frequency <= 0:
            raise InputError(f"sine amplitude and frequency must be positive (got {amplitude:g} m, {frequency:g} Hz)")
        if cycles < 1 or discard_cycles < 0:
            raise InputError(f"cycles = {cycles} must be at least 1 (and discarded cycles not negative)")
        self.check_stroke(-amplitude, amplitude)
        kept, cycles = cycles, cycles + discard_cycles
        t0 = _time.perf_counter()
        integrator = sine_integrator(self.structure, cycles, points_per_cycle, self.settings)
        build = _time.perf_counter() - t0
        p = np.concatenate([self.values, [amplitude, frequency]])
        t0 = _time.perf_counter()
        sol = self._call(integrator, x0=self.symbolic.initial(self.values), p=p,
                         what=f"sine {amplitude * 1e3:g} mm at {frequency:g} Hz")
        wall = _time.perf_counter() - t0
        z = np.asarray(sol["xf"])
        work = np.asarray(sol["qf"]).ravel()
        tau = np.linspace(0.0, cycles, cycles * points_per_cycle + 1)
        keep = tau >= discard_cycles - 1e-12
        t = tau / frequency
        velocity = 2 * np.pi * frequency * amplitude * np.cos(2 * np.pi * tau)
        result = self._result(t[keep], z[:, keep], velocity[keep], work[keep], kept)
        result.build_time_s, result.wall_time_s = build, wall
        return result

    def displacement_series(self, time: np.ndarray, displacement: np.ndarray,
                            temperature: np.ndarray | None = None) -> SimulationResult:
        """Replay a measured stroke ``displacement(time)`` [m, s], starting at rest at ``displacement[0]``.

        The damper starts in equilibrium at mid-stroke pressure with the stroke offset removed:
        the series is shifted so that its mean is mid-stroke. ``temperature`` [K] at the samples (a
        rig file's temperature channel, e.g. ``Measurement.temperature``) replaces
        ``thermal.temperature`` sample by sample, linear in between; the damper starts at its first value.
        """
        time = np.asarray(time, dtype=float)
        x = np.asarray(displacement, dtype=float)
        if time.ndim != 1 or time.shape != x.shape or time.size < 3:
            raise InputError("time and displacement must be 1-D arrays of the same length (at least 3 samples)")
        if np.any(np.diff(time) <= 0):
            raise InputError("time must increase strictly from sample to sample")
        self.check_stroke(float(x.min()), float(x.max()))
        values = self._with_temperature_channel(temperature, time.shape)
        grid = tuple(float(t) for t in time)
        t0 = _time.perf_counter()
        integrator = series_integrator(self.structure, grid, self.settings, temperature is not None)
        build = _time.perf_counter() - t0
        segment_velocity = np.diff(x) / np.diff(time)
        u = np.concatenate([[segment_velocity[0]], segment_velocity])[None, :]
        if temperature is not None:
            u = np.vstack([u, np.asarray(temperature, dtype=float)[None, :]])
        z0 = np.asarray(self.symbolic.initial(values[:, 0])).ravel()
        z0[0] = x[0] / self.symbolic.model.state_scales[0]
        t0 = _time.perf_counter()
        sol = self._call(integrator, x0=z0, p=self.values, u=u, what="displacement series")
        wall = _time.perf_counter() - t0
        result = self._result(time, np.asarray(sol["xf"]), np.gradient(x, time),
                              np.asarray(sol["qf"]).ravel(), 0, values)
        result.build_time_s, result.wall_time_s = build, wall
        return result

    def _with_temperature_channel(self, temperature, shape) -> np.ndarray:
        """The parameter vector per sample (columns): ``thermal.temperature`` set to the channel's values."""
        if temperature is None:
            return self.values[:, None]
        temperature = np.asarray(temperature, dtype=float)
        if temperature.shape != shape or not np.all(np.isfinite(temperature)) or np.any(temperature <= 0):
            raise InputError(f"the temperature channel must hold one finite absolute temperature [K] per sample "
                             f"({shape[0]} samples)")
        if self.symbolic.model.thermal_state:
            raise InputError("a temperature channel and a thermal_mass model both set the temperature: drop one")
        values = np.repeat(self.values[:, None], temperature.size, axis=1)
        values[self.names.index("thermal.temperature"), :] = temperature
        return values

    def velocity_sweep(self, velocities, stroke: float = 0.05, points_per_cycle: int = 200) -> VelocitySweepResult:
        """Dyno sweep: a sine per peak velocity at fixed peak-to-peak ``stroke`` [m]; peak forces of the
        second cycle (the first is discarded)."""
        velocities = np.asarray(velocities, dtype=float)
        if velocities.size == 0 or np.any(velocities <= 0):
            raise InputError("sweep velocities must be positive numbers (m/s)")
        amplitude = stroke / 2
        sine_integrator(self.structure, 2, points_per_cycle, self.settings)  # built once, before the threads
        tests = parallel_map(lambda v: self.sine(amplitude, v / (2 * np.pi * amplitude), cycles=1,
                                                 points_per_cycle=points_per_cycle), velocities)
        return VelocitySweepResult(
            velocity=velocities,
            compression_force=np.array([t.peak_compression_force for t in tests]),
            rebound_force=np.array([t.peak_rebound_force for t in tests]),
            stroke=stroke, tests=tests,
            build_time_s=sum(t.build_time_s for t in tests), wall_time_s=sum(t.wall_time_s for t in tests),
        )

    def _call(self, integrator: ca.Function, what: str, **inputs) -> dict:
        try:
            return call_quietly(integrator, **inputs)
        except RuntimeError as err:
            raise IntegratorError(f"{self.settings.method.upper()} failed on the {what}: {failure_reason(err)}") \
                from None

    def _result(self, t, z, velocity, work, cycles, values=None) -> SimulationResult:
        rig = self.symbolic
        values = self.values if values is None else values
        out = np.asarray(rig.outputs.map(z.shape[1])(z, velocity[None, :], values))
        outputs = {name: out[i] for i, name in enumerate(rig.output_names)}
        return SimulationResult(time=t, displacement=z[0] * rig.model.state_scales[0], velocity=velocity,
                                outputs=outputs, work=work, cycles=cycles, integrator=self.settings.method,
                                topology=self.topology, output_units=dict(rig.model.outputs),
                                pressure_names=rig.model.pressures)

    def oil_mass(self, result: SimulationResult) -> np.ndarray:
        """Oil mass [kg] along a result (conserved by the model; for checks), at its temperature."""
        model = self.symbolic.model
        series = [result.displacement] + [result.outputs[name] for name in model.state_names[1:]]
        z = np.vstack([s / scale for s, scale in zip(series, model.state_scales)])
        values = np.repeat(self.values[:, None], z.shape[1], axis=1)
        values[self.names.index("thermal.temperature"), :] = result.outputs["temperature"]
        return np.asarray(self.symbolic.oil_mass.map(z.shape[1])(z, values)).ravel()
