"""Systematic errors: mean parameter offsets from measured poses (kinematic calibration).

* :func:`solve_offsets` — one linear least-squares step ``J Δp ≈ residuals``.
* :func:`calibrate` — damped, iterated Gauss–Newton (Levenberg–Marquardt) on any model
  ``fk(p)`` of vectors (K, d) or transforms (K, 4, 4); :class:`CalibrationResult`.
* :func:`calibrate_robot` — a robot's geometric parameters by name or group, with the exact
  parameter Jacobian; :class:`RobotCalibration` (the calibrated model, errors before and
  after in study units).

Directions the data cannot identify are dropped (minimum norm) or regularised, and the
parameters involved are reported by name (:func:`~kinrel.measurement.confounded_groups`).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable, Literal, Sequence

import numpy as np

from kinrel._core.display import field_item, parameter_frame, quantity, summary
from kinrel._core.validation import KinrelError, KinrelWarning, as_float_array, check_choice
from kinrel.geometry.kinematics import fk as forward_kinematics
from kinrel.geometry.kinematics import parameter_jacobian
from kinrel.geometry.model import RobotModel
from kinrel.geometry.rotations import matrix_to_rotvec
from kinrel.measurement._common import _output_scales, _readonly
from kinrel.measurement._robot import _configurations
from kinrel.measurement.parameters import _check_names, confounded_groups, resolve_parameters
from kinrel.uncertainty.errormodel import is_angle

__all__ = ["CalibrationResult", "solve_offsets", "calibrate", "RobotCalibration", "calibrate_robot"]


@summary(field_item(lambda c: len(c.names), "parameters"), "rank", "rms_before", "rms_after",
         quantity("position_rms_after", "position_rms_after", "mm", fmt=".4g"), "iterations", "converged")
@dataclass(frozen=True)
class CalibrationResult:
    """Mean parameter offsets estimated by (damped, iterated) Gauss–Newton least squares.

    Attributes
    ----------
    names : tuple of str, length m
    offsets : numpy.ndarray, shape (m,)
        Estimated offsets ``Δp`` (parameter units).
    parameters : numpy.ndarray, shape (m,)
        ``p0 + Δp``.
    std_errors : numpy.ndarray, shape (m,)
        From ``σ̂² (JᵀJ)⁺`` on the identifiable subspace (nan for unidentifiable ones).
    rank : int
        Rank of the column-scaled Jacobian.
    unidentifiable : tuple of tuple of str
        Groups of parameters the data cannot separate (their split is the minimum-norm
        one in scaled units with ``"drop"``, the regularised one with ``"regularize"``).
    identifiable : numpy.ndarray of bool, shape (m,)
    handling : {"drop", "regularize"}
    rms_before, rms_after : float
        RMS of the (weighted) residual entries before and after.
    position_rms_before, position_rms_after, orientation_rms_before, orientation_rms_after : float or None
        For transform data: RMS position error (m) and rotation angle (rad) per pose.
    iterations : int
    converged : bool
    """

    names: tuple[str, ...]
    offsets: np.ndarray
    parameters: np.ndarray
    std_errors: np.ndarray
    rank: int
    unidentifiable: tuple[tuple[str, ...], ...]
    identifiable: np.ndarray
    handling: str
    rms_before: float
    rms_after: float
    iterations: int
    converged: bool
    position_rms_before: float | None = None
    position_rms_after: float | None = None
    orientation_rms_before: float | None = None
    orientation_rms_after: float | None = None

    def __post_init__(self):
        m = len(self.names)
        object.__setattr__(self, "names", tuple(self.names))
        for f in ("offsets", "parameters", "std_errors"):
            a = as_float_array(getattr(self, f), f, finite=False)
            if a.shape != (m,):
                raise KinrelError(f"{f}: expected shape ({m},), got {a.shape}")
            object.__setattr__(self, f, _readonly(a))
        ident = np.asarray(self.identifiable, dtype=bool).copy()
        ident.setflags(write=False)
        object.__setattr__(self, "identifiable", ident)
        check_choice(self.handling, "handling", _HANDLING)
        object.__setattr__(self, "unidentifiable", tuple(tuple(g) for g in self.unidentifiable))

    def to_dataframe(self):
        """One row per parameter as a ``pandas.DataFrame`` (needs pandas), in the parameters' own
        units: ``parameter``, ``unit`` (empty), ``estimate`` (the offset), ``std_error``,
        ``ci_low``/``ci_high`` (NaN), ``value`` (``p0 + offset``), ``identifiable``."""
        return parameter_frame("CalibrationResult", self.names, self.offsets, std_error=self.std_errors,
                               extra={"value": self.parameters, "identifiable": self.identifiable})

    def summary(self) -> str:
        """A short text summary."""
        lines = [f"calibration: rank {self.rank}/{len(self.names)}, residual RMS {self.rms_before:.4g} -> "
                 f"{self.rms_after:.4g} ({self.iterations} iterations{'' if self.converged else ', not converged'})"]
        for n, o, s in zip(self.names, self.offsets, self.std_errors):
            lines.append(f"  {n:<16} {o:+.6g}  (se {s:.2g})")
        if self.unidentifiable:
            lines.append(f"  not separable ({self.handling}): " + "; ".join(" + ".join(g) for g in self.unidentifiable))
        return "\n".join(lines)


_HANDLING = {"drop": "drop", "regularize": "regularize"}


def _rms(x: np.ndarray) -> float:
    """Root mean square of the entries."""
    return float(np.sqrt(np.mean(x ** 2)))


def _rms_norm(e: np.ndarray) -> float:
    """Root mean square of the row norms of e (K, 3)."""
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


def _column_scale(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column norms of J and the factors that scale each non-zero column to unit norm (0 for zero columns)."""
    norms = np.linalg.norm(J, axis=0)
    return norms, np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 0.0)


def _scaled_step(Js: np.ndarray, r: np.ndarray, mu: float, rcond: float, handling: str, reg: float):
    """Minimise |Js x - r|² + mu |x|² restricted to (drop) or damping (regularize) the small directions."""
    U, s, Vt = np.linalg.svd(Js, full_matrices=False)
    if s.size == 0 or s[0] == 0:
        return np.zeros(Js.shape[1]), 0
    keep = s > rcond * s[0]
    ur = U.T @ r
    if handling == "drop":
        f = np.where(keep, s / (s ** 2 + mu), 0.0)
    else:
        f = s / (s ** 2 + mu + (reg * s[0]) ** 2 * (~keep))
    return Vt.T @ (f * ur), int(keep.sum())


def _lm(resid_fn, jac_fn, p0, names, handling, rcond, reg, damping, max_iter, tol):
    p = p0.copy()
    r = resid_fn(p)
    cost = float(r @ r)
    J = jac_fn(p)
    norms, scale = _column_scale(J)
    mu = float(damping)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        Js = J * scale
        step_s = -_scaled_step(Js, r, mu, rcond, handling, reg)[0]  # Gauss-Newton: J step = -r
        step = step_s * scale
        p_new = p + step
        r_new = resid_fn(p_new)
        cost_new = float(r_new @ r_new)
        if cost_new <= cost:
            small = np.linalg.norm(step_s) <= tol * (1.0 + np.linalg.norm(p * norms))
            flat = (cost - cost_new) <= tol * max(cost, 1e-300)
            p, r, cost = p_new, r_new, cost_new
            mu = max(mu / 3.0, 1e-15)
            if small or flat or cost == 0.0:
                converged = True
                break
            J = jac_fn(p)
        else:
            mu *= 4.0
            if mu > 1e12:
                converged = True  # no further decrease possible
                break
    J = jac_fn(p)
    return p, r, J, it, converged, scale


def _finalise(names, p0, p, r0, r, J, it, conv, handling, rcond, extra=None):
    N, m = J.shape
    _, scale = _column_scale(J)
    rank, groups, ident = confounded_groups(J, names, rcond=rcond)
    Js = J * scale
    U, s, Vt = np.linalg.svd(Js, full_matrices=False)
    keep = s > rcond * (s[0] if s.size else 0.0)
    sigma2 = float(r @ r) / max(N - rank, 1)
    Vk = Vt[keep].T / s[keep]
    cov_s = Vk @ Vk.T
    se = np.sqrt(np.clip(np.diag(cov_s), 0, None)) * scale * math.sqrt(sigma2)
    se = np.where(ident, se, np.nan)
    extra = extra or {}
    return CalibrationResult(
        names=names, offsets=p - p0, parameters=p, std_errors=se, rank=rank, unidentifiable=groups,
        identifiable=ident, handling=handling, rms_before=_rms(r0), rms_after=_rms(r), iterations=it, converged=conv, **extra,
    )


def solve_offsets(
    jacobian,
    residuals,
    *,
    names: Sequence[str] | None = None,
    weights=None,
    handling: Literal["drop", "regularize"] = "drop",
    rcond: float = 1e-8,
    regularization: float = 1e-3,
) -> CalibrationResult:
    """One linear least-squares step: offsets ``Δp`` with ``J Δp ≈ residuals``.

    Parameters
    ----------
    jacobian : array_like, shape (N, m)
        Stacked parameter Jacobian (rows: residual entries of all configurations).
    residuals : array_like, shape (N,)
        Measured minus model.
    names : sequence of str, optional
    weights : array_like, shape (N,), optional
        Row weights (e.g. 1/σ of each entry).
    handling : {"drop", "regularize"}
        Unidentifiable directions (singular values < ``rcond s_max`` of the column-scaled
        Jacobian) are left out (minimum-norm solution) or Tikhonov-damped with
        ``(regularization s_max)²``.
    rcond, regularization : float

    Returns
    -------
    CalibrationResult
        ``rms_after`` is the RMS of ``residuals − J Δp``.
    """
    handling = check_choice(handling, "handling", _HANDLING)
    J = as_float_array(jacobian, "jacobian", tail=(None, None))
    if J.ndim != 2:
        raise KinrelError(f"jacobian: expected shape (N, m), got {J.shape}")
    r = as_float_array(residuals, "residuals", ndim_min=1)
    if r.shape != (J.shape[0],):
        raise KinrelError(f"residuals: expected shape ({J.shape[0]},), got {r.shape}")
    w = np.ones(J.shape[0]) if weights is None else as_float_array(weights, "weights", ndim_min=1)
    if w.shape != r.shape:
        raise KinrelError(f"weights: expected shape {r.shape}, got {w.shape}")
    names = _check_names(names, J.shape[1])
    Jw, rw = J * w[:, None], r * w
    _, scale = _column_scale(Jw)
    step = _scaled_step(Jw * scale, rw, 0.0, rcond, handling, regularization)[0] * scale
    p0 = np.zeros(J.shape[1])
    return _finalise(names, p0, step, rw, rw - Jw @ step, Jw, 1, True, handling, rcond)


def _rotation_errors(Rm: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``log(R_mᵀ R)`` (K, 3) of measured rotations R against model rotations R_m (K, 3, 3)."""
    return matrix_to_rotvec(np.swapaxes(Rm, -1, -2) @ R)


def _pose_residual(model, measured):
    """6-vector per pose in the nominal (model) tool frame: (R_mᵀ(p − p_m), log(R_mᵀ R))."""
    Rm = model[..., :3, :3]
    dp = np.einsum("kji,kj->ki", Rm, measured[..., :3, 3] - model[..., :3, 3])
    dw = _rotation_errors(Rm, measured[..., :3, :3])
    return np.concatenate([dp, dw], axis=-1)


def calibrate(
    fk: Callable[[np.ndarray], np.ndarray],
    measured,
    p0,
    *,
    names: Sequence[str] | None = None,
    jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
    weights=None,
    handling: Literal["drop", "regularize"] = "drop",
    rcond: float = 1e-8,
    regularization: float = 1e-3,
    damping: float = 1e-3,
    max_iter: int = 100,
    tol: float = 1e-10,
    fd_step: float = 1e-7,
) -> CalibrationResult:
    """Estimate mean parameter offsets from measured poses (damped Gauss–Newton).

    Minimises ``Σ |w ⊙ (measured − fk(p))|²`` over ``p`` starting at ``p0`` by
    Levenberg–Marquardt iterations on the column-scaled Jacobian (each column divided by
    its norm at ``p0`` so lengths and angles mix), with unidentifiable directions dropped
    or regularised (see :func:`solve_offsets`) and reported by name.

    Parameters
    ----------
    fk : callable
        ``fk(p)`` with ``p`` of shape (m,) returns the model poses of all measured
        configurations: positions/vectors of shape (K, d) or transforms (K, 4, 4).
    measured : array_like, shape (K, d) or (K, 4, 4)
        Measured poses in the same form. For transforms the residual of each pose is the
        6-vector ``(R_mᵀ(p − p_m), log(R_mᵀ R))`` of the project's deviation convention.
    p0 : array_like, shape (m,)
        Nominal parameters.
    names : sequence of str, optional
    jacobian : callable, optional
        ``jacobian(p)`` -> (K, d, m) or (K·d, m): derivative of the model poses ``fk(p)``
        (for transforms: of the deviation 6-vector, tool frame, i.e. the parameter
        Jacobian). Default: central finite differences of the residuals with step
        ``fd_step · max(1, |p_i|)``.
    weights : array_like, shape (d,) or (K, d), optional
        Weights of the residual components (e.g. metres per radian for orientation).
    handling : {"drop", "regularize"}
    rcond, regularization, damping : float
        Rank threshold, Tikhonov factor for unidentifiable directions, initial LM damping
        (in scaled units).
    max_iter : int
    tol : float
        Relative tolerance on the cost decrease and step.
    fd_step : float

    Returns
    -------
    CalibrationResult
    """
    handling = check_choice(handling, "handling", _HANDLING)
    p0 = as_float_array(p0, "p0", ndim_min=1)
    if p0.ndim != 1:
        raise KinrelError(f"p0: expected shape (m,), got {p0.shape}")
    m = p0.size
    names = _check_names(names, m)
    meas = as_float_array(measured, "measured", ndim_min=2)
    transforms = meas.ndim == 3 and meas.shape[1:] == (4, 4)
    f0 = np.asarray(fk(p0), dtype=np.float64)
    if f0.shape != meas.shape:
        raise KinrelError(f"fk: expected poses of shape {meas.shape} like measured, got {f0.shape}")
    d = 6 if transforms else meas.shape[-1]
    K = meas.shape[0]
    if weights is None:
        w = np.ones((K, d))
    else:
        w = as_float_array(weights, "weights", ndim_min=1)
        try:
            w = np.broadcast_to(w, (K, d)).copy()
        except ValueError:
            raise KinrelError(f"weights: expected shape ({d},) or ({K}, {d}), got {w.shape}") from None
    if K * d < 1:
        raise KinrelError("measured: expected at least one pose")

    def raw(p):
        f = np.asarray(fk(p), dtype=np.float64)
        if f.shape != meas.shape:
            raise KinrelError(f"fk: expected poses of shape {meas.shape}, got {f.shape}")
        return _pose_residual(f, meas) if transforms else (meas - f).reshape(K, d)

    def resid(p):
        return (w * raw(p)).ravel()

    if jacobian is None:
        def jac(p):
            out = np.empty((K * d, m))
            for i in range(m):
                h = fd_step * max(1.0, abs(p[i]))
                e = np.zeros(m)
                e[i] = h
                out[:, i] = (resid(p + e) - resid(p - e)) / (2 * h)
            return out
    else:
        def jac(p):
            Jm = np.asarray(jacobian(p), dtype=np.float64)
            if Jm.shape == (K, d, m):
                Jm = Jm.reshape(K * d, m)
            if Jm.shape != (K * d, m):
                raise KinrelError(f"jacobian: expected shape ({K}, {d}, {m}) or ({K * d}, {m}), got {Jm.shape}")
            return -(w.ravel()[:, None] * Jm)

    r0 = resid(p0)
    p, r, J, it, conv, _ = _lm(resid, jac, p0, names, handling, rcond, regularization, damping, max_iter, tol)
    extra = {}
    if transforms:
        e0, e1 = raw(p0), raw(p)
        extra = {"position_rms_before": _rms_norm(e0[:, :3]), "position_rms_after": _rms_norm(e1[:, :3]),
                 "orientation_rms_before": _rms_norm(e0[:, 3:]), "orientation_rms_after": _rms_norm(e1[:, 3:])}
    if not conv:
        warnings.warn(f"calibration did not converge in {max_iter} iterations", KinrelWarning, stacklevel=2)
    return _finalise(names, p0, p, r0, r, J, it, conv, handling, rcond, extra)


@summary(field_item("model.name", "robot"), "kind", field_item(lambda c: len(c.names), "parameters"),
         quantity("position_rms", lambda c: (c.position_rms_before, c.position_rms_after), "mm", fmt=".4g"),
         quantity("position_max", lambda c: (c.position_max_before, c.position_max_after), "mm", fmt=".4g"))
@dataclass(frozen=True, eq=False)
class RobotCalibration:
    """Kinematic calibration of a robot: parameter offsets from measured poses.

    Attributes
    ----------
    result : CalibrationResult
        The generic result (offsets, standard errors, rank, unidentifiable groups).
    model : RobotModel
        The calibrated model ``nominal.with_parameters(offsets)``.
    nominal : RobotModel
    names : tuple of str
    kind : {"position", "pose"}
        What was measured.
    position_rms_before, position_rms_after : float
        RMS over poses of the position error ``|p_meas − p_model|`` (m).
    position_max_before, position_max_after : float
        Largest position error (m).
    orientation_rms_before, orientation_rms_after : float or None
        RMS rotation angle error (rad), for measured poses.
    """

    result: CalibrationResult
    model: RobotModel
    nominal: RobotModel
    names: tuple[str, ...]
    kind: str
    position_rms_before: float
    position_rms_after: float
    position_max_before: float
    position_max_after: float
    orientation_rms_before: float | None = None
    orientation_rms_after: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        check_choice(self.kind, "kind", ("position", "pose"))

    @property
    def offsets(self) -> dict[str, float]:
        """Estimated offset of each parameter (SI)."""
        return {n: float(v) for n, v in zip(self.names, self.result.offsets)}

    @property
    def std_errors(self) -> dict[str, float]:
        """Standard error of each offset (SI; nan when not identifiable)."""
        return {n: float(v) for n, v in zip(self.names, self.result.std_errors)}

    @property
    def unidentifiable(self) -> tuple[tuple[str, ...], ...]:
        """Groups of parameters the measurements cannot separate."""
        return self.result.unidentifiable

    def write_urdf(self, path, *, inputs=()):
        """Write the calibrated model as a URDF (:func:`kinrel.geometry.write_urdf`): a model read from a URDF
        goes back into a copy of that file with the identified offsets folded into its joint origins.

        Returns
        -------
        pathlib.Path
        """
        from kinrel.geometry.urdf import write_urdf

        return write_urdf(self.model, path, inputs=inputs)

    def to_dict(self, length_unit: str = "mm", angle_unit: str = "deg") -> dict:
        ls, an = _output_scales(length_unit, angle_unit)
        r = self.result
        rows = []
        for n, o, s, ok in zip(self.names, r.offsets, r.std_errors, r.identifiable):
            f = an if is_angle(n) else ls
            rows.append({"name": n, "unit": angle_unit if is_angle(n) else length_unit, "offset": float(o) * f,
                         "std_error": None if not np.isfinite(s) else float(s) * f, "identifiable": bool(ok)})
        out = {
            "units": {"length": length_unit, "angle": angle_unit}, "robot": self.nominal.name, "measured": self.kind,
            "parameters": rows, "rank": r.rank, "unidentifiable": [list(g) for g in r.unidentifiable],
            "handling": r.handling,
            "position_rms_before": self.position_rms_before * ls, "position_rms_after": self.position_rms_after * ls,
            "position_max_before": self.position_max_before * ls, "position_max_after": self.position_max_after * ls,
            "iterations": r.iterations, "converged": r.converged,
        }
        if self.orientation_rms_before is not None:
            out["orientation_rms_before"] = self.orientation_rms_before * an
            out["orientation_rms_after"] = self.orientation_rms_after * an
        return out

    def to_dataframe(self):
        """One row per parameter as a ``pandas.DataFrame`` (needs pandas): ``parameter``, ``unit``
        (mm or deg), ``estimate`` (the offset), ``std_error``, ``ci_low``/``ci_high`` (NaN),
        ``identifiable``."""
        r = self.result
        return parameter_frame("RobotCalibration", self.names, r.offsets, std_error=r.std_errors,
                               units=["rad" if is_angle(n) else "m" for n in self.names],
                               extra={"identifiable": r.identifiable})

    def summary(self, length_unit: str = "mm", angle_unit: str = "deg") -> str:
        ls, an = _output_scales(length_unit, angle_unit)
        r = self.result
        lines = [f"calibration of {self.nominal.name}: {len(self.names)} parameters, rank {r.rank}"
                 f"{'' if r.converged else ' (not converged)'}",
                 f"position error RMS {self.position_rms_before * ls:.4g} -> {self.position_rms_after * ls:.4g} "
                 f"{length_unit} (max {self.position_max_before * ls:.4g} -> {self.position_max_after * ls:.4g})"]
        if self.orientation_rms_before is not None:
            lines.append(f"orientation error RMS {self.orientation_rms_before * an:.4g} -> "
                         f"{self.orientation_rms_after * an:.4g} {angle_unit}")
        w = max([12] + [len(n) for n in self.names])
        lines.append(f"{'parameter':<{w}} {'offset':>12} {'std error':>12}  unit")
        for n, o, s in zip(self.names, r.offsets, r.std_errors):
            f, u = (an, angle_unit) if is_angle(n) else (ls, length_unit)
            se = "n/a" if not np.isfinite(s) else f"{s * f:.3g}"
            lines.append(f"{n:<{w}} {o * f:>+12.5g} {se:>12}  {u}")
        if r.unidentifiable:
            lines.append(f"not separable ({r.handling}; minimum-norm split): "
                         + "; ".join(" + ".join(g) for g in r.unidentifiable))
        return "\n".join(lines)


def calibrate_robot(
    model: RobotModel,
    q,
    measured,
    *,
    parameters,
    weights=None,
    handling: Literal["drop", "regularize"] = "drop",
    rcond: float = 1e-8,
    regularization: float = 1e-3,
    max_iter: int = 100,
    tol: float = 1e-12,
) -> RobotCalibration:
    """Estimate geometric parameter offsets of a robot from measured tool points or poses.

    Damped Gauss–Newton (:func:`kinrel.measurement.calibrate`) on
    ``fk(model.with_parameters(Δp), q_k)`` with the exact parameter Jacobian
    (:func:`kinrel.geometry.parameter_jacobian`, ``frame="world"`` position rows for
    measured points; the tool-frame deviation rows for measured poses, as the generic
    residual ``(R_mᵀ(p − p_m), log(R_mᵀR))`` requires). Directions the data cannot
    identify are dropped (minimum norm) or regularised and reported by name. Base
    parameters (``base_x`` ...) absorb a measurement frame that is not exactly World.

    Parameters
    ----------
    model : RobotModel
        Nominal model.
    q : array_like, shape (K, n)
        Joint angles of the measured poses (rad, user convention).
    measured : array_like, shape (K, 3) or (K, 4, 4)
        Measured tool points (m) or poses in World.
    parameters : str or sequence of str
        Names and/or groups (see :func:`resolve_parameters`).
    weights : array_like, shape (d,) or (K, d), optional
        Residual weights (d = 3 or 6), e.g. ``[1, 1, 1, w, w, w]`` with w in m/rad.
    handling : {"drop", "regularize"}
    rcond, regularization, max_iter, tol
        As in :func:`kinrel.measurement.calibrate`.

    Returns
    -------
    RobotCalibration
    """
    if not isinstance(model, RobotModel):
        raise KinrelError(f"model: expected a RobotModel, got {type(model).__name__}")
    names = resolve_parameters(model, parameters)
    Q = _configurations(model, q, "q")
    K = Q.shape[0]
    meas = as_float_array(measured, "measured", ndim_min=2)
    if meas.shape == (K, 3):
        kind = "position"
    elif meas.shape == (K, 4, 4):
        kind = "pose"
    else:
        raise KinrelError(f"measured: expected shape ({K}, 3) points or ({K}, 4, 4) poses, got {meas.shape}")
    idx = [model.parameter_index[n] for n in names]
    cache: dict[bytes, RobotModel] = {}

    def perturbed(p: np.ndarray) -> RobotModel:
        key = np.asarray(p, dtype=np.float64).tobytes()
        if key not in cache:
            if len(cache) > 8:
                cache.clear()
            cache[key] = model.with_parameters(dict(zip(names, (float(v) for v in p))))
        return cache[key]

    # points: world-frame position rows; poses: the tool-frame rows of the generic pose residual
    rows, jframe = (slice(0, 3), "world") if kind == "position" else (slice(None), "tool")

    def fk_fn(p):
        T = forward_kinematics(perturbed(p), Q, limits="ignore")
        return T[:, :3, 3] if kind == "position" else T

    def jac_fn(p):
        return parameter_jacobian(perturbed(p), Q, frame=jframe)[:, rows, :][:, :, idx]

    p0 = np.zeros(len(names))
    res = calibrate(fk_fn, meas, p0, names=names, jacobian=jac_fn, weights=weights, handling=handling, rcond=rcond,
                    regularization=regularization, max_iter=max_iter, tol=tol)
    calibrated = model.with_parameters(dict(zip(names, (float(v) for v in res.offsets))))
    T0 = forward_kinematics(model, Q, limits="ignore")
    T1 = forward_kinematics(calibrated, Q, limits="ignore")
    pm = meas if kind == "position" else meas[:, :3, 3]
    e0 = np.linalg.norm(pm - T0[:, :3, 3], axis=1)
    e1 = np.linalg.norm(pm - T1[:, :3, 3], axis=1)
    o0 = o1 = None
    if kind == "pose":
        o0, o1 = (_rms(np.linalg.norm(_rotation_errors(T[:, :3, :3], meas[:, :3, :3]), axis=1)) for T in (T0, T1))
    return RobotCalibration(res, calibrated, model, names, kind, _rms(e0), _rms(e1), float(e0.max()),
                            float(e1.max()), o0, o1)
