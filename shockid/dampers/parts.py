"""Hydraulic building blocks shared by the topologies, so that a topology is wiring.

Every function takes a :class:`~shockid.dampers.base.ParameterView` ``p`` and the dotted name of
the group it reads (``"rebound_valve"``), and works with numbers and CasADi symbols alike.
Sign conventions: ``dp_open`` is the pressure difference in a valve's opening direction; a mass
flow from ``a`` to ``b`` is positive when it goes from ``a`` to ``b``. ``temperature`` [K] is the
oil and gas temperature (a parameter, an input or a state: :mod:`shockid.dampers.base`);
``temperature_rate`` [K/s] its rate, which expands the oil in the chamber mass balances.
"""

from __future__ import annotations

import math

from shockid.dampers.components import P_ATM
from shockid.physics.disc import curtain_area, edge_deflection, stack_rigidity, valve_lift
from shockid.physics.friction import seal_friction
from shockid.physics.gas_temperature import gas_pressure_at
from shockid.physics.laminar import bleed_passage_mass_flow, laminar_orifice_mass_flow, orifice_hydraulic_diameter
from shockid.physics.oil import effective_bulk_modulus, oil_density
from shockid.physics.orifice import parallel_area, series_area
from shockid.physics.plate_large import large_edge_deflection
from shockid.physics.smooth import clip, exp, one_way_switch, smooth_max0, smooth_ramp
from shockid.physics.stack import crossover_stack_deflection, stack_deflection
from shockid.physics.viscosity import bulk_modulus_at, dynamic_viscosity, kinematic_viscosity, oil_density_at


def oil_constants(p, temperature) -> tuple:
    """``(density, bulk modulus, entrained air, p_atm)`` at ``temperature``: the arguments of the oil laws."""
    t_ref = p["thermal.reference_temperature"]
    return (oil_density_at(temperature, p["oil.density"], t_ref, p["oil.thermal_expansion"]),
            bulk_modulus_at(temperature, p["oil.bulk_modulus"], t_ref, p["oil.bulk_modulus_decay"]),
            p["oil.entrained_air"], P_ATM)


def density(p, pressure, temperature):
    """Oil density [kg/m^3] at absolute ``pressure`` [Pa] and ``temperature`` [K]."""
    return oil_density(pressure, *oil_constants(p, temperature))


def expansion_of(p, pressure, temperature):
    """``-d ln(rho) / dT`` [1/K] of the oil (with its air) at fixed ``pressure``: the volume it gains per kelvin."""
    rho_liquid, bulk, _, _ = oil_constants(p, temperature)
    expansion = p["oil.thermal_expansion"] / (1.0 - p["oil.thermal_expansion"]
                                              * (temperature - p["thermal.reference_temperature"]))
    liquid_share = exp(-(pressure - P_ATM) / bulk) / rho_liquid * density(p, pressure, temperature)
    return expansion - liquid_share * p["oil.bulk_modulus_decay"] * (pressure - P_ATM) / bulk


def gas_pressure_of(p, temperature, volume):
    """Absolute gas pressure [Pa] at ``volume`` [m^3]: ``p_ref (T / T_ref) (V0 / V)^n``, the charge
    ``p_ref`` stated at mid-stroke (``geometry.gas_volume``) and the reference temperature."""
    return gas_pressure_at(temperature, volume, p["gas.charge_pressure"] + P_ATM,
                           p["thermal.reference_temperature"], p["geometry.gas_volume"], p["gas.polytropic_exponent"])


def gas_at_rest(p, temperature, oil_volume):
    """``(absolute pressure [Pa], gas volume [m^3])`` at rest at mid-stroke at ``temperature``.

    The damper is filled and charged at the reference temperature; at ``temperature`` its
    ``oil_volume`` [m^3] (the oil that can move the gas) has expanded into the gas volume by
    ``V (rho_ref / rho(T) - 1)``. At the reference temperature this is the charge at ``geometry.gas_volume``.
    """
    rho_t = oil_density_at(temperature, p["oil.density"], p["thermal.reference_temperature"],
                           p["oil.thermal_expansion"])
    volume = p["geometry.gas_volume"] - oil_volume * (p["oil.density"] / rho_t - 1.0)
    return gas_pressure_of(p, temperature, volume), volume


def piston_areas(p) -> tuple:
    """``(bore area, rod area)`` [m^2] from ``geometry.bore`` and ``geometry.rod``."""
    return math.pi / 4 * p["geometry.bore"] ** 2, math.pi / 4 * p["geometry.rod"] ** 2


def face_stack(p, valve: str) -> list:
    """``[(outer radius [m], thickness [m])]`` of ``valve``'s face stack (``stack``), face shim first:
    at ``stack_diameters``, or every shim at the seat radius ``outer_radius`` when none are given."""
    thicknesses, diameters = p.items(f"{valve}.stack"), p.items(f"{valve}.stack_diameters")
    if diameters:
        return [(d / 2, t) for d, t in zip(diameters, thicknesses)]
    return [(p[f"{valve}.outer_radius"], t) for t in thicknesses]


def has_crossover(p, valve: str) -> bool:
    """Whether ``valve``'s stack has a crossover gap (decided by the structure: ``crossover_diameter`` given)."""
    return bool(p.items(f"{valve}.crossover_diameter"))


def disc_deflection(p, valve: str, pressure):
    """Face-edge deflection [m] of ``valve``'s stack under a uniform ``pressure`` [Pa].

    A crossover stack (``crossover_diameter`` given) is the face stack, the crossover gap and the
    ramp shims of :func:`shockid.physics.stack.crossover_stack_deflection` (linear; the knee rounded
    over ``smoothing.switch_pressure``, the width of the valves' one-way switch). A tapered stack
    (``stack_diameters`` given) is the stepped plate of :mod:`shockid.physics.stack` (linear, full
    contact); a stack at the seat diameter blends the linear plate with the large-deflection law by
    ``membrane`` (0: linear, the seed's; 1: membrane stiffening).
    """
    nu, modulus = p["shim_material.poisson_ratio"], p["shim_material.youngs_modulus"]
    a, b, thicknesses = p[f"{valve}.outer_radius"], p[f"{valve}.clamp_radius"], p.items(f"{valve}.stack")
    if has_crossover(p, valve):
        crossover = (p.items(f"{valve}.crossover_diameter")[0] / 2, p.items(f"{valve}.crossover_thickness")[0])
        rear = [(d / 2, t) for d, t in zip(p.items(f"{valve}.ramp_diameters"), p.items(f"{valve}.ramp_stack"))]
        return crossover_stack_deflection(pressure, b, face_stack(p, valve), crossover, rear, modulus, nu,
                                          p["smoothing.switch_pressure"])
    if p.items(f"{valve}.stack_diameters"):
        return stack_deflection(pressure, b, face_stack(p, valve), modulus, nu)
    linear = edge_deflection(pressure, a, b, stack_rigidity(modulus, nu, thicknesses), nu)
    large = large_edge_deflection(pressure, a, b, thicknesses, modulus, nu)
    return linear + p[f"{valve}.membrane"] * (large - linear)


def disc_lift(p, valve: str, dp_open):
    """Lift [m] of ``valve``'s stack when the pressure difference in its opening direction is ``dp_open``."""
    w = disc_deflection(p, valve, p[f"{valve}.loading_factor"] * dp_open)
    return valve_lift(w, p[f"{valve}.preload"], p["smoothing.lift_width"])


def disc_area(p, valve: str, dp_open):
    """One-way curtain area [m^2] (seed A_k): open for ``dp_open > 0``, closed otherwise; and the lift."""
    lift = one_way_switch(dp_open, p["smoothing.switch_pressure"]) * disc_lift(p, valve, dp_open)
    return curtain_area(p[f"{valve}.outer_radius"], lift), lift


def gap_area(p, gap: str, dp_close):
    """Circumferential gap area [m^2] (seed A_B, A_C) that shrinks as ``dp_close > 0`` deflects its shim."""
    nu = p["shim_material.poisson_ratio"]
    t = p[f"{gap}.thickness"]
    rigidity = stack_rigidity(p["shim_material.youngs_modulus"], nu, [t])
    w = edge_deflection(p[f"{gap}.loading_factor"] * dp_close, p[f"{gap}.outer_radius"],
                        p[f"{gap}.clamp_radius"], rigidity, nu)
    closing = one_way_switch(dp_close, p["smoothing.switch_pressure"]) * w
    return math.pi * p[f"{gap}.diameter"] * smooth_max0(t - closing, p["smoothing.lift_width"])


def adjuster_area(p, valve: str):
    """Bleed area [m^2] the clicker adds: the click table interpolated at ``clicks``, or
    ``area_per_click * clicks`` without a table."""
    clicks = p[f"{valve}.clicks"]
    table = p.items(f"{valve}.click_table")
    if not table:
        return p[f"{valve}.area_per_click"] * clicks
    area = table[0]
    for k in range(1, len(table)):
        area = area + (table[k] - table[k - 1]) * clip(clicks - (k - 1), 0.0, 1.0)
    return area


def has_bleed_passage(p, valve: str) -> bool:
    """Whether ``valve``'s fixed bleed is a long passage (``bleed_length`` given) rather than a sharp hole."""
    return bool(p.items(f"{valve}.bleed_length"))


def bleed_area(p, valve: str):
    """Open bleed area [m^2] of ``valve`` in its path: the fixed bleed (unless it is a long passage,
    see :func:`mass_flow`) plus its adjuster."""
    fixed = 0.0 if has_bleed_passage(p, valve) else p[f"{valve}.bleed_area"]
    return fixed + adjuster_area(p, valve)


def valve_path(p, valve: str, dp_open, parallel=(), series=()):
    """Area [m^2] of a valve path and the stack's lift [m]: the curtain, the bleed and ``parallel``
    areas side by side, then the valve's ports and ``series`` areas in series (a long bleed passage
    is not in it: :func:`mass_flow` adds its flow)."""
    curtain, lift = disc_area(p, valve, dp_open)
    inlet = parallel_area([curtain, bleed_area(p, valve), *parallel]) if parallel else curtain + bleed_area(p, valve)
    return series_area([inlet, *p.items(f"{valve}.port_areas"), *series]), lift


def upwind(rho_a, rho_b, dp_ab, width):
    """Density of the upstream side for a flow driven by ``dp_ab = p_a - p_b``."""
    return rho_b + (rho_a - rho_b) * one_way_switch(dp_ab, width)


def viscosity(p, rho, temperature):
    """Dynamic viscosity [Pa s] of oil of density ``rho`` at ``temperature`` (ASTM D341 from the two points)."""
    return dynamic_viscosity(kinematic_viscosity(temperature, p["oil.viscosity_40C"], p["oil.viscosity_100C"]), rho)


def mass_flow(p, area, p_a, p_b, rho_a, rho_b, temperature, bleeds=()):
    """Mass flow [kg/s] from ``a`` to ``b`` through ``area`` [m^2] with the upstream density, plus the
    long bleed passages of the valves named in ``bleeds`` (in parallel); and that density.

    The Reynolds-dependent law of :mod:`shockid.physics.laminar` on the path's area and its hydraulic
    diameter ``sqrt(4 A / pi)``, regularised by ``smoothing.orifice_transition_pressure``; its viscous
    resistance is scaled by ``thermal.laminar_flow`` (0: exactly the seed's turbulent law).
    """
    dp = p_a - p_b
    rho = upwind(rho_a, rho_b, dp, p["smoothing.switch_pressure"])
    mu, cd = viscosity(p, rho, temperature), p["cd"]
    options = {"transition_pressure": p["smoothing.orifice_transition_pressure"], "laminar": p["thermal.laminar_flow"]}
    flow = laminar_orifice_mass_flow(cd, area, orifice_hydraulic_diameter(area), dp, rho, mu, **options)
    for valve in bleeds:
        if has_bleed_passage(p, valve):
            flow = flow + bleed_passage_mass_flow(cd, orifice_hydraulic_diameter(p[f"{valve}.bleed_area"]),
                                                  p.items(f"{valve}.bleed_length")[0], dp, rho, mu, **options)
    return flow, rho


def chamber_pressure_rate(p, pressure, volume, mass_inflow, volume_rate, temperature, temperature_rate=0.0):
    """dp/dt [Pa/s] of a chamber: ``d(rho V)/dt = mass inflow`` with ``rho(p, T)``, so
    ``dp/dt = B_eff (inflow / (rho V) - dV/dt / V + e dT/dt)``, ``e = -d ln(rho)/dT`` the expansion."""
    oil = oil_constants(p, temperature)
    rate = mass_inflow / (oil_density(pressure, *oil) * volume) - volume_rate / volume
    if not (isinstance(temperature_rate, float) and temperature_rate == 0.0):
        rate = rate + expansion_of(p, pressure, temperature) * temperature_rate
    return effective_bulk_modulus(pressure, *oil) * rate


def sliding_piston_velocity(p, piston: str, dp):
    """Velocity [m/s] of a floating (dividing) piston pushed by ``dp`` [Pa] from the oil to the gas.

    The inverse of ``F = F_c sign(v) + c v``: ``v = (smooth_max0(A dp - F_c) - smooth_max0(-A dp - F_c)) / c``.
    """
    area = math.pi / 4 * p[f"{piston}.diameter"] ** 2
    push, breakaway = area * dp, p[f"{piston}.friction"]
    width = area * p["smoothing.switch_pressure"]
    return (smooth_max0(push - breakaway, width) - smooth_max0(-push - breakaway, width)) / p[f"{piston}.seal_damping"]


def sliding_piston_area(p, piston: str):
    return math.pi / 4 * p[f"{piston}.diameter"] ** 2


def rod_friction(p, velocity):
    """Seal friction [N], compression-positive (it resists the motion)."""
    return seal_friction(velocity, p["friction.coulomb_force"], p["friction.transition_velocity"])


def end_stop_penetrations(p, stroke) -> tuple:
    """How far [m] the stroke is into the bump stop and into the rebound stop (>= 0, exactly 0 off contact)."""
    width = p["end_stops.contact_width"]
    return (smooth_ramp(stroke - p["end_stops.bump_clearance"], width),
            smooth_ramp(-stroke - p["end_stops.rebound_clearance"], width))


def end_stop_force(p, stroke):
    """Force [N] of the end stops, compression-positive: ``k s (1 + (s / L)^2)`` in each stop."""
    bump, rebound = end_stop_penetrations(p, stroke)
    bump_force = p["end_stops.bump_stiffness"] * bump * (1 + (bump / p["end_stops.bump_length"]) ** 2)
    rebound_force = p["end_stops.rebound_stiffness"] * rebound * (1 + (rebound / p["end_stops.rebound_length"]) ** 2)
    return bump_force - rebound_force
