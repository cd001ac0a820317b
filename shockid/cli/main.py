"""Command line: thin commands over the library. Heavy modules are imported inside the commands.

Every command module defines ``register(subparsers)``; errors that shockid raises on purpose
(:class:`shockid.core.errors.ShockidError`) are printed on one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys

from shockid._version import __version__


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # pragma: no cover - exercised through the CLI
        sys.stderr.write(f"shockid: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from shockid.cli import batch as cli_batch
    from shockid.cli import cache as cli_cache
    from shockid.cli import compare as cli_compare
    from shockid.cli import design as cli_design
    from shockid.cli import export as cli_export
    from shockid.cli import fit as cli_fit
    from shockid.cli import params as cli_params
    from shockid.cli import plan as cli_plan
    from shockid.cli import inspect as cli_inspect
    from shockid.cli import simulate as cli_simulate
    from shockid.cli import thermal as cli_thermal

    parser = _Parser(prog="shockid", description="Twin-tube damper models identified from rig data.")
    parser.add_argument("--version", action="version", version=f"shockid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    cli_params.register(sub)
    cli_simulate.register(sub)
    cli_inspect.register(sub)
    cli_fit.register(sub)
    cli_export.register(sub)
    cli_design.register(sub)
    cli_compare.register(sub)
    cli_batch.register(sub)
    cli_cache.register(sub)
    cli_plan.register(sub)
    cli_thermal.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from shockid.core.errors import ShockidError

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
