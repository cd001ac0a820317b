"""Parameter groups that every damper topology is built from: oil, gas, shims, valves, stops, temperature.

All values are SI: m, m^2, m^3, Pa, kg/m^3, N, m/s, K (files may give "15 mm^2/s" or "60 C"). A topology's parameter class (one per file in
:mod:`shockid.dampers`) combines these groups with its own geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

from shockid.core.errors import ParameterError
from shockid.core.params import param

P_ATM = 101325.0  # Pa, absolute pressure of the atmosphere
REFERENCE_TEMPERATURE = 293.15  # K (20 C): the gas charge, density and bulk modulus are stated here


@dataclass(frozen=True)
class Oil:
    """Hydraulic oil: density and bulk modulus of the liquid at the reference temperature, entrained
    air at atmospheric pressure, and the temperature laws (docs/temperature.md).

    The viscosity defaults are the bundled damper oil, MIL-PRF-5606H (13.2 and 4.90 mm^2/s); the
    expansion is MIL-H-5606's (The Lee Company); the bulk-modulus decay is an assumption to identify.
    """

    density: float = param(870.0, "kg/m^3", 600.0, 1200.0,
                           doc="liquid density at atmospheric pressure and the reference temperature")
    bulk_modulus: float = param(1.5e9, "Pa", 1e7, 5e9, doc="liquid bulk modulus at the reference temperature")
    entrained_air: float = param(0.0, "1", 0.0, 0.5, log=False,
                                 doc="free-air volume fraction at atmospheric pressure (isothermal bubbles)")
    viscosity_40C: float = param(13.2e-6, "m^2/s", 1e-6, 1e-3, doc="kinematic viscosity at 40 C (ASTM D341 point)")
    viscosity_100C: float = param(4.90e-6, "m^2/s", 5e-7, 2e-4, doc="kinematic viscosity at 100 C (ASTM D341 point)")
    thermal_expansion: float = param(8.28e-4, "1/K", 0.0, 3e-3, log=False, doc="volumetric expansion coefficient")
    bulk_modulus_decay: float = param(5e-3, "1/K", 0.0, 0.05, log=False,
                                      doc="c in B = B_ref exp(-c (T - T_ref)) (assumed)")

    def check(self, prefix: str) -> None:
        if self.viscosity_100C >= self.viscosity_40C:
            raise ParameterError(f"{prefix}viscosity_100C = {self.viscosity_100C * 1e6:g} mm^2/s must be below "
                                 f"{prefix}viscosity_40C = {self.viscosity_40C * 1e6:g} mm^2/s")


@dataclass(frozen=True)
class Thermal:
    """The oil and gas temperature and the flow law's viscosity dependence.

    ``temperature`` is the constant temperature of a test, or the start of a lumped thermal model's
    run (``thermal_mass``); the gas charge, oil density and bulk modulus are stated at
    ``reference_temperature``. ``laminar_flow`` scales the viscous resistance of every restriction:
    1 is the Reynolds-dependent discharge law (viscosity acts), 0 exactly the seed's regularised
    turbulent law (``cd`` with ``smoothing.orifice_transition_pressure``, no viscosity).
    """

    temperature: float = param(REFERENCE_TEMPERATURE, "K", 200.0, 450.0, doc="oil and gas temperature")
    reference_temperature: float = param(REFERENCE_TEMPERATURE, "K", 200.0, 450.0,
                                         doc="temperature of the gas charge, density and bulk modulus")
    laminar_flow: float = param(1.0, "1", 0.0, 1.0, log=False,
                                doc="1: Reynolds-dependent discharge (viscous), 0: the seed's turbulent law")


@dataclass(frozen=True)
class ThermalMass:
    """Lumped thermal model: ``C dT/dt = F v - G (T - T_amb)``; the temperature becomes a state
    that starts at ``thermal.temperature``."""

    heat_capacity: float = param(500.0, "J/K", 1.0, 1e6, doc="heat capacity C of oil, tubes and piston")
    conductance: float = param(1.0, "W/K", 0.0, 1e4, log=False, doc="heat-transfer conductance G to ambient (0: adiabatic)")
    ambient: float = param(REFERENCE_TEMPERATURE, "K", 200.0, 400.0, doc="ambient temperature")


@dataclass(frozen=True)
class Gas:
    """Gas charge (polytropic), stated at the reference temperature (``thermal.reference_temperature``)."""

    charge_pressure: float = param(0.5e6, "Pa", 0.0, 1e7,
                                   doc="gauge pressure at mid-stroke and the reference temperature")
    polytropic_exponent: float = param(1.3, "1", 1.0, 1.67, log=False)


@dataclass(frozen=True)
class ShimMaterial:
    """Elastic constants of the shim discs."""

    youngs_modulus: float = param(206e9, "Pa", 1e9, 500e9)
    poisson_ratio: float = param(0.3, "1", 0.0, 0.49, log=False)


@dataclass(frozen=True)
class Valve:
    """A shim-disc valve: clamped annular stack, curtain at the outer radius, a bleed (with an
    optional clicker adjuster) in parallel with the curtain, and ports in series.

    The adjuster opens ``area_per_click * clicks`` more bleed area (clicks counted open from fully
    closed), or, when ``click_table`` is given, the area of the table interpolated at ``clicks``
    (entry ``k`` is the added area at ``k`` clicks).

    Shims (docs/shims.md): ``stack_diameters`` gives each shim's outer diameter, face first,
    non-increasing, the first at the seat (``2 outer_radius``): a tapered stack, solved as a stepped
    plate in full contact; empty = every shim at the seat diameter. ``membrane`` blends the linear
    plate (0) with the large-deflection law (1: membrane stiffening, cubic). A crossover stack adds,
    behind the face stack, a crossover shim (``crossover_diameter``, ``crossover_thickness``: one
    entry each, the gap that closes) and the ramp shims behind it (``ramp_stack`` thicknesses and
    ``ramp_diameters``, ramp shim first): the stack stiffens when the gap closes
    (:func:`shockid.physics.stack.crossover_stack_deflection`); all four empty = no crossover. ``bleed_length`` (one
    value, or empty): the fixed bleed is a round passage of that length, Hagen-Poiseuille in series
    with its sharp entry, in parallel with the whole valve path; empty = a sharp hole in the path.
    """

    clamp_radius: float = param(5.5e-3, "m", 1e-4, 0.05, doc="inner (clamp) radius b")
    outer_radius: float = param(10.5e-3, "m", 2e-4, 0.06, doc="outer (seat) radius a")
    stack: tuple[float, ...] = param((0.3e-3,), "m", 1e-6, 5e-3, doc="free shim thicknesses, sum t^3")
    preload: float = param(0.0, "m", 0.0, 1e-3, doc="seat preload (lift starts past it)")
    loading_factor: float = param(0.6, "1", 0.01, 1.0, doc="share of the annulus the pressure acts on")
    bleed_area: float = param(0.0, "m^2", 0.0, 1e-4, doc="fixed area, open both ways")
    port_areas: tuple[float, ...] = param((25e-6,), "m^2", 1e-9, 1e-3, doc="holes in series")
    clicks: float = param(0.0, "1", 0.0, 200.0, log=False, doc="adjuster setting, clicks open from closed")
    area_per_click: float = param(0.0, "m^2", 0.0, 1e-5, log=False, doc="bleed area the adjuster adds per click")
    click_table: tuple[float, ...] = param((), "m^2", 0.0, 1e-4, log=False, allow_empty=True,
                                           doc="added bleed area at 0, 1, 2 ... clicks (replaces area_per_click)")
    stack_diameters: tuple[float, ...] = param((), "m", 2e-4, 0.12, allow_empty=True,
                                               doc="outer diameter of each shim, face first (empty: all at the seat)")
    membrane: float = param(0.0, "1", 0.0, 1.0, log=False,
                            doc="0: linear plate, 1: large deflection (membrane stiffening)")
    bleed_length: tuple[float, ...] = param((), "m", 0.0, 0.1, log=False, allow_empty=True,
                                            doc="length of the fixed bleed as a long passage (empty: a sharp hole)")
    crossover_diameter: tuple[float, ...] = param((), "m", 2e-4, 0.12, allow_empty=True,
                                                  doc="outer diameter of the crossover shim (empty: no crossover)")
    crossover_thickness: tuple[float, ...] = param((), "m", 1e-6, 5e-3, allow_empty=True,
                                                   doc="thickness of the crossover shim: the gap that closes")
    ramp_stack: tuple[float, ...] = param((), "m", 1e-6, 5e-3, allow_empty=True,
                                          doc="thicknesses of the shims behind the crossover, ramp shim first")
    ramp_diameters: tuple[float, ...] = param((), "m", 2e-4, 0.12, allow_empty=True,
                                              doc="outer diameter of each ramp shim, ramp shim first")

    def check(self, prefix: str) -> None:
        if self.clamp_radius >= self.outer_radius:
            raise ParameterError(
                f"{prefix}clamp_radius = {self.clamp_radius:g} m must be smaller than "
                f"{prefix}outer_radius = {self.outer_radius:g} m"
            )
        self._check_shims(prefix)
        if len(self.bleed_length) > 1:
            raise ParameterError(f"{prefix}bleed_length holds one length (or none), got {len(self.bleed_length)}")
        if self.click_table and self.clicks > len(self.click_table) - 1:
            raise ParameterError(f"{prefix}clicks = {self.clicks:g} is beyond {prefix}click_table, which "
                                 f"covers 0 to {len(self.click_table) - 1} clicks")

    def _check_shims(self, prefix: str) -> None:
        self._check_stack_diameters(prefix)
        self._check_crossover(prefix)

    def _check_stack_diameters(self, prefix: str) -> None:
        d = self.stack_diameters
        if not d:
            return
        if self.membrane > 0:
            raise ParameterError(f"{prefix}membrane = {self.membrane:g} with {prefix}stack_diameters: a tapered stack "
                                 "is solved as a linear plate only (docs/shims.md); set membrane = 0")
        if len(d) != len(self.stack):
            raise ParameterError(f"{prefix}stack_diameters holds {len(d)} diameters for the {len(self.stack)} "
                                 f"shims of {prefix}stack (one per shim, face first)")
        if abs(d[0] - 2 * self.outer_radius) > 1e-6 * d[0]:
            raise ParameterError(f"{prefix}stack_diameters[0] = {d[0] * 1e3:g} mm (the face shim) must be the seat "
                                 f"diameter 2 {prefix}outer_radius = {2e3 * self.outer_radius:g} mm")
        for i in range(1, len(d)):
            if d[i] > d[i - 1]:
                raise ParameterError(f"{prefix}stack_diameters[{i}] = {d[i] * 1e3:g} mm is larger than the shim in "
                                     f"front of it ({d[i - 1] * 1e3:g} mm): write a crossover stack with "
                                     f"{prefix}crossover_diameter, {prefix}crossover_thickness, {prefix}ramp_stack "
                                     f"and {prefix}ramp_diameters (docs/shims.md)")
            if d[i] <= 2 * self.clamp_radius:
                raise ParameterError(f"{prefix}stack_diameters[{i}] = {d[i] * 1e3:g} mm must exceed the clamp "
                                     f"diameter {2e3 * self.clamp_radius:g} mm")

    def _check_crossover(self, prefix: str) -> None:
        diameter, thickness, ramp, ramp_d = (self.crossover_diameter, self.crossover_thickness, self.ramp_stack,
                                             self.ramp_diameters)
        if not (diameter or thickness or ramp or ramp_d):
            return
        for name, value in (("crossover_diameter", diameter), ("crossover_thickness", thickness)):
            if len(value) != 1:
                raise ParameterError(f"{prefix}{name} holds {len(value)} values: a crossover stack needs one "
                                     f"{prefix}crossover_diameter and one {prefix}crossover_thickness "
                                     "(or neither, and no ramp shims)")
        if not ramp:
            raise ParameterError(f"{prefix}ramp_stack is empty: a crossover needs at least one ramp shim behind it")
        if len(ramp_d) != len(ramp):
            raise ParameterError(f"{prefix}ramp_diameters holds {len(ramp_d)} diameters for the {len(ramp)} "
                                 f"shims of {prefix}ramp_stack (one per ramp shim, ramp shim first)")
        if self.membrane > 0:
            raise ParameterError(f"{prefix}membrane = {self.membrane:g} with a crossover: a crossover stack is "
                                 "solved as a linear plate only (docs/shims.md); set membrane = 0")
        cross = diameter[0]
        if cross <= 2 * self.clamp_radius:
            raise ParameterError(f"{prefix}crossover_diameter[0] = {cross * 1e3:g} mm must exceed the clamp "
                                 f"diameter {2e3 * self.clamp_radius:g} mm")
        face = min(self.stack_diameters) if self.stack_diameters else 2 * self.outer_radius
        for i, d in enumerate(ramp_d):
            if d <= cross:
                raise ParameterError(f"{prefix}ramp_diameters[{i}] = {d * 1e3:g} mm must be larger than "
                                     f"{prefix}crossover_diameter[0] = {cross * 1e3:g} mm (the gap is the crossover "
                                     "shim's thickness between the face stack and the ramp shims)")
            if i and d > ramp_d[i - 1]:
                raise ParameterError(f"{prefix}ramp_diameters[{i}] = {d * 1e3:g} mm is larger than the ramp shim "
                                     f"in front of it ({ramp_d[i - 1] * 1e3:g} mm): ramp diameters must not increase")
            if d > face * (1 + 1e-9):
                raise ParameterError(f"{prefix}ramp_diameters[{i}] = {d * 1e3:g} mm is larger than the smallest "
                                     f"face shim ({face * 1e3:g} mm): ramp shims must not reach beyond the face "
                                     "stack")


@dataclass(frozen=True)
class DeflectionGap:
    """A circumferential gap that a disc closes by negative deflection (seed A_B, A_C)."""

    diameter: float = param(20e-3, "m", 1e-4, 0.1, doc="effective gap diameter D")
    thickness: float = param(0.1e-3, "m", 1e-6, 5e-3, doc="shim thickness t, also the open gap height")
    outer_radius: float = param(11e-3, "m", 2e-4, 0.06, doc="outer contact radius of the shim")
    clamp_radius: float = param(6.5e-3, "m", 1e-4, 0.05, doc="inner contact radius of the shim")
    loading_factor: float = param(0.6, "1", 0.01, 1.0)

    def check(self, prefix: str) -> None:
        if self.clamp_radius >= self.outer_radius:
            raise ParameterError(f"{prefix}clamp_radius = {self.clamp_radius:g} m must be smaller than "
                                 f"{prefix}outer_radius = {self.outer_radius:g} m")


@dataclass(frozen=True)
class SlidingPiston:
    """A floating or dividing piston between oil and gas: breakaway friction and a viscous seal.

    Its velocity is the inverse of the friction law ``F = F_c sign(v) + c v``: it moves only once
    the pressure difference across it exceeds ``friction / area`` (smoothly).
    """

    diameter: float = param(0.036, "m", 0.005, 0.2, doc="piston diameter")
    friction: float = param(0.0, "N", 0.0, 2e3, log=False, doc="breakaway (Coulomb) friction")
    seal_damping: float = param(20.0, "N s/m", 0.1, 1e5, doc="viscous seal coefficient c")


@dataclass(frozen=True)
class Friction:
    """Seal friction: smooth Coulomb law ``F_c tanh(v / v_t)``."""

    coulomb_force: float = param(0.0, "N", 0.0, 5e3, log=False)
    transition_velocity: float = param(5e-3, "m/s", 1e-5, 0.5)


@dataclass(frozen=True)
class EndStops:
    """Bump stop (compression) and rebound stop at the ends of the travel.

    A stop touches at its clearance from mid-stroke and pushes back with ``k s (1 + (s / L)^2)``
    for a penetration ``s``: stiffness ``k`` at contact, hardening as the stop of free length ``L``
    is squeezed (a polyurethane bump stop stiffens about tenfold over its length).
    """

    bump_clearance: float = param(0.07, "m", 1e-3, 1.0, doc="stroke from mid-stroke at which the bump stop touches")
    rebound_clearance: float = param(0.07, "m", 1e-3, 1.0, doc="extension from mid-stroke at which the rebound stop touches")
    bump_stiffness: float = param(2e6, "N/m", 1e2, 1e9, doc="bump stop stiffness at contact")
    rebound_stiffness: float = param(1e6, "N/m", 1e2, 1e9, doc="rebound stop stiffness at contact")
    bump_length: float = param(0.006, "m", 1e-4, 0.2, doc="bump stop free length (hardening scale)")
    rebound_length: float = param(0.005, "m", 1e-4, 0.2, doc="rebound stop free length (hardening scale)")
    contact_width: float = param(1e-5, "m", 1e-8, 1e-3, doc="smoothing of the contact (numerical)")

    def check_within(self, travel) -> None:
        """Each stop must be squeezed over its free length before the chambers run out of volume
        (``travel``: a :class:`~shockid.dampers.base.Travel`)."""
        for side, clearance, length, limit, reason in (
                ("bump", self.bump_clearance, self.bump_length, travel.compression, travel.compression_reason),
                ("rebound", self.rebound_clearance, self.rebound_length, travel.rebound, travel.rebound_reason)):
            if clearance + length >= limit:
                raise ParameterError(
                    f"end_stops.{side}_clearance + end_stops.{side}_length = {(clearance + length) * 1e3:.1f} mm "
                    f"must be less than the {limit * 1e3:.1f} mm travel set by {reason}")


@dataclass(frozen=True)
class Smoothing:
    """Widths of the smooth approximations (numerical, not physical)."""

    orifice_transition_pressure: float = param(3e3, "Pa", 1.0, 1e6, doc="laminar-turbulent dp_t")
    lift_width: float = param(2e-6, "m", 1e-9, 1e-4, doc="smooth max(0, w - preload) width")
    switch_pressure: float = param(5e3, "Pa", 1.0, 1e6, doc="one-way valve switch width dp_s")
