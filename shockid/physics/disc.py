"""Shim discs: annular Kirchhoff plate clamped at the inner radius, free at the outer radius.

Edge deflection ``w(a) = K(b/a, nu) q a^4 / D`` (Roark, Table 11.2 case 2L, uniform load ``q``
over the annulus), ``D = E sum(t_i^3) / (12 (1 - nu^2))`` for a stack of free-sliding shims.
"""

from __future__ import annotations

import math

from .smooth import log, smooth_max0


def plate_coefficient(beta, nu):
    """Dimensionless edge-deflection coefficient ``K(beta = b/a, nu)`` of the clamped-free annulus."""
    b2 = beta * beta
    lnb = log(beta)
    numerator = ((7 + 3 * nu) - (1 + 7 * nu) * b2 - (7 - 5 * nu) * b2 * b2 + (1 - nu) * b2 * b2 * b2
                 + 4 * b2 * (5 - nu + (1 + nu) * b2) * lnb - 16 * (1 + nu) * b2 * lnb * lnb)
    return numerator / (64 * ((1 + nu) + (1 - nu) * b2))


def stack_rigidity(youngs_modulus, nu, thicknesses):
    """Flexural rigidity [N m] of a stack of free-sliding shims: ``E sum(t^3) / (12 (1 - nu^2))``."""
    cubes = 0.0
    for t in thicknesses:
        cubes = cubes + t * t * t
    return youngs_modulus * cubes / (12 * (1 - nu * nu))


def edge_deflection(pressure, outer_radius, clamp_radius, rigidity, nu):
    """Deflection [m] of the free outer edge under uniform ``pressure`` [Pa] over the annulus."""
    a = outer_radius
    return plate_coefficient(clamp_radius / a, nu) * pressure * a ** 4 / rigidity


def valve_lift(deflection, preload, width):
    """Lift [m] off the seat: smooth ``max(0, w - preload)`` of smoothing ``width``."""
    return smooth_max0(deflection - preload, width)


def curtain_area(seat_radius, lift):
    """Curtain flow area [m^2] between the lifted disc edge and its seat: ``2 pi r lift``."""
    return 2 * math.pi * seat_radius * lift
