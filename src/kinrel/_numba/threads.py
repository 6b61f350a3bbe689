"""Run a serial, GIL-free Numba kernel over disjoint index ranges on threads.

Numba's parallel loops (``prange``) cost seconds of compilation per kernel on a first run
(the parallel-loop passes and the generated work function), which a user meets once after
every install or kernel change. A kernel written as ``kernel(t0, t1, *args)`` that handles
items ``t0 .. t1 - 1`` serially with ``nogil=True`` runs here on a small pool of Python
threads instead: the work of item ``t`` depends only on ``t`` (each writes its own output
rows), so the result is the same for any thread count or split.

The thread count is Numba's (:func:`numba.get_num_threads`: ``NUMBA_NUM_THREADS``, or what a
Dask worker set with :func:`numba.set_num_threads`); one thread, or one item, runs in the
calling thread with no pool at all.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

__all__ = ["run_ranges"]

_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_LOCK = threading.Lock()
#: Ranges per thread: a few more pieces than threads even out uneven items.
PIECES_PER_THREAD = 4


def _pool(size: int) -> ThreadPoolExecutor:
    global _POOL, _POOL_SIZE
    with _LOCK:
        if _POOL is None or _POOL_SIZE < size:
            if _POOL is not None:
                _POOL.shutdown(wait=False)
            _POOL = ThreadPoolExecutor(max_workers=size, thread_name_prefix="kinrel")
            _POOL_SIZE = size
        return _POOL


def run_ranges(kernel: Callable[..., Any], n: int, *args: Any) -> None:
    """``kernel(t0, t1, *args)`` over ``0 .. n - 1`` in disjoint ranges, on Numba's thread count.

    Parameters
    ----------
    kernel : Numba dispatcher compiled with ``nogil=True``
        Handles items ``t0 .. t1 - 1``; must write only the outputs of those items.
    n : int
        Number of items.
    *args
        The kernel's other arguments (shared, read-only except for each item's own outputs).
    """
    import numba

    threads = min(int(numba.get_num_threads()), n)
    if threads <= 1:
        kernel(0, n, *args)
        return
    pieces = min(n, threads * PIECES_PER_THREAD)
    bounds = [(n * i) // pieces for i in range(pieces + 1)]
    first = 0
    if not getattr(kernel, "signatures", True):  # not compiled yet: compile (or load) it once, here
        kernel(bounds[0], bounds[1], *args)
        first = 1
    pool = _pool(threads)
    futures = [pool.submit(kernel, bounds[i], bounds[i + 1], *args) for i in range(first, pieces)]
    for f in futures:
        f.result()
