"""``shockid fit`` and ``shockid validate``: identify a damper from rig files or a test plan, predict tests."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, replace
from pathlib import Path


def add_test_options(p) -> None:
    """Rig files or a plan, and how to read them (shared by fit, validate and inspect)."""
    p.add_argument("paths", nargs="*", metavar="PATH", help="rig files or folders of rig files (sine tests)")
    p.add_argument("--plan", metavar="PLAN.toml",
                   help="test plan: the files with the known conditions of each test (gas charge, clicks ...)")
    p.add_argument("--columns", help="explicit column mapping, e.g. time=0:s,displacement=1:mm,force=3:N "
                                     "(overrides the plan's)")
    p.add_argument("--sign", choices=("compression-positive", "extension-positive"),
                   help="sign convention of the files (default: the plan's, else read from the file, else "
                        "compression-positive)")
    p.add_argument("--cycles", metavar="FIRST-LAST",
                   help="cycles kept, numbered as 'shockid inspect' prints them (overrides the plan's)")
    p.add_argument("--polarity", choices=("check", "as-is"),
                   help="check (default): refuse a file whose force does work on the damper; as-is: use it")


def _add_data_options(p) -> None:
    add_test_options(p)
    p.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    p.add_argument("--temperature", metavar="T|measured|model",
                   help="oil and gas temperature of the tests: a value, e.g. 60C (held fixed as "
                        "thermal.temperature); measured: every file's temperature channel; model: the "
                        "parameter set's. Default: the channel of each file that has one (its mean over "
                        "the kept cycles), else the parameter set's; a plan's set wins")
    p.add_argument("--temperature-span", metavar="K", type=float, default=None,
                   help="a test whose kept cycles warm by more than K kelvin (default 2) is fitted as runs "
                        "of cycles spanning at most K, each at its own measured temperature")


def _measured_temperature_mode(args) -> str:
    """How the files' temperature channels are used (:func:`shockid.rigdata.temperature.with_measured_temperature`)."""
    if args.temperature is None:
        return "auto"
    return {"measured": "measured", "model": "off"}.get(args.temperature.strip().lower(), "off")


def _temperature_assignment(args) -> dict:
    """``{"thermal.temperature": T [K]}`` from a value of ``--temperature``, or nothing."""
    from shockid.core.units import parse_quantity

    if (args.temperature or "").strip().lower() in ("", "measured", "model"):
        return {}
    return {"thermal.temperature": parse_quantity(args.temperature, "temperature", "--temperature")}


def register(sub) -> None:
    p = sub.add_parser("fit", help="identify the damper's physical parameters from rig sine tests")
    _add_data_options(p)
    p.add_argument("--free", help="comma-separated parameters to fit (default: the plan's, else the "
                                  "topology's default set less the parameters known per test)")
    p.add_argument("--fix", default="", help="NAME=VALUE,... held fixed (units allowed: 50psi, 0.15mm)")
    p.add_argument("--force-offset", action="store_true",
                   help="also fit a load-cell zero offset [N] (rig.force_offset); shared by the tests unless "
                        "named in --per-test; validate adds a shared one to its predictions")
    p.add_argument("--per-test", help="free parameters fitted separately for each test (default: the plan's)")
    p.add_argument("--weights", metavar="W1,W2,...",
                   help="per-test weights in the order the tests are read (default: the plan's, else all 1)")
    p.add_argument("--prior", action="append", default=[], metavar="NAME=VALUE+-SD",
                   help="Gaussian prior on a fitted parameter, e.g. rebound_valve.preload=0.05mm+-0.02mm "
                        "(repeatable; overrides the plan's [prior]): a MAP fit")
    p.add_argument("--init", metavar="FILE.toml", help="starting parameter set (default: the plan's init, else "
                                                       "the bundled damper of its topology)")
    p.add_argument("--method", choices=("periodic", "trf", "ipopt", "nlp"), default=None,
                   help="periodic (default): each test's periodic collocation loop solved by Newton, trust-region "
                        "least squares on the parameters (trf is the default for a model with a thermal state or "
                        "a test with over 1024 distinct sample phases); "
                        "trf: the same least squares on CVODES loops from rest; ipopt: IPOPT with Gauss-Newton "
                        "Hessian; nlp: the periodic collocation NLP in IPOPT (states and parameters, constraints)")
    p.add_argument("--no-cavitation", action="store_true",
                   help="nlp only: keep every chamber pressure above the oil's vapour pressure at every sample "
                        "(a binding constraint is reported)")
    p.add_argument("--multistart", type=int, default=0, help="extra seeded starts within +-30 %%")
    p.add_argument("--shim-catalogue", nargs="?", const="bundled", metavar="SHIMS.toml",
                   help="list the stacks of this catalogue (default: the bundled stock) consistent with each "
                        "fitted stack stiffness")
    p.add_argument("--out", metavar="DIR", default="fit_result", help="output folder (default fit_result)")
    p.set_defaults(func=run_fit)

    v = sub.add_parser("validate", help="predict rig tests with an identified model and report the errors")
    v.add_argument("model", metavar="MODEL.json")
    _add_data_options(v)
    v.add_argument("--set", default="", help="NAME=VALUE,... changed before predicting (e.g. gas.charge_pressure=50psi;"
                                             " overrides the plan's conditions)")
    v.add_argument("--out", metavar="DIR", help="write predictions (CSV), plots and a report to DIR")
    v.set_defaults(func=run_validate)


@dataclass
class Tests:
    """What the fit or prediction needs of the tests: measurements, loops and known conditions (SI)."""

    measurements: list
    loops: list
    conditions: list[dict]
    plan: object = None  # a shockid.rigdata.plan.TestPlan, or None


def read_plan_option(args, parameters=None):
    """The ``--plan`` of ``args`` (checked against ``parameters``), or ``None``."""
    from shockid.rigdata.plan import read_plan

    return read_plan(args.plan, parameters) if getattr(args, "plan", None) else None


def read_measurements(args, plan):
    """Measurements of ``args.paths`` or of the plan, with ``--cycles`` and the polarity check applied."""
    from shockid.core.errors import InputError
    from shockid.rigdata.plan import check_polarity, keep_cycles, parse_cycles, read_plan_measurements
    from shockid.rigdata.reader import read_rig_series

    cycles = parse_cycles(args.cycles, "--cycles") if args.cycles else None
    if plan is not None:
        if args.paths:
            raise InputError("give rig files or --plan, not both (list extra files in the plan)")
        return read_plan_measurements(plan, args.columns, args.sign, cycles, args.polarity)
    if not args.paths:
        raise InputError("no tests: give rig files (PATH ...) or --plan PLAN.toml")
    measurements = read_rig_series(args.paths, args.columns, args.sign)
    if cycles is not None:
        measurements = [keep_cycles(m, cycles, f"{m.source}: --cycles") for m in measurements]
    for m in measurements:
        check_polarity(m, args.polarity or "check", m.source)
    return measurements


def _read_tests(args, parameters, plan, weights: str | None = None, reduce_above="default") -> Tests:
    """The tests of ``args``, each at its measured temperature unless told otherwise (a warming file
    becomes several tests, named with their cycles)."""
    from shockid.core.errors import InputError
    from shockid.fitting.loops import REDUCE_ABOVE, loops_from_measurements
    from shockid.core.params import flatten
    from shockid.rigdata.temperature import TEMPERATURE_SPAN, with_measured_temperature

    measurements = read_measurements(args, plan)
    for m in measurements:
        for warning in m.warnings:
            sys.stderr.write(f"warning: {m.source}: {warning}\n")
    values = [t.weight for t in plan.tests] if plan is not None else None
    if weights is not None:
        try:
            values = [float(w) for w in weights.split(",")]
        except ValueError:
            raise InputError(f"--weights: expected comma-separated numbers, got '{weights}'") from None
        if len(values) != len(measurements):
            raise InputError(f"--weights: {len(values)} weights for {len(measurements)} tests "
                             f"({', '.join(m.source for m in measurements)})")
    reduce = REDUCE_ABOVE if reduce_above == "default" else reduce_above
    conditions = [dict(t.set) for t in plan.tests] if plan is not None else [{} for _ in measurements]
    span = TEMPERATURE_SPAN if args.temperature_span is None else args.temperature_span
    thermal_state = "thermal_mass.heat_capacity" in flatten(parameters)  # the model's own temperature
    mode = "off" if thermal_state else _measured_temperature_mode(args)
    tests = with_measured_temperature(measurements, conditions, values or [1.0] * len(measurements), mode, span)
    measurements = [t.measurement for t in tests]
    loops = loops_from_measurements(measurements, [t.weight for t in tests], reduce_above=reduce)
    loops = [replace(loop, name=f"{loop.name} [{t.label}]") if t.label else loop for loop, t in zip(loops, tests)]
    return Tests(measurements, loops, [t.conditions for t in tests], plan)


def parse_priors(texts: list[str], parameters) -> dict:
    """``--prior NAME=VALUE+-SD`` options -> ``{name: Prior}`` (units as in the plan's ``[prior]``)."""
    from shockid.core.errors import InputError
    from shockid.core.params import field_specs
    from shockid.core.units import SI_UNIT
    from shockid.rigdata.plan import FORCE_OFFSET, parse_prior

    dimension_of = {unit: dim for dim, unit in SI_UNIT.items()}
    specs = field_specs(parameters)
    priors = {}
    for text in texts:
        name, sep, rest = text.partition("=")
        name = name.strip()
        if not sep:
            raise InputError(f"--prior '{text}': expected NAME=VALUE+-SD, e.g. rebound_valve.preload=0.05mm+-0.02mm")
        if name != FORCE_OFFSET and name not in specs:
            raise InputError(f"--prior {name}: unknown parameter (names as in 'shockid params default'; a tuple's "
                             "entries as name[0])")
        dimension = "force" if name == FORCE_OFFSET else dimension_of.get(specs[name].unit, "dimensionless")
        priors[name] = parse_prior(name, rest, dimension, "--prior")
    return priors


def _progress(evaluation: int, cost: float) -> None:
    sys.stderr.write(f"\r  model evaluation {evaluation:3d}: cost {cost:.6g}   ")
    sys.stderr.flush()


def _names(text: str | None):
    return None if text is None else tuple(n.strip() for n in text.split(",") if n.strip())


def _initial_parameters(args, plan_path):
    """``--init``, else the plan's start (its init or topology), else the bundled damper."""
    from shockid.cli.common import load_damper_parameters
    from shockid.rigdata.plan import read_plan

    if args.init:
        initial = load_damper_parameters(args.init)
        return initial, read_plan(plan_path, initial) if plan_path else None
    if plan_path:
        plan = read_plan(plan_path)
        return plan.initial_parameters(), plan
    return load_damper_parameters(None), None


def run_fit(args: argparse.Namespace) -> int:
    from shockid.cli.common import print_json
    from shockid.core.errors import InputError
    from shockid.core.params import parse_assignments, with_values
    from shockid.fitting.free import FORCE_OFFSET
    from shockid.fitting.model_file import IdentifiedModel
    from shockid.fitting.problem import FitProblem, default_method, fit
    from shockid.fitting.report import write_report

    if args.no_cavitation and args.method != "nlp":
        raise InputError("--no-cavitation is a constraint of the periodic NLP: use it with --method nlp")
    cavitation = {"no_cavitation": True} if args.no_cavitation else {}
    initial, plan = _initial_parameters(args, args.plan)
    tests = _read_tests(args, initial, plan, args.weights)
    fixed = {**parse_assignments(args.fix, initial), **_temperature_assignment(args)}
    fixed_bases = {f.split("[")[0] for f in fixed}
    conditions = [{k: v for k, v in c.items() if k.split("[")[0] not in fixed_bases} for c in tests.conditions]
    free = _names(args.free)
    if free is None and plan is not None and plan.free is not None:
        free = plan.free
    automatic = free is None
    theta0, identifiability = None, None
    if automatic:  # the start read off the data, and the free set the tests can determine
        initial, free, identifiability = _automatic_start(tests.loops, with_values(initial, fixed), conditions,
                                                          fixed_bases)
    if args.force_offset and FORCE_OFFSET not in free:
        free = (*free, FORCE_OFFSET)
    per_test = _names(args.per_test)
    if per_test is None:
        per_test = plan.per_test if plan is not None and plan.per_test is not None else ()
    per_test = tuple(n for n in per_test if n in free) if automatic else per_test
    priors = dict(plan.priors) if plan is not None else {}
    priors.update(parse_priors(args.prior, initial))
    problem = FitProblem(tests.loops, initial=initial, free=free, fixed=fixed, per_test=per_test,
                         conditions=conditions, priors={n: (p.value, p.sd) for n, p in priors.items()})
    args.method = args.method or default_method(problem)
    if not args.json:
        sys.stderr.write(f"fitting {problem.theta_size} variables ({', '.join(free)}) to {len(tests.loops)} tests "
                         f"({args.method}{', MAP with priors' if priors else ''}"
                         f"{'; start and free set chosen from the data' if automatic else ''})\n")
    progress = _progress if sys.stderr.isatty() and not args.json else None
    if automatic:
        from shockid.fitting.start import fit_with_restarts, start_theta

        theta0 = start_theta(problem, identifiability["start"])
        result, restarts = fit_with_restarts(problem, theta0, multistart=max(args.multistart, 4),
                                             method=args.method, progress=progress, **cavitation)
        result.identifiability = {**identifiability, "restarts": restarts}
    else:
        result = fit(problem, method=args.method, multistart=args.multistart, progress=progress, **cavitation)
    result.identifiability = {**(result.identifiability or {}), **_geometry_records(result, args.shim_catalogue)}
    out = Path(args.out)
    IdentifiedModel.from_fit(result, plan=str(plan.path) if plan is not None else "").save(out / "model.json")
    write_report(result, out, plan=str(plan.path) if plan is not None else "")
    if args.json:
        print_json(result.summary())
    else:
        if sys.stderr.isatty():
            sys.stderr.write("\n")
        _print_fit(result, out)
    return 0 if result.converged else 1


def _automatic_start(loops, initial, conditions, fixed: set[str]):
    """The data-derived start and the chosen free set (``shockid.fitting.start`` and
    ``shockid.fitting.identifiability``): ``(start parameters, free names, identifiability record)``."""
    from shockid.fitting.identifiability import candidate_free, choose_free_set
    from shockid.fitting.start import data_derived_start

    start, derived = data_derived_start(loops, initial, conditions, known=fixed)
    candidates = tuple(n for n in candidate_free(loops, start, derived, conditions) if n.split("[")[0] not in fixed)
    free, report = choose_free_set(loops, start, candidates, derived=derived, conditions=conditions)
    return start, free, {**report, "start": {k: v for k, v in derived.items() if k != "features"}}


GEOMETRY_SUFFIXES = (".stack", "_radius", ".port_areas", ".loading_factor")


def _geometry_records(result, catalogue: str | None) -> dict:
    """What a fit that frees geometry can say: the combinations the data determine (the SVD at the
    solution, ``identifiable_combinations``) and, with ``--shim-catalogue``, the stocked stacks
    consistent with each fitted stack."""
    from shockid.fitting.catalogue import catalogue_matches, read_catalogue
    from shockid.fitting.identifiability import identifiable_combinations

    records = {}
    if any(n == "cd" or n.split("[")[0].endswith(GEOMETRY_SUFFIXES) for n in result.free):
        records["combinations"] = [{k: c[k] for k in ("combination", "relative_stderr", "identifiable", "implied")}
                                   for c in identifiable_combinations(result)]
    if catalogue is not None:
        records["catalogue_stacks"] = catalogue_matches(result, read_catalogue(None if catalogue == "bundled"
                                                                               else catalogue))
    return records


def _print_fit(result, out: Path) -> None:
    from shockid.fitting.report import condition_text, trade_units

    print(f"{result.status} in {result.wall_time_s:.1f} s ({result.iterations} iterations, {result.method}"
          f"{'; MAP fit with priors on ' + ', '.join(result.priors) if result.priors else ''})")
    for name, e in result.estimates.items():
        factor, unit = trade_units(e.value, e.unit)
        print(f"  {name:34s} {e.value * factor:12.6g} +- {e.stderr * factor:.3g} {unit}")
    for t, known in zip(result.tests, result.problem.conditions):
        print(f"  {t.name:34s} NRMSE {100 * t.nrmse:5.2f} %, peak error compression "
              f"{t.peak_error_compression_pct:+.1f} %, rebound {t.peak_error_rebound_pct:+.1f} %"
              + (f"  [{condition_text(known, result.parameters)}]" if known else ""))
    info = result.identifiability or {}
    for name, reason in info.get("fixed", {}).items():
        print(f"  not fitted: {name}: {reason}")
    if info.get("restarts", {}).get("restarted"):
        print(f"  restarted: {info['restarts'].get('reason', '')}")
    for c in info.get("combinations", []):
        print(f"  combination {c['combination']}: relative stderr {c['relative_stderr']:.3g}"
              + ("" if c["identifiable"] else " (not determined by the tests)"))
    for match in info.get("catalogue_stacks", []):
        stacks = "; ".join(" + ".join(f"{t * 1e3:.2f}" for t in s["thicknesses_m"]) + " mm"
                           + ("" if s["within_stderr"] else " (outside 1 stderr)") for s in match["stacks"])
        print(f"  catalogue stacks for {match['valve']} ({match['diameter_m'] * 1e3:g} mm shims): {stacks or 'none'}")
    for warning in result.warnings:
        print(f"warning: {warning}")
    print(f"wrote {out / 'model.json'}, {out / 'report.md'}, {out / 'report.html'}, "
          f"{out / 'peak_force_velocity.png'}")


def run_validate(args: argparse.Namespace) -> int:
    from shockid.cli.common import print_json
    from shockid.core.errors import InputError
    from shockid.core.params import parse_assignments, with_values
    from shockid.dampers.registry import topology_of
    from shockid.fitting.loop_model import loop_forces
    from shockid.fitting.model_file import load_model
    from shockid.fitting.report import condition_text, write_predictions
    from shockid.fitting.result import loop_errors

    model = load_model(args.model)
    plan = read_plan_option(args, model.parameters)
    if plan is not None and plan.topology and plan.topology != topology_of(model.parameters):
        raise InputError(f"{plan.path}: topology = \"{plan.topology}\", but {args.model} is a "
                         f"{topology_of(model.parameters)} damper")
    changes = {**parse_assignments(args.set, model.parameters), **_temperature_assignment(args)}
    tests = _read_tests(args, model.parameters, plan, reduce_above=None)
    conditions = [{**known, **changes} for known in tests.conditions]
    parameters = [with_values(model.parameters, known) for known in conditions]
    forces = loop_forces(parameters, tests.loops, model.settings, model.discard_cycles)
    offsets = [model.test_force_offset(loop.name) for loop in tests.loops]
    errors = [loop_errors(loop, force + offset) for loop, force, offset in zip(tests.loops, forces, offsets)]
    written = []
    if args.out:
        written = write_predictions(model, tests, errors, conditions, offsets, Path(args.out),
                                    plan=str(plan.path) if plan is not None else "", model_path=args.model)
    if args.json:
        print_json({"model": str(args.model), "changes": args.set, "force_offset_N": model.force_offset,
                    "plan": str(plan.path) if plan is not None else None,
                    "tests": [{**t.as_dict(), "conditions": known, "force_offset_N": offset}
                              for t, known, offset in zip(errors, conditions, offsets)],
                    "written": [str(p) for p in written]})
    else:
        for t, known in zip(errors, conditions):
            print(f"{t.name}: NRMSE {100 * t.nrmse:.2f} %, peak error compression "
                  f"{t.peak_error_compression_pct:+.1f} %, rebound {t.peak_error_rebound_pct:+.1f} %"
                  + (f"  [{condition_text(known, model.parameters)}]" if known else ""))
        if written:
            print(f"wrote {len(written)} files to {args.out} (predictions/, report.html, peak_force_velocity.png)")
    return 0
