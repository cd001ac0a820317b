"""Start values read from the data, and a fit that restarts when it ends far above the noise.

The loop of a sine test is read as ``F = F0 + k x + D(v)``: the static force ``F0`` (gas force
``p_gauge A_rod`` plus any load-cell offset), a gas stiffness ``k`` and a damping force ``D`` that
depends on the velocity only, with a jump ``2 F_c`` at ``v = 0`` (seal friction). Each loop is
regressed on ``[1, x, sign(v), hat functions of v that vanish at v = 0]``; ``x`` and ``v`` are
separable because every velocity occurs at two strokes ``+-x``. The damping curves ``D(|v|)`` of
all loops, pooled per direction and binned, give three features per direction: the force below
the knee (the bleed), at the knee (the crack pressure, set by the preload) and at the top of the
tested range (the stack stiffness); the knee is the break of a two-segment fit.

The start is *calibrated through the model*, so it works for every topology: the model is run on
the same loops, the same features are read off its forces, and each parameter is moved until its
feature matches the data's (a secant iteration per parameter, all at once, from exponents of the
orifice and plate laws: ``D_low ~ A_bleed^-2``, ``D_knee ~ preload^(1/2)``, ``D_high ~ stack``).
Only names every topology shares are moved: ``gas.charge_pressure``, ``friction.coulomb_force``,
``rebound_valve.*``, ``compression_valve.*`` and, when the tests span gas charges,
``geometry.rod``; the load-cell offset is returned for the caller (``rig.force_offset``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shockid.core.errors import IntegratorError
from shockid.core.params import field_specs, flatten, with_values
from shockid.fitting.loop_model import loop_forces
from shockid.fitting.loops import SineLoop
from shockid.simulation.settings import SolverSettings

GAS = "gas.charge_pressure"
FRICTION = "friction.coulomb_force"
ROD = "geometry.rod"
MAX_ROD_SHARE = 0.9  # a rod diameter read from the data above this share of the bore is not believed
OFFSET = "rig.force_offset"
VALVES = {"compression": "compression_valve", "rebound": "rebound_valve"}
HATS_PER_SIDE = 8  # hat functions of v per direction in the loop regression
BINS = 12  # bins of |v| of the pooled damping curves
ITERATIONS = 8  # calibration sweeps (one model evaluation each)
TOLERANCE = 0.02  # relative feature mismatch at which the calibration stops
MAX_STEP = math.log(4.0)  # largest change of a log parameter per sweep
CALIBRATION_LOOPS = 3  # loops the model is run on while calibrating (lowest, middle, highest speed)
START_SETTINGS = SolverSettings(rtol=1e-6, atol=1e-8)
MIN_GAS_FORCE_SHARE = 0.1  # F0 below this share of the start's gas force: an offset, not the gas
RESTART_FACTOR = 3.0  # a fit ending above this multiple of the noise level is restarted
REVERSAL_BAND = 1e-6  # |v| below this share of the peak velocity is at a reversal (1.6e-7 cycles from it)


@dataclass(frozen=True)
class LoopStatics:
    """Static part of one loop: force at mid-stroke at rest ``F0`` [N], gas stiffness ``k`` [N/m],
    Coulomb friction ``F_c`` [N] (half the jump at the reversals)."""

    static_force: float
    stiffness: float
    friction: float


def loop_velocity(loop: SineLoop) -> np.ndarray:
    """Velocity [m/s] of every point of a loop (compression-positive), from its phase; exactly 0 at
    points within ``REVERSAL_BAND`` of a stroke reversal (a rig sampling 4N times a cycle puts points
    on the reversals, where the phase's rounding alone would pick the sign of the friction)."""
    v = loop.peak_velocity * np.cos(2 * np.pi * loop.phase)
    v[np.abs(v) < REVERSAL_BAND * loop.peak_velocity] = 0.0
    return v


def _hat_basis(v: np.ndarray, peak: float) -> np.ndarray:
    """Hat functions on ``HATS_PER_SIDE`` nodes per direction, none at ``v = 0`` (so ``D(0) = 0``)."""
    nodes = np.linspace(-peak, peak, 2 * HATS_PER_SIDE + 1)
    width = nodes[1] - nodes[0]
    columns = [np.clip(1 - np.abs(v - node) / width, 0, None) for node in nodes if node != 0.0]
    return np.column_stack(columns)


def loop_statics(loop: SineLoop, force: np.ndarray | None = None) -> tuple[LoopStatics, np.ndarray]:
    """Regress a loop (or ``force`` at its points) on ``[1, x, sign v, hats(v)]``; the statics and
    the damping force ``D = F - F0 - k x`` at every point [N]."""
    force = loop.force if force is None else force
    x, v = loop.displacement, loop_velocity(loop)
    design = np.column_stack([np.ones_like(x), x, np.sign(v), _hat_basis(v, loop.peak_velocity)])
    coefficients, *_ = np.linalg.lstsq(design, force, rcond=None)
    statics = LoopStatics(float(coefficients[0]), float(coefficients[1]), float(coefficients[2]))
    return statics, force - statics.static_force - statics.stiffness * x


@dataclass(frozen=True)
class Features:
    """What the calibration matches: statics per loop and the binned damping curves per direction
    (``curves[direction]`` = magnitude of ``D - F_c`` [N] at the bin centres ``speeds`` [m/s])."""

    statics: list[LoopStatics]
    speeds: np.ndarray
    curves: dict[str, np.ndarray]

    peak_velocities: np.ndarray

    @property
    def friction(self) -> float:
        return float(np.median([s.friction for s in self.statics]))

    @property
    def static_weights(self) -> np.ndarray:
        """Weights ``1 / v_peak^2`` of the loops' static forces: the slow loops' reversals are the
        least blurred by the damping and the compliance."""
        w = 1.0 / self.peak_velocities ** 2
        return w / w.sum()


def loop_features(loops: list[SineLoop], forces: list[np.ndarray] | None = None,
                  edges: np.ndarray | None = None) -> Features:
    """:class:`Features` of the loops' measured forces (or of ``forces``), binned on ``edges`` of |v|."""
    forces = [loop.force for loop in loops] if forces is None else forces
    if edges is None:
        edges = np.linspace(0.0, max(loop.peak_velocity for loop in loops), BINS + 1)
    statics, speeds, damping = [], [], []
    for loop, force in zip(loops, forces):
        s, d = loop_statics(loop, force)
        statics.append(s)
        speeds.append(loop_velocity(loop))
        damping.append(d)
    v, d = np.concatenate(speeds), np.concatenate(damping)
    friction = float(np.median([s.friction for s in statics]))
    curves = {}
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        side = sign * v > 0
        bins = np.digitize(sign * v[side], edges) - 1
        values = sign * d[side] - friction
        curves[direction] = np.array([np.median(values[bins == b]) if np.count_nonzero(bins == b) >= 5 else np.nan
                                      for b in range(len(edges) - 1)])
    return Features(statics, 0.5 * (edges[1:] + edges[:-1]), curves,
                    np.array([loop.peak_velocity for loop in loops]))


@dataclass(frozen=True)
class Knee:
    """Two-segment fit ``D = s1 min(v, v_k) + s2 max(v - v_k, 0)`` of a damping curve."""

    velocity: float  # m/s
    low_slope: float  # N s/m
    high_slope: float  # N s/m

    @property
    def found(self) -> bool:
        """A knee is a break to a much flatter curve (a valve opening), not the steepening of a bleed."""
        return self.high_slope < 0.5 * self.low_slope


def find_knee(speeds: np.ndarray, curve: np.ndarray) -> Knee | None:
    """Best two-segment fit over the interior bins; ``None`` with fewer than four valid bins."""
    ok = np.isfinite(curve)
    v, d = speeds[ok], curve[ok]
    if v.size < 4:
        return None
    best = None
    for vk in v[1:-1]:
        design = np.column_stack([np.minimum(v, vk), np.maximum(v - vk, 0.0)])
        (s1, s2), *_ = np.linalg.lstsq(design, d, rcond=None)
        sse = float(np.sum((design @ np.array([s1, s2]) - d) ** 2))
        if best is None or sse < best[0]:
            best = (sse, Knee(float(vk), float(s1), float(s2)))
    return best[1]


@dataclass(frozen=True)
class Target:
    """One calibrated parameter: its feature (a mean over bins of one direction's curve, or a
    static), the data's value and the exponent d log(feature) / d log(parameter) assumed at first."""

    name: str
    direction: str  # "compression", "rebound" or "" for a static feature
    bins: np.ndarray  # bool mask over the bins
    exponent: float
    source: str  # what it was read from (for the report)

    def value(self, features: Features) -> float:
        return float(np.nanmean(features.curves[self.direction][self.bins]))


def _damping_targets(data: Features, parameters) -> tuple[list[Target], dict]:
    """Bleed, preload and stack targets per direction, where the tested speeds reach them."""
    flat = flatten(parameters)
    targets, knees = [], {}
    v = data.speeds
    for direction, valve in VALVES.items():
        curve = data.curves[direction]
        knee = find_knee(v, curve)
        knees[direction] = knee
        valid = np.isfinite(curve)
        if not np.any(valid):
            continue
        top = v[valid].max()
        if knee is not None and knee.found:
            low = valid & (v <= 0.7 * knee.velocity)
            at_knee = valid & (v >= 0.8 * knee.velocity) & (v <= 1.5 * knee.velocity)
            high = valid & (v > max(1.5 * knee.velocity, 0.75 * top))
        else:
            # no break in the tested range: the bleed shapes the slow end, the stack the fast end
            low, at_knee, high = valid & (v <= 0.3 * top), np.zeros_like(valid), valid & (v >= 0.7 * top)
        if not np.any(low):
            low = valid & (v <= v[valid].min())
        if f"{valve}.bleed_area" in flat:
            targets.append(Target(f"{valve}.bleed_area", direction, low, -2.0,
                                  f"{direction} damping force below the knee (|v| <= {v[low].max():.3g} m/s)"))
        if np.any(at_knee) and f"{valve}.preload" in flat:
            targets.append(Target(f"{valve}.preload", direction, at_knee, 0.5,
                                  f"{direction} force at the knee ({knee.velocity:.3g} m/s)"))
        if np.any(high) and f"{valve}.stack[0]" in flat:
            targets.append(Target(f"{valve}.stack", direction, high, 1.0,
                                  f"{direction} force at the top speeds (|v| >= {v[high].min():.3g} m/s)"))
    return targets, knees


def _calibration_loops(loops: list[SineLoop]) -> list[int]:
    """Indices of the slowest, a middle and the fastest loop (all of them if few)."""
    order = sorted(range(len(loops)), key=lambda i: loops[i].peak_velocity)
    if len(order) <= CALIBRATION_LOOPS:
        return order
    return sorted({order[0], order[len(order) // 2], order[-1]})


def _log_value(parameters, name: str) -> float:
    """log of a scalar parameter, or of a stack's first shim (a stack is scaled as one factor)."""
    flat = flatten(parameters)
    return math.log(flat[name + "[0]"] if name + "[0]" in flat else flat[name])


def _set_log(parameters, name: str, log_value: float):
    """``parameters`` with ``name`` at ``exp(log_value)`` (a stack scaled so its first shim is that),
    clipped to the parameter's range."""
    flat, specs = flatten(parameters), field_specs(parameters)
    if name + "[0]" in flat:
        stack = getattr(getattr(parameters, name.split(".")[0]), "stack")
        spec = specs[name + "[0]"]
        factor = math.exp(log_value) / stack[0]
        factor = min(max(factor, spec.lower / min(stack)), spec.upper / max(stack))
        return with_values(parameters, {name: tuple(t * factor for t in stack)})
    spec = specs[name]
    return with_values(parameters, {name: float(np.clip(math.exp(log_value), spec.lower, spec.upper))})


def _static_start(data: Features, parameters, conditions, known: set[str]) -> tuple[dict, dict, float]:
    """Gas charge, rod diameter and load-cell offset from the loops' static forces.

    ``F0_i = p_i A_rod + offset``: with known charges that differ between tests, a line through
    ``(p_i, F0_i)`` gives ``A_rod`` (its slope) and the offset (its intercept); with one known
    charge, the offset is the rest; with none, the charge is ``F0 / A_rod`` and the offset zero,
    unless ``F0`` is far below the start's gas force (an unzeroed load cell): then the charge is kept.
    """
    f0 = np.array([s.static_force for s in data.statics])
    charges = np.array([c.get(GAS, parameters.gas.charge_pressure) for c in conditions])
    rod_area = math.pi / 4 * parameters.geometry.rod ** 2
    values, derived = {}, {}
    weights = data.static_weights
    mean_f0 = float(weights @ f0)
    charge_known = GAS in known or any(GAS in c for c in conditions)
    if charge_known and np.ptp(charges) > 0.05 * np.max(charges):
        slope, offset = np.polyfit(charges, f0, 1, w=np.sqrt(weights))
        rod = math.sqrt(4 * slope / math.pi) if slope > 0 else 0.0
        if ROD not in known and 0 < rod < MAX_ROD_SHARE * parameters.geometry.bore:
            values[ROD] = rod
            derived[ROD] = {"value": values[ROD], "unit": "m",
                            "from": "slope of the static force against the stated gas charges (F0 = p A_rod + offset)"}
        else:
            offset = float(weights @ (f0 - charges * rod_area))
            if ROD not in known:
                derived[ROD] = {"value": parameters.geometry.rod, "unit": "m",
                                "from": f"kept: the static forces against the stated charges give {rod * 1e3:.1f} mm, "
                                        f"not within {MAX_ROD_SHARE:.0%} of the bore (load-cell offsets that differ "
                                        "between sessions?)"}
        how = "intercept of the static force against the stated gas charges"
    elif charge_known:
        offset, how = float(weights @ (f0 - charges * rod_area)), "static force minus the stated gas force p A_rod"
    elif mean_f0 < MIN_GAS_FORCE_SHARE * parameters.gas.charge_pressure * rod_area:
        offset = mean_f0 - parameters.gas.charge_pressure * rod_area
        how = (f"static force {mean_f0:.0f} N is below {MIN_GAS_FORCE_SHARE:.0%} of the start's gas force: "
               "an unzeroed load cell; the gas charge is kept")
    else:
        offset, how = 0.0, "assumed zero (one gas charge: the offset and the gas force cannot be told apart)"
        values[GAS] = mean_f0 / rod_area
        derived[GAS] = {"value": values[GAS], "unit": "Pa",
                        "from": f"static force {mean_f0:.1f} N at mid-stroke (loop regression, slow tests first) "
                                "/ rod area, calibrated through the model"}
    derived[OFFSET] = {"value": offset, "unit": "N", "from": how}
    return values, derived, offset


def data_derived_start(loops: list[SineLoop], parameters, conditions: list[dict] | None = None,
                       known=(), settings: SolverSettings = START_SETTINGS):
    """Start values read off ``loops`` through the model (see the module docstring).

    ``conditions``: per loop, the parameter values known for that test (SI, e.g. a plan's
    ``[tests.set]``); ``known``: names the user has stated for every test (kept as given).
    Returns ``(parameters, derived)``: the start (conditions of the first test applied) and, per
    derived name, ``{"value", "unit", "from"}``, with ``rig.force_offset`` [N] for the caller
    and ``"features"``: the static force, gas stiffness and friction of each loop and the knees.
    """
    conditions = [dict(c) for c in conditions] if conditions is not None else [{} for _ in loops]
    known = set(known) | {name for c in conditions for name in c}
    data = loop_features(loops)
    edges = np.linspace(0.0, max(loop.peak_velocity for loop in loops), BINS + 1)
    values, derived, offset = _static_start(data, parameters, conditions, known)
    parameters = with_values(parameters, {k: v for k, v in values.items() if k not in known})
    targets, knees = _damping_targets(data, parameters)
    targets = [t for t in targets if t.name not in known]
    chosen = _calibration_loops(loops)
    sub_loops = [loops[i] for i in chosen]
    data_sub = loop_features(sub_loops, edges=edges)
    for target in targets:  # start a log parameter that sits at zero (a missing preload) off zero
        if _flat_value(parameters, target.name) <= 0:
            parameters = _set_log(parameters, target.name, math.log(1e-5 if "preload" in target.name else 1e-8))
    history: dict[str, list[tuple[float, float]]] = {}
    notes = []
    for sweep in range(ITERATIONS):
        per_loop = [with_values(parameters, conditions[i]) for i in chosen]
        try:
            model = loop_features(sub_loops, loop_forces(per_loop, sub_loops, settings), edges)
        except IntegratorError as err:
            notes.append(f"calibration stopped at sweep {sweep + 1}: {err}")
            break
        updates, worst = _static_updates(data_sub, model, parameters, known, offset, conditions, chosen), 0.0
        for target in targets:
            want, have = target.value(data_sub), target.value(model)
            if not (np.isfinite(want) and np.isfinite(have)) or want <= 0:
                continue
            worst = max(worst, abs(math.log(max(have, 1e-9) / want)))
            log_p = _log_value(parameters, target.name)
            past = history.setdefault(target.name, [])
            past.append((log_p, math.log(max(have, 1e-9))))
            slope = target.exponent
            if len(past) >= 2 and abs(past[-1][0] - past[-2][0]) > 1e-3:
                observed = (past[-1][1] - past[-2][1]) / (past[-1][0] - past[-2][0])
                if observed * target.exponent > 0:
                    slope = math.copysign(min(max(abs(observed), 0.1), 5.0), target.exponent)
            step = float(np.clip((math.log(want) - past[-1][1]) / slope, -MAX_STEP, MAX_STEP))
            updates[target.name] = log_p + step
        static_done = all(abs(_flat_value(parameters, k) - v) <= 0.01 * max(abs(v), 1.0)
                          for k, v in updates.items() if k in (GAS, FRICTION))
        if worst < TOLERANCE and static_done:
            break
        for name, value in updates.items():
            parameters = (_set_log(parameters, name, value) if name not in (GAS, FRICTION)
                          else _set_linear(parameters, name, value))
    for target in targets:
        derived[target.name] = {"value": _flat_value(parameters, target.name), "unit": _unit(parameters, target.name),
                                "from": target.source}
    if GAS in derived:
        derived[GAS]["value"] = parameters.gas.charge_pressure
    if FRICTION not in known:
        derived[FRICTION] = {"value": parameters.friction.coulomb_force, "unit": "N",
                             "from": f"half the force jump at the stroke reversals ({data.friction:.1f} N in the data)"}
    derived["features"] = {
        "tests": [{"name": loop.name, "static_force_N": s.static_force, "gas_stiffness_N_per_m": s.stiffness,
                   "friction_N": s.friction} for loop, s in zip(loops, data.statics)],
        "knees": {d: (None if k is None or not k.found else {"velocity_m_per_s": k.velocity,
                                                           "low_slope_N_s_per_m": k.low_slope,
                                                           "high_slope_N_s_per_m": k.high_slope})
                  for d, k in knees.items()},
        "calibration_tests": [loops[i].name for i in chosen],
        "notes": notes,
    }
    return with_values(parameters, conditions[0]), derived


def _static_updates(data: Features, model: Features, parameters, known, offset, conditions, chosen) -> dict:
    """Additive corrections of the gas charge (static force, less the offset) and the friction."""
    updates = {}
    if GAS not in known:
        rod_area = math.pi / 4 * parameters.geometry.rod ** 2
        gap = data.static_weights @ np.array([d.static_force - offset - m.static_force
                                              for d, m in zip(data.statics, model.statics)])
        updates[GAS] = parameters.gas.charge_pressure + gap / rod_area
    if FRICTION not in known:
        updates[FRICTION] = parameters.friction.coulomb_force + data.friction - model.friction
    return updates


def _flat_value(parameters, name: str) -> float:
    flat = flatten(parameters)
    return flat[name + "[0]"] if name + "[0]" in flat else flat[name]


def _unit(parameters, name: str) -> str:
    specs = field_specs(parameters)
    return (specs.get(name) or specs[name + "[0]"]).unit


def _set_linear(parameters, name: str, value: float):
    spec = field_specs(parameters)[name]
    return with_values(parameters, {name: float(np.clip(value, spec.lower, spec.upper))})


# --- restarts ---------------------------------------------------------------------------------
def noise_level(loops: list[SineLoop], harmonics: int = 60) -> float:
    """Noise estimate as an NRMSE, the RMS over the loops of each loop's force noise over its max |F|.

    A loop's noise is the robust scatter (1.4826 x the median absolute residual, corrected for the
    degrees of freedom) of its samples about a smooth periodic average: a Fourier series in the
    phase with up to ``harmonics`` harmonics (at most one per eight samples); the median ignores
    the few samples at the sharp reversals that the series cannot follow. For a phase-averaged loop:
    its within-bin noise over ``sqrt(samples per point)``.
    """
    levels = []
    for loop in loops:
        if loop.counts is not None:
            noise = loop.force_noise / math.sqrt(float(np.mean(loop.counts)))
        else:
            h = np.arange(1, max(1, min(harmonics, loop.samples // 8)) + 1)
            angle = 2 * np.pi * np.outer(loop.phase, h)
            design = np.column_stack([np.ones(loop.samples), np.cos(angle), np.sin(angle)])
            coefficients, *_ = np.linalg.lstsq(design, loop.force, rcond=None)
            residual = loop.force - design @ coefficients
            dof = loop.samples / (loop.samples - design.shape[1])
            noise = 1.4826 * float(np.median(np.abs(residual))) * math.sqrt(dof)
        levels.append(noise / np.max(np.abs(loop.force)))
    return float(np.sqrt(np.mean(np.square(levels))))


def fit_with_restarts(problem, theta0=None, multistart: int = 4, factor: float = RESTART_FACTOR,
                      seed: int = 0, **options):
    """Fit ``problem`` once; if its RMS NRMSE ends above ``factor`` times the noise level
    (:func:`noise_level`), fit again with ``multistart`` extra seeded starts around the same start
    and keep the better. Returns ``(result, report)``, the report saying whether it restarted and why."""
    from shockid.fitting.problem import fit

    first = fit(problem, theta0=theta0, **options)
    noise = noise_level(problem.loops)
    reached = float(np.sqrt(np.mean([t.nrmse ** 2 for t in first.tests])))
    report = {"noise_nrmse": noise, "first_nrmse": reached, "restarted": False, "threshold": factor * noise}
    if not (reached > factor * noise) or multistart <= 0:
        return first, report
    second = fit(problem, theta0=theta0, multistart=multistart, seed=seed, **options)
    again = float(np.sqrt(np.mean([t.nrmse ** 2 for t in second.tests])))
    report.update(restarted=True, multistart=multistart, restart_nrmse=again,
                  reason=f"the first fit ended at NRMSE {reached:.3g}, above {factor:g} x the noise {noise:.3g}")
    return (second if again < reached else first), report


def start_theta(problem, derived: dict) -> np.ndarray:
    """Scaled start of ``problem`` (built on the derived parameters): zeros, with the load-cell
    offset, when free, at the derived value."""
    theta = np.zeros(problem.theta_size)
    offset = derived.get(OFFSET, {}).get("value", 0.0)
    for k in range(problem.theta_size):
        f = problem.theta_parameter(k)
        if f.name == OFFSET:
            theta[k] = f.theta(offset)
    return theta
