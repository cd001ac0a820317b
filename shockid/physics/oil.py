"""Oil as a compressible liquid with optional entrained air (isothermal bubbles).

Specific volume of the mixture, per unit mass of liquid:
``v(p) = exp(-(p - p_atm)/B) / rho0 + alpha / ((1 - alpha) rho0) * p_atm / p``, with ``alpha`` the
free-air volume fraction at atmospheric pressure. With air, ``B_eff = -v / (dv/dp)`` collapses as
the absolute pressure approaches zero, so pressures stay positive (gaseous cavitation); with
``alpha = 0`` it is the liquid's ``B`` and the density law is exact for mass balances.
"""

from __future__ import annotations

from .smooth import exp, smooth_max0

# pressure floor [Pa] of the air term's smooth positive part (keeps p_atm/p finite for trial steps)
AIR_PRESSURE_FLOOR = 1e3


def _specific_volume_and_slope(p, density, bulk_modulus, air_fraction, p_atm):
    liquid = exp(-(p - p_atm) / bulk_modulus) / density
    p_pos = smooth_max0(p, AIR_PRESSURE_FLOOR)
    dp_pos = 0.5 * (1 + p / (2 * p_pos - p))  # d p_pos / d p, since sqrt(p^2 + f^2) = 2 p_pos - p
    air = air_fraction / ((1 - air_fraction) * density) * p_atm / p_pos
    v = liquid + air
    dv_dp = -liquid / bulk_modulus - air / p_pos * dp_pos
    return v, dv_dp


def oil_density(p, density, bulk_modulus, air_fraction, p_atm):
    """Mixture density [kg/m^3] at absolute pressure ``p`` [Pa]."""
    v, _ = _specific_volume_and_slope(p, density, bulk_modulus, air_fraction, p_atm)
    return 1 / v


def effective_bulk_modulus(p, density, bulk_modulus, air_fraction, p_atm):
    """``rho / (d rho / dp)`` [Pa] of the mixture at absolute pressure ``p``."""
    v, dv_dp = _specific_volume_and_slope(p, density, bulk_modulus, air_fraction, p_atm)
    return -v / dv_dp
