"""Geometry: rotations, immutable robot models, the catalogue, FK/Jacobians and IK.

Modules: :mod:`~kinrel.geometry.rotations`, :mod:`~kinrel.geometry.model`
(:class:`RobotModel`, its elementary chain and joint conventions),
:mod:`~kinrel.geometry.robots` (the catalogue), :mod:`~kinrel.geometry.kinematics` (FK,
Jacobians, dexterity; its *checked* entry points ``fk_checked`` and ``jacobians_checked``
take already-validated mechanical angles; the Numba kernels and chain operations are in
:mod:`~kinrel.geometry.kernels`), :mod:`~kinrel.geometry.fanuc` (the LR Mate
structure, its vectorised closed-form IK candidates and the FANUC CONFIG string),
:mod:`~kinrel.geometry.structure` (joint screws at the zero configuration, closed-form
structure detection, branch labels), :mod:`~kinrel.geometry.subproblems` (Paden-Kahan),
:mod:`~kinrel.geometry.pieper` (spherical wrists), :mod:`~kinrel.geometry.ur` (three
parallel axes), :mod:`~kinrel.geometry.numerical` (multi-start damped least squares),
:mod:`~kinrel.geometry.inverse` (IK; named so that the function ``ik`` does not shadow its module)
and :mod:`~kinrel.geometry.urdf` (URDF serial chains in and out).
"""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.geometry.fanuc": [
        "BRANCH_LABELS", "FanucCandidates", "FanucStructure", "fanuc_config", "fanuc_ik_candidates", "fanuc_structure",
        "turn_number",
    ],
    "kinrel.geometry.inverse": ["IKSolutions", "SOLVERS", "closed_form", "ik", "ik_branches", "ik_numerical",
                                "pose_error"],
    "kinrel.geometry.kinematics": [
        "SingularityDistances", "condition_number", "fk", "fk_chain", "fk_checked", "jacobian", "jacobians_checked",
        "manipulability", "parameter_jacobian", "poses_jacobians_checked", "singularity_distances",
    ],
    "kinrel.geometry.model": ["Chain", "Convention", "JointType", "RobotModel"],
    "kinrel.geometry.numerical": ["multistart"],
    "kinrel.geometry.pieper": ["IKCandidates", "spherical_wrist_candidates"],
    "kinrel.geometry.robots": ["ROBOTS", "get_robot", "robot_names"],
    "kinrel.geometry.rotations": [
        "invert_transform", "is_rotation", "make_transform", "matrix_to_quat", "matrix_to_rotvec", "matrix_to_wpr",
        "matrix_to_zyx", "quat_to_matrix", "rotvec_to_matrix", "rotx", "roty", "rotz", "skew", "wpr_rate_matrix",
        "wpr_to_matrix", "zyx_to_matrix",
    ],
    "kinrel.geometry.structure": ["ClosedFormStructure", "ScrewChain", "closed_form_structure", "screw_chain"],
    "kinrel.geometry.ur": ["three_parallel_candidates"],
    "kinrel.geometry.urdf": ["UrdfChain", "UrdfJoint", "read_urdf", "read_urdf_chain", "urdf_text", "write_urdf"],
})
