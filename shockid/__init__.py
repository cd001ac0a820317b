"""shockid: physical twin-tube damper and quarter-car models in CasADi, identified from rig data.

The public API is re-exported here lazily, so that ``import shockid`` (and ``shockid --version``)
stays fast: CasADi, numpy and matplotlib load on first use.
"""

from ._version import __version__

_EXPORTS = {
    "DamperParameters": "damper_params",
    "default_damper": "damper_params",
    "TwinTubeDamper": "damper",
    "DamperRig": "simulate",
    "SolverSettings": "simulate",
    "SimulationResult": "results",
    "VelocitySweepResult": "results",
    "Measurement": "measurement",
    "read_rig_file": "rig_csv",
    "read_rig_series": "rig_csv",
    "SineLoop": "fit_data",
    "loops_from_measurements": "fit_data",
    "FitProblem": "fit_problem",
    "fit": "fit_problem",
    "FitResult": "fit_result",
    "IdentifiedModel": "model_file",
    "load_model": "model_file",
    "write_report": "report",
    "QuarterCar": "quarter_car",
    "VehicleParameters": "vehicle_params",
    "load_vehicle": "vehicle_params",
    "ShockidError": "errors",
    "ParameterError": "errors",
    "InputError": "errors",
    "IntegratorError": "errors",
}

_MODULES = ("road",)  # submodules reached as attributes: shockid.road.Bump(...)

__all__ = ["__version__", *_EXPORTS, *_MODULES]


def __getattr__(name):
    from importlib import import_module

    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    if name in _MODULES:
        return import_module(f".{name}", __name__)
    raise AttributeError(f"module 'shockid' has no attribute '{name}'")
