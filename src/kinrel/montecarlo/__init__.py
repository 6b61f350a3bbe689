"""Exact nonlinear Monte Carlo estimators (fused Numba kernel).

Registered estimators (``kinrel.reliability.estimate(problem, method, **options)``):

``mc``     plain Monte Carlo, Wilson (or Clopper-Pearson) interval
``qmc``    randomised scrambled Sobol', Student-t interval over scramblings
``lhs``    replicated Latin hypercube
``cv``     control variate from the first-order model (same sample), exact E[C]
``is``     importance sampling for rare failures around the nominal pose: directional
           sampling in the whitened space (default) or a variance-inflated Gaussian
``subset`` subset simulation (modified Metropolis, p0 = 0.1)
``form``, ``sorm``  approximations (several design points), labelled ``exact=False``
``auto``   the fastest unbiased method for the requested interval

:func:`sample_deviations` returns the exact pose-deviation samples (pose clouds).
"""
from ._kernel import compile_errors, sample_deviations
from .estimators import baselines, cv, first_order_value, lhs, mc, qmc
from .rare import directional_is, subset
from .form import form, sorm
from .auto import auto

__all__ = [
    "sample_deviations", "compile_errors", "baselines", "first_order_value",
    "mc", "qmc", "lhs", "cv", "directional_is", "subset", "form", "sorm", "auto",
]
