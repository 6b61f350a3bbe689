"""Python entry points of the Monte Carlo kernels: counts, margins and deviations of samples.

* :func:`count_cells` — the one counting kernel: integer counts (:data:`COUNT_COLUMNS`) of
  any blocks of samples of any cells of a :class:`~.compile.BatchChain`;
  :func:`count_inside` is its one-configuration case.
* :func:`cell_deviations` — exact pose deviations of given parameter draws at every cell.
* :func:`margins`, :func:`inside_points` — the domain margin / membership at given
  points (QMC, LHS, importance sampling, FORM).
* :func:`sample_deviations` — the exact pose cloud of a problem (the ``mc`` samples).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.validation import KinrelError, check_positive
from kinrel._numba.rng import seed_key
from kinrel._numba.threads import run_ranges
from kinrel.domains.encoding import COUPLED
from kinrel.reliability.montecarlo.compile import BatchChain, Compiled, compile_errors
from kinrel.reliability.montecarlo.kernels import (
    BLOCK,
    _cell_deviations,
    _dev_samples,
    _eval_points,
    _inside_points,
    block_counts,
)
from kinrel.reliability.problem import Problem
from kinrel.uncertainty.errormodel import ErrorModel

__all__ = ["COUNT_COLUMNS", "count_cells", "count_inside", "cell_deviations", "margins", "inside_points", "parts",
           "sample_deviations"]

COUNT_COLUMNS = ("inside", "linear_inside", "both", "samples", "position_inside", "orientation_inside",
                 "position_and_linear", "orientation_and_linear")


def count_cells(cells: BatchChain, keys: ArrayLike, blocks: ArrayLike, *, linear: bool = False) -> np.ndarray:
    """Integer Monte Carlo counts of blocks of samples of many cells (one fused kernel).

    Every sample of cell ``c`` has index ``i`` on the counter-based stream of ``keys[c]``;
    its standard normals, parameters, exact pose deviation (with the cell's own chain
    arrays), membership and, with ``linear``, first-order membership are computed by the
    lane kernels of this module. A block's counts therefore depend only on the cell, the
    key and the sample indices, never on the blocking, the other blocks or the threads:
    the counts of samples ``0 .. n - 1`` of a one-cell batch
    (:func:`~.compile.compile_errors`) summed over any blocking equal
    :func:`count_inside`'s, which is this function on that batch.

    Parameters
    ----------
    cells : BatchChain
        From :func:`~.compile.batch_chain` (or ``compile_errors(problem).batch``).
    keys : (C,) uint64
        Stream key of each cell (e.g. ``seed_key(seed)[0]``, ``kinrel.workspace.cell_keys``).
    blocks : (T, 3) int
        One task per row ``(cell, first sample index, number of samples)``: samples
        ``first .. first + number - 1`` of that cell's stream.
    linear : bool
        Also count the first-order (control variate) columns; they are 0 otherwise.

    Returns
    -------
    (T, 8) int64
        Columns :data:`COUNT_COLUMNS`: exact inside, linear inside, both, samples, inside
        the position primitives, inside the orientation primitives (see :func:`parts`),
        and each of those two with linear inside.
    """
    keys = np.ascontiguousarray(keys, dtype=np.uint64).reshape(-1)
    blocks = np.asarray(blocks, dtype=np.int64).reshape(-1, 3)
    if keys.shape[0] != cells.cells:
        raise KinrelError(f"keys: expected one key per cell ({cells.cells}), got {keys.shape[0]}")
    out = np.zeros((blocks.shape[0], 8), dtype=np.int64)
    if blocks.shape[0]:
        tcell, tstart, tsize = (np.ascontiguousarray(blocks[:, j]) for j in range(3))
        if tcell.min() < 0 or tcell.max() >= cells.cells:
            raise KinrelError(f"blocks: expected cell indices in 0..{cells.cells - 1}, got {tcell.min()}..{tcell.max()}")
        if tstart.min() < 0 or tsize.min() < 0:
            raise KinrelError("blocks: expected first sample indices and sample numbers >= 0")
        run_ranges(block_counts, tcell.shape[0], keys, tcell, tstart, tsize, bool(linear), *cells.count_args(), out)
    return out


def count_inside(cp: Compiled, key: int | np.uint64, start: int, n: int, *, linear: bool = False) -> np.ndarray:
    """Per-block integer counts (nblocks, 8), columns :data:`COUNT_COLUMNS`, of samples
    ``start .. start + n - 1`` of one compiled problem, in blocks of :data:`BLOCK` samples:
    :func:`count_cells` on its one-cell batch."""
    if start % BLOCK:
        raise KinrelError(f"start: expected a multiple of the block size {BLOCK}, got {start}")
    first = start + BLOCK * np.arange((max(n, 0) + BLOCK - 1) // BLOCK, dtype=np.int64)
    blocks = np.stack([np.zeros_like(first), first, np.minimum(BLOCK, start + n - first)], axis=1)
    return count_cells(cp.batch, np.array([key], dtype=np.uint64), blocks, linear=linear)


def cell_deviations(cells: BatchChain, E: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Exact pose deviations of given parameter draws at every cell of a :class:`BatchChain`.

    Parameters
    ----------
    cells : BatchChain
    E : (C, N, k) or (N, k) float
        Parameter deviations (SI, the error model's order); (N, k) is shared by every cell.

    Returns
    -------
    X : (C, N, 6) float
        Deviations ``(dp, dw)`` in each cell's nominal tool frame.
    inside : (C, N) bool
        Membership in the domain the batch was compiled with.
    """
    Ea = np.asarray(E, dtype=float)
    if Ea.ndim == 2:
        Ea = np.broadcast_to(Ea, (cells.cells,) + Ea.shape)
    Ea = np.ascontiguousarray(Ea)
    C, N = Ea.shape[:2]
    X = np.empty((C, N, 6))
    inside = np.empty((C, N), dtype=np.bool_)
    if C and N:
        f = cells.fixed
        _cell_deviations(Ea, cells.kinds, cells.vals, cells.c0, cells.s0, cells.pmap, cells.cidx, cells.consts,
                         f.dcodes, f.dparams, X, inside)
    return X, inside


def _points(cp: Compiled, Z: ArrayLike) -> np.ndarray:
    Za = np.ascontiguousarray(Z, dtype=np.float64)
    if Za.ndim != 2 or Za.shape[1] != cp.k:
        raise KinrelError(f"points: expected shape (n, {cp.k}), got {Za.shape}")
    return Za


def margins(cp: Compiled, Z: ArrayLike, *, uniform: bool = False) -> np.ndarray:
    """Exact margins (> 0 inside, :func:`kinrel.domains.margin_encoded`) at points Z (n, k).

    ``Z`` holds independent standard normals per parameter (whitened: Cholesky factor and
    copula applied in the kernel), or uniforms with ``uniform`` (mapped by the inverse
    normal CDF). Returns (n,).
    """
    Za = _points(cp, Z)
    m = np.empty(Za.shape[0])
    if Za.shape[0]:
        _eval_points(Za, bool(uniform), False, *cp.args(), m, np.empty(1))  # type: ignore[call-arg]  # mypy cannot count star-expanded kernel arguments
    return m


def inside_points(cp: Compiled, Z: ArrayLike, *, uniform: bool = False) -> np.ndarray:
    """Counts (3,) (inside, inside the position part, inside the orientation part) at points Z (n, k) (as :func:`margins`)."""
    Za = _points(cp, Z)
    out = np.zeros(((Za.shape[0] + 1023) // 1024, 3), dtype=np.int64)
    if Za.shape[0]:
        _inside_points(Za, bool(uniform), *cp.args()[:17], out)  # type: ignore[call-arg]  # mypy cannot count star-expanded kernel arguments
    return out.sum(axis=0)


def parts(cp: Compiled) -> tuple[bool, bool]:
    """Whether the position / orientation reliabilities are defined for this domain.

    The domain's primitives split into position ones (sphere, ellipsoid, cylinder, box)
    and orientation ones (angle box, cone, geodesic ball); a coupled primitive ties both,
    so neither part is reported then (as :func:`kinrel.reliability.analytic.probability`, which gives
    NaN). A part without primitives has reliability 1.
    """
    types = cp.dcodes[1::2][: int(cp.dcodes[0])]
    ok = not np.any(types == COUPLED)
    return ok, ok


def sample_deviations(problem: Problem, n: int, seed: int | None = 0, *, errors: ErrorModel | None = None,
                      return_parameters: bool = False) -> tuple[np.ndarray, ...]:
    """Exact pose-deviation samples (pose cloud) of a problem.

    Parameters
    ----------
    problem : Problem
    n : int
        Number of samples (> 0).
    seed : int or None
        The same seed gives the same samples as the ``mc`` estimator's first ``n``; None
        draws fresh entropy.
    errors : ErrorModel, optional
        Another error model on the same robot (e.g. ``problem.errors.subset(...)``).
    return_parameters : bool
        Also return the sampled parameter values (n, k) (SI, model parameter order).

    Returns
    -------
    x : (n, 6) float
        Deviation vectors ``(dp, dw)`` in the nominal tool frame.
    inside : (n,) bool
        Membership in the problem's domain.
    params : (n, k) float, only with ``return_parameters``
    """
    if isinstance(n, bool) or int(check_positive(n, "n")) != n:
        raise KinrelError(f"n: expected a positive integer, got {n!r}")
    n = int(n)
    cp = compile_errors(problem, errors)
    key, _ = seed_key(seed)
    X = np.empty((n, 6))
    E = np.empty((n, cp.k))
    inside = np.empty(n, dtype=np.bool_)
    _dev_samples(np.uint64(key), np.int64(0), *cp.args(), X, E, inside)  # type: ignore[call-arg]  # mypy cannot count star-expanded kernel arguments
    return (X, inside, E) if return_parameters else (X, inside)
