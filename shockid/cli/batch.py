"""``shockid batch``: fit a fleet of dampers listed in a manifest on a Dask cluster."""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import threading
import time
from pathlib import Path

CONNECT_TIMEOUT_S = 10
# one fit at a time per worker process: stdout/stderr capture and matplotlib are process-wide
# (a cluster's workers may run several threads)
_FIT_LOCK = threading.Lock()


def register(sub) -> None:
    p = sub.add_parser("batch", help="fit every damper of a manifest (id, plan or files, options) on Dask")
    p.add_argument("manifest", metavar="MANIFEST.csv",
                   help="one row per damper: id, then plan (a test plan) or files (rig files or folders "
                        "separated by ';'), optionally options (further 'shockid fit' options); paths "
                        "relative to the manifest")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output folder: fleet.csv, fleet_report.html and one folder per damper")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local "
                        "cluster; workers must see the files and DIR at the same paths)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--force", action="store_true", help="fit again dampers already fitted with the same inputs")
    p.add_argument("--json", action="store_true", help="print a machine-readable summary on stdout")
    p.set_defaults(func=run_batch)


def run_fit_command(argv: list[str]) -> tuple[int, str, str]:
    """``shockid fit ...`` (``argv`` without the program name) in this process: its exit status,
    stdout and stderr (runs on a worker). Only the fit command is parsed: the batch command does
    not go through the whole command line (which registers it)."""
    from shockid.cli import fit as cli_fit
    from shockid.core.errors import ShockidError

    parser = argparse.ArgumentParser(prog="shockid")
    cli_fit.register(parser.add_subparsers(dest="command", required=True))
    stdout, stderr = io.StringIO(), io.StringIO()
    with _FIT_LOCK, contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            args = parser.parse_args(argv)
            code = int(args.func(args) or 0)
        except ShockidError as err:  # as the command line reports it
            sys.stderr.write(f"shockid: error: {err}\n")
            code = 2
        except SystemExit as exit_:  # usage errors of the fit options
            code = exit_.code if isinstance(exit_.code, int) else 2
    return code, stdout.getvalue(), stderr.getvalue()


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None):
    """A Dask client of the scheduler at ``scheduler``, or of a new local cluster of worker processes."""
    import logging
    import os

    from distributed import Client, LocalCluster

    from shockid.core.threads import THREADS_ENV

    from shockid.core.errors import InputError

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as err:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler} within {CONNECT_TIMEOUT_S} s "
                             f"({type(err).__name__}: {err})") from None
        with client:
            yield client
        return
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}: expected a positive number of worker processes")
    inherited = os.environ.get(THREADS_ENV)
    os.environ.setdefault(THREADS_ENV, "1")  # the workers inherit it: one core each, no threads per test
    try:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
            yield client
    finally:
        if inherited is None:
            os.environ.pop(THREADS_ENV, None)


def _progress_bar(done: int, total: int, outcome) -> None:
    width = 30
    filled = int(width * done / total)
    note = "skipped" if outcome.skipped else outcome.status
    sys.stderr.write(f"\r  [{'#' * filled}{'.' * (width - filled)}] {done}/{total}  {outcome.id}: {note}"
                     + " " * 12)
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def run_batch(args: argparse.Namespace) -> int:
    from shockid.cli.common import print_json
    from shockid.fleet.manifest import read_manifest
    from shockid.fleet.report import write_fleet_results
    from shockid.fleet.runner import run_fleet

    start = time.perf_counter()
    jobs = read_manifest(args.manifest)  # every row checked before anything runs
    out = Path(args.out)
    show = sys.stderr.isatty() and not args.json
    with dask_client(args.scheduler, args.workers) as client:
        if show:
            sys.stderr.write(f"fitting {len(jobs)} dampers on {len(client.scheduler_info()['workers'])} workers\n")
        outcomes = run_fleet(jobs, out, client, run_fit_command, force=args.force,
                             progress=_progress_bar if show else None)
    flags = write_fleet_results(outcomes, out)
    summary = {
        "dampers": len(outcomes),
        "succeeded": [o.id for o in outcomes if o.fitted and not o.skipped],
        "failed": [o.id for o in outcomes if not o.fitted],
        "skipped": [o.id for o in outcomes if o.skipped],
        "flagged": sorted(flags),
        "wall_time_s": time.perf_counter() - start,
    }
    if args.json:
        print_json(summary)
    else:
        print(f"{summary['dampers']} dampers in {summary['wall_time_s']:.1f} s: {len(summary['succeeded'])} fitted, "
              f"{len(summary['skipped'])} skipped (done before), {len(summary['failed'])} failed, "
              f"{len(summary['flagged'])} flagged")
        for o in outcomes:
            if not o.fitted:
                print(f"  failed {o.id}: {o.error}")
        for ident, names in flags.items():
            print(f"  flagged {ident}: {', '.join(names)}")
        print(f"wrote {out / 'fleet.csv'}, {out / 'fleet_report.html'}")
    return 1 if summary["failed"] else 0
