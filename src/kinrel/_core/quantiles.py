"""The two-sided standard normal quantile of a confidence level: one home for the ``z`` of every interval.

SciPy's ``scipy.special.ndtri``, imported on first use (``scipy.stats`` takes 0.7 s to import;
``scipy.stats.norm.ppf`` gives the same values).
"""
from __future__ import annotations

__all__ = ["normal_quantile"]


def normal_quantile(confidence: float) -> float:
    """Two-sided standard normal quantile ``z`` of a confidence level (0.95 -> 1.95996...)."""
    from scipy.special import ndtri

    return float(ndtri(0.5 + 0.5 * confidence))
