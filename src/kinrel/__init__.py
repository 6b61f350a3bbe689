"""kinrel — geometric (kinematic) reliability of industrial robot arms.

R = P(X in Omega): the probability that the tool pose X of an arm with random geometric
and joint errors lies inside the process tolerance Omega.

The package is layered (see docs/DEVELOPING.md): ``_core`` -> ``_numba`` -> ``geometry`` ->
``uncertainty`` -> ``domains`` -> ``reliability`` -> ``workspace`` -> ``measurement`` ->
``lifetime`` -> ``study`` -> ``report`` -> ``cli``. The entry points a notebook needs are
importable from here; they are loaded on first use, so ``import kinrel`` stays light.
"""
from kinrel._core.lazy import attach
from kinrel._core.validation import KinrelError, KinrelWarning

__version__ = "0.1.0"

# The entry points a notebook needs, loaded on first use (so ``import kinrel`` stays light).
_getattr, _dir, _entry_points = attach(__name__, {
    "kinrel._core.display": ["ProgressBar"],
    "kinrel.geometry.robots": ["get_robot", "robot_names"],
    "kinrel.geometry.model": ["RobotModel"],
    "kinrel.geometry.kinematics": ["fk", "jacobian"],
    "kinrel.geometry.inverse": ["ik"],
    "kinrel.uncertainty.errormodel": ["ErrorModel"],
    "kinrel.uncertainty.propagation": ["propagate"],
    "kinrel.reliability.problem": ["Problem", "ReliabilityResult"],
    "kinrel.reliability.registry": ["estimate", "assess", "ESTIMATORS"],
    "kinrel.study.files": ["load_study", "parse_study"],
    "kinrel.workspace.maps": ["joint_map", "plane_map"],
    "kinrel.workspace.trajectory": ["trajectory_reliability"],
    "kinrel.report.html": ["write_report"],
})
__getattr__, __dir__ = _getattr, _dir
__all__ = ["KinrelError", "KinrelWarning", "__version__", *_entry_points]
