"""Independent integrations (the tests of a fit, the loops of a prediction) on the machine's cores.

CasADi (3.7 and later) releases Python's GIL while a numeric function runs, so threads integrate
different tests at once without copying models into other processes. ``SHOCKID_THREADS`` sets the
number of threads (:func:`shockid.core.threads.thread_count`).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

from shockid.core.threads import thread_count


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
