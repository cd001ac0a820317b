"""Lumped thermal model of the damper: one heat capacity, one conductance to ambient.

``C dT/dt = P - G (T - T_amb)`` with the dissipated power ``P`` [W] (the damper force times the
stroke velocity), ``C`` [J/K], ``G`` [W/K], temperatures in K.

Identification (:func:`fit_lump`) uses the balance integrated from each run's start,
``C (T - T0) + G integral (T - T_amb) dt = W - W0``, which is linear in ``(C, G, G T_amb)`` and
each run's ``C T0``, and needs no derivative of a noisy temperature channel. Each run's columns are
averaged over consecutive blocks of samples (one test cycle): an average is a linear operator, so
the balance still holds exactly, while the intra-cycle ripple and most of the channel noise,
which would otherwise bias the fit (noise in a regressor), are averaged out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shockid.core.errors import InputError

from .smooth import exp

MIN_TEMPERATURE_SPAN = 1.0  # K: a run that heats less does not determine the lump
MIN_BLOCKS = 8  # block averages each run needs
MAX_DECAY_PER_CHUNK = 300.0  # time constants per chunk of the closed-form integration (no overflow)


class UndeterminedLump(InputError):
    """The data fix no physical lump (``C <= 0``, ``G < 0`` or a singular balance)."""


def temperature_rate(temperature, power, heat_capacity, conductance, ambient):
    """``dT/dt`` [K/s] = ``(P - G (T - T_amb)) / C``."""
    return (power - conductance * (temperature - ambient)) / heat_capacity


def step_response(time, initial, power, heat_capacity, conductance, ambient):
    """Temperature [K] at ``time`` [s] for constant ``power`` from ``initial`` [K] (closed form).

    ``T(t) = T_inf + (T0 - T_inf) exp(-t G / C)`` with ``T_inf = T_amb + P / G``.
    """
    final = ambient + power / conductance
    return final + (initial - final) * exp(-time * conductance / heat_capacity)


def lump_temperature(time, work, heat_capacity, conductance, ambient, initial):
    """Temperature [K] of the lump heated by the cumulative ``work`` [J] from ``initial`` [K].

    The power is taken constant over each sample step (``dW / dt``); within a step the linear ODE
    is integrated exactly, so the only error is that of the piecewise-constant power.
    """
    time, work = np.asarray(time, dtype=float), np.asarray(work, dtype=float)
    decay = conductance * np.diff(time) / heat_capacity  # step / time constant
    small = decay < 1e-8
    gain = np.where(small, 1.0 - decay / 2, -np.expm1(-decay) / np.where(small, 1.0, decay))
    heating = np.diff(work) / heat_capacity * gain  # excess temperature each step adds [K]
    log_factor = np.concatenate([[0.0], np.cumsum(-decay)])
    excess = np.empty(time.size)
    excess[0] = initial - ambient
    start = 0
    while start < time.size - 1:  # x[i+1] = a_i x[i] + u_i by cumulative products, chunked
        stop = int(np.searchsorted(-log_factor, -log_factor[start] + MAX_DECAY_PER_CHUNK, side="right")) - 1
        stop = min(max(stop, start + 1), time.size - 1)
        relative = log_factor[start + 1:stop + 1] - log_factor[start]
        summed = np.cumsum(heating[start:stop] * np.exp(-relative))
        excess[start + 1:stop + 1] = np.exp(relative) * (excess[start] + summed)
        start = stop
    return ambient + excess


@dataclass(frozen=True)
class HeatRun:
    """One run's samples for the lump: ``time`` [s], ``temperature`` [K], cumulative ``work`` [J]
    done on the damper; ``block`` samples are averaged together (one test cycle)."""

    time: np.ndarray
    temperature: np.ndarray
    work: np.ndarray
    source: str = "run"
    block: int = 1

    def check(self) -> None:
        """Refuse a run that cannot inform the lump (too little heating, no net work, too short)."""
        span = float(np.ptp(self.temperature))
        if span < MIN_TEMPERATURE_SPAN:
            raise InputError(f"{self.source}: the temperature varies by only {span:.3g} K; expected a run that "
                             f"heats the damper by at least {MIN_TEMPERATURE_SPAN:g} K")
        net = float(self.work[-1] - self.work[0])
        if not net > 0:
            raise InputError(f"{self.source}: the net work done on the damper is {net:.3g} J; expected positive work "
                             "(the heat it dissipates): is the force or the displacement polarity reversed?")
        if self.time.size // max(self.block, 1) < MIN_BLOCKS:
            raise InputError(f"{self.source}: {self.time.size} samples make {self.time.size // self.block} blocks of "
                             f"{self.block}; expected at least {MIN_BLOCKS} (a longer run)")


@dataclass(frozen=True)
class LumpFit:
    """Estimated lump: ``heat_capacity`` C [J/K], ``conductance`` G [W/K], ``ambient`` [K].

    ``stderr`` holds their standard errors (the ambient's is 0 when it was given), ``covariance``
    the 3x3 covariance (delta method from the regression's ``s^2 (A^T A)^-1``);
    ``initial_temperatures`` [K] are each run's fitted start; ``rms_balance`` [J] is the RMS residual
    of the block-averaged balance, ``rms_temperature`` [K] that of the measured temperature against
    :func:`lump_temperature` with the estimates; ``samples`` and ``blocks`` are what was used.
    """

    heat_capacity: float
    conductance: float
    ambient: float
    stderr: tuple[float, float, float]
    covariance: tuple[tuple[float, ...], ...]
    ambient_given: bool
    initial_temperatures: tuple[float, ...]
    rms_balance: float
    rms_temperature: float
    samples: int
    blocks: int
    sources: tuple[str, ...] = field(default=())

    @property
    def time_constant(self) -> float:
        """``C / G`` [s] (infinite for an adiabatic lump)."""
        return self.heat_capacity / self.conductance if self.conductance > 0 else math.inf

    @property
    def time_constant_stderr(self) -> float:
        """Standard error of ``C / G`` [s] (delta method)."""
        if not self.conductance > 0:
            return math.inf
        c, g = self.heat_capacity, self.conductance
        gradient = np.array([1 / g, -c / g ** 2])
        return float(np.sqrt(max(gradient @ np.asarray(self.covariance)[:2, :2] @ gradient, 0.0)))

    def as_dict(self) -> dict:
        """JSON-ready record (SI units in the key names)."""
        return {
            "heat_capacity_J_K": self.heat_capacity, "heat_capacity_stderr_J_K": self.stderr[0],
            "conductance_W_K": self.conductance, "conductance_stderr_W_K": self.stderr[1],
            "ambient_K": self.ambient, "ambient_stderr_K": self.stderr[2], "ambient_given": self.ambient_given,
            "time_constant_s": self.time_constant, "time_constant_stderr_s": self.time_constant_stderr,
            "initial_temperatures_K": list(self.initial_temperatures),
            "rms_balance_J": self.rms_balance, "rms_temperature_K": self.rms_temperature,
            "samples": self.samples, "blocks": self.blocks, "files": list(self.sources),
            "covariance": [list(row) for row in self.covariance],
        }


def _cumulative_trapezoid(values: np.ndarray, time: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * np.diff(time) * (values[1:] + values[:-1]))])


def _block_means(columns: np.ndarray, block: int) -> np.ndarray:
    n = columns.shape[0] // block * block
    return columns[:n].reshape(-1, block, columns.shape[1]).mean(axis=1)


def fit_lump(runs, ambient: float | None = None) -> LumpFit:
    """Least-squares lump ``(C, G, T_amb)`` shared by ``runs`` (:class:`HeatRun`, each its own start).

    With ``ambient`` [K] given, only C and G are estimated. Raises :class:`InputError` for a run
    that cannot inform the lump and :class:`UndeterminedLump` when the estimate is not physical.
    A single run at constant power fixes only ``T_amb + P / G`` and ``C / G``: the ambient then
    needs a change in power (a second run at another speed, a cool-down) or must be given.
    """
    runs = list(runs)
    for run in runs:
        run.check()
    sources = tuple(run.source for run in runs)
    reference = float(runs[0].temperature[0]) if ambient is None else float(ambient)
    shared = 2 if ambient is not None else 3
    rows, targets = [], []
    for k, run in enumerate(runs):
        t = run.time - run.time[0]
        excess = run.temperature - reference
        columns = [excess, _cumulative_trapezoid(excess, t)] + ([-t] if ambient is None else [])
        start = np.zeros((t.size, len(runs)))
        start[:, k] = 1.0  # each run's own intercept -C (T0 - T_ref)
        averaged = _block_means(np.column_stack(columns + [start, run.work - run.work[0]]), run.block)
        rows.append(averaged[:, :-1])
        targets.append(averaged[:, -1])
    a, b = np.vstack(rows), np.concatenate(targets)
    scale = np.max(np.abs(a), axis=0)
    scale[scale == 0] = 1.0
    coefficients, _, rank, _ = np.linalg.lstsq(a / scale, b, rcond=None)
    where = ", ".join(sources)
    if rank < a.shape[1] or a.shape[0] <= a.shape[1]:
        raise UndeterminedLump(f"{where}: the runs do not determine the lump (singular balance); expected a longer "
                               "run with a temperature rise, or give the ambient temperature")
    beta = coefficients / scale
    residual = b - a @ beta
    dof = a.shape[0] - a.shape[1]
    covariance_beta = (residual @ residual / dof) * np.linalg.inv((a / scale).T @ (a / scale)) / np.outer(scale, scale)
    capacity, conductance = float(beta[0]), float(beta[1])
    if not capacity > 0 or conductance < 0 or (ambient is None and not conductance > 0):
        raise UndeterminedLump(
            f"{where}: the runs do not determine the lump (C = {capacity:.3g} J/K, G = {conductance:.3g} W/K); "
            "expected a longer run, or a change in power (a second test at another speed, a cool-down), "
            "or give the ambient temperature")
    if ambient is None:
        offset = float(beta[2])  # G (T_amb - T_ref)
        estimate_ambient = reference + offset / conductance
        jacobian = np.array([[1, 0, 0], [0, 1, 0], [0, -offset / conductance ** 2, 1 / conductance]])
        covariance = jacobian @ covariance_beta[:3, :3] @ jacobian.T
    else:
        estimate_ambient = reference
        covariance = np.zeros((3, 3))
        covariance[:2, :2] = covariance_beta[:2, :2]
    initial = tuple(reference - float(beta[shared + k]) / capacity for k in range(len(runs)))
    misfit = np.concatenate([run.temperature - lump_temperature(run.time, run.work, capacity, conductance,
                                                                estimate_ambient, t0)
                             for run, t0 in zip(runs, initial)])
    return LumpFit(
        heat_capacity=capacity, conductance=conductance, ambient=float(estimate_ambient),
        stderr=tuple(float(np.sqrt(max(covariance[i, i], 0.0))) for i in range(3)),
        covariance=tuple(tuple(float(v) for v in row) for row in covariance), ambient_given=ambient is not None,
        initial_temperatures=initial, rms_balance=float(np.sqrt(np.mean(residual ** 2))),
        rms_temperature=float(np.sqrt(np.mean(misfit ** 2))), samples=int(sum(run.time.size for run in runs)),
        blocks=int(a.shape[0]), sources=sources)


def identify_lump(time, temperature, work, ambient):
    """``(C [J/K], G [W/K])`` of a run at known ``ambient`` [K] (see :func:`fit_lump`).

    ``work`` is the cumulative work done on the damper [J] (the integral of F v dt, e.g. a
    simulation's ``work`` or the trapezoid of a rig file's force times velocity) and
    ``temperature`` [K] at the samples ``time`` [s]; every sample is its own block.
    """
    run = HeatRun(*(np.asarray(a, dtype=float) for a in (time, temperature, work)))
    estimate = fit_lump([run], ambient)
    return estimate.heat_capacity, estimate.conductance
