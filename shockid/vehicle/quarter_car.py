"""Quarter car (2 DOF) driven through its tyre by a road, with any damper force law.

Coordinates from static equilibrium, up positive: ``x1`` unsprung, ``x2`` sprung [m]; damper
stroke ``x = x1 - x2`` (compression positive) and compression-positive damper force ``F_d``:

    Ms x2'' = -Ks (x2 - x1) + (F_d - F_d0)
    Mu x1'' =  Ks (x2 - x1) - (F_d - F_d0) + Kt (xo - x1) + Ct (xo' - x1')

By default the tyre stays attached to the road (linear, it may pull); with ``tyre_lift_off`` the
total tyre load ``(Ms + Mu) g + Kt (xo - x1) + Ct (xo' - x1')`` is cut smoothly at zero (the wheel
leaves the road). ``F_d0`` is the damper's force at rest (the gas rod force of a physical
damper); the spring preload carries the weight less ``F_d0``, so the car is in equilibrium at rest
on level road. The damper's internal states (chamber pressures, gas volume) are integrated
together with the vehicle states in one stiff system (CVODES/IDAS). Vehicle, damper and road
parameters are one symbolic parameter input: one cached integrator per structure and time grid.
"""

from __future__ import annotations

import time as _time

import casadi as ca
import numpy as np

from shockid.vehicle.damper_laws import LinearDamper, NonlinearDamper, as_damper_law
from shockid.core.errors import InputError, IntegratorError
from shockid.core.params import flatten
from shockid.physics.smooth import smooth_max0
from shockid.vehicle.result import SIGNAL_UNITS, QuarterCarResult
from shockid.vehicle.road import Road
from shockid.simulation.compiled import build_integrator
from shockid.simulation.settings import SolverSettings, call_quietly, failure_reason
from shockid.vehicle.parameters import GRAVITY, VehicleParameters

VEHICLE_SCALES = (1e-2, 1e-1, 1e-2, 1e-1)  # x1, v1, x2, v2 in m, m/s: the integrator sees O(1) numbers
WORK_NAMES = ("road_work", "damper_work", "tyre_damping_work")  # J
WORK_SCALE = 100.0  # J: the work integrals are extra states of this scale (cheaper than quadratures)
LIFT_OFF_WIDTH = 10.0  # N: smoothing of the tyre load's cut at zero (lift-off)
OUTPUT_NAMES = (
    "road_height", "road_velocity",
    "unsprung_displacement", "unsprung_velocity", "unsprung_acceleration",
    "sprung_displacement", "sprung_velocity", "sprung_acceleration",
    "suspension_travel", "damper_velocity", "damper_force", "tyre_force_dynamic",
)


def static_damper_force(law, damper_vector):
    """The damper's force at rest at mid-stroke [N] (a physical damper's gas rod force)."""
    force, _, _ = law.force_and_rates(0.0, 0.0, law.initial_internal(damper_vector), damper_vector)
    return force


def quarter_car_equations(state, xo, vo, vehicle, law, damper_vector, static_force, lift_off: bool = False):
    """``(rates, outputs, powers)`` of the quarter car in SI, for numbers or CasADi symbols.

    ``state = [x1, v1, x2, v2, *damper internal states]``; road height ``xo`` [m] and velocity
    ``vo`` [m/s]; ``vehicle = [Ms, Mu, Ks, Kt, Ct]``; ``static_force`` = :func:`static_damper_force`;
    ``lift_off``: the tyre load cannot become negative; ``powers`` = road power on the tyre, power
    absorbed by the damper, tyre damping power [W] (the tyre's power balance holds exactly only for
    the attached tyre).
    """
    ms, mu, ks, kt, ct = (vehicle[i] for i in range(5))
    x1, v1, x2, v2 = state[:4]
    internal = list(state[4:])
    stroke, stroke_velocity = x1 - x2, v1 - v2
    force, internal_rates, damper_outputs = law.force_and_rates(stroke, stroke_velocity, internal, damper_vector)
    damper_dynamic = force - static_force
    spring = ks * (x2 - x1)
    tyre = kt * (xo - x1) + ct * (vo - v1)
    if lift_off:  # structural option (a Python bool), never a symbol
        static_load = (ms + mu) * GRAVITY
        tyre = smooth_max0(static_load + tyre, LIFT_OFF_WIDTH) - smooth_max0(static_load, LIFT_OFF_WIDTH)
    a2 = (-spring + damper_dynamic) / ms
    a1 = (spring - damper_dynamic + tyre) / mu
    outputs = {
        "road_height": xo, "road_velocity": vo,
        "unsprung_displacement": x1, "unsprung_velocity": v1, "unsprung_acceleration": a1,
        "sprung_displacement": x2, "sprung_velocity": v2, "sprung_acceleration": a2,
        "suspension_travel": stroke, "damper_velocity": stroke_velocity, "damper_force": force,
        "tyre_force_dynamic": tyre,
    }
    for name in law.signal_units:
        outputs[name] = damper_outputs[name]
    powers = [tyre * vo, damper_dynamic * stroke_velocity, ct * (v1 - vo) ** 2]
    return [v1, a1, v2, a2, *internal_rates], outputs, powers


class SymbolicQuarterCar:
    """Scaled CasADi rates, work rates and outputs for one damper and road structure.

    The car is an SX function of the road's height and velocity; the DAE calls it with the road's
    profile in the road's symbol type (:attr:`Road.symbol`): inlined into one SX graph for a
    closed-form road, called from an MX graph for a road that looks its samples up by index.
    """

    def __init__(self, law, road: Road, lift_off: bool = False):
        self.scales = VEHICLE_SCALES + tuple(law.internal_scales)
        self.output_names = OUTPUT_NAMES + tuple(law.signal_units)
        n_v, n_d, n_r = 5, len(law.values), road.values.size
        z = ca.SX.sym("z", len(self.scales))
        state = [z[i] * s for i, s in enumerate(self.scales)]
        xo, vo, pv = ca.SX.sym("xo"), ca.SX.sym("vo"), ca.SX.sym("p_vehicle_damper", n_v + n_d)
        rates, outputs, powers = quarter_car_equations(state, xo, vo, pv[:n_v], law, pv[n_v:],
                                                       static_damper_force(law, pv[n_v:]), lift_off)
        rates_scaled = ca.vertcat(*[r / s for r, s in zip(rates, self.scales)], *[w / WORK_SCALE for w in powers])
        self.rates = ca.Function("quarter_car_rates", [z, xo, vo, pv], [rates_scaled])  # [zdot; work rates]
        # outputs take the road as inputs (sampled in numpy): no road parameters in the map
        self.outputs = ca.Function("outputs", [z, xo, vo, pv], [ca.vertcat(*[outputs[k] for k in self.output_names])])
        symbol = road.symbol
        self.z, self.t, self.p = symbol.sym("z", len(self.scales)), symbol.sym("t"), symbol.sym("p", n_v + n_d + n_r)
        self.rates_of_time = self.rates(self.z, *road.profile_at(self.t, self.p, n_v + n_d), self.p[:n_v + n_d])
        p0 = ca.SX.sym("p", n_v + n_d + n_r)
        internal0 = law.initial_internal(p0[n_v:n_v + n_d])
        z0 = [0.0] * 4 + [q / s for q, s in zip(internal0, law.internal_scales)] + [0.0] * len(WORK_NAMES)
        self.initial = ca.Function("z0", [p0], [ca.vertcat(*z0)])  # at rest, no work done yet

    def integrator(self, grid: tuple[float, ...], settings: SolverSettings, max_step: float | None) -> ca.Function:
        """States ``[z; work / WORK_SCALE]`` on ``grid``; parameters ``[vehicle; damper; road]``;
        steps of at most ``max_step`` [s] (the road's, if it has quiet stretches)."""
        work = type(self.z).sym("work", len(WORK_NAMES))
        dae = {"x": ca.vertcat(self.z, work), "t": self.t, "p": self.p, "ode": ca.cse(self.rates_of_time)}
        options = {} if max_step is None else {"max_step_size": max_step}
        return build_integrator("quarter_car", settings, dae, grid[0], grid, options)


_SYMBOLIC: dict[tuple, SymbolicQuarterCar] = {}
_INTEGRATORS: dict[tuple, ca.Function] = {}
_CACHE_SIZE = 16


def _cached(cache: dict, key, build):
    if key not in cache:
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = build()
    return cache[key]


def time_grid(duration: float, sample_rate: float) -> tuple[float, ...]:
    """Output times ``0, 1/rate, ..., duration`` [s]."""
    if duration <= 0 or sample_rate <= 0:
        raise InputError(f"duration ({duration:g} s) and sample rate ({sample_rate:g} Hz) must be positive")
    n = int(round(duration * sample_rate))
    if n < 1:
        raise InputError(f"duration {duration:g} s at {sample_rate:g} Hz gives no output sample after t = 0; "
                         "lengthen the duration or raise the sample rate")
    return tuple(float(t) for t in np.linspace(0.0, n / sample_rate, n + 1))


class QuarterCar:
    """A quarter car with a damper: a law (:class:`NonlinearDamper`, :class:`LinearDamper`), damper
    parameters, an identified model or a linear coefficient [N s/m] (:func:`as_damper_law`); with
    ``tyre_lift_off`` the wheel may leave the road (default: the linear tyre stays attached)."""

    def __init__(self, vehicle: VehicleParameters | None = None, damper=None,
                 settings: SolverSettings | None = None, tyre_lift_off: bool = False):
        self.tyre_lift_off = bool(tyre_lift_off)
        self.vehicle = vehicle if vehicle is not None else VehicleParameters()
        self.damper = as_damper_law(damper)
        self.settings = settings if settings is not None else SolverSettings(rtol=1e-7, atol=1e-8)
        self.vehicle_values = np.array(list(flatten(self.vehicle).values()))

    def symbolic(self, road: Road) -> SymbolicQuarterCar:
        key = (self.damper.structure, road.structure, self.tyre_lift_off)
        return _cached(_SYMBOLIC, key, lambda: SymbolicQuarterCar(self.damper, road, self.tyre_lift_off))

    def parameter_vector(self, road: Road) -> np.ndarray:
        return np.concatenate([self.vehicle_values, self.damper.values, road.values])

    def simulate(self, road: Road, duration: float | None = None, sample_rate: float = 1000.0) -> QuarterCarResult:
        """Response to ``road`` from rest over ``duration`` [s] (default: the road's end + 3 s for a
        step or bump, the road's length otherwise), sampled at ``sample_rate`` [Hz]."""
        if duration is None:
            duration = road.end + 3.0 if road.transient else road.end
        if duration > road.defined_until * (1 + 1e-12):
            raise InputError(f"the {road.kind} road is sampled until {road.defined_until:g} s: simulate at most "
                             f"that long (duration {duration:g} s), or make the road longer")
        grid = time_grid(duration, sample_rate)
        t0 = _time.perf_counter()
        symbolic = self.symbolic(road)  # the symbolic model is part of the one-off build
        key = (self.damper.structure, road.structure, self.tyre_lift_off, grid, self.settings, road.max_step)
        integrator = _cached(_INTEGRATORS, key, lambda: symbolic.integrator(grid, self.settings, road.max_step))
        build = _time.perf_counter() - t0
        p = self.parameter_vector(road)
        t0 = _time.perf_counter()
        try:
            sol = call_quietly(integrator, x0=symbolic.initial(p), p=p)
        except RuntimeError as err:
            raise IntegratorError(f"{self.settings.method.upper()} failed on the quarter car "
                                  f"({road.kind} road): {failure_reason(err)}; {self.damper.failure_hint}") from None
        wall = _time.perf_counter() - t0
        states = np.asarray(sol["xf"])
        n = len(symbolic.scales)
        z = states[:n]
        time = np.asarray(grid)
        xo, vo = road.sample(time)
        p_car = p[:p.size - road.values.size]
        out = np.asarray(symbolic.outputs.map(time.size)(z, xo[None, :], vo[None, :], p_car))
        signals = {name: out[i] for i, name in enumerate(symbolic.output_names)}
        work = {name: states[n + i] * WORK_SCALE for i, name in enumerate(WORK_NAMES)}
        return QuarterCarResult(time=time, signals=signals, work=work, road=road, vehicle=self.vehicle,
                                damper=self.damper.describe(), integrator=self.settings.method,
                                build_time_s=build, wall_time_s=wall, warnings=self.damper.warnings(signals),
                                tyre_lift_off=self.tyre_lift_off, damper_summary=self.damper.summary(signals),
                                signal_units={**SIGNAL_UNITS, **self.damper.signal_units})


def linear_quarter_car(damping: float, rebound: float | None = None, vehicle: VehicleParameters | None = None,
                       settings: SolverSettings | None = None) -> QuarterCar:
    """A quarter car with a linear damper of ``damping`` [N s/m] (``rebound`` if asymmetric)."""
    return QuarterCar(vehicle, LinearDamper(damping, rebound), settings)


__all__ = ["QuarterCar", "LinearDamper", "NonlinearDamper", "linear_quarter_car", "quarter_car_equations",
           "static_damper_force"]
