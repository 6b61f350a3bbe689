"""Run a serial, GIL-free Numba kernel over disjoint ranges of items on a few threads.

A kernel ``kernel(t0, t1, *args)`` compiled with ``nogil=True`` handles items
``t0 .. t1 - 1`` one after the other and writes only those items' outputs, so its result
does not depend on how the items are split or on the threads. :func:`run_ranges` runs it
on Numba's thread count (:func:`numba.get_num_threads`: ``NUMBA_NUM_THREADS``, or what a
worker set with :func:`numba.set_num_threads`), in the calling thread when that is one or
there is one item. Against a Numba parallel loop (``prange``) it compiles the kernel once,
by the normal pipeline: a parallel loop compiles its body as a separate function that is
optimised and turned into machine code again with everything it calls, seconds of every
first run for the Monte Carlo kernel.
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

__all__ = ["run_ranges"]

#: Ranges per thread: one more piece than threads evens out items of unequal cost a little
#: (a Numba parallel loop splits its range into one chunk per thread).
PIECES_PER_THREAD = 2

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def _executor(workers: int) -> ThreadPoolExecutor:
    """The module's pool with at least ``workers`` threads (made on first use, grown when asked for more)."""
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < workers:
            old, _pool, _pool_size = _pool, ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kinrel-kernel"), workers
            if old is not None:
                old.shutdown(wait=False)
        return _pool


def run_ranges(kernel: Callable[..., Any], n: int, *args: Any) -> None:
    """``kernel(t0, t1, *args)`` over the items ``0 .. n - 1`` in disjoint ranges, on Numba's thread count.

    Parameters
    ----------
    kernel : Numba dispatcher compiled with ``nogil=True``
        Handles items ``t0 .. t1 - 1``, writing only their outputs.
    n : int
        Number of items.
    *args
        The kernel's other arguments.

    Notes
    -----
    The calling thread takes a share of the ranges itself, next to ``threads - 1`` pool
    threads; a kernel not compiled yet runs its first range alone first (it is compiled, or
    loaded, once).
    """
    import numba

    threads = min(int(numba.get_num_threads()), n)
    if threads <= 1:
        if n > 0:
            kernel(0, n, *args)
        return
    pieces = min(n, threads * PIECES_PER_THREAD)
    bounds = [(n * i) // pieces for i in range(pieces + 1)]
    todo = list(range(pieces))
    if not getattr(kernel, "signatures", True):  # not compiled yet: compile (or load) it here, once
        kernel(bounds[0], bounds[1], *args)
        todo = todo[1:]
    pool = _executor(threads - 1)
    mine = todo[::threads]  # every threads-th range in this thread, the others on the pool
    futures = [pool.submit(kernel, bounds[i], bounds[i + 1], *args) for i in todo if i not in mine]
    try:
        for i in mine:
            kernel(bounds[i], bounds[i + 1], *args)
    finally:
        for f in futures:
            f.result()
