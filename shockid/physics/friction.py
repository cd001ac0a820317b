"""Seal friction."""

from __future__ import annotations

from .smooth import tanh


def seal_friction(velocity, coulomb_force, transition_velocity):
    """Friction force [N], same sign as ``velocity``: ``F_c tanh(v / v_t)`` (smooth Coulomb)."""
    return coulomb_force * tanh(velocity / transition_velocity)
