"""Sharp-edged orifice flow with a regularised square root; restriction areas in series and parallel."""

from __future__ import annotations

from .smooth import sqrt


def orifice_mass_flow(cd, area, dp, density, dp_transition):
    """Mass flow [kg/s] from the high to the low side for ``dp = p_up - p_down`` [Pa].

    ``cd A sqrt(2 rho) dp / (dp^2 + dp_t^2)^(1/4)``: the turbulent law ``cd A sqrt(2 rho |dp|)``
    above ``dp_transition``, linear (laminar-like, slope ``cd A sqrt(2 rho / dp_t)``) below it;
    odd in ``dp`` and smooth everywhere.
    """
    return cd * area * sqrt(2.0 * density) * dp / sqrt(sqrt(dp * dp + dp_transition * dp_transition))


def series_area(areas):
    """Equivalent area [m^2] of restrictions in series, ``(sum A_i^-2)^(-1/2)``.

    Written as ``prod A / sqrt(sum_j prod_{i != j} A_i^2)`` (the seed's eq 7 form) so that one
    closed element (area 0) gives 0 without dividing by zero; at most one area may be zero.
    """
    areas = list(areas)
    if len(areas) == 1:
        return areas[0]
    product = 1.0
    for a in areas:
        product = product * a
    denominator = 0.0
    for j in range(len(areas)):
        others = 1.0
        for i, a in enumerate(areas):
            if i != j:
                others = others * a * a
        denominator = denominator + others
    return product / sqrt(denominator)


def parallel_area(areas):
    """Equivalent area [m^2] of restrictions in parallel (same pressure drop): the sum."""
    total = 0.0
    for a in areas:
        total = total + a
    return total
