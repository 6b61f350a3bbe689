"""Uncertain inputs: the error model (parameters, laws, correlations) and first-order, second-order and unscented propagation."""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.uncertainty.errormodel": [
        "GROUPS", "ISO9283_RP_FACTOR", "ErrorModel", "GeneralizedNormal", "Mixture", "Normal", "TruncatedNormal", "Uniform", "is_angle",
        "parameter_group", "sigma_from_repeatability",
    ],
    "kinrel.uncertainty.propagation": ["PoseDistribution", "absolute_wpr_covariance", "propagate", "propagate_checked"],
    "kinrel.uncertainty.secondorder": ["SecondOrder", "parameter_hessian", "propagate_second_order", "quadratic_moments"],
    "kinrel.uncertainty.sigmapoints": ["Unscented", "law_kurtosis", "unscented"],
})
