"""A rig test's measured oil temperature as the fit's known condition.

A test whose file has a temperature channel is fitted at the channel's mean over its kept cycles
(``thermal.temperature`` [K]). A test that warms while it runs (its kept cycles' mean temperatures
span more than ``span`` kelvin) is cut into runs of consecutive cycles spanning at most ``span``
each, and every run becomes a test of its own at its own mean temperature: the fit's loop model
holds the temperature constant over a loop, and the runs follow the fade cycle by cycle. The runs
share the file's weight by their numbers of cycles, so a warming file counts as much as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shockid.core.errors import InputError

from .plan import keep_cycles

TEMPERATURE = "thermal.temperature"
TEMPERATURE_SPAN = 2.0  # K: largest spread of cycle-mean temperatures fitted as one test


@dataclass(frozen=True)
class MeasuredTest:
    """One test as the fit sees it: a measurement (or a run of its cycles), its known conditions,
    its weight and a label that tells the runs of one file apart (``""`` for a whole file)."""

    measurement: object
    conditions: dict
    weight: float
    label: str = ""


def cycle_temperatures(measurement) -> np.ndarray:
    """Mean temperature [K] of each kept cycle of ``measurement`` (which must have a channel)."""
    bounds = measurement.cycles.bounds
    return np.array([float(np.mean(measurement.temperature[slice(*bounds[k])])) for k in measurement.cycles.kept])


def temperature_runs(measurement, span: float = TEMPERATURE_SPAN) -> list[tuple[int, int]]:
    """Consecutive kept cycles ``(first, last)`` whose mean temperatures span at most ``span`` [K]."""
    means = cycle_temperatures(measurement)
    kept = measurement.cycles.kept
    runs, start = [], 0
    for k in range(1, len(kept) + 1):
        if k == len(kept) or kept[k] != kept[k - 1] + 1 or \
                max(means[start:k + 1]) - min(means[start:k + 1]) > span:
            runs.append((kept[start], kept[k - 1]))
            start = k
    return runs


def with_measured_temperature(measurements, conditions, weights, mode: str = "auto",
                              span: float = TEMPERATURE_SPAN) -> list[MeasuredTest]:
    """The tests with the temperature of their files' channels added to their known conditions.

    ``mode``: ``auto`` uses a channel where a file has one, ``measured`` requires one in every file,
    ``off`` ignores the channels. A test whose conditions already state ``thermal.temperature`` (a
    plan's ``set``) keeps it. ``span`` [K] (positive) cuts warming tests into runs (module docstring).
    """
    if mode not in ("auto", "measured", "off"):
        raise InputError(f"measured temperature mode '{mode}': expected auto, measured or off")
    if not (np.isfinite(span) and span > 0):
        raise InputError(f"--temperature-span = {span!r} K: expected a positive number of kelvin")
    tests = []
    for m, known, weight in zip(measurements, conditions, weights):
        if mode == "off" or TEMPERATURE in known or (m.temperature is None and mode == "auto"):
            tests.append(MeasuredTest(m, dict(known), weight))
            continue
        if m.temperature is None:
            raise InputError(f"{m.source}: --temperature measured, but the file has no temperature column "
                             "(give a value, e.g. --temperature 40C, or map the column with --columns)")
        runs = temperature_runs(m, span)
        cycles = sum(last - first + 1 for first, last in runs)
        for first, last in runs:
            part = m if len(runs) == 1 else keep_cycles(m, (first, last), f"{m.source}: cycles")
            label = "" if len(runs) == 1 else f"cycles {first}-{last}"
            mean = float(np.mean(part.temperature[part.cycles.kept_range]))
            tests.append(MeasuredTest(part, {**known, TEMPERATURE: mean}, weight * (last - first + 1) / cycles, label))
    return tests
