"""Main job on the shipped data: identify the reference damper from its rig files (``make demo``).

Fits ``measurements/reference_damper/`` (six 50 mm sine tests, 1-6 Hz, and a seven-point dyno
velocity sweep) with shockid's default free parameters plus the load-cell offset, each test at the
oil temperature of its file's channel (as ``shockid fit`` does by default), writes the
identified model, the report and its plots to ``results/reference_damper/``, and prints the fitted
values beside the documented truth. Takes about 20-30 s on two cores.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from shockid.dampers.twin_tube import TwinTubeParameters
from shockid.fitting.problem import FitProblem, fit
from shockid.fitting.loops import loops_from_measurements
from shockid.dampers.twin_tube import TwinTubeDamper
from shockid.fitting.free import FORCE_OFFSET
from shockid.core.files import atomic_write_text
from shockid.fitting.model_file import IdentifiedModel
from shockid.core.params import flatten, load
from shockid.fitting.report import write_report
from shockid.rigdata.reader import read_rig_series
from shockid.rigdata.temperature import with_measured_temperature

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "measurements" / "reference_damper"
OUT = ROOT / "results" / "reference_damper"
TRUE_LOAD_CELL_OFFSET = 8.0  # N, documented in measurements/reference_damper/README.md


def true_value(truth: TwinTubeParameters, name: str) -> float:
    """The documented true value of a free parameter (stacks as a factor on the bundled stack)."""
    if name == FORCE_OFFSET:
        return TRUE_LOAD_CELL_OFFSET
    flat, default = flatten(truth), flatten(TwinTubeParameters())
    if name in flat:
        return flat[name]
    return flat[f"{name}[0]"] / default[f"{name}[0]"]


def comparison_table(result, truth: TwinTubeParameters) -> str:
    lines = ["| parameter | fitted | stderr | truth | (fitted - truth) / stderr |", "|---|---|---|---|---|"]
    for name, e in result.estimates.items():
        true = true_value(truth, name)
        lines.append(f"| {name} | {e.value:.6g} | {e.stderr:.3g} | {true:.6g} | {(e.value - true) / e.stderr:+.1f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    start = time.perf_counter()
    measurements = read_rig_series(DATA)
    tests = with_measured_temperature(measurements, [{} for _ in measurements], [1.0] * len(measurements))
    loops = loops_from_measurements([t.measurement for t in tests])
    problem = FitProblem(loops, free=(*TwinTubeDamper.default_free, FORCE_OFFSET),
                         conditions=[t.conditions for t in tests])
    print(f"fitting {len(problem.free)} parameters to {len(loops)} rig tests in {DATA.relative_to(ROOT)} ...")
    result = fit(problem)
    IdentifiedModel.from_fit(result).save(OUT / "model.json")
    write_report(result, OUT, title="Reference damper: identified from measurements/reference_damper")
    truth = load(TwinTubeParameters, DATA / "truth.toml")
    table = comparison_table(result, truth)
    atomic_write_text(OUT / "truth_comparison.md",
                      "# Fitted vs true parameters (synthetic reference data)\n\n"
                      "Stack values are factors on the bundled damper's stack.\n\n" + table)
    print(table)
    worst = max(t.nrmse for t in result.tests)
    print(f"{result.status}: {result.iterations} iterations, fit {result.wall_time_s:.1f} s; "
          f"worst NRMSE {100 * worst:.2f} % over {len(loops)} tests")
    print(f"wrote {OUT.relative_to(ROOT)}/ (model.json, report.md, report.html, plots) "
          f"in {time.perf_counter() - start:.0f} s")
    return 0 if result.converged else 1


if __name__ == "__main__":
    sys.exit(main())
