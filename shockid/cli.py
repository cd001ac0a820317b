"""Command line: thin commands over the library. Heavy modules are imported inside the commands.

Every command module defines ``register(subparsers)``; errors that shockid raises on purpose
(:class:`shockid.errors.ShockidError`) are printed on one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from ._version import __version__


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # pragma: no cover - exercised through the CLI
        sys.stderr.write(f"shockid: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def print_json(data) -> None:
    """Machine-readable output on stdout (non-finite numbers as null)."""
    from .io_utils import json_safe

    sys.stdout.write(json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def load_damper_parameters(path: str | None):
    """The bundled default damper, or the parameter file at ``path`` (TOML or JSON)."""
    from .damper_params import DamperParameters, default_damper
    from .params import load

    return default_damper() if path is None else load(DamperParameters, path)


def _cmd_params(args) -> int:
    from .damper_params import default_damper
    from .params import to_dict, to_toml

    params = default_damper() if args.which == "default" else load_damper_parameters(args.which)
    if args.json:
        print_json(to_dict(params))
    else:
        sys.stdout.write(to_toml(params))
    return 0


def _register_params(sub) -> None:
    p = sub.add_parser("params", help="print a damper parameter set as editable TOML")
    p.add_argument("which", help="'default' (the bundled damper) or a parameter file to check and print")
    p.add_argument("--json", action="store_true", help="print JSON instead of TOML")
    p.set_defaults(func=_cmd_params)


def build_parser() -> argparse.ArgumentParser:
    from . import cli_fit, cli_inspect, cli_simulate

    parser = _Parser(prog="shockid", description="Twin-tube damper models identified from rig data.")
    parser.add_argument("--version", action="version", version=f"shockid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _register_params(sub)
    cli_simulate.register(sub)
    cli_inspect.register(sub)
    cli_fit.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .errors import ShockidError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ShockidError as err:
        sys.stderr.write(f"shockid: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("shockid: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
