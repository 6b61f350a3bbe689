"""Inverse kinematics: every branch in closed form where the chain allows it, a multi-start search otherwise.

:func:`ik` returns *every* solution of one pose inside the joint limits — the up to eight
branches (front/back, elbow up/down, wrist no-flip/flip) and each extra whole turn of any
joint whose range exceeds 360 deg — with angles normalised into the limits, labelled and
verified by FK. The solver is chosen from the chain's geometry (:func:`closed_form`), for
any convention (DH, modified DH, general frames / URDF):

``"fanuc"``
    The FANUC LR Mate DH structure (:mod:`kinrel.geometry.fanuc`; kept for its exact
    historical results).
``"spherical_wrist"``
    Any six-joint arm whose last three axes meet (Pieper: FANUC, PUMA, KUKA, ABB, Yaskawa
    ...; :mod:`kinrel.geometry.pieper`).
``"three_parallel"``
    J2, J3, J4 parallel (the UR family; :mod:`kinrel.geometry.ur`).
``None``
    Any other chain (7-DOF arms, offset wrists): damped least squares from many seeded
    starts (:mod:`kinrel.geometry.numerical`), solutions de-duplicated modulo whole turns
    and labelled. Such a search may miss branches: :attr:`IKSolutions.complete` is False
    and :attr:`IKSolutions.note` says so. For a redundant arm (more than six joints) the
    solutions form continuous self-motion manifolds: one representative per branch label
    is kept.

:func:`ik_branches` returns one closed-form solution per branch label for many poses at
once (vectorised; the workspace maps and paths use it).

Checked entry points
--------------------
:func:`ik` and :func:`ik_numerical` validate the pose and ``q0`` once, then call workers
that take them checked (``T`` a validated (4, 4) float array, ``q0`` checked user joint
angles or None). FK and the Jacobian go through the checked kinematics entry points
(:func:`kinrel.geometry.kinematics.fk_checked`, :func:`~kinrel.geometry.kinematics.jacobians_checked`).
:func:`ik_branches` takes a batch of poses as given (no validation), for callers that built them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.display import dataframe, field_item, quantity, summary, vector_columns
from kinrel._core.validation import KinrelError, as_float_array, check_choice
from kinrel.geometry.fanuc import BRANCH_LABELS, _wrap, fanuc_ik_candidates, fanuc_structure
from kinrel.geometry.kinematics import fk_checked
from kinrel.geometry.model import RobotModel
from kinrel.geometry.numerical import into_limits, lm_batch, multistart, starts_for
from kinrel.geometry.pieper import spherical_wrist_candidates, target_motion
from kinrel.geometry.rotations import is_rotation, matrix_to_rotvec
from kinrel.geometry.structure import ClosedFormStructure, branch_index, closed_form_structure, label_spec, screw_chain
from kinrel.geometry.ur import three_parallel_candidates

__all__ = ["ik", "ik_numerical", "ik_branches", "IKSolutions", "pose_error", "closed_form", "SOLVERS"]

_TWOPI = 2 * np.pi

#: The closed-form solvers :func:`closed_form` can name, with what they need.
SOLVERS: dict[str, str] = {
    "fanuc": "the FANUC LR Mate DH structure",
    "spherical_wrist": "six revolute joints, the last three axes meeting in one point (Pieper)",
    "three_parallel": "six revolute joints, J2, J3, J4 parallel, J5 meeting J6 (UR family)",
}
Method = Literal["auto", "analytic", "numerical"]
_METHODS = ("auto", "analytic", "numerical")


@summary(field_item(len, "solutions"), field_item(lambda s: tuple(sorted(set(s.branch))), "branches"), "method", "complete",
         quantity("max_residual", lambda s: float(np.max(s.residual[:, 0])) if len(s) else None, "mm", fmt=".2g"),
         field_item(lambda s: True if s.singular else None, "singular"))
@dataclass(frozen=True)
class IKSolutions:
    """Inverse-kinematics solutions for one target pose.

    Attributes
    ----------
    q : (k, n) ndarray
        Joint solutions in the model's user convention (rad), k >= 1, each inside the
        joint limits.
    branch : tuple of str
        Label of each solution, ``side/elbow/wrist`` (e.g. ``"front/up/noflip"``, see
        :mod:`kinrel.geometry.structure`); a numerical search labels distinct solutions of
        one label ``"front/up/noflip #2"``, ...; ``"solution 1"``, ... where a chain has no
        labels (fewer than five joints).
    turns : (k, n) int ndarray
        Whole turns added to each joint relative to its principal value in [-pi, pi).
    residual : (k, 2) ndarray
        Position (m) and orientation (rad) error of each solution, from FK.
    singular : bool
        True if the target lies on a wrist or shoulder singularity, where infinitely many
        solutions exist; one representative per branch is returned.
    method : str
        The solver: a key of :data:`SOLVERS` or ``"numerical"``.
    complete : bool
        True when the list is proven complete (closed form); False for a numerical search.
    note : str
        What the list may lack (empty for a closed form).
    """

    q: np.ndarray
    branch: tuple[str, ...]
    turns: np.ndarray
    residual: np.ndarray
    singular: bool = False
    method: str = "fanuc"
    complete: bool = True
    note: str = ""

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def to_dataframe(self):
        """One row per solution as a ``pandas.DataFrame`` (needs pandas): ``branch``, ``q1_deg`` ...,
        ``turns1`` ..., ``position_residual_mm``, ``orientation_residual_deg``."""
        n = self.q.shape[1]
        cols = {"branch": list(self.branch), **vector_columns(self.q, [f"q{j + 1}" for j in range(n)], "deg"),
                **{f"turns{j + 1}": self.turns[:, j] for j in range(n)},
                **vector_columns(self.residual[:, :1], ["position_residual"], "mm"),
                **vector_columns(self.residual[:, 1:], ["orientation_residual"], "deg")}
        return dataframe(cols, "IKSolutions")

    def closest(self, q_ref: ArrayLike) -> np.ndarray:
        """The solution nearest to ``q_ref`` (max joint difference)."""
        d = np.abs(self.q - np.asarray(q_ref, dtype=float)).max(axis=1)
        return self.q[int(np.argmin(d))]


def _check_pose(T: ArrayLike, name: str = "pose") -> np.ndarray:
    T = as_float_array(T, name)
    if T.shape != (4, 4):
        raise KinrelError(f"{name}: expected a 4x4 homogeneous transform, got shape {T.shape}")
    if not is_rotation(T[:3, :3], 1e-6):
        raise KinrelError(f"{name}: the rotation block is not orthonormal with det +1")
    return T


def pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Position (m) and rotation-angle (rad) differences of poses (..., 4, 4), shape (..., 2)."""
    dp = np.linalg.norm(T_target[..., :3, 3] - T[..., :3, 3], axis=-1)
    dR = np.swapaxes(T_target[..., :3, :3], -1, -2) @ T[..., :3, :3]
    dw = np.linalg.norm(matrix_to_rotvec(dR), axis=-1)
    return np.stack([dp, dw], axis=-1)


def _fk_user(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """FK of checked user joint angles (..., n)."""
    return fk_checked(model, model.to_mechanical(q))


def _expand_turns(qm: np.ndarray, limits: np.ndarray) -> list[np.ndarray]:
    """Every 2*pi shift of each joint that stays inside its limits (mechanical angles)."""
    options = []
    for j in range(qm.shape[0]):
        base = _wrap(qm[j])
        kmin = int(np.ceil((limits[j, 0] - base) / _TWOPI - 1e-12))
        kmax = int(np.floor((limits[j, 1] - base) / _TWOPI + 1e-12))
        options.append([base + k * _TWOPI for k in range(kmin, kmax + 1)])
    grids = np.meshgrid(*options, indexing="ij")
    return [row for row in np.stack([g.ravel() for g in grids], axis=-1)]


# ------------------------------------------------------------------ solver choice
def _is_fanuc(model: RobotModel) -> bool:
    try:
        fanuc_structure(model)
    except KinrelError:
        return False
    return True


def closed_form(model: RobotModel) -> str | None:
    """The closed-form solver that applies to ``model`` (a key of :data:`SOLVERS`), or None.

    Read from the chain's joint axes at the zero configuration, whatever the model's
    convention (see :mod:`kinrel.geometry.structure`).
    """
    if _is_fanuc(model):
        return "fanuc"
    st = closed_form_structure(model)
    return None if st is None else st.kind


def _structure(model: RobotModel) -> ClosedFormStructure:
    """The closed-form structure of a model :func:`closed_form` named (not the FANUC DH one)."""
    st = closed_form_structure(model)
    if st is None:
        raise KinrelError(f"robot {model.name!r}: no closed-form IK for this chain; solve each pose with ik()")
    return st


def _candidates(model: RobotModel, kind: str, T: np.ndarray, q0m: np.ndarray | None):
    """Closed-form candidates (FanucCandidates or IKCandidates) of poses T (m, 4, 4)."""
    hint = np.zeros(model.n) if q0m is None else q0m
    if kind == "fanuc":
        return fanuc_ik_candidates(model, T, hint4=None if q0m is None else float(q0m[3] + model.offset[3]))
    st = _structure(model)
    if kind == "spherical_wrist":
        return spherical_wrist_candidates(st, T, hint1=float(hint[0]), hint4=float(hint[3]))
    return three_parallel_candidates(st, T, hint1=float(hint[0]), hint6=float(hint[5]))


def ik(
    model: RobotModel,
    pose: ArrayLike,
    *,
    method: Method = "auto",
    q0: ArrayLike | None = None,
    tol: float = 1e-9,
    seed: int = 0,
    starts: int = 64,
) -> IKSolutions:
    """All inverse-kinematics solutions of one target pose inside the joint limits.

    Parameters
    ----------
    model : RobotModel
    pose : (4, 4) array_like
        Target tool pose in the world frame (m).
    method : {"auto", "analytic", "numerical"}
        ``auto`` uses the closed form where the chain has one (:func:`closed_form`), else
        the multi-start search; ``analytic`` insists on the closed form.
    q0 : (n,) array_like, optional
        User convention. The numerical search tries it first (and for a redundant arm
        keeps, of each branch, the solution nearest to it); the closed forms take J1 at a
        shoulder singularity and J4 (J6 for three parallel axes) at a wrist singularity
        from it.
    tol : float
        Accepted position (m) and orientation (rad) residual of every solution.
    seed : int
        Seed of the numerical search's random starts.
    starts : int
        Number of random starts of the numerical search.

    Returns
    -------
    IKSolutions

    Raises
    ------
    KinrelError
        The target is out of reach, every solution violates the joint limits, or
        ``analytic`` was asked of a chain without a closed form.
    """
    T = _check_pose(pose)
    m = check_choice(method, "method", _METHODS)
    q_start = None if q0 is None else model.check_joints(q0, name="q0", limits="ignore")
    if isinstance(starts, bool) or not isinstance(starts, (int, np.integer)) or starts < 0:
        raise KinrelError(f"starts: expected a non-negative integer, got {starts!r}")
    kind = closed_form(model)
    if m == "analytic" and kind is None:
        raise KinrelError(
            f"method: {model.name} has no closed-form IK (it needs {'; or '.join(SOLVERS.values())}); "
            "use method='numerical' or 'auto'")
    if m == "numerical" or kind is None:
        return _ik_multistart(model, T, q_start, tol=tol, seed=seed, starts=int(starts))
    return _ik_closed_form(model, kind, T, None if q_start is None else model.to_mechanical(q_start), tol)


def _out_of_reach(model: RobotModel, kind: str, T: np.ndarray, c) -> KinrelError:
    if kind == "fanuc":
        s = fanuc_structure(model)
        span = f"[{abs(s.L2 - s.elbow_to_wrist):.6f}, {s.L2 + s.elbow_to_wrist:.6f}] m"
        reach_msgs = [f"{side}: wrist centre {c.wrist_distance[i]:.6f} m from J2, reachable span {span}"
                      for i, side in enumerate(("front", "back")) if not c.reachable[i]]
        return KinrelError(f"pose: target out of reach of {model.name} ({'; '.join(reach_msgs)})")
    st = _structure(model)
    RG, tG = target_motion(st.chain.home, T[None])
    p = (RG @ st.wrist + tG)[0]
    what = "wrist centre" if kind == "spherical_wrist" else "J5/J6 intersection"
    return KinrelError(f"pose: target out of reach of {model.name} (no branch places its {what} at "
                       f"{np.round(p, 6).tolist()} m)")


def _ik_closed_form(model: RobotModel, kind: str, T: np.ndarray, q0m: np.ndarray | None, tol: float) -> IKSolutions:
    """:func:`ik` by the closed form ``kind`` for a checked pose ``T`` (4, 4); ``q0m`` mechanical hints or None."""
    c = _candidates(model, kind, T, q0m)
    if not c.exists.any():
        raise _out_of_reach(model, kind, T, c)
    sols, labels, turns = [], [], []
    for k in np.flatnonzero(c.exists):
        qm_principal = c.qm[k]
        for qm in _expand_turns(qm_principal, model.limits):
            if np.all((qm >= model.limits[:, 0] - 1e-12) & (qm <= model.limits[:, 1] + 1e-12)):
                sols.append(model.from_mechanical(qm))
                labels.append(BRANCH_LABELS[c.branch[k]])
                turns.append(np.rint((qm - qm_principal) / _TWOPI).astype(int))
    if not sols:
        raise KinrelError(
            f"pose: reachable by {model.name} but all {int(c.exists.sum())} closed-form solutions lie outside "
            "the joint limits"
        )
    Q = np.array(sols)
    res = pose_error(T, _fk_user(model, Q))
    good = (res[:, 0] <= max(tol, 1e-9)) & (res[:, 1] <= max(tol, 1e-9))
    # drop duplicates (e.g. both elbow signs coincide at the reach boundary)
    keep: list[int] = []
    for i in np.flatnonzero(good):
        if not keep or np.abs(Q[keep] - Q[i]).max(axis=1).min() > 1e-9:
            keep.append(int(i))
    if not keep:
        raise KinrelError(f"pose: closed-form IK of {model.name} failed its FK check (residual {res.min(axis=0)})")
    kept = np.array(keep)
    return IKSolutions(Q[kept], tuple(labels[i] for i in keep), np.array(turns)[kept], res[kept], bool(c.singular),
                       method=kind)


def _labels(model: RobotModel, qm: np.ndarray) -> list[str]:
    """Geometric branch labels of distinct numerical solutions (k, n), numbered where a label repeats."""
    sc = screw_chain(model)
    spec = label_spec(sc) if sc.revolute else None
    if spec is None:
        return [f"solution {i + 1}" for i in range(qm.shape[0])]
    base = [BRANCH_LABELS[b] for b in branch_index(sc, spec, qm)]
    seen: dict[str, int] = {}
    out = []
    for b in base:
        seen[b] = seen.get(b, 0) + 1
        out.append(b if seen[b] == 1 else f"{b} #{seen[b]}")
    return out


def _ik_multistart(model: RobotModel, T: np.ndarray, q0: np.ndarray | None, *, tol: float, seed: int,
                   starts: int) -> IKSolutions:
    """:func:`ik` by the numerical search for a checked pose ``T`` and checked start ``q0`` (user) or None."""
    qm, tried = multistart(model, T, q0=q0, starts=starts, seed=seed, tol=min(tol, 1e-11))
    if qm.shape[0] == 0:
        raise KinrelError(
            f"pose: numerical IK found no solution of {model.name} within the joint limits from {tried} starts; "
            "the target is probably out of reach (or raise starts)")
    labels = _labels(model, qm)
    redundant = model.n > 6
    if redundant:  # one representative per branch: nearest q0, else nearest the middle of the ranges
        lo, hi = model.limits[:, 0], model.limits[:, 1]
        if q0 is None:
            cost = np.abs((qm - (lo + hi) / 2) / ((hi - lo) / 2)).max(axis=1)
        else:
            cost = np.abs(model.from_mechanical(qm) - q0).max(axis=1)
        best: dict[str, int] = {}
        for i, lab in enumerate(labels):
            key = lab.split(" #")[0]
            if key not in best or cost[i] < cost[best[key]]:
                best[key] = i
        order = sorted(best.values())
        qm, labels = qm[order], [labels[i].split(" #")[0] for i in order]
    sols, labs, turns = [], [], []
    for qp, lab in zip(qm, labels):
        principal = _wrap(qp)
        for q in _expand_turns(principal, model.limits):
            if np.all((q >= model.limits[:, 0] - 1e-12) & (q <= model.limits[:, 1] + 1e-12)):
                sols.append(model.from_mechanical(q))
                labs.append(lab)
                turns.append(np.rint((q - principal) / _TWOPI).astype(int))
    Q = np.array(sols)
    res = pose_error(T, _fk_user(model, Q))
    note = (f"numerical search from {tried} seeded starts (seed {seed}) found {qm.shape[0]} distinct "
            f"{'branch(es)' if redundant else 'solution(s)'}; it may miss branches")
    if redundant:
        note += (f"; a {model.n}-joint arm has infinitely many solutions (self-motion): one per branch label is "
                 "kept, " + ("nearest q0" if q0 is not None else "nearest the middle of the joint ranges"))
    return IKSolutions(Q, tuple(labs), np.array(turns), res, False, method="numerical", complete=False, note=note)


def ik_branches(model: RobotModel, poses: ArrayLike, *, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """One closed-form solution per branch label for many poses (any closed-form structure).

    Of the whole-turn variants of a candidate, the one inside the limits nearest to zero
    is kept (turns change neither the pose nor the Jacobians); where two candidates share
    a label (only at the reach boundary) the first in slot order wins
    (:mod:`kinrel.geometry.fanuc`, :mod:`kinrel.geometry.pieper`). Every solution is
    verified by FK.

    Parameters
    ----------
    model : RobotModel
    poses : (..., 4, 4) array_like
        Target tool poses (world), taken as given (not validated).
    tol : float
        Accepted FK residual: position (m), and orientation (rad) at least 1e-9.

    Returns
    -------
    q : (m, 8, n) float
        Solutions (user convention), ``m`` the number of poses; NaN where invalid.
    valid : (m, 8) bool
        Reachable inside the joint limits and verified by FK.
    labels : tuple of str
        :data:`~kinrel.geometry.fanuc.BRANCH_LABELS`, the label of each of the 8 columns.

    Raises
    ------
    KinrelError
        The model has no closed-form IK (:func:`closed_form`).
    """
    kind = closed_form(model)
    if kind is None:
        raise KinrelError(f"robot {model.name!r}: no closed-form IK for this chain; solve each pose with ik()")
    T = np.asarray(poses, float).reshape(-1, 4, 4)
    m = T.shape[0]
    c = _candidates(model, kind, T, None)
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    kmin = np.ceil((lo - c.qm) / _TWOPI - 1e-12)
    kmax = np.floor((hi - c.qm) / _TWOPI + 1e-12)
    qm = c.qm + _TWOPI * np.clip(0.0, kmin, kmax)
    inside = np.all(kmin <= kmax, axis=-1) & np.all((qm >= lo - 1e-12) & (qm <= hi + 1e-12), axis=-1)
    good = c.exists & inside
    qs = np.full((m, 8, model.n), np.nan)
    valid = np.zeros((m, 8), dtype=bool)
    for slot in range(8):  # slot order: the first candidate of a label wins
        rows = np.flatnonzero(good[:, slot])
        col = c.branch[rows, slot]
        free = ~valid[rows, col]
        rows, col = rows[free], col[free]
        qs[rows, col] = model.from_mechanical(qm[rows, slot])
        valid[rows, col] = True
    if valid.any():
        idx = np.nonzero(valid)
        res = pose_error(T[idx[0]], _fk_user(model, qs[idx]))
        bad = (res[:, 0] > tol) | (res[:, 1] > max(tol, 1e-9))
        valid[idx[0][bad], idx[1][bad]] = False
        qs[idx[0][bad], idx[1][bad]] = np.nan
    return qs, valid, BRANCH_LABELS


def ik_numerical(
    model: RobotModel,
    pose: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    tol: float = 1e-10,
    max_iter: int = 300,
    restarts: int = 16,
    seed: int = 0,
    within_limits: bool = True,
) -> np.ndarray:
    """Damped-least-squares (Levenberg-Marquardt) IK for any chain; one solution (n,).

    The residual is the world-frame position error and the rotation vector of
    ``R_target R^T``; the damping adapts (divided by 3 on success, multiplied by 4 on
    failure). Starts: ``q0`` (if given), the zero configuration, then ``restarts`` seeded
    random configurations inside the limits; the first (in that order) that converges
    (inside the limits, after whole turns, when ``within_limits``) is returned. For every
    branch use :func:`ik`.

    Raises
    ------
    KinrelError
        If no start converges: the message gives the best residual reached.
    """
    T = _check_pose(pose)
    q_start = None if q0 is None else model.check_joints(q0, name="q0", limits="ignore")
    return _ik_numerical(model, T, q_start, tol=tol, max_iter=max_iter, restarts=restarts, seed=seed,
                         within_limits=within_limits)


def _ik_numerical(
    model: RobotModel,
    T: np.ndarray,
    q0: np.ndarray | None,
    *,
    tol: float,
    max_iter: int,
    restarts: int,
    seed: int,
    within_limits: bool,
) -> np.ndarray:
    """:func:`ik_numerical` for a checked pose ``T`` (4, 4) and checked start ``q0`` (n,) (user convention) or None."""
    Q0 = starts_for(model, q0, restarts, seed)
    Q, ok, E = lm_batch(model, T, Q0, tol=tol, max_iter=max_iter)
    qm, inside = into_limits(model, model.to_mechanical(Q))
    fits = ok & (inside | (not within_limits))
    if fits.any():
        return model.from_mechanical(qm[int(np.argmax(fits))])
    best = E[int(np.argmin(np.einsum("ij,ij->i", E, E)))]
    raise KinrelError(
        f"pose: numerical IK did not converge for {model.name} within the joint limits after {len(Q0)} starts "
        f"(best residual {np.linalg.norm(best[:3]) * 1e3:.3g} mm, {np.degrees(np.linalg.norm(best[3:])):.3g} deg); "
        "the target is probably out of reach"
    )
