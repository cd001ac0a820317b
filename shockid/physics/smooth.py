"""Elementary functions that accept CasADi symbols and numpy values alike, and smooth switches.

Model code never branches on a symbol (no Python ``if``/``min``/``max``); it uses these forms.
Dispatch on the argument type lets the same physics serve the CasADi model and a numpy baseline.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

_SYMBOLIC = (ca.SX, ca.MX, ca.DM)


def _pick(x):
    return ca if isinstance(x, _SYMBOLIC) else np


def sqrt(x):
    return _pick(x).sqrt(x)


def tanh(x):
    return _pick(x).tanh(x)


def exp(x):
    return _pick(x).exp(x)


def log(x):
    return _pick(x).log(x)


def smooth_max0(u, width):
    """Smooth ``max(0, u)``: ``(u + sqrt(u^2 + width^2)) / 2``, error ``width/2`` at ``u = 0``."""
    return 0.5 * (u + sqrt(u * u + width * width))


def one_way_switch(dp, width):
    """Logistic switch of ``dp / width``: 0 for ``dp << -width``, 1 for ``dp >> width``."""
    return 0.5 * (1.0 + tanh(0.5 * dp / width))
