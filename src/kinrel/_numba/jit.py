"""``njit`` and ``prange`` of the kinematics kernels: Numba's, or plain Python where the kernels
run interpreted.

A command whose work is a few poses (``kinrel fk`` of one configuration, ``kinrel ik`` of one
pose: :func:`kinrel.cli._few_poses`) sets ``NUMBA_DISABLE_JIT=1`` in its own process before
anything imports Numba. Numba would then return every decorated function undecorated; here
:mod:`kinrel.geometry.kernels` and :mod:`kinrel._numba.trig` do the same without importing
Numba at all, which is 0.2-0.4 s of such a command. The same source runs either way, the same
IEEE operations in the same order (the compiled code has no fast-math and no fused
multiply-add), so the same bits (tests/test_cli_kinematics.py compares the command's output
with the compiled library's).

When Numba is imported already, or the variable is not set, these are Numba's own (which
honour ``NUMBA_DISABLE_JIT`` as usual).
"""
from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["INTERPRETED", "njit", "prange"]

#: The kernels are plain Python in this process (NUMBA_DISABLE_JIT set before Numba was imported).
INTERPRETED: bool = os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0") and "numba" not in sys.modules

njit: Any
prange: Any
if INTERPRETED:
    def njit(*args: Any, **options: Any) -> Any:
        """The function itself, as ``numba.njit`` returns it under ``NUMBA_DISABLE_JIT``."""
        if len(args) == 1 and callable(args[0]) and not options:
            return args[0]
        return lambda f: f

    prange = range
else:
    from numba import njit, prange
