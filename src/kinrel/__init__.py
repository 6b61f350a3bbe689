"""kinrel — geometric (kinematic) reliability of industrial robot arms.

R = P(X in Omega): the probability that the tool pose X of an arm with random geometric
and joint errors lies inside the process tolerance Omega.
"""
from ._validation import KinrelError, KinrelWarning

__version__ = "0.1.0"

__all__ = ["KinrelError", "KinrelWarning", "__version__"]
