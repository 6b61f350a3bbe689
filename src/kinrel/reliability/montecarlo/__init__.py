"""Exact nonlinear Monte Carlo estimators (fused Numba kernels).

Registered estimators (``kinrel.reliability.estimate(problem, method, **options)``; their
options and the seed convention: :mod:`kinrel.reliability.options`):

``mc``     plain Monte Carlo, Wilson (or Clopper-Pearson) interval
``qmc``    randomised scrambled Sobol', Student-t interval over scramblings
``lhs``    replicated Latin hypercube
``cv``     control variate from the first-order model (same sample), exact E[C]
``is``     importance sampling for rare failures around the nominal pose: directional
           sampling in the whitened space (default) or a variance-inflated Gaussian
``subset`` subset simulation (modified Metropolis, p0 = 0.1)
``form``, ``sorm``  approximations (several design points), labelled ``exact=False``
``auto``   the fastest unbiased method for the requested interval

Modules, bottom up: :mod:`.compile` (problem or configurations -> kernel arrays),
:mod:`.kernels` (Numba), :mod:`.sampling` (the kernels' Python entry points),
:mod:`.stopping` (intervals, stopping rule), :mod:`.results` (first-order value,
baselines, the result record), then the estimators.

:func:`sample_deviations` returns the exact pose-deviation samples (pose clouds).
Many configurations at once (map cells, path points): :func:`batch_chain` compiles them
into a :class:`BatchChain` (:func:`compile_errors` is its one-cell case);
:func:`count_cells` gives the integer Monte Carlo counts (columns :data:`COUNT_COLUMNS`) of
any blocks of samples of any cells, bit-identical to the single-problem estimators for
the same stream key; :func:`cell_deviations` the exact pose deviations of given parameter
draws at every cell.

:func:`sobol_indices` (:mod:`.sensitivity`): first-order and total Sobol' indices of the
failure indicator per group of error sources (pick-freeze on the exact kernels).
"""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.reliability.montecarlo.compile": ["BatchChain", "Compiled", "batch_chain", "compile_errors"],
    "kinrel.reliability.montecarlo.sampling": [
        "COUNT_COLUMNS", "cell_deviations", "count_cells", "count_inside", "sample_deviations",
    ],
    "kinrel.reliability.montecarlo.results": ["baselines", "first_order_value"],
    "kinrel.reliability.montecarlo.estimators": ["cv", "lhs", "mc", "qmc"],
    "kinrel.reliability.montecarlo.rare": ["directional_is", "subset"],
    "kinrel.reliability.montecarlo.design_point": ["form", "sorm"],
    "kinrel.reliability.montecarlo.automatic": ["auto"],
    "kinrel.reliability.montecarlo.sensitivity": ["SobolResult", "parameter_groups", "sobol_indices"],
})
