"""Integrator settings and the handling of integrator failures, shared by every simulation."""

from __future__ import annotations

import contextlib
import io
import re
import sys
import threading
from dataclasses import dataclass

from shockid.core.errors import InputError

INTEGRATORS = ("cvodes", "idas")


@dataclass(frozen=True)
class SolverSettings:
    """Integrator choice and tolerances (``abstol`` applies to the scaled states: cm, MPa, cm^3, hJ).

    ``jit`` integrates with the model's right-hand side and its Jacobian compiled to C, built once
    per model structure and kept in the on-disk cache (:mod:`shockid.simulation.compiled`); without
    a C compiler it falls back to the interpreted functions with one warning.
    """

    method: str = "cvodes"
    rtol: float = 1e-6
    atol: float = 1e-8
    max_steps: int = 20000
    jit: bool = True

    def __post_init__(self) -> None:
        if self.method not in INTEGRATORS:
            raise InputError(f"unknown integrator '{self.method}' (choose {' or '.join(INTEGRATORS)})")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value < 1):
                raise InputError(f"integrator {name} = {value!r} must be a number between 0 and 1")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise InputError(f"integrator max_steps = {self.max_steps!r} must be a positive integer")

    def casadi_options(self) -> dict:
        """The integrator options of these settings (the compiled right-hand side is chosen apart).

        Everything else stays at SUNDIALS' defaults (BDF up to order 5, Newton with the exact sparse
        Jacobian, CasADi's QR): measured on the twin-tube sine at rtol 1e-6 (issue 13), ``max_order``
        2-4, Adams, GMRES, csparse or LAPACK LU, ``step0`` and ``nonlin_conv_coeff`` 0.2-0.5 take as
        many solver calls or more, or at best 6 % fewer with a different error, at the same accuracy
        (CasADi 3.8's CVODES ignores ``max_multistep_order``; its per-state ``abstolv`` does not exist:
        the states are scaled instead)."""
        return {"abstol": self.atol, "reltol": self.rtol, "max_num_steps": self.max_steps}


_SOLVER_FLAGS = {
    "TOO_MUCH_WORK": "too many steps (raise max_steps, or the model left its valid range)",
    "CONV_FAILURE": "the Newton iteration failed repeatedly (a stiff jump the model cannot follow)",
    "ERR_FAILURE": "the error test failed repeatedly (tolerances too tight, or a discontinuity)",
    "TOO_MUCH_ACC": "the requested accuracy cannot be reached (tolerances too tight)",
}


def failure_reason(err: Exception) -> str:
    """A readable reason from a CasADi/SUNDIALS error: the solver's return flag and what it means."""
    text = str(err)
    match = re.search(r'returned "((?:CV|IDA)_(\w+))"', text)
    if match:
        return f"{match.group(1)}: {_SOLVER_FLAGS.get(match.group(2), 'see the SUNDIALS documentation')}"
    return text.strip().splitlines()[-1] if text.strip() else type(err).__name__


_QUIET_LOCK = threading.Lock()
_quiet = {"depth": 0, "saved": None}  # threads inside call_quietly, and the streams to restore


@contextlib.contextmanager
def _captured_output():
    """``sys.stdout`` and ``sys.stderr`` captured while any thread is inside (the first in redirects,
    the last out restores: ``contextlib.redirect_stdout`` per thread would restore out of order)."""
    with _QUIET_LOCK:
        if _quiet["depth"] == 0:
            _quiet["saved"] = (sys.stdout, sys.stderr)
            sys.stdout, sys.stderr = io.StringIO(), io.StringIO()
        _quiet["depth"] += 1
    try:
        yield
    finally:
        with _QUIET_LOCK:
            _quiet["depth"] -= 1
            if _quiet["depth"] == 0:
                sys.stdout, sys.stderr = _quiet["saved"]


def call_quietly(function, *args, **kwargs):
    """Call a CasADi function with its diagnostic printing (SUNDIALS warnings, input dumps on
    failure) captured: failures reach the user once, as the exception's one-line message.
    Safe to call from several threads at once."""
    with _captured_output():
        return function(*args, **kwargs)
