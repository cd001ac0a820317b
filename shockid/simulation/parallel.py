"""Independent integrations (the tests of a fit, the loops of a prediction) on the machine's cores.

CasADi (3.7 and later) releases Python's GIL while a numeric function runs, so threads integrate
different tests at once without copying models into other processes. ``SHOCKID_THREADS`` sets the
number of threads (default: the cores this process may use; 1 runs everything in the calling
thread, e.g. inside a Dask worker that already has a core of its own).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

from shockid.core.errors import InputError

THREADS_ENV = "SHOCKID_THREADS"


def thread_count() -> int:
    """Threads for independent integrations: ``SHOCKID_THREADS`` or the usable cores."""
    text = os.environ.get(THREADS_ENV, "").strip()
    if not text:
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        raise InputError(f"{THREADS_ENV} = '{text}': expected a whole number of threads, 1 or more")
    return count


@lru_cache(maxsize=None)
def _pool(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="shockid")


def parallel_map(function, items) -> list:
    """``[function(item) for item in items]``, on up to :func:`thread_count` threads, in order.

    The first exception raised by a call is raised here (after every call has ended).
    """
    items = list(items)
    threads = min(thread_count(), len(items))
    if threads <= 1:
        return [function(item) for item in items]
    return list(_pool(threads).map(function, items))
