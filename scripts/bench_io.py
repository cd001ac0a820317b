"""Benchmark: reading and fitting big rig files, 10k to 1M samples, against ``pandas.read_csv``.

One synthetic test (the bundled twin-tube damper with known changes, 50 mm at 2 Hz, 400 cycles
plus a start-up cycle, 5 N load-cell noise, 2 um displacement noise, 1 % sample-time jitter) is
written as CSV (``Time [s],Position [mm],Force [N]``, 10 significant digits) with 10k, 100k and 1M
samples into a temporary folder. Every case runs in a fresh process that first imports everything
and reads a small file (lazy imports are not timed); its peak memory is the rise of the peak
resident set size (reset through ``/proc/self/clear_refs``, Linux) over the resident size before.
Both wall and CPU (process) time are reported, each as a ratio to pandas; ``pandas``, ``parse`` and
``read`` run in ``--repeat`` interleaved rounds (default 5, so that the baseline sees the same states
of a shared machine) and the best of each is kept, since that noise only ever adds. The read goals (``GOALS``: 3 x ``pandas.read_csv``, peak memory 3 x the file) are
checked at every size:

- ``pandas``: ``pandas.read_csv`` of the file (the baseline);
- ``parse``: shockid's fast text layer alone (:func:`shockid.rigdata.text.fast_table`);
- ``read``: :func:`shockid.rigdata.reader.read_rig_file`, the checked Measurement (cycle analysis,
  derived velocity, peak points);
- ``careful``: the same with ``parser='careful'`` (the Python parser every odd file takes; up to
  100k samples unless ``--careful-1m``);
- ``fit``: read, phase-average (:mod:`shockid.fitting.loops`) and fit 4 parameters from a start
  20-30 % off; the time is the fit's own, the memory that of reading and fitting.

Accuracy: a 20,000-sample version (every 50th row of the 1M file) is fitted sample by sample and
phase-averaged: the largest difference of the estimates in its standard errors, and the ratio of
the standard errors. The 1M fit is compared with that sample-by-sample fit too (in the 20k fit's
standard errors; the two see different samples, so differences of order 1 are statistics).
Usage::

    python scripts/bench_io.py [--json] [--careful-1m] [--no-fit] [--keep DIR [--reuse]]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SIZES = (10_000, 100_000, 1_000_000)
CYCLES, FREQUENCY, AMPLITUDE = 400, 2.0, 0.05  # kept cycles, Hz, m
FORCE_NOISE, STROKE_NOISE, JITTER = 5.0, 2e-6, 0.01  # N, m, share of the sample interval
SEED = 13
TRUE_CHANGES = {"gas.charge_pressure": 0.45e6, "friction.coulomb_force": 40.0,
                "rebound_valve.bleed_area": 3e-7, "compression_valve.bleed_area": 1.5e-7}
START = {"gas.charge_pressure": 0.55e6, "friction.coulomb_force": 30.0,
         "rebound_valve.bleed_area": 2.5e-7, "compression_valve.bleed_area": 1.8e-7}
DECIMATION = 50  # the 20k version of the 1M file
GOALS = {"read_ratio": 3.0, "memory_per_file_size": 3.0, "fit_seconds": 10.0, "fit_memory_MB": 1500.0,
         "difference_stderr": 0.1}


def synthetic_columns(samples: int) -> dict[str, np.ndarray]:
    """Time [s], position [mm] and force [N] of the test sampled ``samples`` times (seeded)."""
    from scipy.interpolate import PchipInterpolator

    from shockid.core.params import with_values
    from shockid.dampers.registry import default_parameters
    from shockid.simulation.rig import DamperRig
    from shockid.simulation.settings import SolverSettings

    rig = DamperRig(with_values(default_parameters(), TRUE_CHANGES), SolverSettings(rtol=1e-10, atol=1e-12))
    steady = rig.sine(AMPLITUDE, FREQUENCY, cycles=1, points_per_cycle=4096)  # after the start-up cycle
    shape = PchipInterpolator((steady.time - steady.time[0]) * FREQUENCY, steady.force)
    rng = np.random.default_rng(SEED)
    dt = (CYCLES + 1) / FREQUENCY / samples
    t = np.arange(samples) * dt + np.clip(rng.normal(0.0, JITTER * dt, samples), -0.3 * dt, 0.3 * dt)
    t[0] = 0.0
    x = AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * t) + rng.normal(0.0, STROKE_NOISE, samples)
    force = shape((FREQUENCY * t) % 1.0) + rng.normal(0.0, FORCE_NOISE, samples)
    return {"Time [s]": t, "Position [mm]": x * 1e3, "Force [N]": force}


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    import pandas as pd

    text = pd.DataFrame(columns).to_csv(index=False, float_format="%.10g", lineterminator="\n")
    path.write_text("# sign: compression-positive\n" + text)
    return path


def write_files(folder: Path) -> dict[str, Path]:
    """The 10k, 100k and 1M files, and the 20k version of the 1M file."""
    files = {}
    for samples in SIZES:
        columns = synthetic_columns(samples)
        files[f"{samples}"] = write_csv(folder / f"sine_{samples}.csv", columns)
        if samples == SIZES[-1]:
            files["20k"] = write_csv(folder / "sine_20k.csv", {k: v[::DECIMATION] for k, v in columns.items()})
    return files


def _existing_files(folder: Path) -> dict[str, Path] | None:
    """The files :func:`write_files` wrote into ``folder`` before, or ``None`` if any is missing."""
    files = {f"{samples}": folder / f"sine_{samples}.csv" for samples in SIZES} | {"20k": folder / "sine_20k.csv"}
    return files if all(path.is_file() for path in files.values()) else None


# --- one case, in its own process ------------------------------------------------------------
def _status_mb(key: str) -> float:
    """``VmRSS`` or ``VmHWM`` (peak) of this process [MB], from ``/proc/self/status``."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no {key} in /proc/self/status")


def _warm_up(folder: Path) -> None:
    """Read a small file once, so that the timed case pays for no lazy import."""
    import pandas as pd

    from shockid.rigdata.reader import read_rig_file

    t = np.linspace(0.0, 3.0, 3001)
    path = write_csv(folder / "warm_up.csv", {"Time [s]": t, "Position [mm]": 50 * np.sin(2 * np.pi * t),
                                               "Force [N]": 1e3 * np.cos(2 * np.pi * t)})
    pd.read_csv(path, comment="#")
    read_rig_file(path)
    read_rig_file(path, parser="careful")


def run_case(case: str, path: Path, reduce: bool) -> dict:
    """Time [s] and peak memory rise [MB] of one case on one file (see the module docstring)."""
    import pandas as pd

    from shockid.core.params import with_values
    from shockid.dampers.registry import default_parameters
    from shockid.fitting.loops import loops_from_measurements
    from shockid.fitting.problem import FitProblem, fit
    from shockid.rigdata.reader import read_rig_file
    from shockid.rigdata.text import fast_table

    with tempfile.TemporaryDirectory() as tmp:
        _warm_up(Path(tmp))
    Path("/proc/self/clear_refs").write_text("5")  # reset the peak resident set size
    baseline = _status_mb("VmRSS")
    t0, cpu0 = time.perf_counter(), time.process_time()
    out: dict = {}
    if case == "pandas":
        pd.read_csv(path, comment="#")
    elif case == "parse":
        if fast_table(path) is None:
            raise RuntimeError(f"{path}: the fast path declined this file")
    elif case in ("read", "careful"):
        read_rig_file(path, parser="careful" if case == "careful" else "auto")
    elif case == "fit":
        loops = loops_from_measurements([read_rig_file(path)], reduce_above=None if not reduce else 4000)
        problem = FitProblem(loops, initial=with_values(default_parameters(), START), free=tuple(START))
        t0, cpu0 = time.perf_counter(), time.process_time()
        result = fit(problem)
        out = {"points": loops[0].samples, "iterations": result.iterations, "converged": result.converged,
               "force_noise_N": loops[0].force_noise,
               "estimates": {k: [e.value, e.stderr] for k, e in result.estimates.items()}}
    return {"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - cpu0,
            "memory_MB": _status_mb("VmHWM") - baseline, **out}


def in_process(case: str, path: Path, reduce: bool = True) -> dict:
    command = [sys.executable, __file__, "--case", case, str(path)] + ([] if reduce else ["--no-reduce"])
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode:
        raise RuntimeError(f"{case} on {path.name} failed:\n{done.stderr}")
    return json.loads(done.stdout)


# --- the run ---------------------------------------------------------------------------------
def best_of(runs: list[dict]) -> dict:
    """The run with the least time (a shared machine's noise only adds), with the least CPU time and
    peak memory of all the runs."""
    best = dict(min(runs, key=lambda r: r["seconds"]))
    best.update(cpu_seconds=min(r["cpu_seconds"] for r in runs), memory_MB=min(r["memory_MB"] for r in runs))
    return best


def interleaved(repeat: int, cases: tuple[str, ...], path: Path) -> dict[str, dict]:
    """``repeat`` rounds of every case in turn, the best of each (:func:`best_of`): the baseline and
    the cases it is compared with see the same states of a shared machine."""
    runs: dict[str, list[dict]] = {case: [] for case in cases}
    for _ in range(repeat):
        for case in cases:
            runs[case].append(in_process(case, path))
    return {case: best_of(found) for case, found in runs.items()}


def measure(files: dict[str, Path], careful_1m: bool, fits: bool = True, repeat: int = 5) -> dict:
    rows = []
    for samples in SIZES:
        path = files[f"{samples}"]
        row = {"samples": samples, "file_MB": path.stat().st_size / 2 ** 20}
        row.update(interleaved(repeat, ("pandas", "parse", "read"), path))
        if careful_1m or samples != SIZES[-1]:
            row["careful"] = in_process("careful", path)
        if fits:
            row["fit"] = in_process("fit", path)
        rows.append(row)
    if not fits:
        return {"rows": rows, "repeat": repeat}
    accuracy = {"20k samples": in_process("fit", files["20k"], reduce=False),
                "20k reduced": in_process("fit", files["20k"])}
    return {"rows": rows, "accuracy": accuracy, "repeat": repeat}


def compare(a: dict, b: dict) -> tuple[float, float]:
    """Largest ``|a - b| / stderr_b`` over the estimates, and the largest ``|stderr_a / stderr_b - 1|``."""
    names = b["estimates"]
    diff = max(abs(a["estimates"][k][0] - b["estimates"][k][0]) / b["estimates"][k][1] for k in names)
    ratio = max(abs(a["estimates"][k][1] / b["estimates"][k][1] - 1) for k in names)
    return diff, ratio


def report(results: dict) -> None:
    print(f"{'samples':>9} {'file MB':>8} {'case':>8} {'time s':>8} {'x pandas':>9} {'cpu s':>8} {'x pandas':>9} "
          f"{'peak MB':>8} {'x file':>7}  notes")
    for row in results["rows"]:
        base, base_cpu = row["pandas"]["seconds"], row["pandas"]["cpu_seconds"]
        for case in ("pandas", "parse", "read", "careful", "fit"):
            if case not in row:
                continue
            r = row[case]
            note = f"{r['points']} points, {r['iterations']} iterations" if case == "fit" else ""
            print(f"{row['samples']:>9} {row['file_MB']:>8.1f} {case:>8} {r['seconds']:>8.3f} "
                  f"{r['seconds'] / base:>9.2f} {r['cpu_seconds']:>8.3f} {r['cpu_seconds'] / base_cpu:>9.2f} "
                  f"{r['memory_MB']:>8.1f} {r['memory_MB'] / row['file_MB']:>7.2f}  {note}")
    print(f"\n(2 cores shared with other work: best of {results['repeat']} interleaved rounds of pandas, parse and read)")
    print(f"read goals: within {GOALS['read_ratio']:g} x pandas.read_csv, peak memory within "
          f"{GOALS['memory_per_file_size']:g} x the file")
    for row in results["rows"]:
        r, base = row["read"], row["pandas"]
        ratio, cpu_ratio = r["seconds"] / base["seconds"], r["cpu_seconds"] / base["cpu_seconds"]
        memory = r["memory_MB"] / row["file_MB"]
        passed = ratio <= GOALS["read_ratio"] and memory <= GOALS["memory_per_file_size"]
        print(f"  {row['samples']:>9} samples: read {ratio:.2f} x pandas (cpu {cpu_ratio:.2f} x), "
              f"peak memory {memory:.2f} x the file: {'met' if passed else 'NOT met'}")
    if "accuracy" not in results:
        return
    acc = results["accuracy"]
    big = results["rows"][-1]["fit"]
    diff, ratio = compare(acc["20k reduced"], acc["20k samples"])
    print(f"\n20k version: phase-averaged vs sample-by-sample fit: largest difference {diff:.3f} standard errors "
          f"(goal < {GOALS['difference_stderr']}), standard errors differ by at most {100 * ratio:.1f} %")
    diff_1m, _ = compare(big, acc["20k samples"])
    print(f"1M fit vs the 20k sample-by-sample fit: largest difference {diff_1m:.2f} standard errors of the 20k fit "
          f"(statistics: the 1M fit sees 50 x the samples)")
    print(f"noise from the scatter within the phase bins: {big['force_noise_N']:.3f} N (1M), "
          f"{acc['20k reduced']['force_noise_N']:.3f} N (20k); injected {FORCE_NOISE} N")
    for name, (value, stderr) in big["estimates"].items():
        print(f"  {name:30s} 1M {value:.6g} +- {stderr:.2g}   20k {acc['20k samples']['estimates'][name][0]:.6g} "
              f"+- {acc['20k samples']['estimates'][name][1]:.2g}   true {TRUE_CHANGES[name]:g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--careful-1m", action="store_true", help="also time the careful parser on 1M samples")
    parser.add_argument("--keep", type=Path, help="write the files here and keep them (default: a temporary folder)")
    parser.add_argument("--reuse", action="store_true", help="with --keep: read the files already there, if all are")
    parser.add_argument("--no-fit", action="store_true", help="time the reading only (no fits, no accuracy check)")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds of pandas, parse and read per "
                        "size (the best is reported; default 5)")
    parser.add_argument("--case", nargs=2, metavar=("CASE", "FILE"), help=argparse.SUPPRESS)
    parser.add_argument("--no-reduce", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case[0], Path(args.case[1]), not args.no_reduce)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        files = _existing_files(folder) if args.reuse and args.keep else None
        if files is None:
            t0 = time.perf_counter()
            files = write_files(folder)
            print(f"wrote {len(files)} files in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        results = measure(files, args.careful_1m, fits=not args.no_fit, repeat=args.repeat)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        report(results)


if __name__ == "__main__":
    main()
