"""Forward kinematics, exact Jacobians and dexterity measures (kernels: :mod:`kinrel.geometry.kernels`).

All functions are vectorised over leading batch dimensions: ``q`` of shape (..., n)
gives poses (..., 4, 4), geometric Jacobians (..., 6, n) and parameter Jacobians
(..., 6, P). Jacobian rows are linear velocity of the tool point first, then angular
velocity; by default both are expressed in the world (base) frame; ``frame="tool"``
expresses them in the nominal tool frame, which is the frame of the pose deviation
vector ``(dp, dw)`` used by the domains and estimators.

Checked entry points
--------------------
The public functions take joint angles in the model's user convention, validate them
once (shape, finiteness, the ``limits`` policy: :meth:`RobotModel.check_joints`) and
convert them to mechanical angles once. The work is done by entry points that take
already-checked *mechanical* angles, a float64 array (..., n), and check nothing; code
that has validated and converted its joints at its own edge (workspace maps,
trajectories, estimators) calls them directly:

* :func:`fk_checked` ``(model, qm) -> (..., 4, 4)``;
* :func:`jacobians_checked` ``(model, qm, *, tool_frame) -> (Jq (..., 6, n), Jp (..., 6, P))``,
  ``Jq`` with respect to the *user* joints, as :func:`jacobian`;
* :func:`poses_jacobians_checked` ``(model, qm, *, tool_frame) -> (T, Jq, Jp)``, both at once;
* :func:`fk_chain` ``(chain, qm (N, n)) -> (N, 4, 4)`` on a compiled (possibly perturbed) chain.

Serial and parallel kernels
---------------------------
Each kernel (:mod:`kinrel.geometry.kernels`) exists as a ``parallel=True`` and a serial
twin around one inlined body; batches of fewer than :data:`SERIAL_BELOW` poses run the
serial one (starting Numba's thread pool for one pose costs milliseconds under load, the
pose itself microseconds). The kernels take the joint angles as given with the model's
coupling (applied exactly inside when its rows have at most two entries +-1, as the FANUC
J2/J3 coupling; otherwise ``q @ coupling.T`` first, as :meth:`RobotModel.to_mechanical`), so
:func:`fk`/:func:`jacobian` of any batch convert, validate and compute in one compiled call
(a one-pose ``fk`` takes a few microseconds); what the kernels refuse (not finite, outside
the limits) goes to :meth:`RobotModel.check_joints`, which reports it. All give
bitwise-identical results.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.display import summary
from kinrel._core.timing import setup_section
from kinrel._core.validation import KinrelError, check_choice, check_positive
from kinrel.geometry import kernels as _kernels
from kinrel.geometry.fanuc import fanuc_structure
from kinrel.geometry.kernels import LANES as _LANES
from kinrel.geometry.model import Chain, RobotModel

__all__ = [
    "fk",
    "fk_chain",
    "fk_checked",
    "jacobian",
    "parameter_jacobian",
    "jacobians_checked",
    "poses_jacobians_checked",
    "manipulability",
    "condition_number",
    "singularity_distances",
    "SingularityDistances",
    "SERIAL_BELOW",
]


# --------------------------------------------------------------------------- kernels
# Numba dispatchers, called with the plans' argument tuples (typed Any: their signatures are Numba's)
_fk_poses: Any = _kernels.fk_poses
_fk_block: Any = _kernels._fk_block
_fk_parallel: Any = _kernels.fk_parallel
_jac_block: Any = _kernels._jac_block
_jac_parallel: Any = _kernels.jac_parallel

#: Batches of fewer poses run the serial kernels: starting a thread pool costs more than the work.
SERIAL_BELOW = 512


def _fk_run(fk_args: tuple, q: np.ndarray, ci: np.ndarray, cv: np.ndarray, limits: np.ndarray, check: int,
            out: np.ndarray) -> bool:
    """FK of joint angles q (N, n) into out by the kernel for N: pose by pose below one lane group,
    serial lane groups below :data:`SERIAL_BELOW`, parallel above; False if ``check`` refused q."""
    N = q.shape[0]
    if N < _LANES:
        return _fk_poses(*fk_args, q, ci, cv, limits, check, out)
    if N < SERIAL_BELOW:
        return _fk_block(0, N, *fk_args, q, ci, cv, limits, check, out)
    return _fk_parallel(*fk_args, q, ci, cv, limits, check, out)


def _packed(rows: list[np.ndarray], dtype: type) -> np.ndarray:
    """Rows of equal length as one C-contiguous array (E arrays of a chain in one kernel argument)."""
    return np.ascontiguousarray(np.stack(rows), dtype=dtype)


def _fk_args(chain: Chain) -> tuple:
    """The FK kernels' arrays of a chain, gathered once: ints (3, E) (kinds, joints, cidx), floats
    (3, E) (values, and cs, sn: the cosines and sines of its free rotations), consts and its joint
    rotations rj (:mod:`kinrel.geometry.kernels`)."""
    cs, sn = _kernels.free_trig(chain.kinds, chain.values, chain.joints, True)
    rj = np.flatnonzero((chain.kinds >= 3) & (chain.kinds < 6) & (chain.joints >= 0)).astype(np.int64)
    return (_packed([chain.kinds, chain.joints, chain.const_index], np.int64),
            _packed([chain.values, cs, sn], np.float64), chain.consts, rj)


def _jac_args(chain: Chain) -> tuple:
    """The Jacobian kernels' arrays of a chain: ints (4, E) (kinds, joints, params, cidx), floats
    (3, E) (values, cs, sn) and consts."""
    cs, sn = _kernels.free_trig(chain.kinds, chain.values, chain.joints, False)
    return (_packed([chain.kinds, chain.joints, chain.params, chain.const_index], np.int64),
            _packed([chain.values, cs, sn], np.float64), chain.consts)


def _coupling_rows(coupling: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """The kernels' coupling rows (ci, cv) (n, 2) for a coupling (n, n) whose rows each have one or
    two non-zero entries, all +-1 (the user-to-mechanical product is then exact in any order: the
    kernels apply it); else the identity rows (the caller multiplies first) and False."""
    n = coupling.shape[0]
    nz = coupling != 0.0
    exact = bool(np.all(np.abs(coupling[nz]) == 1.0) and np.all((nz.sum(axis=1) >= 1) & (nz.sum(axis=1) <= 2)))
    ci = np.full((n, 2), -1, np.int64)
    cv = np.zeros((n, 2))
    if not exact:
        coupling = np.eye(n)
    for j in range(n):
        cols = np.flatnonzero(coupling[j])
        ci[j, :cols.size] = cols
        cv[j, :cols.size] = coupling[j, cols]
    return ci, cv, exact


@dataclass(frozen=True, eq=False)
class _Plan:
    """What the kernels take of a model, gathered once per model (:func:`_plan`).

    ``fk``/``jac``: the kernels' arrays of the FK chain and of the full chain (parameter Jacobian),
    :func:`_fk_args` and :func:`_jac_args`;
    ``rows``: the kernels' coupling rows (ci, cv) for user angles, or None when the coupling is
    not one the kernels apply exactly (the caller then multiplies first); ``mech``: the identity
    rows (mechanical angles).
    """

    n: int
    n_params: int
    fk: tuple
    jac: tuple
    rows: tuple | None
    mech: tuple
    coupling: np.ndarray
    limits: np.ndarray


_PLANS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _plan(model: RobotModel) -> _Plan:
    """The model's :class:`_Plan` (checks that it is a model); building it is set-up (:mod:`kinrel._core.timing`)."""
    try:
        return _PLANS[model]
    except KeyError:
        pass
    except TypeError:  # not weak-referenceable: not a model
        _check_model(model)
        raise
    _check_model(model)
    with setup_section():  # once per model, as compiling a problem for the kernels is
        ch, full = model.chain(), model._chain_full
        ci, cv, exact = _coupling_rows(np.ascontiguousarray(model.coupling))
        mech = _identity_rows(model.n)
        plan = _Plan(model.n, len(model.parameter_names), _fk_args(ch), _jac_args(full),
                     (ci, cv) if exact else None, mech, np.ascontiguousarray(model.coupling),
                     _read_only(model.limits))
    _PLANS[model] = plan
    return plan


def _kernel_rows(flat: np.ndarray) -> np.ndarray:
    """Joint angles (N, n) as the kernels take them, C-contiguous and writable: Numba compiles a
    read-only array (a model's stored configuration) as a type of its own, seconds of a first run."""
    if flat.flags.c_contiguous and flat.flags.writeable:
        return flat
    return np.array(flat, order="C")


def _read_only(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 read-only copy (the kernels' limits are always read-only: one compiled signature)."""
    out = np.array(a, dtype=np.float64, order="C")
    out.setflags(write=False)
    return out


#: The kernels' ``check`` for mechanical angles (nothing), for user angles by limits policy.
_UNCHECKED = 0
_CHECK_LIMITS = {"raise": 2, "warn": 2, "ignore": 1}
_NO_LIMITS = np.zeros((0, 2))  # the kernels read the limits only when they check them
_NO_LIMITS.setflags(write=False)  # read-only like every plan's limits: one kernel signature


@lru_cache(maxsize=None)
def _identity_rows(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' coupling rows of mechanical angles (n joints)."""
    ci, cv, _ = _coupling_rows(np.eye(n))
    return ci, cv


# --------------------------------------------------------------------------- checked entry points
def _flat(model: RobotModel, qm: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """Mechanical angles (..., n) as a C-contiguous (N, n) array, and the batch shape."""
    return _kernel_rows(qm.reshape(-1, model.n)), qm.shape[:-1]


def fk_chain(chain: Chain, qm: np.ndarray) -> np.ndarray:
    """FK of a compiled chain for mechanical joint angles (N, n) (C-contiguous float64) -> (N, 4, 4)."""
    out = np.empty((qm.shape[0], 4, 4))
    _fk_run(_fk_args(chain), qm, *_identity_rows(qm.shape[1]), _NO_LIMITS, _UNCHECKED, out)
    return out


def fk_checked(model: RobotModel, qm: np.ndarray) -> np.ndarray:
    """:func:`fk` at already-checked *mechanical* joint angles.

    Parameters
    ----------
    model : RobotModel
    qm : numpy.ndarray of float64, shape (..., n)
        Mechanical joint angles (rad), e.g. ``model.to_mechanical(model.check_joints(q))``;
        nothing is validated.

    Returns
    -------
    numpy.ndarray, shape (..., 4, 4)
    """
    plan = _plan(model)
    flat, batch = _flat(model, qm)
    out = np.empty((flat.shape[0], 4, 4))
    ci, cv = plan.mech
    _fk_run(plan.fk, flat, ci, cv, _NO_LIMITS, _UNCHECKED, out)
    return out.reshape(batch + (4, 4))


def jacobians_checked(model: RobotModel, qm: np.ndarray, *, tool_frame: bool) -> tuple[np.ndarray, np.ndarray]:
    """Both Jacobians at already-checked *mechanical* joint angles ``qm`` (..., n) (float64).

    Parameters
    ----------
    model : RobotModel
    qm : numpy.ndarray of float64, shape (..., n)
        Mechanical joint angles (rad); nothing is validated.
    tool_frame : bool
        Rows in the tool frame (True) or the world frame (False).

    Returns
    -------
    Jq : numpy.ndarray, shape (..., 6, n)
        Geometric Jacobian with respect to the *user* joint angles (as :func:`jacobian`).
    Jp : numpy.ndarray, shape (..., 6, P)
        Parameter Jacobian (as :func:`parameter_jacobian`).
    """
    plan = _plan(model)
    flat, batch = _flat(model, qm)
    return _jac_run(plan, flat, plan.mech, _UNCHECKED, tool_frame, batch)[1:]  # type: ignore[index]


def _jac_run(plan: _Plan, q: np.ndarray, rows: tuple, check: int, tool_frame: bool,
             batch: tuple[int, ...], poses: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(T, Jq, Jp)`` of joint angles q (N, n) by the Jacobian kernel (coupling rows ``rows``) in
    the batch shape, the poses T only with ``poses`` (else an empty array); None when the kernel's
    ``check`` refused the angles."""
    N = q.shape[0]
    Jq, Jp = np.zeros((N, 6, plan.n)), np.zeros((N, 6, plan.n_params))
    T = np.empty((N if poses else 0, 4, 4))
    args = (*plan.jac, q, *rows, plan.limits, check, plan.coupling, tool_frame, Jq, Jp, T)
    # serial below SERIAL_BELOW poses: starting a thread pool costs more than the work
    if not (_jac_block(0, N, *args) if N < SERIAL_BELOW else _jac_parallel(*args)):
        return None
    return (T.reshape(batch + (4, 4)) if poses else T, Jq.reshape(batch + (6, plan.n)),
            Jp.reshape(batch + (6, plan.n_params)))


def poses_jacobians_checked(model: RobotModel, qm: np.ndarray, *, tool_frame: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fk_checked` and :func:`jacobians_checked` at once, from one pass of the Jacobian
    kernel: ``(T (..., 4, 4), Jq, Jp)``. The poses equal the FK's to rounding (the Jacobian
    kernel walks the parameter chain, every parameter an elementary; the FK the folded one),
    the Jacobians are :func:`jacobians_checked`'s bit for bit. One kernel instead of two: the
    analytic and Monte Carlo set-up need not compile the FK kernel."""
    plan = _plan(model)
    flat, batch = _flat(model, qm)
    return _jac_run(plan, flat, plan.mech, _UNCHECKED, tool_frame, batch, poses=True)  # type: ignore[return-value]  # unchecked: never None


# --------------------------------------------------------------------------- API
Limits = Literal["raise", "warn", "ignore"]
Frame = Literal["world", "tool"]
_FRAMES = {"world": False, "tool": True}


def _check_model(model) -> None:
    if not isinstance(model, RobotModel):
        raise KinrelError(f"model: expected a RobotModel (e.g. kinrel.get_robot('fanuc_lrmate200id7l')), "
                          f"got {type(model).__name__}")


def _mechanical(model: RobotModel, q: ArrayLike, limits: Limits) -> np.ndarray:
    """Validate user joint angles (..., n) against the limits policy; return them mechanical."""
    _check_model(model)
    return model.to_mechanical(model.check_joints(q, limits=limits))


def _user_rows(plan: _Plan, q: ArrayLike, limits: Limits) -> tuple[np.ndarray, tuple, int, tuple[int, ...]] | None:
    """User joint angles for the validating kernels: (angles (N, n) C-contiguous float64, their
    coupling rows, the kernels' check, the batch shape).

    The angles are q itself when the kernels apply the coupling (:func:`coupling_rows`), else
    ``q @ coupling.T`` as :meth:`RobotModel.to_mechanical` (with the identity rows). None for
    what the kernels do not take (a wrong shape, an unknown policy, input that is not real
    numbers): the general path, where :meth:`RobotModel.check_joints` validates and reports.
    """
    check = _CHECK_LIMITS.get(limits) if isinstance(limits, str) else None
    if check is None:
        return None
    if type(q) is np.ndarray:
        qa = q
    else:
        try:
            qa = np.asarray(q)
        except (TypeError, ValueError):
            return None
    if qa.dtype != np.float64:
        if qa.dtype.kind not in "biuf":  # complex, strings, objects: check_joints says what is wrong
            return None
        qa = qa.astype(np.float64)
    n = plan.n
    if qa.ndim == 0 or qa.shape[-1] != n:
        return None
    flat = _kernel_rows(qa.reshape(-1, n))
    if plan.rows is None:
        return flat @ plan.coupling.T, plan.mech, check, qa.shape[:-1]
    return flat, plan.rows, check, qa.shape[:-1]


def fk(model: RobotModel, q: ArrayLike, *, limits: Limits = "raise") -> np.ndarray:
    """Tool pose(s) in the world frame.

    Parameters
    ----------
    model : RobotModel
    q : array_like, shape (..., n)
        Joint angles in the model's user convention (rad).
    limits : {"raise", "warn", "ignore"}
        What to do with configurations outside the mechanical joint limits.

    Returns
    -------
    numpy.ndarray, shape (..., 4, 4)
    """
    plan = _plan(model)
    user = _user_rows(plan, q, limits)
    if user is not None:  # one compiled call converts, validates and computes
        flat, rows, check, batch = user
        N = flat.shape[0]
        out = np.empty((N, 4, 4))
        # below SERIAL_BELOW pose by pose: a first small call does not compile the lane code (seconds)
        kernel: Any = _fk_poses if N < SERIAL_BELOW else _fk_parallel
        if kernel(*plan.fk, flat, *rows, plan.limits, check, out):
            return out.reshape(batch + (4, 4))
    return fk_checked(model, _mechanical(model, q, limits))


def jacobian(model: RobotModel, q: ArrayLike, *, frame: Frame = "world", limits: Limits = "ignore") -> np.ndarray:
    """Geometric Jacobian (..., 6, n) with respect to the user joint angles.

    Rows: linear velocity of the tool point (3), then angular velocity (3); in the world
    frame or the tool frame. Exact (closed form on the elementary chain).
    """
    return _jacobians(model, q, frame, limits)[0]


def parameter_jacobian(model: RobotModel, q: ArrayLike, *, frame: Frame = "tool", limits: Limits = "ignore") -> np.ndarray:
    """Identification Jacobian d(pose)/d(parameters), shape (..., 6, P).

    Columns follow :attr:`RobotModel.parameter_names`. Rows are the first-order pose
    deviation ``(dp, dw)``: position change of the tool point and the rotation vector of
    the deviation rotation, in the tool frame by default (``R = R_nom exp([dw]x)``) or in
    the world frame (``R = exp([dw]x) R_nom``).
    """
    return _jacobians(model, q, frame, limits)[1]


def _jacobians(model: RobotModel, q: ArrayLike, frame: Frame, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """Both Jacobians of user joint angles (validated once): :func:`jacobians_checked`'s result."""
    tool_frame = _FRAMES.get(frame) if isinstance(frame, str) else None
    if tool_frame is None:
        tool_frame = check_choice(frame, "frame", _FRAMES)  # raises: the valid names are in the table
    plan = _plan(model)
    user = _user_rows(plan, q, limits)
    if user is not None:  # one compiled call converts, validates and computes
        flat, rows, check, batch = user
        res = _jac_run(plan, flat, rows, check, tool_frame, batch)
        if res is not None:
            return res[1], res[2]
    return jacobians_checked(model, _mechanical(model, q, limits), tool_frame=tool_frame)


def _reach(model: RobotModel) -> float:
    ch = model._chain_min
    L = float(np.sum(np.abs(ch.values[(ch.kinds < 3) & (ch.joints < 0)])))
    L += float(np.sum(np.linalg.norm(ch.consts[:, :3, 3], axis=-1)))
    return max(L, 1e-3)


Part = Literal["full", "position", "orientation"]
_PARTS = {"full": slice(0, 6), "position": slice(0, 3), "orientation": slice(3, 6)}


def manipulability(model: RobotModel, q: ArrayLike, *, part: Part = "full") -> np.ndarray:
    """Yoshikawa's measure sqrt(det(J J^T)) (or sqrt(det(J^T J)) when n < rows), shape (...,)."""
    rows = check_choice(part, "part", _PARTS)
    J = jacobian(model, q)[..., rows, :]
    M = J @ np.swapaxes(J, -1, -2) if J.shape[-1] >= J.shape[-2] else np.swapaxes(J, -1, -2) @ J
    return np.sqrt(np.clip(np.linalg.det(M), 0.0, None))


def condition_number(model: RobotModel, q: ArrayLike, *, length: float | None = None, part: Part = "full") -> np.ndarray:
    """Condition number of the Jacobian, shape (...,); inf at a singularity.

    For ``part="full"`` the linear rows are divided by a characteristic length (default:
    the model's reach) so that position and orientation rows are commensurate.
    """
    rows = check_choice(part, "part", _PARTS)
    J = jacobian(model, q)
    if part == "full":
        L = _reach(model) if length is None else check_positive(length, "length")
        J = J.copy()
        J[..., :3, :] /= L
    J = J[..., rows, :]
    s = np.linalg.svd(J, compute_uv=False)
    r = min(J.shape[-1], J.shape[-2])
    s = s[..., :r]
    with np.errstate(divide="ignore"):
        return np.where(s[..., -1] > 1e-15 * s[..., 0], s[..., 0] / s[..., -1], np.inf)


@summary()
@dataclass(frozen=True)
class SingularityDistances:
    """Distances to singular configurations, each of shape (...,).

    Attributes
    ----------
    sigma_min : smallest singular value of the length-scaled Jacobian (0 at any singularity)
    elbow : angle (rad) from the nearest elbow singularity (arm stretched or folded); FANUC only
    wrist : angle (rad) of J5 from the nearest wrist singularity (J4 and J6 aligned); FANUC only
    shoulder : distance (m) of the wrist centre from the J1 axis; FANUC only
    """

    sigma_min: np.ndarray
    elbow: np.ndarray | None = None
    wrist: np.ndarray | None = None
    shoulder: np.ndarray | None = None


def _angle_to_multiple_of_pi(x: np.ndarray) -> np.ndarray:
    return np.abs(np.arcsin(np.clip(np.sin(x), -1, 1)))


def singularity_distances(model: RobotModel, q: ArrayLike) -> SingularityDistances:
    """Distances from the elbow, wrist and shoulder singularities (see the result class)."""
    qm = _mechanical(model, q, "ignore")
    J = jacobians_checked(model, qm, tool_frame=False)[0]
    J[..., :3, :] /= _reach(model)
    smin = np.linalg.svd(J, compute_uv=False)[..., min(6, model.n) - 1]
    if model.ik != "fanuc":
        return SingularityDistances(smin)
    s = fanuc_structure(model)
    theta = qm + model.offset
    elbow = _angle_to_multiple_of_pi(theta[..., 2] - s.phi)
    wrist = _angle_to_multiple_of_pi(theta[..., 4])
    T = fk_checked(model, qm)
    T06 = np.linalg.inv(model.base) @ T @ np.linalg.inv(model.tool)
    wc = T06[..., :3, 3] - s.d6 * T06[..., :3, 2]
    shoulder = np.hypot(wc[..., 0], wc[..., 1])
    return SingularityDistances(smin, elbow, wrist, shoulder)
