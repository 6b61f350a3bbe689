"""Run a serial, GIL-free Numba kernel over disjoint ranges of items on a few threads.

A kernel ``kernel(t0, t1, *args)`` compiled with ``nogil=True`` handles items
``t0 .. t1 - 1`` one after the other and writes only those items' outputs, so its result
does not depend on how the items are split or on the threads. :func:`run_ranges` runs it
on Numba's thread count (:func:`numba.get_num_threads`: ``NUMBA_NUM_THREADS``, or what a
worker set with :func:`numba.set_num_threads`), in the calling thread when that is one or
there is one item. A kernel that replaces a parallel loop is compiled with
``error_model="numpy"``, as Numba compiles a parallel loop's body, so it keeps the loop's
semantics (a division by zero gives inf or NaN, not an exception). A kernel whose inner loop
calls other kernels with arrays per item can be slower than the parallel loop was (measured:
the directional IS four times); time it against the loop before converting. Against a Numba
parallel loop (``prange``) it compiles the kernel once,
by the normal pipeline: a parallel loop compiles its body as a separate function that is
optimised and turned into machine code again with everything it calls, seconds of every
first run for the Monte Carlo kernel.
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

__all__ = ["run_ranges"]

#: Ranges per thread: the threads take the ranges one after the other as they finish one, so a
#: thread slowed down (other work on the machine, a core shared with it) takes fewer of them.
PIECES_PER_THREAD = 8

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
    The items are cut into up to ``threads * PIECES_PER_THREAD`` ranges, which the calling
    thread and ``threads - 1`` pool threads take in turn, each the next one left as it finishes
    one; a kernel not compiled yet runs its first range alone first (it is compiled, or loaded,
    once). Which thread runs a range changes nothing of its outputs.
    """
    import numba

    threads = min(int(numba.get_num_threads()), n)
    if threads <= 1:
        if n > 0:
            kernel(0, n, *args)
        return
    pieces = min(n, threads * PIECES_PER_THREAD)
    bounds = [(n * i) // pieces for i in range(pieces + 1)]
    first = 0
    if not getattr(kernel, "signatures", True):  # not compiled yet: compile (or load) it here, once
        kernel(bounds[0], bounds[1], *args)
        first = 1
    pending = iter(range(first, pieces))
    take = threading.Lock()
    failed: list[BaseException] = []

    def drain() -> None:
        while not failed:
            with take:
                i = next(pending, None)
            if i is None:
                return
            try:
                kernel(bounds[i], bounds[i + 1], *args)
            except BaseException as exc:  # stop the other threads at their next range; re-raised below
                failed.append(exc)
                raise

    pool = _executor(threads - 1)
    futures = [pool.submit(drain) for _ in range(threads - 1)]
    try:
        drain()
    finally:
        for f in futures:
            f.exception()  # wait for every thread: the outputs are complete (or an error is raised) on return
    if failed:
        raise failed[0]
