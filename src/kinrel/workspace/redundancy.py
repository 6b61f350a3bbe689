"""Redundant arms and free tool axes: the continuous families of configurations of one task.

A tool pose ``T`` is 6 constraints. An arm of n > 6 joints reaches it along an
(n - 6)-dimensional *self-motion manifold*; a symmetric tool (``free_axis = "tool_z"``: a
round peg, a drill, a screwdriver) leaves the rotation ``phi`` about its own z axis free, so
the task is the family ``T Rz(phi)`` and the manifold gains one dimension (a 6-joint arm
then has a one-dimensional family per IK branch). The pose stays, but the Jacobians of the
error parameters change along the manifold, and so does R: this module finds its most
reliable point.

Coordinates
    ``x = (q, phi)``: the user joint angles and, with a free axis, ``phi`` as a *virtual
    joint* after the tool (unbounded, rad). Constraint ``e(x) = 0`` with
    ``e = (p_T - p(q), log(R_T Rz(phi) R(q)^T))`` (world frame); ``A = -de/dx =
    [J(q), -(0, z_T(phi))]`` is 6 x (n + f) with ``f = 1`` for a free axis. The manifold has
    dimension ``d = n + f - 6``.
Projection (:func:`project`)
    Levenberg-Marquardt steps ``dx = A^T (A A^T + lam I)^-1 e``, batched over points: near
    the manifold this is the minimum-norm (normal-space) correction.
Tracing (:func:`self_motion`)
    A one-dimensional manifold (a 7-joint arm at a fixed pose, a 6-joint arm with a free
    axis) is traced by predictor-corrector continuation: a step of ``step`` (rad, Euclidean in
    x) along the null vector of ``A``, projection back, the step halved where the corrector
    fails or the curve turns by more than 30 degrees, stopped at a joint limit (located to
    step/64), where the curve closes (modulo whole turns) or after ``max_points``.
Search (:func:`optimise_redundancy`)
    Seeds: the default configuration and multi-start IK (random starts inside the limits,
    projected). Each seed that does not lie on an already traced component starts a new
    trace. First-order R (:func:`kinrel.workspace.batch.evaluate_checked`) at every sample,
    excluding samples nearer a singularity than ``min_sigma`` (smallest singular value of the
    length-scaled Jacobian) or nearer a joint limit than ``limit_margin``; the best sample of
    each component is refined by projected gradient ascent on the manifold. Manifolds of
    dimension 2 and more (a 7-joint arm with a free axis; n >= 8) are searched by the same
    ascent started from the best samples of traces at fixed angles (free axis) or from the
    multi-start seeds: a local search, which may miss a better region.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from kinrel._core.display import field_item, quantity, summary
from kinrel._core.jsonio import jsonable
from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_nonnegative, check_positive
from kinrel.geometry.kinematics import fk_checked, jacobians_checked, singularity_distances
from kinrel.geometry.model import RobotModel
from kinrel.geometry.rotations import make_transform, matrix_to_rotvec, rotz
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.workspace.batch import evaluate_checked

__all__ = ["FREE_AXES", "check_free_axis", "free_dimension", "rotate_tool", "project", "SelfMotion", "self_motion",
           "RedundancyOptimum", "RedundancySearch", "optimise_redundancy", "follow_self_motion"]

FreeAxis = Literal["none", "tool_z"]
#: The free-axis options of a target: none, or the rotation about the tool z axis.
FREE_AXES = ("none", "tool_z")
_TWOPI = 2 * math.pi


def check_free_axis(free_axis) -> bool:
    """Whether ``free_axis`` (one of :data:`FREE_AXES`, the error lists them) frees the tool z rotation."""
    return check_choice(free_axis, "free_axis", FREE_AXES) == "tool_z"


def free_dimension(model: RobotModel, free_axis: FreeAxis = "none") -> int:
    """Dimension ``n + f - 6`` of the family of configurations reaching one task (0: finitely many)."""
    return model.n + int(check_free_axis(free_axis)) - 6


def rotate_tool(poses, angles) -> np.ndarray:
    """Poses turned about their own tool z axis: ``T Rz(phi)``, (..., 4, 4) for poses (..., 4, 4), angles (...)."""
    T = np.asarray(poses, float)
    a = np.asarray(angles, float)
    return T @ make_transform(rotz(a))


# =========================================================================== the task
@dataclass(frozen=True, eq=False)
class _Task:
    """A checked task: the pose, whether phi is free, the joint limits (mechanical, shrunk by the margin)."""

    model: RobotModel
    T: np.ndarray
    free: bool
    lo: np.ndarray
    hi: np.ndarray

    @property
    def nx(self) -> int:
        return self.model.n + int(self.free)

    def q(self, X: np.ndarray) -> np.ndarray:
        return X[..., :self.model.n]

    def inside(self, X: np.ndarray) -> np.ndarray:
        qm = self.model.to_mechanical(self.q(X))
        return np.all((qm >= self.lo - 1e-12) & (qm <= self.hi + 1e-12), axis=-1)

    @property
    def angular(self) -> np.ndarray:
        """(nx,) bool: the coordinates that are angles (revolute joints and phi), compared modulo whole turns."""
        types = getattr(self.model, "joint_types", None)  # prismatic joints, where the model has them
        rev = np.ones(self.model.n, bool) if types is None else np.array([t != "prismatic" for t in types])
        return np.append(rev, True) if self.free else rev

    def wrap(self, d: np.ndarray) -> np.ndarray:
        """Differences of points with the angles wrapped into [-pi, pi)."""
        return np.where(self.angular, _wrap(d), d)

    def targets(self, X: np.ndarray) -> np.ndarray:
        if not self.free:
            return np.broadcast_to(self.T, X.shape[:-1] + (4, 4))
        return rotate_tool(self.T, X[..., -1])


def _make_task(model: RobotModel, pose: np.ndarray, free: bool, limit_margin: float) -> _Task:
    lo = model.limits[:, 0] + limit_margin
    hi = model.limits[:, 1] - limit_margin
    if np.any(lo > hi):
        raise KinrelError(f"limit_margin: {math.degrees(limit_margin):.3g} deg leaves no room inside the limits of "
                          f"{model.name}; give a smaller margin")
    return _Task(model, pose, free, lo, hi)


def _check_pose(pose) -> np.ndarray:
    T = as_float_array(pose, "pose")
    if T.shape != (4, 4):
        raise KinrelError(f"pose: expected a 4x4 transform, got shape {T.shape}")
    return T


def _residual(task: _Task, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constraint ``e`` (m, 6) and ``A = -de/dx`` (m, 6, nx) at points X (m, nx)."""
    model = task.model
    qm = model.to_mechanical(task.q(X))
    Tc = fk_checked(model, qm)
    J = jacobians_checked(model, qm, tool_frame=False)[0]
    Tt = task.targets(X)
    e = np.concatenate([Tt[:, :3, 3] - Tc[:, :3, 3],
                        matrix_to_rotvec(Tt[:, :3, :3] @ np.swapaxes(Tc[:, :3, :3], -1, -2))], axis=-1)
    if not task.free:
        return e, J
    col = np.zeros((X.shape[0], 6, 1))
    col[:, 3:, 0] = -Tt[:, :3, 2]
    return e, np.concatenate([J, col], axis=-1)


def _project(task: _Task, X0: np.ndarray, *, tol: float = 1e-11, max_iter: int = 60,
             lam0: float = 1e-6, box: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched Levenberg-Marquardt projection of points X0 (m, nx) onto the task manifold.

    ``box``: every step is clipped into the joint limits (a projected method: multi-start IK
    then converges inside the limits far more often than unconstrained steps).
    Returns the points (m, nx), whether each converged (m,) and ``A`` at each (m, 6, nx).
    """
    X = np.array(X0, float, copy=True)
    m = X.shape[0]
    e, A = _residual(task, X)
    err = np.einsum("ij,ij->i", e, e)
    lam = np.full(m, lam0)
    done = (np.linalg.norm(e[:, :3], axis=1) < tol) & (np.linalg.norm(e[:, 3:], axis=1) < tol)
    I6 = np.eye(6)
    for _ in range(max_iter):
        act = np.flatnonzero(~done & (lam < 1e8))
        if act.size == 0:
            break
        Aa = A[act]
        M = Aa @ np.swapaxes(Aa, -1, -2) + lam[act, None, None] * I6
        dx = np.einsum("mji,mj->mi", Aa, np.linalg.solve(M, e[act][..., None])[..., 0])
        Xn = X[act] + dx
        if box:
            model = task.model
            qm = np.clip(model.to_mechanical(task.q(Xn)), task.lo, task.hi)
            Xn[:, :model.n] = model.from_mechanical(qm)
        en, An = _residual(task, Xn)
        errn = np.einsum("ij,ij->i", en, en)
        good = errn < err[act]
        g = act[good]
        X[g], e[g], A[g], err[g] = Xn[good], en[good], An[good], errn[good]
        lam[g] = np.maximum(lam[g] / 10, 1e-14)
        lam[act[~good]] *= 10
        done = (np.linalg.norm(e[:, :3], axis=1) < tol) & (np.linalg.norm(e[:, 3:], axis=1) < tol)
    return X, done, A


def project(model: RobotModel, pose, q0, *, angle0=None, free_axis: FreeAxis = "none",
            tol: float = 1e-11) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Nearest configurations reaching a pose (damped least squares from ``q0``), batched.

    Parameters
    ----------
    model : RobotModel
    pose : (4, 4) float
        Task pose (World, m).
    q0 : (m, n) float
        Starting configurations (user convention, rad).
    angle0 : (m,) float, optional
        Starting free-axis angles (rad; default 0), with ``free_axis="tool_z"``.
    free_axis : {"none", "tool_z"}
    tol : float
        Accepted residual (m and rad).

    Returns
    -------
    q : (m, n) float
        Configurations (no limit check, no wrapping).
    angle : (m,) float or None
        The free-axis angles reached (None without a free axis).
    converged : (m,) bool
    """
    free = check_free_axis(free_axis)
    T = _check_pose(pose)
    q0 = np.atleast_2d(model.check_joints(q0, name="q0", limits="ignore"))
    task = _Task(model, T, free, model.limits[:, 0], model.limits[:, 1])
    X0 = q0
    if free:
        a0 = np.zeros(q0.shape[0]) if angle0 is None else np.broadcast_to(as_float_array(angle0, "angle0"),
                                                                           (q0.shape[0],))
        X0 = np.concatenate([q0, a0[:, None]], axis=1)
    X, ok, _ = _project(task, X0, tol=check_positive(tol, "tol"))
    return task.q(X), (X[:, -1] if free else None), ok


def _null(A: np.ndarray) -> np.ndarray:
    """Orthonormal null-space bases (m, nx, nx - 6) of full-rank A (m, 6, nx)."""
    Vt = np.linalg.svd(A)[2]
    return np.swapaxes(Vt[:, 6:, :], -1, -2)


def _wrap(d: np.ndarray) -> np.ndarray:
    return (d + np.pi) % _TWOPI - np.pi


def _into_limits(task: _Task, X: np.ndarray) -> np.ndarray:
    """Whole-turn shifts of each joint into the limits where possible (the one nearest 0); phi wrapped."""
    model = task.model
    X = X.copy()
    qm = model.to_mechanical(task.q(X))
    rev = task.angular[:model.n]
    base = np.where(rev, _wrap(qm), qm)
    lo, hi = task.lo, task.hi
    kmin = np.ceil((lo - base) / _TWOPI - 1e-12)
    kmax = np.floor((hi - base) / _TWOPI + 1e-12)
    k = np.clip(0.0, kmin, kmax)
    qm = np.where(rev & (kmin <= kmax), base + _TWOPI * k, qm)
    X[..., :model.n] = model.from_mechanical(qm)
    if task.free:
        X[..., -1] = _wrap(X[..., -1])
    return X


def _seeds(task: _Task, count: int, rng: np.random.Generator) -> np.ndarray:
    """Multi-start IK: ``count`` random starts inside the limits projected; the converged, inside ones (k, nx)."""
    if count <= 0:
        return np.zeros((0, task.nx))
    model = task.model
    qm = rng.uniform(task.lo, task.hi, size=(count, model.n))
    X0 = model.from_mechanical(qm)
    if task.free:
        X0 = np.concatenate([X0, rng.uniform(-np.pi, np.pi, (count, 1))], axis=1)
    X, ok, _ = _project(task, X0, max_iter=200, lam0=1e-2, box=True)
    X = _into_limits(task, X[ok])
    return X[task.inside(X)]


# =========================================================================== tracing
@summary(field_item(lambda s: s.q.shape[0], "points"), "closed", "ends", quantity("step", "step", "deg", fmt=".3g"),
         quantity("length", lambda s: float(s.arc[-1]) if s.arc.size else None, "deg", fmt=".4g"))
@dataclass(frozen=True, eq=False)
class SelfMotion:
    """A traced one-dimensional family of configurations reaching one task, in order along it.

    Attributes
    ----------
    q : (m, n) float
        Configurations (user convention, rad), consecutive ones at most ``step`` apart.
    angle : (m,) float or None
        Free-axis angle of each (rad): the tool pose is ``T Rz(angle)``; None without a free axis.
    arc : (m,) float
        Cumulative arc length along the curve (rad, Euclidean in (q, angle)).
    closed : bool
        The curve closes on itself (modulo whole turns of the joints and of the angle).
    ends : (str, str)
        Why each end stopped: ``"closed"``, ``"limit"`` (a joint limit), ``"singular"`` (the
        corrector failed at the smallest step), ``"max_points"``.
    step : float
        The predictor step (rad).
    """

    q: np.ndarray
    angle: np.ndarray | None
    arc: np.ndarray
    closed: bool
    ends: tuple
    step: float

    def to_dict(self) -> dict:
        return jsonable({k: getattr(self, k) for k in ("q", "angle", "arc", "closed", "ends", "step")})


def _trace(task: _Task, x0: np.ndarray, step: float, max_points: int) -> tuple[np.ndarray, bool, tuple]:
    """Predictor-corrector continuation of the 1-D manifold through x0 (on it): points (m, nx), closed, ends."""
    hmin = step / 64
    _, A0 = _residual(task, x0[None])
    t0 = _null(A0)[0, :, 0]
    halves: list[list[np.ndarray]] = []
    ends: list[str] = []
    closed = False
    budget = max_points - 1
    cos_turn = math.cos(math.radians(30))
    for sign in (1.0, -1.0):
        pts: list[np.ndarray] = []
        x, t, h = x0, sign * t0, step
        travelled = 0.0
        why = "max_points"
        while budget > 0:
            xp = x + h * t
            xc, ok, A = _project(task, xp[None], max_iter=20)
            good = bool(ok[0])
            if good:
                xc = xc[0]
                d = float(np.linalg.norm(xc - x))
                tn = _null(A)[0, :, 0]
                if tn @ t < 0:
                    tn = -tn
                good = d < 2 * h and float(tn @ t) > cos_turn
            if not good:
                h /= 2
                if h < hmin:
                    why = "singular"
                    break
                continue
            if not task.inside(xc[None])[0]:
                h /= 2
                if h < hmin:
                    why = "limit"
                    break
                continue
            pts.append(xc)
            budget -= 1
            travelled += d
            x, t, h = xc, tn, min(step, 2 * h)
            if travelled > 3 * step and float(np.linalg.norm(task.wrap(xc - x0))) < 0.75 * step:
                closed, why = True, "closed"
                pts.pop()  # x0 itself closes the loop
                break
        halves.append(pts)
        ends.append(why)
        if closed:
            ends.append("closed")
            break
    if closed:
        X = np.array([x0] + halves[0])
    else:
        X = np.array(halves[1][::-1] + [x0] + halves[0])
    return X, closed, tuple(ends)


def _arc(X: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])


def _check_step(step, max_points) -> tuple[float, int]:
    step = check_positive(step, "step")
    if step > 0.5:
        raise KinrelError(f"step: expected at most 0.5 rad (28.6 deg) between samples, got {step:g}")
    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < 3:
        raise KinrelError(f"max_points: expected an integer >= 3, got {max_points!r}")
    return step, int(max_points)


def self_motion(model: RobotModel, pose, q0, *, angle0: float = 0.0, free_axis: FreeAxis = "none",
                step: float = math.radians(3.0), max_points: int = 4000,
                limit_margin: float = 0.0) -> SelfMotion:
    """Trace the one-dimensional family of configurations through ``q0`` that reach ``pose``.

    Parameters
    ----------
    model : RobotModel
        Seven joints, or six with ``free_axis="tool_z"`` (a family of dimension 1).
    pose : (4, 4) float
        Task pose (World, m).
    q0 : (n,) float
        A configuration on the family (user convention, rad); it is first projected onto it
        (so an approximate one is fine) and must lie inside the joint limits.
    angle0 : float
        Free-axis angle of ``q0`` (rad).
    free_axis : {"none", "tool_z"}
    step : float
        Largest distance between consecutive samples (rad), at most 0.5.
    max_points : int
    limit_margin : float
        Stay this far inside the joint limits (rad).

    Returns
    -------
    SelfMotion

    Raises
    ------
    KinrelError
        The family is not one-dimensional, or ``q0`` does not reach the pose inside the limits.
    """
    free = check_free_axis(free_axis)
    d = model.n + int(free) - 6
    if d != 1:
        raise KinrelError(f"self_motion: {model.name} ({model.n} joints{', free tool axis' if free else ''}) has a "
                          f"{d}-dimensional family of solutions; tracing needs exactly 1 (7 joints, or 6 with a "
                          "free tool axis)")
    step, max_points = _check_step(step, max_points)
    task = _make_task(model, _check_pose(pose), free, check_nonnegative(limit_margin, "limit_margin"))
    x0 = _on_task(task, q0, angle0, "q0")
    X, closed, ends = _trace(task, x0, step, max_points)
    return SelfMotion(q=task.q(X), angle=X[:, -1] if free else None, arc=_arc(X), closed=closed, ends=ends, step=step)


def _on_task(task: _Task, q0, angle0, name: str, *, margin: bool = True) -> np.ndarray:
    """``q0`` (and its angle) projected onto the task, checked to stay close and inside the limits: x (nx,).

    ``margin``: inside the limits less the margin (a start), else inside the joint limits (a reference).
    """
    q = task.model.check_joints(q0, name=name, limits="ignore")
    if q.shape != (task.model.n,):
        raise KinrelError(f"{name}: expected {task.model.n} joint values, got shape {q.shape}")
    x = np.append(q, float(angle0)) if task.free else q
    X, ok, _ = _project(task, x[None], max_iter=100)
    if not ok[0] or np.abs(task.wrap(X[0] - x)).max() > math.radians(5):
        raise KinrelError(f"{name}: does not reach the pose (no configuration within 5 deg of it does); give a "
                          "configuration whose FK is the pose")
    inside = task.inside(X)[0] if margin else task.model.within_limits(task.q(X[0]))
    if not inside:
        raise KinrelError(f"{name}: outside the joint limits of {task.model.name}"
                          + (" (less the margin)" if margin else ""))
    return X[0]


# =========================================================================== search
@summary("component", field_item("reliability", "R", fmt="prob"), quantity("q", "q", "deg", fmt=".4g"),
         quantity("angle", "angle", "deg", fmt=".4g"), "sigma_min")
@dataclass(frozen=True, eq=False)
class RedundancyOptimum:
    """The most reliable configuration found on one component of the family.

    Attributes
    ----------
    component : int
        Index of the traced component (0-based), or of the local search start.
    q : (n,) float
        Configuration (user convention, rad).
    angle : float or None
        Free-axis angle (rad): the tool pose is ``T Rz(angle)``.
    reliability : float
        First-order R.
    sigma_min : float
        Smallest singular value of the length-scaled Jacobian there.
    """

    component: int
    q: np.ndarray
    angle: float | None
    reliability: float
    sigma_min: float

    def to_dict(self) -> dict:
        return jsonable({k: getattr(self, k) for k in ("component", "q", "angle", "reliability", "sigma_min")})


@summary(field_item(lambda s: s.optima[0].reliability if s.optima else None, "R_best", fmt="prob"),
         field_item("default_reliability", "R_default", fmt="prob"), "gain", field_item(lambda s: len(s.optima), "optima"), "dimension",
         "evaluations")
@dataclass(frozen=True, eq=False)
class RedundancySearch:
    """The result of :func:`optimise_redundancy`.

    Attributes
    ----------
    optima : tuple of RedundancyOptimum
        One per component (or distinct local optimum), most reliable first.
    curves : tuple of SelfMotion
        The traced components (empty for families of dimension >= 2 without a free axis).
    curve_reliability : tuple of (m_c,) float
        First-order R at the samples of each curve (NaN where excluded: singular, margin).
    default_q : (n,) float or None
        The default configuration compared against.
    default_angle : float or None
    default_reliability : float or None
        First-order R at the default.
    gain : float or None
        ``optima[0].reliability - default_reliability``.
    dimension : int
        Dimension of the family (``n + f - 6``).
    evaluations : int
        Configurations at which R was evaluated.
    """

    optima: tuple
    curves: tuple
    curve_reliability: tuple
    default_q: np.ndarray | None
    default_angle: float | None
    default_reliability: float | None
    gain: float | None
    dimension: int
    evaluations: int

    @property
    def best(self) -> RedundancyOptimum:
        return self.optima[0]

    def to_dict(self) -> dict:
        return jsonable({"optima": [o.to_dict() for o in self.optima], "default_q": self.default_q,
                         "default_angle": self.default_angle, "default_reliability": self.default_reliability,
                         "gain": self.gain, "dimension": self.dimension, "evaluations": self.evaluations,
                         "components": len(self.curves)})


class _Scorer:
    """First-order R of points x with the exclusion rules, counting evaluations."""

    def __init__(self, errors: ErrorModel, domain, task: _Task, min_sigma: float):
        self.errors, self.domain, self.task, self.min_sigma = errors, domain, task, min_sigma
        self.count = 0

    def __call__(self, X: np.ndarray, *, constrained: bool = True) -> tuple[np.ndarray, np.ndarray]:
        X = np.atleast_2d(X)
        self.count += X.shape[0]
        q = np.ascontiguousarray(self.task.q(X))
        R = evaluate_checked(self.errors, self.domain, q, singularities=False, parts=False)["reliability"].copy()
        if not constrained:
            return R, np.full(R.shape, np.nan)
        smin = singularity_distances(self.task.model, q).sigma_min
        R[(smin < self.min_sigma) | ~self.task.inside(X)] = np.nan
        return R, smin


def _ascend(score: _Scorer, x: np.ndarray, r: float, h0: float, *, iterations: int = 60,
            eps: float = 1e-5) -> tuple[np.ndarray, float]:
    """Projected gradient ascent of R on the manifold from x (R = r there); returns the best point and its R."""
    task = score.task
    h = h0
    for _ in range(iterations):
        _, A = _residual(task, x[None])
        N = _null(A)[0]  # (nx, d)
        pts = np.concatenate([x + eps * N.T, x - eps * N.T])
        Rv, _ = score(pts, constrained=False)
        d = N.shape[1]
        g = (Rv[:d] - Rv[d:]) / (2 * eps)
        gn = float(np.linalg.norm(g))
        if not np.isfinite(gn) or gn < 1e-12:
            break
        direction = N @ (g / gn)
        moved = False
        while h > 1e-7:
            Xn, ok, _ = _project(task, (x + h * direction)[None], max_iter=20)
            if ok[0]:
                rn = float(score(Xn)[0][0])
                if np.isfinite(rn) and rn > r:
                    x, r, moved = Xn[0], rn, True
                    h = min(2 * h, 4 * h0)
                    break
            h /= 2
        if not moved:
            break
    return x, r


def _on_curve(task: _Task, curves: list[np.ndarray], x: np.ndarray, tol: float) -> bool:
    return any(float(np.min(np.linalg.norm(task.wrap(C - x), axis=1))) < tol for C in curves)


def optimise_redundancy(errors: ErrorModel, domain, pose, *, free_axis: FreeAxis = "none", q_default=None,
                        angle_default: float = 0.0, step: float = math.radians(3.0), starts: int = 64,
                        angles: int = 12, min_sigma: float = 0.02, limit_margin: float = math.radians(5.0),
                        max_points: int = 4000, seed: int = 0) -> RedundancySearch:
    """The most reliable configurations reaching ``pose`` on a redundant family (self-motion, free tool axis).

    Parameters
    ----------
    errors : ErrorModel
        All-normal (the search uses the first-order R).
    domain : Domain
        Tolerance in the tool frame (it turns with the free angle: give an axially symmetric
        one, e.g. a cylinder, for a round tool).
    pose : (4, 4) float
        Task pose (World, m).
    free_axis : {"none", "tool_z"}
    q_default : (n,) float, optional
        The configuration the gain is measured against (e.g. the taught one); it must reach
        the pose (with ``angle_default``) inside the joint limits. Without it the result has
        no default and no gain.
    angle_default : float
        Free-axis angle of ``q_default`` (rad).
    step : float
        Sample spacing along traced curves (rad).
    starts : int
        Random multi-start IK seeds (>= 0).
    angles : int
        Fixed angles traced for a free axis on a 7-joint arm (>= 1).
    min_sigma : float
        Exclude configurations whose length-scaled Jacobian has a smallest singular value
        below this (singularities); 0 allows all.
    limit_margin : float
        Keep the candidates this far inside the joint limits (rad; default 5 deg).
    max_points : int
        Samples per traced curve.
    seed : int
        Seed of the random starts.

    Returns
    -------
    RedundancySearch

    Raises
    ------
    KinrelError
        No redundancy (``n + f <= 6``: use :func:`kinrel.workspace.rank_branches`), or no
        configuration inside the limits and away from singularities reaches the pose.
    """
    model = errors.model
    free = check_free_axis(free_axis)
    d = model.n + int(free) - 6
    if d < 1:
        raise KinrelError(f"optimise_redundancy: {model.name} has {model.n} joints and "
                          f"{'a free' if free else 'no free'} tool axis: the pose has finitely many IK solutions; "
                          "rank them with rank_branches")
    errors.require_gaussian("the redundancy search (first-order R)")
    step, max_points = _check_step(step, max_points)
    for name, v, least in (("starts", starts, 0), ("angles", angles, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
            raise KinrelError(f"{name}: expected an integer >= {least}, got {v!r}")
    min_sigma = check_nonnegative(min_sigma, "min_sigma")
    task = _make_task(model, _check_pose(pose), free, check_nonnegative(limit_margin, "limit_margin"))
    rng = np.random.default_rng(seed)
    score = _Scorer(errors, domain, task, min_sigma)
    x_def = None if q_default is None else _on_task(task, q_default, angle_default, "q_default", margin=False)
    if d == 1:
        found = _search_curves(task, score, x_def, rng, step=step, starts=starts, max_points=max_points)
        curves, curve_R, optima = found
    else:
        curves, curve_R, optima = _search_local(task, score, x_def, rng, step=step, starts=starts, angles=angles,
                                                max_points=max_points)
    if not optima:
        raise KinrelError(f"pose: no configuration of {model.name} reaches it inside the joint limits and away from "
                          f"singularities (min_sigma {min_sigma:g}); check the pose, or lower min_sigma / limit_margin")
    optima.sort(key=lambda o: -o.reliability)
    r_def = None if x_def is None else float(score(x_def[None], constrained=False)[0][0])
    return RedundancySearch(
        optima=tuple(optima), curves=tuple(curves), curve_reliability=tuple(curve_R),
        default_q=None if x_def is None else task.q(x_def), default_angle=float(x_def[-1]) if free and x_def is not None
        else None, default_reliability=r_def, gain=None if r_def is None else optima[0].reliability - r_def,
        dimension=d, evaluations=score.count)


def _optimum(task: _Task, score: _Scorer, k: int, x: np.ndarray, r: float, h0: float) -> RedundancyOptimum:
    x, r = _ascend(score, x, r, h0)
    _, smin = score(x[None])
    return RedundancyOptimum(component=k, q=task.q(x).copy(), angle=float(_wrap(x[-1])) if task.free else None,
                             reliability=float(r), sigma_min=float(smin[0]))


def _search_curves(task, score, x_def, rng, *, step, starts, max_points, refine=True):
    """d = 1: trace every component met by the seeds; the best sample of each, refined."""
    seeds = _seeds(task, starts, rng)
    if x_def is not None and task.inside(x_def[None])[0]:
        seeds = np.concatenate([x_def[None], seeds])
    traced: list[np.ndarray] = []
    curves, curve_R, optima = [], [], []
    for x0 in seeds:
        if _on_curve(task, traced, x0, 1.5 * step):
            continue
        X, closed, ends = _trace(task, x0, step, max_points)
        traced.append(X)
        R, _ = score(X)
        curves.append(SelfMotion(q=task.q(X), angle=X[:, -1] if task.free else None, arc=_arc(X), closed=closed,
                                 ends=ends, step=step))
        curve_R.append(R)
        if refine and np.isfinite(R).any():
            i = int(np.nanargmax(R))
            optima.append(_optimum(task, score, len(curves) - 1, X[i], float(R[i]), step / 4))
    return curves, curve_R, optima


def _search_local(task, score, x_def, rng, *, step, starts, angles, max_points):
    """d >= 2: local ascent from the best samples of fixed-angle traces (free axis) or from multi-start seeds."""
    model = task.model
    starts_x: list[np.ndarray] = []
    curves, curve_R = [], []
    if task.free and model.n == 7:
        for a in -np.pi + _TWOPI * np.arange(angles) / angles:
            sub = _Task(model, rotate_tool(task.T, a), False, task.lo, task.hi)
            sub_score = _Scorer(score.errors, score.domain, sub, score.min_sigma)
            x_sub = None
            if x_def is not None:
                xs, ok, _ = _project(sub, np.asarray(task.q(x_def))[None], max_iter=100)
                x_sub = xs[0] if ok[0] else None
            cs, rs, _ = _search_curves(sub, sub_score, x_sub, rng, step=step, starts=max(2, starts // angles),
                                       max_points=max_points, refine=False)
            score.count += sub_score.count
            for c, r in zip(cs, rs):
                curves.append(SelfMotion(q=c.q, angle=np.full(c.q.shape[0], a), arc=c.arc, closed=c.closed,
                                         ends=c.ends, step=c.step))
                curve_R.append(r)
                if np.isfinite(r).any():
                    i = int(np.nanargmax(r))
                    starts_x.append(np.append(c.q[i], a))
    else:
        seeds = _seeds(task, max(starts, 1), rng)
        if x_def is not None and task.inside(x_def[None])[0]:
            seeds = np.concatenate([x_def[None], seeds])
        starts_x = list(seeds)
    optima: list[RedundancyOptimum] = []
    if not starts_x:
        return curves, curve_R, optima
    R0, _ = score(np.array(starts_x))
    order = [i for i in np.argsort(-np.nan_to_num(R0, nan=-np.inf)) if np.isfinite(R0[i])]
    for i in order[:8]:
        o = _optimum(task, score, len(optima), starts_x[i], float(R0[i]), step / 2)
        xo = np.append(o.q, o.angle) if task.free else o.q
        if all(float(np.linalg.norm(task.wrap(xo - (np.append(p.q, p.angle) if task.free else p.q)))) > 2 * step
               for p in optima):
            optima.append(o)
    return curves, curve_R, optima


# =========================================================================== along a path
def follow_self_motion(model: RobotModel, poses: np.ndarray, *, step: float, q_start=None, starts: int = 64,
                       seed: int = 0, limit_margin: float = 0.0,
                       max_points: int = 4000) -> list[tuple[np.ndarray, np.ndarray]]:
    """Samples of the self-motion of a 7-joint arm at every point of a path, carried along it.

    At the first pose every component met by the seeds (``q_start`` and ``starts`` multi-start
    solutions) is traced (:func:`self_motion`, spacing ``step``); the samples of each point are
    then projected onto the next pose (batched damped least squares: each sample moves to the
    nearest configuration of the new pose), those that fail or leave the limits are dropped
    (splitting the component) and gaps wider than 1.5 ``step`` are filled with projected
    midpoints. Components that appear only later along the path are not discovered.

    Parameters
    ----------
    model : RobotModel
        Seven joints.
    poses : (K, 4, 4) float
        Checked path poses.
    step : float
        Sample spacing (rad).
    q_start : (n,) float, optional
        A configuration at the first pose (its component is traced first).
    starts, seed, limit_margin, max_points
        As for :func:`optimise_redundancy`.

    Returns
    -------
    list of (X (S_k, n), component (S_k,) int)
        Samples of each point and the component (at the first point) each descends from.
    """
    if model.n != 7:
        raise KinrelError(f"follow_self_motion: expected a 7-joint arm, got {model.n} joints")
    margin = check_nonnegative(limit_margin, "limit_margin")
    step, max_points = _check_step(step, max_points)
    rng = np.random.default_rng(seed)
    task = _make_task(model, poses[0], False, margin)
    seeds = _seeds(task, starts, rng)
    if q_start is not None:
        seeds = np.concatenate([_on_task(task, q_start, 0.0, "q_start")[None], seeds])
    comps: list[tuple[np.ndarray, bool, int]] = []
    for x0 in seeds:
        if _on_curve(task, [c[0] for c in comps], x0, 1.5 * step):
            continue
        X, closed, _ = _trace(task, x0, step, max_points)
        comps.append((X, closed, len(comps)))
    if not comps:
        raise KinrelError(f"path: point 0 is not reachable by {model.name} inside the joint limits (no multi-start "
                          "IK solution converged)")
    out = [_stack(comps)]
    for k in range(1, poses.shape[0]):
        task = _make_task(model, poses[k], False, margin)
        new: list[tuple[np.ndarray, bool, int]] = []
        for X, closed, c in comps:
            Xp, ok, _ = _project(task, X, max_iter=40)
            ok &= task.inside(Xp)
            if closed and ok.all():
                new.append((_fill(task, Xp, True, step), True, c))
                continue
            for run in _runs(ok):
                new.append((_fill(task, Xp[run], False, step), False, c))
        comps = new
        out.append(_stack(comps))
    return out


def _stack(comps) -> tuple[np.ndarray, np.ndarray]:
    if not comps:
        return np.zeros((0, 0)), np.zeros(0, np.int64)
    return (np.concatenate([c[0] for c in comps]), np.concatenate([np.full(c[0].shape[0], c[2]) for c in comps]))


def _runs(ok: np.ndarray) -> list[np.ndarray]:
    """Index runs of consecutive True values."""
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx) > 1) + 1
    return np.split(idx, cuts)


def _fill(task: _Task, X: np.ndarray, closed: bool, step: float, rounds: int = 6) -> np.ndarray:
    """Insert projected midpoints where consecutive samples are more than 1.5 step apart."""
    for _ in range(rounds):
        nxt = np.roll(X, -1, axis=0) if closed else X[1:]
        cur = X if closed else X[:-1]
        gap = np.flatnonzero(np.linalg.norm(nxt - cur, axis=1) > 1.5 * step)
        if gap.size == 0 or X.shape[0] < 2:
            break
        mid, ok, _ = _project(task, 0.5 * (cur[gap] + nxt[gap]), max_iter=40)
        ok &= task.inside(mid)
        if not ok.any():
            break
        X = np.insert(X, gap[ok] + 1, mid[ok], axis=0)
    return X
