"""How many threads shockid's independent work may use, and a task run beside the caller's own.

``SHOCKID_THREADS`` sets the number (default: the cores this process may use; 1 runs everything
in the calling thread, e.g. inside a Dask worker that already has a core of its own).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

from shockid.core.errors import InputError

THREADS_ENV = "SHOCKID_THREADS"


def thread_count() -> int:
    """Threads for independent work: ``SHOCKID_THREADS`` or the usable cores."""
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


@contextmanager
def beside(task, *args, **kwargs):
    """``task(*args, **kwargs)`` on a second thread while the ``with`` block runs (on the calling
    thread first where :func:`thread_count` is 1); yields a function that waits for its result."""
    if thread_count() < 2:
        result = task(*args, **kwargs)
        yield lambda: result
        return
    with ThreadPoolExecutor(1, thread_name_prefix="shockid-beside") as pool:
        yield pool.submit(task, *args, **kwargs).result
