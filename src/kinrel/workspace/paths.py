"""Cartesian paths and the continuous IK branch along them.

Path
    :func:`make_path` interpolates waypoints: ``"none"`` (as given), ``"linear"``
    (positions on straight segments, orientation by slerp, points spread by arc length) or
    ``"circular"`` (an arc through three waypoint positions, orientation slerp from the
    first to the last).

Branch choice
    :func:`choose_branches` solves every IK branch (and every whole-turn variant inside the
    limits) at every point and runs a dynamic programme over them: a transition is allowed
    only if no joint moves more than ``max_step`` between consecutive points (continuity: no
    jump of branch or turn), and the path maximises the minimum first-order R, ties broken
    by the least joint motion.

Continuous families (:mod:`kinrel.workspace.redundancy`)
    The same dynamic programme chooses a point of a continuous family at every path point,
    over samples of it: for a symmetric tool (``free_axis="tool_z"``) on a 6-joint arm, every
    IK branch at a grid of rotations about the tool axis (spacing at most ``max_step / 2``);
    for a 7-joint arm, the self-motion traced at the first point and carried along the path
    (:func:`kinrel.workspace.redundancy.follow_self_motion`, spacing at most ``max_step / 4``).
    The continuity bound then also keeps the free angle and the self-motion from jumping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from kinrel._core.display import dataframe, field_item, quantity, summary, vector_columns
from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_positive
from kinrel.geometry.rotations import make_transform, matrix_to_rotvec, rotvec_to_matrix
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.workspace.batch import evaluate_checked
from kinrel.workspace.redundancy import FreeAxis, check_free_axis, follow_self_motion, rotate_tool
from kinrel.workspace.selection import ik_candidates

__all__ = ["make_path", "choose_branches", "BranchPath", "check_poses", "choose_checked"]

INTERPOLATIONS = ("none", "linear", "circular")


# =============================================================================== paths
def _slerp(R0, R1, t):
    w = matrix_to_rotvec(R0.T @ R1)
    return R0 @ rotvec_to_matrix(np.asarray(t)[:, None] * w)


def make_path(waypoints, *, interpolation: Literal["none", "linear", "circular"] = "linear",
              points: int | None = None) -> np.ndarray:
    """Tool poses along a Cartesian path.

    Parameters
    ----------
    waypoints : (W, 4, 4) float
        Poses in World (m).
    interpolation : {"none", "linear", "circular"}
        ``circular`` needs exactly 3 waypoints (start, a point on the arc, end).
    points : int, optional
        Number of path points (default: W for ``none``, 100 otherwise), >= 2.

    Returns
    -------
    (K, 4, 4) float
    """
    interp = check_choice(interpolation, "interpolation", INTERPOLATIONS)
    W = as_float_array(waypoints, "waypoints")
    if W.ndim != 3 or W.shape[1:] != (4, 4) or W.shape[0] < 1:
        raise KinrelError(f"waypoints: expected (W, 4, 4) poses, got shape {W.shape}")
    if interp == "none":
        if points is not None and points != W.shape[0]:
            raise KinrelError("points: with interpolation 'none' the path is the waypoints themselves")
        return W.copy()
    K = 100 if points is None else points
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 2:
        raise KinrelError(f"points: expected an integer >= 2, got {points!r}")
    if W.shape[0] < 2:
        raise KinrelError("waypoints: expected at least 2 waypoints to interpolate")
    P, R = W[:, :3, 3], W[:, :3, :3]
    if interp == "circular":
        if W.shape[0] != 3:
            raise KinrelError(f"waypoints: a circular path needs exactly 3 waypoints (start, via, end), got {W.shape[0]}")
        a, b, c = P
        ab, ac = b - a, c - a
        n = np.cross(ab, ac)
        if np.linalg.norm(n) < 1e-12:
            raise KinrelError("waypoints: the three positions of a circular path are collinear")
        # circumcentre
        d = 2 * np.dot(n, n)
        centre = a + (np.dot(ac, ac) * np.cross(n, ab) + np.dot(ab, ab) * np.cross(ac, n)) / d
        u = a - centre
        r = np.linalg.norm(u)
        u /= r
        v = np.cross(n / np.linalg.norm(n), u)
        ang = lambda p: math.atan2(np.dot(p - centre, v), np.dot(p - centre, u)) % (2 * np.pi)  # noqa: E731
        end = ang(c)
        if ang(b) > end:  # the via point must lie on the arc from a to c
            raise KinrelError("waypoints: the via point is not between start and end on the arc")
        t = np.linspace(0, 1, K)
        th = t * end
        pos = centre + r * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
        rot = _slerp(R[0], R[2], t)
        return make_transform(rot, pos)
    seg_len = np.linalg.norm(np.diff(P, axis=0), axis=1)
    seg_ang = np.array([np.linalg.norm(matrix_to_rotvec(R[i].T @ R[i + 1])) for i in range(len(R) - 1)])
    length = seg_len + 0.1 * seg_ang  # a pure rotation still advances (0.1 m per rad)
    if np.any(length <= 0):
        raise KinrelError("waypoints: two consecutive waypoints are identical")
    cum = np.concatenate([[0], np.cumsum(length)])
    s = np.linspace(0, cum[-1], K)
    seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(length) - 1)
    t = (s - cum[seg]) / length[seg]
    pos = P[seg] + t[:, None] * (P[seg + 1] - P[seg])
    rot = np.empty((K, 3, 3))
    for i in range(len(length)):
        sel = seg == i
        if sel.any():
            rot[sel] = _slerp(R[i], R[i + 1], t[sel])
    return make_transform(rot, pos)


# ====================================================================== branch choice
def _turn_variants(model, Q, valid):
    """Every whole-turn variant inside the limits: (K, B*V, n) with validity."""
    K, B, n = Q.shape
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    ks = [np.arange(math.ceil((lo[j] - np.pi) / (2 * np.pi)), math.floor((hi[j] + np.pi) / (2 * np.pi)) + 1)
          for j in range(n)]
    combos = np.stack(np.meshgrid(*ks, indexing="ij"), axis=-1).reshape(-1, n) * 2 * np.pi  # (V, n)
    qm = model.to_mechanical(np.nan_to_num(Q))  # (K, B, n)
    base = (qm + np.pi) % (2 * np.pi) - np.pi
    cand = base[:, :, None, :] + combos[None, None]  # (K, B, V, n)
    ok = valid[:, :, None] & np.all((cand >= lo - 1e-12) & (cand <= hi + 1e-12), axis=-1)
    V = combos.shape[0]
    qu = model.from_mechanical(cand).reshape(K, B * V, n)
    return qu, ok.reshape(K, B * V), np.repeat(np.arange(B), V)


@summary(field_item(lambda p: p.q.shape[0], "points"), field_item(lambda p: tuple(sorted(set(p.branch))), "branches"),
         field_item("min_reliability", "R_min", fmt="prob"), quantity("motion", "motion", "deg", fmt=".4g"))
@dataclass(frozen=True, eq=False)
class BranchPath:
    """The IK solution chosen at every path point.

    Attributes
    ----------
    q : (K, n) float
        Configurations (user convention, rad), continuous along the path.
    branch : tuple of str
        Branch label at each point.
    reliability : (K,) float
        First-order R of the chosen configurations.
    min_reliability : float
        The max-min objective reached.
    motion : float
        Total joint motion sum_k |q_k - q_{k-1}| (rad, Euclidean).
    max_step : float
        The continuity bound used (rad).
    candidates : (K,) int
        Number of valid IK solutions (branches x turns, or samples of the family) at each point.
    angle : (K,) float or None
        Free-axis angle at each point (rad): the tool reaches ``T_k Rz(angle_k)``; None without a free axis.
    """

    q: np.ndarray
    branch: tuple
    reliability: np.ndarray
    min_reliability: float
    motion: float
    max_step: float
    candidates: np.ndarray
    angle: np.ndarray | None = None

    def to_dataframe(self):
        """One row per path point as a ``pandas.DataFrame`` (needs pandas): ``k``, ``branch``,
        ``reliability`` (first order), ``candidates``, ``angle_deg`` (free tool axis only), ``q1_deg`` ...."""
        cols = {"k": np.arange(self.q.shape[0]), "branch": list(self.branch), "reliability": self.reliability,
                "candidates": self.candidates}
        if self.angle is not None:
            cols.update(vector_columns(self.angle[:, None], ["angle"], "deg"))
        cols.update(vector_columns(self.q, [f"q{j + 1}" for j in range(self.q.shape[1])], "deg"))
        return dataframe(cols, "BranchPath")


def choose_branches(errors: ErrorModel, domain, poses, *, max_step: float = math.radians(20.0),
                    start_branch: str | None = None, q_start=None, free_axis: FreeAxis = "none",
                    seed: int = 0) -> BranchPath:
    """Continuous IK branch choice along a path maximising the minimum first-order R.

    Dynamic programme over the solutions of every point (all branches and whole-turn
    variants inside the limits; samples of the free-axis family or of the self-motion, see
    the module notes): ``V_k(j) = max_i min(V_{k-1}(i), R_k(j))`` over the
    predecessors ``i`` with ``max |q_k(j) - q_{k-1}(i)| <= max_step``; ties (within 1e-12)
    go to the least accumulated joint motion. O(K S^2) for S solutions per point.

    Parameters
    ----------
    errors : ErrorModel
    domain : Domain
    poses : (K, 4, 4) float
    max_step : float
        Largest joint move between consecutive points (rad).
    start_branch : str, optional
        Restrict the first point to this branch label.
    q_start : (n,) float, optional
        Restrict the first point to the solution nearest this configuration.
    free_axis : {"none", "tool_z"}
        ``tool_z``: the tool is symmetric about its z axis (6-joint arms).
    seed : int
        Seed of the multi-start IK that finds the self-motion components (7-joint arms).

    Returns
    -------
    BranchPath

    Raises
    ------
    KinrelError
        A point is unreachable, or no continuous choice exists (the message names the point).
    """
    return choose_checked(errors, domain, check_poses(poses), max_step=max_step, start_branch=start_branch,
                          q_start=q_start, free_axis=free_axis, seed=seed)


def check_poses(poses) -> np.ndarray:
    """``poses`` as a checked (K, 4, 4) float array (finite)."""
    T = as_float_array(poses, "poses")
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise KinrelError(f"poses: expected (K, 4, 4), got shape {T.shape}")
    return T


def _unreachable(model, T, valid) -> None:
    bad = np.flatnonzero(~valid.any(axis=1))
    if bad.size:
        p = T[bad[0], :3, 3]
        raise KinrelError(f"path: point {int(bad[0])} (position {np.round(p * 1e3, 3).tolist()} mm) is not reachable "
                          f"by {model.name} inside the joint limits ({bad.size} unreachable point(s))")


def _compress(Qv, ok, *extra):
    """The valid solutions of each point first: (K, S, n), (K, S) and each extra (K, S) array."""
    S = int(ok.sum(axis=1).max())
    order = np.argsort(~ok, axis=1, kind="stable")[:, :S]
    return (np.take_along_axis(Qv, order[..., None], axis=1), np.take_along_axis(ok, order, axis=1),
            *(np.take_along_axis(e, order, axis=1) for e in extra))


def _branch_candidates(model, T):
    """Every IK branch and whole-turn variant: Qs (K, S, n), oks (K, S), label index (K, S), labels, angles None."""
    Q, valid, labels = ik_candidates(model, T)
    _unreachable(model, T, valid)
    Qv, ok, bidx = _turn_variants(model, Q, valid)
    Qs, oks, bs = _compress(Qv, ok, np.broadcast_to(bidx, ok.shape))
    return Qs, oks, bs, labels, None


def _free_candidates(model, T, max_step):
    """IK branches (and turns) at a grid of rotations about the tool axis, spacing <= max_step / 2."""
    K = T.shape[0]
    G = max(24, math.ceil(2 * np.pi / (max_step / 2)))
    grid = -np.pi + 2 * np.pi * np.arange(G) / G
    Q, valid, labels = ik_candidates(model, rotate_tool(T[:, None], grid[None, :]).reshape(-1, 4, 4))
    B = len(labels)
    Q = Q.reshape(K, G * B, model.n)
    valid = valid.reshape(K, G * B)
    _unreachable(model, T, valid)
    Qv, ok, bidx = _turn_variants(model, Q, valid)  # bidx: column of (G * B)
    cols = np.broadcast_to(bidx, ok.shape)
    Qs, oks, cs = _compress(Qv, ok, cols)
    return Qs, oks, cs % B, labels, grid[cs // B]


def _self_motion_candidates(model, T, max_step, q_start, seed):
    """Samples of the self-motion of a 7-joint arm at every point (spacing <= max_step / 4)."""
    step = min(math.radians(3.0), max_step / 4)
    per = follow_self_motion(model, T, step=step, q_start=q_start, seed=seed)
    empty = [k for k, (X, _) in enumerate(per) if X.shape[0] == 0]
    if empty:
        p = T[empty[0], :3, 3]
        raise KinrelError(f"path: the self-motion of {model.name} carried from point 0 does not reach point "
                          f"{empty[0]} (position {np.round(p * 1e3, 3).tolist()} mm) inside the joint limits")
    K, S = T.shape[0], max(X.shape[0] for X, _ in per)
    Qs = np.zeros((K, S, model.n))
    oks = np.zeros((K, S), bool)
    comp = np.zeros((K, S), np.int64)
    for k, (X, c) in enumerate(per):
        Qs[k, :X.shape[0]], oks[k, :X.shape[0]], comp[k, :X.shape[0]] = X, True, c
    labels = tuple(f"self-motion {c + 1}" for c in range(int(comp.max()) + 1))
    return Qs, oks, comp, labels, None


def choose_checked(errors: ErrorModel, domain, T: np.ndarray, *, max_step, start_branch, q_start,
                   free_axis: FreeAxis = "none", seed: int = 0) -> BranchPath:
    """:func:`choose_branches` on poses ``T`` (K, 4, 4) already checked by :func:`check_poses`."""
    model = errors.model
    max_step = check_positive(max_step, "max_step")
    free = check_free_axis(free_axis)
    q0 = None if q_start is None else model.check_joints(q_start, name="q_start", limits="ignore")
    K = T.shape[0]
    if model.n + int(free) - 6 > 1:
        raise KinrelError(f"path: {model.name} ({model.n} joints{', free tool axis' if free else ''}) has a "
                          f"{model.n + int(free) - 6}-dimensional family of solutions at every point; trajectories "
                          "choose along a one-dimensional one (7 joints, or 6 with a free tool axis)"
                          + (": fix the tool angle (free_axis = \"none\")" if free else ""))
    if model.n > 6:
        Qs, oks, bs, labels, ang = _self_motion_candidates(model, T, max_step, q0, seed)
    elif free:
        Qs, oks, bs, labels, ang = _free_candidates(model, T, max_step)
    else:
        Qs, oks, bs, labels, ang = _branch_candidates(model, T)
    S = Qs.shape[1]
    rows, cols = np.nonzero(oks)
    R = np.full((K, S), -np.inf)
    R[rows, cols] = evaluate_checked(errors, domain, Qs[rows, cols], singularities=False, parts=False)["reliability"]
    if start_branch is not None:
        if start_branch not in labels:
            raise KinrelError(f"start_branch: expected one of {', '.join(labels)}; got {start_branch!r}")
        lab0 = np.array([labels[b] for b in bs[0]])
        R[0, lab0 != start_branch] = -np.inf
        if not np.isfinite(R[0]).any():
            raise KinrelError(f"start_branch: {start_branch!r} does not reach the first point")
    if q0 is not None:
        d = np.where(oks[0], np.abs(Qs[0] - q0).max(axis=1), np.inf)
        keep = d <= d.min() + 1e-9
        R[0, ~keep] = -np.inf
    V = R[0].copy()
    M = np.zeros(S)
    back = np.zeros((K, S), dtype=np.int64)
    for k in range(1, K):
        step = np.abs(Qs[k][None, :, :] - Qs[k - 1][:, None, :]).max(axis=-1)  # (S_prev, S)
        allowed = (step <= max_step) & np.isfinite(V)[:, None] & oks[k][None, :]
        cand = np.where(allowed, np.minimum(V[:, None], R[k][None, :]), -np.inf)
        best = cand.max(axis=0)
        mot = np.where(allowed & (cand >= best[None, :] - 1e-12),
                       M[:, None] + np.linalg.norm(Qs[k][None, :, :] - Qs[k - 1][:, None, :], axis=-1), np.inf)
        arg = np.argmin(mot, axis=0)
        V = best
        M = mot[arg, np.arange(S)]
        back[k] = arg
        if not np.isfinite(V).any():
            raise KinrelError(
                f"path: no IK solution continues from point {k - 1} to point {k} with joint moves <= "
                f"{math.degrees(max_step):.3g} deg (a singularity or joint limit is crossed); "
                "increase max_step or the number of points, or change the path")
    j = int(np.argmax(np.where(np.isfinite(V), V - 1e-15 * M, -np.inf)))
    best_v = float(V[j])
    path = np.zeros(K, dtype=np.int64)
    path[-1] = j
    for k in range(K - 1, 0, -1):
        path[k - 1] = back[k, path[k]]
    q = Qs[np.arange(K), path]
    r = R[np.arange(K), path]
    motion = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum()) if K > 1 else 0.0
    return BranchPath(q=q, branch=tuple(labels[bs[k, path[k]]] for k in range(K)), reliability=r,
                      min_reliability=best_v, motion=motion, max_step=max_step, candidates=oks.sum(axis=1),
                      angle=None if ang is None else ang[np.arange(K), path])
