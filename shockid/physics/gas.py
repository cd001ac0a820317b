"""Polytropic gas reserve (seed eqs 1-3)."""

from __future__ import annotations


def gas_pressure(charge_pressure_abs, charge_volume, volume, exponent):
    """Absolute gas pressure [Pa] at ``volume`` [m^3]: ``p0 (V0 / V)^n``."""
    return charge_pressure_abs * (charge_volume / volume) ** exponent
