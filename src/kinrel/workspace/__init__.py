"""Workspace: R over many configurations — maps, configuration selection, trajectories, scale-out.

Modules, bottom up: ``execution`` (chunked runs, :class:`Execution`), ``batch`` (R at many
configurations at once), ``selection`` (IK branches, the most reliable branch, fixture
placement), ``maps`` (joint and plane maps), ``paths`` (paths and the continuous branch
along them), ``trajectory`` (per-point and whole-operation reliability); ``redundancy``
(self-motion of redundant arms and free tool axes, below ``selection``).
"""
from kinrel._core.lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "kinrel.workspace.batch": ["METHODS", "cell_keys", "evaluate_configurations"],
    "kinrel.workspace.execution": ["ChunkRun", "Execution", "RunInterrupted", "run_chunks"],
    "kinrel.workspace.keepout": ["KeepOut", "KeepOutBox", "arm_points", "robot_keep_out"],
    "kinrel.workspace.maps": ["ReliabilityMap", "joint_map", "plane_map"],
    "kinrel.workspace.paths": ["BranchPath", "choose_branches", "make_path"],
    "kinrel.workspace.redundancy": [
        "FREE_AXES", "RedundancyOptimum", "RedundancySearch", "SelfMotion", "optimise_redundancy", "self_motion",
    ],
    "kinrel.workspace.selection": [
        "BranchRanking", "BranchReliability", "FixturePlacement", "FreeAxisChoice", "free_axis_search", "ik_candidates",
        "place_fixture", "rank_branches",
    ],
    "kinrel.workspace.trajectory": [
        "OperationReliability", "TrajectoryResult", "operation_reliability", "trajectory_reliability",
    ],
})
