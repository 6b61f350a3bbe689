"""Frames: the best-fit rotation of point sets (Kabsch), the registration of a measurement
frame to World, and measured orientations as rotation vectors about their mean.

A laser tracker measures in its own frame. :func:`register_frame` fits the rigid transform
measurement frame -> World from corresponding points; the private helpers apply such a
transform to measured samples and turn measured W,P,R angles into deviations, as the
comparison and the error-model fit need them (see :mod:`kinrel.measurement.comparison`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinrel._core.display import field_item, quantity, summary
from kinrel._core.validation import KinrelError, as_float_array
from kinrel.geometry.rotations import make_transform, matrix_to_rotvec, matrix_to_wpr, wpr_to_matrix
from kinrel.measurement._common import _readonly

__all__ = ["kabsch", "Registration", "register_frame"]


def kabsch(reference, points) -> np.ndarray:
    """Best-fit rotations taking a centred reference constellation onto centred point sets.

    Minimises ``sum_i |R (r_i - r_mean) - (x_i - x_mean)|^2`` (Kabsch / SVD), with a
    proper rotation (det = +1) enforced.

    Parameters
    ----------
    reference : array_like, shape (r, 3)
        Reference constellation (r >= 3 non-collinear points).
    points : array_like, shape (..., r, 3)
        Point sets in the same order.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        Rotations ``R`` with ``points - mean ≈ (reference - mean) @ R.T``.
    """
    A = as_float_array(reference, "reference", tail=(None, 3))
    X = as_float_array(points, "points", tail=(None, 3))
    if X.shape[-2] != A.shape[-2]:
        raise KinrelError(f"points: expected {A.shape[-2]} points per set like the reference, got {X.shape[-2]}")
    A = A - A.mean(axis=-2, keepdims=True)
    X = X - X.mean(axis=-2, keepdims=True)
    H = np.swapaxes(A, -1, -2) @ X  # (..., 3, 3) = sum a_i x_i^T
    U, _, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, -1, -2)
    d = np.sign(np.linalg.det(V @ np.swapaxes(U, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    D = np.zeros(d.shape + (3, 3))
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    return V @ D @ np.swapaxes(U, -1, -2)


def _mean_rotation(R: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations (n, 3, 3)."""
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


def _orientation_deviations(abc: np.ndarray) -> np.ndarray:
    """World-side rotation vectors log(R_j R̄ᵀ) of W,P,R angles (n, 3) about their mean."""
    R = wpr_to_matrix(abc)
    Rbar = _mean_rotation(R)
    return matrix_to_rotvec(R @ Rbar.T)


def _apply_registration(registration, x: np.ndarray) -> np.ndarray:
    """Positions (and W,P,R) in the measurement frame -> World."""
    T = as_float_array(registration, "registration", tail=(4, 4))
    if T.shape != (4, 4):
        raise KinrelError(f"registration: expected a (4, 4) transform measurement -> World, got {T.shape}")
    R, t = T[:3, :3], T[:3, 3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise KinrelError("registration: expected a rigid transform (orthonormal rotation, det +1)")
    out = x.copy()
    out[:, :3] = x[:, :3] @ R.T + t
    if x.shape[1] == 6:
        out[:, 3:] = matrix_to_wpr(R @ wpr_to_matrix(x[:, 3:]))
    return out


def _blockdiag_rot(R: np.ndarray, d: int) -> np.ndarray:
    """``R`` on the position block (and on the orientation block when d = 6) of a (d, d) matrix."""
    B = np.zeros((d, d))
    B[:3, :3] = R
    if d == 6:
        B[3:, 3:] = R
    return B


@summary(quantity("rms", "rms", "mm", fmt=".4g"), field_item(lambda r: r.residuals.shape[0], "points"))
@dataclass(frozen=True)
class Registration:
    """Rigid transform from a measurement frame to World, fitted to corresponding points.

    Attributes
    ----------
    transform : numpy.ndarray, shape (4, 4)
        ``p_world = R p_meas + t``.
    residuals : numpy.ndarray, shape (K, 3)
        ``nominal − registered measured`` per point (m).
    rms : float
        RMS of the residual distances (m).
    """

    transform: np.ndarray
    residuals: np.ndarray
    rms: float

    def __post_init__(self):
        object.__setattr__(self, "transform", _readonly(self.transform))
        object.__setattr__(self, "residuals", _readonly(self.residuals))
        object.__setattr__(self, "rms", float(self.rms))


def register_frame(measured_points, nominal_points) -> Registration:
    """Best-fit rigid transform taking measured points onto nominal World points (Kabsch).

    Typically the barycentres of three or more measured poses and the nominal tool points
    ``fk(model, q_k)``. The registration absorbs the mean (systematic) errors of the arm at
    these poses, but not the shape of the scatter: covariances registered this way are
    rotated by the (small) registration error only.

    Parameters
    ----------
    measured_points : array_like, shape (K, 3)
        Points in the measurement frame (m), K >= 3, not collinear.
    nominal_points : array_like, shape (K, 3)
        The same points in World (m).

    Returns
    -------
    Registration
    """
    A = as_float_array(measured_points, "measured_points", tail=(None, 3))
    B = as_float_array(nominal_points, "nominal_points", tail=(None, 3))
    if A.ndim != 2 or A.shape != B.shape:
        raise KinrelError(f"nominal_points: expected shape {A.shape} like measured_points, got {B.shape}")
    if A.shape[0] < 3:
        raise KinrelError(f"measured_points: expected at least 3 points to register a frame, got {A.shape[0]}")
    sv = np.linalg.svd(A - A.mean(axis=0), compute_uv=False)
    if sv[1] <= 1e-9 * max(sv[0], 1e-300) or sv[1] < 1e-9:
        raise KinrelError("measured_points: the points are collinear; a frame cannot be registered from them")
    R = kabsch(A, B)
    t = B.mean(axis=0) - R @ A.mean(axis=0)
    res = B - (A @ R.T + t)
    return Registration(make_transform(R, t), res, float(np.sqrt(np.mean(np.sum(res ** 2, axis=1)))))
