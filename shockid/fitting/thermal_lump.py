"""The lumped thermal model fitted to rig files' temperature rise (``shockid thermal``).

A run's work is the cumulative trapezoid of force times velocity (the file's velocity column, or
the Savitzky-Golay derivative :class:`~shockid.rigdata.measurement.Measurement` derives); the
temperature channel is used as measured (the balance is integrated, so it needs no derivative,
and the block averages of :func:`shockid.physics.thermal.fit_lump` take out its noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from shockid.core.errors import InputError
from shockid.core.params import validate_ranges
from shockid.dampers.components import ThermalMass
from shockid.physics.viscosity import CELSIUS_ZERO as CELSIUS
from shockid.physics.thermal import HeatRun, LumpFit, UndeterminedLump, fit_lump, lump_temperature

LOOSE_AMBIENT = 0.5  # K: an estimated ambient less certain than this gets a note


def heat_run(measurement) -> HeatRun:
    """The :class:`HeatRun` of a measurement with a temperature channel, blocks of one test cycle."""
    if measurement.temperature is None:
        raise InputError(f"{measurement.source}: no temperature channel; expected a column such as "
                         "'Temperature [C]' (or map one with --columns temperature=<column>:C)")
    time = measurement.time
    power = measurement.force * measurement.velocity
    work = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(time) * (power[1:] + power[:-1]))])
    block = max(1, int(round(measurement.sample_rate / measurement.frequency)))
    return HeatRun(time, measurement.temperature, work, source=measurement.source, block=block)


@dataclass
class ThermalLumpResult:
    """Each file's lump (``per_file``: source -> :class:`LumpFit`, or the reason it has none) and,
    for several files, the ``joint`` one (shared C, G and ambient, each file its own start)."""

    runs: list[HeatRun]
    per_file: dict[str, LumpFit | str]
    joint: LumpFit | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def estimate(self) -> LumpFit:
        """The joint lump of several files, else the single file's."""
        return self.joint if self.joint is not None else next(iter(self.per_file.values()))

    def thermal_mass(self) -> ThermalMass:
        e = self.estimate
        return ThermalMass(heat_capacity=e.heat_capacity, conductance=e.conductance, ambient=e.ambient)

    def as_dict(self) -> dict:
        return {"files": {source: fit.as_dict() if isinstance(fit, LumpFit) else {"error": fit}
                          for source, fit in self.per_file.items()},
                "joint": self.joint.as_dict() if self.joint else None,
                "estimate": self.estimate.as_dict(), "notes": list(self.notes)}

    def plot(self, path: str | Path) -> Path:
        """Measured temperature against the lump integrated with each run's measured power (estimate above),
        and the residual below; times from each file's start."""
        from shockid.plotting.rig import pyplot, save_figure

        e = self.estimate
        plt = pyplot()
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
        for run, start in zip(self.runs, e.initial_temperatures):
            model = lump_temperature(run.time, run.work, e.heat_capacity, e.conductance, e.ambient, start)
            t = run.time - run.time[0]
            name = Path(run.source).name
            line, = top.plot(t, run.temperature - CELSIUS, lw=0.8, label=f"{name} measured")
            top.plot(t, model - CELSIUS, "--", color=line.get_color(), lw=1.2, label=f"{name} lump")
            bottom.plot(t, run.temperature - model, lw=0.6, color=line.get_color())
        top.axhline(e.ambient - CELSIUS, color="k", lw=0.5, ls=":", label="ambient")
        top.set_ylabel("temperature [C]")
        top.set_title(f"C = {e.heat_capacity:.4g} J/K, G = {e.conductance:.4g} W/K, "
                      f"T_amb = {e.ambient - CELSIUS:.2f} C, C/G = {e.time_constant:.4g} s")
        top.legend(fontsize=8)
        bottom.set_xlabel("time from the file's start [s]")
        bottom.set_ylabel("measured - lump [K]")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
        return save_figure(fig, Path(path))


def fit_thermal_lump(measurements, ambient: float | None = None) -> ThermalLumpResult:
    """Fit the lump to each measurement and, for several, to all of them jointly.

    With several files a file that alone does not determine the lump (e.g. the ambient from one
    constant-power run) is noted; the joint fit must succeed. With one file its fit must succeed.
    """
    runs = [heat_run(m) for m in measurements]
    if not runs:
        raise InputError("no rig files given")
    per_file: dict[str, LumpFit | str] = {}
    notes = []
    for run in runs:
        try:
            per_file[run.source] = fit_lump([run], ambient)
        except UndeterminedLump as err:
            if len(runs) == 1:
                raise
            per_file[run.source] = str(err)
            notes.append(f"{run.source}: alone it does not determine the lump; the joint fit uses it")
    joint = fit_lump(runs, ambient) if len(runs) > 1 else None
    chosen = joint if joint is not None else per_file[runs[0].source]
    if ambient is None and chosen.stderr[2] > LOOSE_AMBIENT:
        notes.append(f"the ambient is poorly determined (+- {chosen.stderr[2]:.2g} K): at constant power a run fixes "
                     "only C/G and T_amb + P/G; give --ambient, or add a run at another speed or a cool-down")
    return ThermalLumpResult(runs, per_file, joint, notes)


def with_thermal_mass(parameters, thermal: ThermalMass):
    """A copy of the damper ``parameters`` whose ``thermal_mass`` is ``thermal`` (ranges checked)."""
    heated = replace(parameters, thermal_mass=thermal)
    validate_ranges(heated)
    return heated
