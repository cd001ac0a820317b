"""``shockid thermal``: the lumped thermal model (C, G, ambient) fitted to rig files' temperature rise."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("thermal", help="fit the lumped thermal model (heat capacity, conductance, ambient) "
                                       "to rig files with a temperature channel")
    p.add_argument("files", nargs="+", metavar="FILE", help="rig files with a temperature channel")
    p.add_argument("--ambient", help="known ambient temperature, e.g. 25C (default: estimated too)")
    damper = p.add_mutually_exclusive_group()
    damper.add_argument("--model", metavar="MODEL.json", help="an identified model to give the estimated thermal_mass")
    damper.add_argument("--params", metavar="PARAMS.toml", help="a damper parameter file to give the estimated thermal_mass")
    p.add_argument("--columns", help="column mapping, e.g. time=0:s,displacement=1:mm,force=2:N,temperature=3:C")
    p.add_argument("--sign", help="the files' sign convention (compression-positive or extension-positive)")
    p.add_argument("--out", metavar="DIR", help="write thermal.json, thermal.png (and thermal_model.json or "
                                                "thermal_params.toml) to DIR")
    p.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    from dataclasses import replace

    from shockid.cli.common import print_json
    from shockid.core.files import atomic_write_text, json_safe
    from shockid.core.units import parse_quantity
    from shockid.dampers.files import parameters_to_toml
    from shockid.fitting.thermal_lump import fit_thermal_lump, with_thermal_mass
    from shockid.rigdata.reader import read_rig_file

    ambient = parse_quantity(args.ambient, "temperature", "--ambient") if args.ambient else None
    measurements = [read_rig_file(path, args.columns, args.sign) for path in args.files]
    result = fit_thermal_lump(measurements, ambient)
    damper_file = None
    if args.model:
        from shockid.fitting.model_file import load_model

        model = load_model(args.model)
        heated = replace(model, parameters=with_thermal_mass(model.parameters, result.thermal_mass()),
                         fit={**model.fit, "thermal_lump": {**result.estimate.as_dict(), "from": args.model}})
        damper_file = ("thermal_model.json", heated.to_json())
    elif args.params:
        from shockid.dampers.files import load_parameters

        heated = with_thermal_mass(load_parameters(args.params), result.thermal_mass())
        e = result.estimate
        header = (f"# {args.params} with the thermal_mass that shockid thermal estimated from "
                  f"{', '.join(args.files)}: C = {e.heat_capacity:.6g} +- {e.stderr[0]:.2g} J/K, "
                  f"G = {e.conductance:.6g} +- {e.stderr[1]:.2g} W/K\n")
        damper_file = ("thermal_params.toml", header + parameters_to_toml(heated))
    summary = result.as_dict()
    files = []
    if args.out:  # everything is computed: only now is anything written
        out = Path(args.out)
        if damper_file:
            files.append(str(atomic_write_text(out / damper_file[0], damper_file[1])))
        files.append(str(result.plot(out / "thermal.png")))
        files.insert(0, str(out / "thermal.json"))
        atomic_write_text(out / "thermal.json", json.dumps(json_safe({**summary, "written": files}), indent=2) + "\n")
    if args.json:
        print_json({**summary, "written": files})
        return 0
    for source, fit in result.per_file.items():
        print(f"{source}: " + (describe(fit) if not isinstance(fit, str) else f"no estimate alone ({fit})"))
    if result.joint:
        print(f"joint ({len(result.runs)} files, shared C, G and ambient): {describe(result.joint)}")
    for note in result.notes:
        print(f"note: {note}")
    if files:
        print("wrote " + ", ".join(files))
    return 0


def describe(fit) -> str:
    """One line: the estimates with standard errors, the time constant and the residuals."""
    from shockid.physics.viscosity import CELSIUS_ZERO as CELSIUS

    ambient = (f"T_amb = {fit.ambient - CELSIUS:.2f} C (given)" if fit.ambient_given else
               f"T_amb = {fit.ambient - CELSIUS:.3f} +- {fit.stderr[2]:.2g} C")
    return (f"C = {fit.heat_capacity:.5g} +- {fit.stderr[0]:.2g} J/K, G = {fit.conductance:.5g} +- {fit.stderr[1]:.2g} W/K, "
            f"{ambient}, C/G = {fit.time_constant:.4g} +- {fit.time_constant_stderr:.2g} s; "
            f"RMS temperature misfit {fit.rms_temperature:.3g} K over {fit.samples} samples")
