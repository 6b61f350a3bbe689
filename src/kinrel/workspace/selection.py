"""Configuration selection: every IK branch of many poses, the most reliable branch, fixture placement.

* :func:`ik_candidates` — every IK branch of many poses at once (the vectorised closed form
  for the FANUC structure, :func:`kinrel.geometry.inverse` pose by pose otherwise).
* :func:`free_axis_search` — with a symmetric tool (``free_axis="tool_z"``), the rotation
  about the tool axis that maximises R, per pose and IK branch: a grid of angles (IK per
  angle), then golden-section refinement around the best grid angle of each branch.
* :func:`rank_branches` — every IK branch of one pose ranked by R (theta* = argmax R, the
  paper's section 10 "configuration selection"); for a free tool axis each branch at its
  best angle, for a redundant arm the best configuration of each self-motion component
  (:func:`kinrel.workspace.redundancy.optimise_redundancy`).
* :func:`place_fixture` — location and yaw of a set of task poses maximising their
  minimum R.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from kinrel._core.display import dataframe, estimate, field_item, format_value, html_table, quantity, summary, vector_columns
from kinrel._core.jsonio import jsonable
from kinrel._core.validation import KinrelError, KinrelWarning, as_float_array
from kinrel.geometry.model import RobotModel
from kinrel.geometry.rotations import make_transform
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.workspace.batch import LIMITING, evaluate_checked
from kinrel.workspace.redundancy import FreeAxis, check_free_axis, optimise_redundancy, rotate_tool

__all__ = ["ik_candidates", "free_axis_search", "FreeAxisChoice", "BranchReliability", "BranchRanking", "rank_branches",
           "FixturePlacement", "place_fixture"]


# ==================================================================== IK branches of many poses
def ik_candidates(model: RobotModel, poses, *, tol: float = 1e-9):
    """Every IK branch of many poses at once (one representative per branch label).

    For the FANUC LR Mate structure the closed form is vectorised (the same branches as
    :func:`kinrel.geometry.inverse`: front/back, elbow up/down, wrist noflip/flip); of the whole-turn
    variants of a joint, the one inside the limits nearest to zero is kept (turns do not
    change the pose, the Jacobians or R). Other robots go through :func:`kinrel.geometry.inverse`
    pose by pose (the numerical solver gives one branch, label ``"numerical"``).

    Parameters
    ----------
    model : RobotModel
    poses : (m, 4, 4) float
        Target tool poses (world).
    tol : float
        Accepted FK residual (m and rad).

    Returns
    -------
    q : (m, b, n) float
        Solutions (user convention); NaN where invalid.
    valid : (m, b) bool
        Reachable inside the joint limits and verified by FK.
    labels : tuple of str
        Branch label of each of the b columns.
    """
    from kinrel.geometry.inverse import closed_form

    T = np.asarray(poses, float).reshape(-1, 4, 4)
    m = T.shape[0]
    if closed_form(model) is None:  # any arm with a closed form is vectorised (FANUC, spherical wrist, UR)
        from kinrel.geometry.inverse import ik

        q = np.full((m, 1, model.n), np.nan)
        valid = np.zeros((m, 1), bool)
        for i in range(m):
            try:
                q[i, 0] = ik(model, T[i]).q[0]
                valid[i, 0] = True
            except KinrelError:
                pass
        return q, valid, ("numerical",)
    from kinrel.geometry.inverse import ik_branches

    return ik_branches(model, T, tol=tol)


# ============================================================ free rotation about the tool axis
@summary(field_item(lambda c: c.reliability.shape[0], "poses"), field_item("labels", "branches"),
         field_item(lambda c: c.grid.size, "grid_angles"))
@dataclass(frozen=True, eq=False)
class FreeAxisChoice:
    """The most reliable rotation about the tool z axis of many poses, per IK branch.

    Attributes
    ----------
    q : (m, B, n) float
        Configuration at the chosen angle (user convention, rad); NaN where the branch has none.
    angle : (m, B) float
        The chosen angle (rad): the tool pose is ``T Rz(angle)``; NaN where invalid.
    reliability : (m, B) float
        First-order R at the chosen angle (NaN where invalid).
    valid : (m, B) bool
        The branch reaches the pose at some angle of the grid (inside the limits, away from
        singularities as asked).
    labels : tuple of str
        Branch label of each of the B columns.
    grid : (G,) float
        The grid angles (rad), uniform on [-pi, pi).
    grid_reliability : (m, G, B) float
        First-order R on the grid (NaN where invalid or excluded).
    """

    q: np.ndarray
    angle: np.ndarray
    reliability: np.ndarray
    valid: np.ndarray
    labels: tuple
    grid: np.ndarray
    grid_reliability: np.ndarray

    def best(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The best branch of each pose: q (m, n), angle (m,), R (m,), branch index (m,) (-1 where none)."""
        score = np.where(self.valid, self.reliability, -np.inf)
        b = np.argmax(score, axis=1)
        i = np.arange(score.shape[0])
        ok = self.valid.any(axis=1)
        return (self.q[i, b], self.angle[i, b], np.where(ok, self.reliability[i, b], np.nan),
                np.where(ok, b, -1))


def _candidate_scores(errors: ErrorModel, domain, Q: np.ndarray, valid: np.ndarray, min_sigma: float,
                      lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """First-order R of candidates Q (..., n) where ``valid``; -inf elsewhere, near singularities or the limits."""
    from kinrel.geometry.kinematics import singularity_distances

    score = np.full(valid.shape, -np.inf)
    idx = np.nonzero(valid)
    if idx[0].size:
        q = np.ascontiguousarray(Q[idx])
        r = evaluate_checked(errors, domain, q, singularities=False, parts=False)["reliability"]
        qm = errors.model.to_mechanical(q)
        keep = np.all((qm >= lo - 1e-12) & (qm <= hi + 1e-12), axis=-1)
        if min_sigma > 0:
            keep &= singularity_distances(errors.model, q).sigma_min >= min_sigma
        score[idx] = np.where(keep, r, -np.inf)
    return score


def _pose_stack(value, name: str) -> np.ndarray:
    """Poses (m, 4, 4) (one (4, 4) pose becomes m = 1), checked finite."""
    T = as_float_array(value, name)
    if T.ndim == 2:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise KinrelError(f"{name}: expected (m, 4, 4) poses, got shape {T.shape}")
    return T


def free_axis_search(errors: ErrorModel, domain, poses, *, angles: int = 36, refine: bool = True,
                     iterations: int = 24, min_sigma: float = 0.0, limit_margin: float = 0.0) -> FreeAxisChoice:
    """The rotation about the tool z axis (a symmetric tool) that maximises R, per pose and IK branch.

    Every pose ``T`` becomes the family ``T Rz(phi)``: all IK branches at ``angles`` grid
    angles (:func:`ik_candidates`, vectorised for the FANUC closed form), first-order R of
    each, the best grid angle of each branch, then (``refine``) a golden-section search on
    ``[phi* - spacing, phi* + spacing]`` with IK per trial angle; the best angle seen is kept,
    so the result is never below the grid maximum.

    Parameters
    ----------
    errors : ErrorModel
        All-normal.
    domain : Domain
        Tolerance in the tool frame; it turns with the angle, so for a round tool give an
        axially symmetric one (a cylinder about tool z, a cone).
    poses : (m, 4, 4) float
        Task poses (World).
    angles : int
        Grid size over [-pi, pi) (>= 4).
    refine : bool
    iterations : int
        Golden-section steps (the bracket shrinks by 0.618 per step).
    min_sigma : float
        Exclude configurations whose length-scaled Jacobian has a smallest singular value
        below this.
    limit_margin : float
        Exclude configurations nearer a joint limit than this (rad).

    Returns
    -------
    FreeAxisChoice
    """
    from kinrel._core.validation import check_nonnegative

    T = _pose_stack(poses, "poses")
    if isinstance(angles, bool) or not isinstance(angles, (int, np.integer)) or angles < 4:
        raise KinrelError(f"angles: expected an integer >= 4 (grid over one turn), got {angles!r}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 0:
        raise KinrelError(f"iterations: expected an integer >= 0, got {iterations!r}")
    min_sigma = check_nonnegative(min_sigma, "min_sigma")
    margin = check_nonnegative(limit_margin, "limit_margin")
    errors.require_gaussian("the free-axis search (first-order R)")
    model = errors.model
    lo, hi = model.limits[:, 0] + margin, model.limits[:, 1] - margin
    m, G = T.shape[0], int(angles)
    grid = -np.pi + 2 * np.pi * np.arange(G) / G
    P = rotate_tool(T[:, None], grid[None, :])
    Qc, valid, labels = ik_candidates(model, P.reshape(-1, 4, 4))
    B = len(labels)
    score = _candidate_scores(errors, domain, Qc, valid, min_sigma, lo, hi).reshape(m, G, B)
    Qc = Qc.reshape(m, G, B, model.n)
    g = np.argmax(score, axis=1)  # (m, B)
    ii, bb = np.meshgrid(np.arange(m), np.arange(B), indexing="ij")
    best = score[ii, g, bb]
    ok = np.isfinite(best)
    q = np.where(ok[..., None], Qc[ii, g, bb], np.nan)
    ang = np.where(ok, grid[g], np.nan)
    if refine and ok.any() and iterations:
        rows, cols = np.nonzero(ok)
        a0 = ang[rows, cols]
        q_r, a_r, r_r = _golden_angles(errors, domain, T[rows], cols, labels, a0 - 2 * np.pi / G,
                                       a0 + 2 * np.pi / G, best[rows, cols], q[rows, cols], a0, int(iterations),
                                       min_sigma, lo, hi)
        q[rows, cols], ang[rows, cols], best[rows, cols] = q_r, a_r, r_r
    grid_R = np.where(np.isfinite(score), score, np.nan)
    return FreeAxisChoice(q=q, angle=np.where(ok, (ang + np.pi) % (2 * np.pi) - np.pi, np.nan),
                          reliability=np.where(ok, best, np.nan), valid=ok, labels=tuple(labels), grid=grid,
                          grid_reliability=grid_R)


def _golden_angles(errors, domain, T, cols, labels, lo_a, hi_a, r_best, q_best, a_best, iterations, min_sigma,
                   lo, hi):
    """Vectorised golden-section search of R over the angle, one (pose, branch) per row; best seen kept."""
    model = errors.model
    g = (math.sqrt(5) - 1) / 2

    def f(a):
        Qc, valid, labs = ik_candidates(model, rotate_tool(T, a))
        col = np.array([labs.index(labels[c]) if labels[c] in labs else -1 for c in cols])
        rows = np.arange(T.shape[0])
        v = valid[rows, np.maximum(col, 0)] & (col >= 0)
        qq = Qc[rows, np.maximum(col, 0)]
        return _candidate_scores(errors, domain, qq, v, min_sigma, lo, hi), qq

    r_best, q_best, a_best = r_best.copy(), q_best.copy(), a_best.copy()
    a, b = lo_a.copy(), hi_a.copy()
    c, d = b - g * (b - a), a + g * (b - a)
    fc, qc = f(c)
    fd, qd = f(d)
    for _ in range(iterations):
        for val, qq, ang in ((fc, qc, c), (fd, qd, d)):
            better = val > r_best
            r_best[better], q_best[better], a_best[better] = val[better], qq[better], ang[better]
        left = fc >= fd  # the maximum is in [a, d]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        new = np.where(left, b - g * (b - a), a + g * (b - a))
        fn, qn = f(new)
        c2 = np.where(left, new, d)
        d2 = np.where(left, c, new)
        fc2 = np.where(left, fn, fd)
        fd2 = np.where(left, fc, fn)
        qc2 = np.where(left[:, None], qn, qd)
        qd2 = np.where(left[:, None], qc, qn)
        c, d, fc, fd, qc, qd = c2, d2, fc2, fd2, qc2, qd2
    for val, qq, ang in ((fc, qc, c), (fd, qd, d)):
        better = val > r_best
        r_best[better], q_best[better], a_best[better] = val[better], qq[better], ang[better]
    return q_best, a_best, r_best


# ================================================================ the most reliable branch
@summary("branch", estimate("R", "reliability", half_width="half_width"), "limiting", quantity("q", "q", "deg", fmt=".4g"),
         quantity("angle", "angle", "deg", fmt=".4g"), "method")
@dataclass(frozen=True, eq=False)
class BranchReliability:
    """One IK branch of a target pose with its reliability.

    Attributes
    ----------
    branch : str
    q : (n,) float
        Configuration (user convention, rad).
    reliability : float
    half_width : float or None
        95 % half-width (sampled methods) or the analytic error bound.
    position_reliability, orientation_reliability : float
        First-order R of each part alone.
    limiting : str
    condition_number, sigma_min : float
    elbow, wrist, shoulder : float or None
    method : str
    angle : float or None
        Free-axis angle (rad): the configuration reaches ``T Rz(angle)``; None without a free axis.
    """

    branch: str
    q: np.ndarray
    reliability: float
    half_width: float | None
    position_reliability: float
    orientation_reliability: float
    limiting: str
    condition_number: float
    sigma_min: float
    elbow: float | None
    wrist: float | None
    shoulder: float | None
    method: str
    angle: float | None = None

    def to_dict(self) -> dict:
        return jsonable({k: getattr(self, k) for k in ("branch", "q", "reliability", "half_width",
                                                         "position_reliability", "orientation_reliability",
                                                         "limiting", "condition_number", "sigma_min", "elbow",
                                                         "wrist", "shoulder", "method", "angle")})


class BranchRanking(list):
    """The list :func:`rank_branches` returns (most reliable first), with a table view for notebooks.

    A plain ``list`` of :class:`BranchReliability` in every other respect."""

    def __repr__(self) -> str:
        best = f", best={self[0].branch!r} R={format_value(self[0].reliability, 'prob')}" if self else ""
        return f"BranchRanking({len(self)} branches{best})"

    def _repr_html_(self) -> str:
        header = ["rank", "branch", "R", "± half-width", "limiting", "condition number"]
        body = [[str(k + 1), b.branch, format_value(b.reliability, "prob"), format_value(b.half_width),
                 b.limiting, format_value(b.condition_number)] for k, b in enumerate(self)]
        return html_table(f"BranchRanking ({len(self)} branches)", [], header=header, body=body)

    def to_dataframe(self):
        """One row per branch, most reliable first, as a ``pandas.DataFrame`` (needs pandas).

        Columns: ``rank`` (1 = most reliable), ``branch``, ``reliability``, ``half_width``,
        ``position_reliability``, ``orientation_reliability``, ``limiting``, ``condition_number``,
        ``sigma_min``, ``elbow_deg``, ``wrist_deg``, ``shoulder_mm`` (NaN where not defined),
        ``angle_deg`` (free tool axis; NaN without), ``method``, ``q1_deg`` ....
        """
        f = lambda v: np.nan if v is None else float(v)  # noqa: E731
        n = len(self[0].q) if self else 0
        cols = {"rank": np.arange(1, len(self) + 1), "branch": [b.branch for b in self]}
        for k in ("reliability", "half_width", "position_reliability", "orientation_reliability"):
            cols[k] = np.array([f(getattr(b, k)) for b in self])
        cols["limiting"] = [b.limiting for b in self]
        cols["condition_number"] = np.array([b.condition_number for b in self], dtype=float)
        cols["sigma_min"] = np.array([b.sigma_min for b in self], dtype=float)
        for k, u in (("elbow", "deg"), ("wrist", "deg"), ("shoulder", "mm"), ("angle", "deg")):
            cols.update(vector_columns(np.array([[f(getattr(b, k))] for b in self]).reshape(-1, 1), [k], u))
        cols["method"] = [b.method for b in self]
        cols.update(vector_columns(np.array([b.q for b in self]).reshape(-1, n), [f"q{j + 1}" for j in range(n)], "deg"))
        return dataframe(cols, "BranchRanking")


def rank_branches(errors: ErrorModel, domain, pose, *, method: str = "analytic", ci_half_width: float = 1e-3,
                  seed: int | None = 0, all_turns: bool = False, free_axis: FreeAxis = "none", angles: int = 36,
                  min_sigma: float = 0.02, limit_margin: float = math.radians(5.0),
                  starts: int = 64) -> list[BranchReliability]:
    """Every IK branch of ``pose`` ranked by R, most reliable first (theta* = the first).

    Three cases, by the dimension of the solution set:

    * a 6-joint arm, no free axis: every IK branch (finitely many), as :func:`kinrel.geometry.ik` gives them;
    * a 6-joint arm with ``free_axis="tool_z"``: each branch at its most reliable rotation
      about the tool axis (:func:`free_axis_search`, ``angles`` grid + refinement);
    * a redundant arm (n > 6, with or without a free axis): the most reliable configuration of
      each self-motion component (:func:`kinrel.workspace.redundancy.optimise_redundancy`,
      ``starts`` multi-start seeds), labelled ``"self-motion 1"``, ``"self-motion 2"``, ...

    The searches maximise the first-order R, away from singularities (``min_sigma``) and the
    joint limits (``limit_margin``); ``method`` then estimates R at the chosen configurations.

    Parameters
    ----------
    errors : ErrorModel
    domain : Domain
    pose : (4, 4) float
        Target tool pose (World).
    method : {"analytic", "cv", "mc", ...}
        ``analytic`` uses the vectorised first-order evaluation; any other name is passed
        to :func:`kinrel.reliability.estimate` per branch with ``ci_half_width`` and ``seed``.
    all_turns : bool
        List every whole-turn variant of :func:`kinrel.geometry.inverse` (same R) instead of one per branch
        (6-joint arms without a free axis).
    free_axis : {"none", "tool_z"}
        ``tool_z``: the tool is symmetric about its z axis; the rotation about it is free.
    angles : int
        Free-axis grid size over one turn.
    min_sigma, limit_margin : float
        Exclusions of the searches (free axis, redundancy): smallest singular value of the
        length-scaled Jacobian, distance to the joint limits (rad).
    starts : int
        Multi-start seeds of the redundancy search.

    Returns
    -------
    list of BranchReliability
    """
    from kinrel.reliability import Problem, estimate

    model = errors.model
    T = as_float_array(pose, "pose")
    if T.shape != (4, 4):
        raise KinrelError(f"pose: expected a 4x4 transform, got shape {T.shape}")
    free = check_free_axis(free_axis)
    angle_of: list = []
    if model.n > 6:
        search = optimise_redundancy(errors, domain, T, free_axis=free_axis, min_sigma=min_sigma,
                                     limit_margin=limit_margin, starts=starts, seed=0 if seed is None else seed)
        Q = np.array([o.q for o in search.optima])
        labels = [f"self-motion {o.component + 1}" for o in search.optima]
        angle_of = [o.angle for o in search.optima]
    elif free:
        fa = free_axis_search(errors, domain, T[None], angles=angles, min_sigma=min_sigma, limit_margin=limit_margin)
        cols = np.flatnonzero(fa.valid[0])
        if cols.size == 0:
            raise KinrelError(f"pose: {model.name} reaches no rotation of it about the tool axis inside the joint "
                              "limits (less the margin) and away from singularities")
        Q = fa.q[0, cols]
        labels = [fa.labels[c] for c in cols]
        angle_of = [float(a) for a in fa.angle[0, cols]]
    else:
        Q, labels = _branches(model, T, all_turns)
    ev = evaluate_checked(errors, domain, np.ascontiguousarray(Q))
    R = ev["reliability"].copy()
    hw = ev["analytic_error"].copy()
    if method != "analytic":
        for i in range(len(Q)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", KinrelWarning)
                r = estimate(Problem(errors, Q[i], domain, labels[i]), method, ci_half_width=ci_half_width, seed=seed,
                             baselines=False)
            R[i] = r.reliability
            hw[i] = r.half_width if r.half_width is not None else np.nan
    order = np.argsort(-R, kind="stable")
    out = []
    for i in order:
        out.append(BranchReliability(
            branch=labels[i], q=Q[i], reliability=float(R[i]), half_width=float(hw[i]),
            position_reliability=float(ev["position_reliability"][i]),
            orientation_reliability=float(ev["orientation_reliability"][i]),
            limiting=LIMITING[int(ev["limiting"][i])], condition_number=float(ev["condition_number"][i]),
            sigma_min=float(ev["sigma_min"][i]), elbow=_f(ev["elbow"][i]), wrist=_f(ev["wrist"][i]),
            shoulder=_f(ev["shoulder"][i]), method=method, angle=angle_of[i] if angle_of else None))
    return BranchRanking(out)


def _branches(model: RobotModel, T: np.ndarray, all_turns: bool) -> tuple[np.ndarray, list[str]]:
    """The IK solutions of one pose: every whole-turn variant, or one per branch label (fewest turns)."""
    from kinrel.geometry.inverse import ik

    sols = ik(model, T)
    if all_turns:
        return sols.q, list(sols.branch)
    seen: dict = {}
    for qq, lab, tr in zip(sols.q, sols.branch, sols.turns):
        if lab not in seen or np.abs(tr).sum() < seen[lab][1]:
            seen[lab] = (qq, np.abs(tr).sum())
    labels = list(seen)
    return np.array([seen[k][0] for k in labels]), labels


def _f(v):
    return None if not np.isfinite(v) else float(v)


@summary(quantity("u", "u", "mm", fmt=".4g"), quantity("v", "v", "mm", fmt=".4g"), quantity("yaw", "yaw", "deg", fmt=".4g"),
         field_item("min_reliability", "R_min", fmt="prob"), field_item(lambda f: len(f.branches), "tasks"), "evaluations")
@dataclass(frozen=True, eq=False)
class FixturePlacement:
    """Best placement of a fixture carrying a set of task poses.

    The fixture frame is ``F(u, v, yaw) = (Rz_n(yaw) R_0, origin + u a + v b)`` with ``Rz_n``
    the rotation about the plane normal ``n = a x b``; task ``k`` is at ``F @ task_k``.

    Attributes
    ----------
    u, v : float
        Plane coordinates (m).
    yaw : float
        Rotation about the plane normal (rad).
    fixture : (4, 4) float
        The fixture frame in World.
    min_reliability : float
        min over tasks of the best-branch first-order R (the objective).
    reliabilities : (m,) float
        Best-branch R of each task.
    branches : tuple of str
        The branch chosen for each task.
    q : (m, n) float
    evaluations : int
        Objective evaluations (grid + refinement).
    grid_best : float
        Objective at the best grid point (before refinement).
    """

    u: float
    v: float
    yaw: float
    fixture: np.ndarray
    min_reliability: float
    reliabilities: np.ndarray
    branches: tuple
    q: np.ndarray
    evaluations: int
    grid_best: float

    def to_dict(self) -> dict:
        return jsonable({k: getattr(self, k) for k in ("u", "v", "yaw", "fixture", "min_reliability",
                                                         "reliabilities", "branches", "q", "evaluations",
                                                         "grid_best")})


def place_fixture(errors: ErrorModel, domain, tasks, *, origin, plane_axes=((1, 0, 0), (0, 1, 0)),
                  rotation=None, u_range=(-0.2, 0.2), v_range=(-0.2, 0.2), yaw_range=(-np.pi, np.pi),
                  grid=(9, 9, 8), refine: bool = True, starts: int = 3) -> FixturePlacement:
    """Place a fixture (translation in a plane + yaw) so the least reliable task is as reliable as possible.

    Robust optimiser: the max-min objective ``f(u, v, yaw) = min_k max_branch R_k`` is
    non-smooth and has plateaus (unreachable placements score -1 per unreachable task), so
    it is first evaluated on a full grid (vectorised IK and first-order R of every task and
    branch), then the ``starts`` best grid points are refined with Nelder-Mead
    (``scipy.optimize.minimize``, bounds enforced by clipping) and the best result kept.

    Parameters
    ----------
    errors : ErrorModel
    domain : Domain
    tasks : (m, 4, 4) float
        Task poses relative to the fixture frame.
    origin : (3,) float
        Fixture origin at u = v = 0 (World, m).
    plane_axes : (2, 3) float
        The plane the fixture slides in.
    rotation : (3, 3) float, optional
        Fixture orientation at yaw = 0 (default identity).
    u_range, v_range, yaw_range : (lo, hi)
        Search box (m, m, rad).
    grid : (int, int, int)
        Grid sizes in u, v, yaw.
    refine : bool
    starts : int
        Grid points refined.

    Returns
    -------
    FixturePlacement
    """
    from scipy.optimize import minimize

    from kinrel.geometry.rotations import rotvec_to_matrix

    Tk = _pose_stack(tasks, "tasks")
    o = as_float_array(origin, "origin")
    A = as_float_array(plane_axes, "plane_axes")
    if o.shape != (3,) or A.shape != (2, 3):
        raise KinrelError("origin/plane_axes: expected a 3-vector and two 3-vectors")
    A = A / np.linalg.norm(A, axis=1)[:, None]
    nvec = np.cross(A[0], A[1])
    if np.linalg.norm(nvec) < 1e-9:
        raise KinrelError("plane_axes: the two directions are parallel")
    nvec /= np.linalg.norm(nvec)
    R0 = np.eye(3) if rotation is None else as_float_array(rotation, "rotation")
    lo = np.array([u_range[0], v_range[0], yaw_range[0]], float)
    hi = np.array([u_range[1], v_range[1], yaw_range[1]], float)
    if np.any(lo > hi):
        raise KinrelError("place_fixture: expected low <= high in u_range, v_range, yaw_range")
    g = [int(x) for x in grid]
    if len(g) != 3 or min(g) < 1:
        raise KinrelError(f"grid: expected three sizes >= 1, got {grid!r}")
    model = errors.model
    count = [0]

    def frames(X):
        X = np.atleast_2d(X)
        Rn = rotvec_to_matrix(X[:, 2:3] * nvec)
        F = make_transform(Rn @ R0, o + X[:, 0:1] * A[0] + X[:, 1:2] * A[1])
        return F

    def evaluate(X):
        X = np.atleast_2d(X)
        count[0] += X.shape[0]
        F = frames(X)
        P = F[:, None] @ Tk[None]  # (p, m, 4, 4)
        p, mt = P.shape[:2]
        Qc, valid, labels = ik_candidates(model, P.reshape(-1, 4, 4))
        score = np.full(valid.shape, -1.0)
        rows, cols = np.nonzero(valid)
        if rows.size:
            score[rows, cols] = evaluate_checked(errors, domain, Qc[rows, cols], singularities=False,
                                                 parts=False)["reliability"]
        pick = np.argmax(score, axis=1)
        best = score[np.arange(score.shape[0]), pick].reshape(p, mt)
        return best.min(axis=1), best, pick.reshape(p, mt), Qc, labels

    axes = [np.linspace(lo[k], hi[k], g[k]) if g[k] > 1 else np.array([0.5 * (lo[k] + hi[k])]) for k in range(3)]
    if g[2] > 1 and math.isclose(hi[2] - lo[2], 2 * np.pi):
        axes[2] = lo[2] + (hi[2] - lo[2]) * np.arange(g[2]) / g[2]  # periodic: no duplicate end
    G = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    fg, _, _, _, _ = evaluate(G)
    order = np.argsort(-fg, kind="stable")
    grid_best = float(fg[order[0]])
    best_x, best_f = G[order[0]], grid_best
    if refine and grid_best > -1:
        scale = np.where(hi > lo, hi - lo, 1.0)
        for s in order[:max(1, int(starts))]:
            x0 = (G[s] - lo) / scale

            def obj(z):
                x = lo + np.clip(z, 0, 1) * scale
                return -float(evaluate(x)[0][0])

            res = minimize(obj, x0, method="Nelder-Mead",
                           options={"xatol": 1e-4, "fatol": 1e-7, "maxfev": 150, "initial_simplex": _simplex(x0)})
            x = lo + np.clip(res.x, 0, 1) * scale
            f = -obj(res.x)
            if f > best_f:
                best_x, best_f = x, f
    fmin, per, pick, Qc, labels = evaluate(best_x)
    if fmin[0] <= -1:
        raise KinrelError("place_fixture: no placement in the search box reaches every task pose")
    mt = Tk.shape[0]
    qsel = Qc.reshape(1, mt, -1, model.n)[0, np.arange(mt), pick[0]]
    return FixturePlacement(u=float(best_x[0]), v=float(best_x[1]), yaw=float(best_x[2]), fixture=frames(best_x)[0],
                            min_reliability=float(fmin[0]), reliabilities=per[0],
                            branches=tuple(labels[k] for k in pick[0]), q=qsel, evaluations=count[0],
                            grid_best=grid_best)


def _simplex(x0):
    step = 0.05
    S = [np.asarray(x0, float)]
    for k in range(len(x0)):
        y = np.array(x0, float)
        y[k] = y[k] + step if y[k] + step <= 1 else y[k] - step
        S.append(y)
    return np.array(S)
