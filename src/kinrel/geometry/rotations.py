"""Orientation representations and conversions on SO(3), vectorised over leading axes.

All functions take batches: a rotation matrix is ``(..., 3, 3)``, a triple of angles,
a rotation vector ``(..., 3)`` and a unit quaternion ``(..., 4)`` stored scalar-first
``(w, x, y, z)``. Angles are radians. Batch dimensions are kept, never squeezed.

Conventions
-----------
* **FANUC W, P, R** — fixed-axis X-Y-Z angles: ``R = Rz(r) @ Ry(p) @ Rx(w)``.
* **ZYX Euler (yaw, pitch, roll)** — intrinsic Z-Y'-X'': ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
  It is the same matrix as W, P, R with the angle order reversed, which is why both exist:
  users of the FANUC teach pendant read (W, P, R); most robotics texts write (yaw, pitch, roll).
* **Rotation vector** — axis times angle, angle in [0, pi].
* **Quaternion** — unit, scalar first, with w >= 0 (the hemisphere is fixed so that the
  map matrix -> quaternion is a function).

Gimbal lock
-----------
W, P, R (and ZYX) are singular at ``p = +-pi/2``: only ``r - w`` (p = +pi/2) or ``r + w``
(p = -pi/2) is determined. :func:`matrix_to_wpr` then returns ``w = 0`` and puts the whole
rotation about the vertical into ``r``; the matrix is reproduced exactly. The zero pose of
the FANUC faceplate is such a case (p = -90 deg). Deviation rotations (near identity) never
are, which is why tolerance boxes are taken on the angles of ``R_nominal.T @ R``.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.validation import KinrelError, as_float_array

__all__ = [
    "rotx",
    "roty",
    "rotz",
    "skew",
    "wpr_to_matrix",
    "matrix_to_wpr",
    "zyx_to_matrix",
    "matrix_to_zyx",
    "quat_to_matrix",
    "matrix_to_quat",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "is_rotation",
    "make_transform",
    "invert_transform",
    "wpr_rate_matrix",
]

# |sin p| within this of 1 is treated as gimbal lock in matrix_to_wpr.
_GIMBAL_EPS = 1e-12


def _elementary(angle: ArrayLike, axis: int) -> np.ndarray:
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def rotx(angle: ArrayLike) -> np.ndarray:
    """Rotation about x by ``angle`` (rad); shape ``angle.shape + (3, 3)``."""
    return _elementary(angle, 0)


def roty(angle: ArrayLike) -> np.ndarray:
    """Rotation about y by ``angle`` (rad)."""
    return _elementary(angle, 1)


def rotz(angle: ArrayLike) -> np.ndarray:
    """Rotation about z by ``angle`` (rad)."""
    return _elementary(angle, 2)


def skew(v: ArrayLike) -> np.ndarray:
    """Cross-product matrix ``[v]x`` of ``v`` with shape (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def wpr_to_matrix(wpr: ArrayLike) -> np.ndarray:
    """FANUC (W, P, R) -> rotation matrix ``Rz(r) Ry(p) Rx(w)``; (..., 3) -> (..., 3, 3)."""
    a = as_float_array(wpr, "wpr", tail=(3,))
    return rotz(a[..., 2]) @ roty(a[..., 1]) @ rotx(a[..., 0])


def matrix_to_wpr(R: ArrayLike) -> np.ndarray:
    """Rotation matrix -> FANUC (W, P, R) with ``p`` in [-pi/2, pi/2], ``w, r`` in (-pi, pi].

    At gimbal lock (``|p| = pi/2``) ``w`` is set to 0 (see module notes).
    """
    R = as_float_array(R, "rotation", tail=(3, 3))
    sp = np.clip(-R[..., 2, 0], -1.0, 1.0)
    p = np.arcsin(sp)
    # cos p from the other entries of the column/row keeps accuracy near +-pi/2
    cp = np.hypot(R[..., 0, 0], R[..., 1, 0])
    p = np.arctan2(sp, cp)
    locked = cp < _GIMBAL_EPS
    w = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    r = np.where(locked, np.arctan2(-R[..., 0, 1], R[..., 1, 1]), np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    # at lock with p = -pi/2: R = Rz(r)Ry(-pi/2)Rx(0) -> R[0,1] = -sin r, R[1,1] = cos r
    return np.stack([w, p, r], axis=-1)


def zyx_to_matrix(ypr: ArrayLike) -> np.ndarray:
    """ZYX Euler (yaw, pitch, roll) -> ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    a = as_float_array(ypr, "zyx", tail=(3,))
    return wpr_to_matrix(a[..., ::-1])


def matrix_to_zyx(R: ArrayLike) -> np.ndarray:
    """Rotation matrix -> ZYX Euler (yaw, pitch, roll); the reverse order of :func:`matrix_to_wpr`."""
    return matrix_to_wpr(R)[..., ::-1].copy()


def quat_to_matrix(q: ArrayLike) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> rotation matrix. The quaternion is normalised first."""
    q = as_float_array(q, "quaternion", tail=(4,))
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-300):
        from kinrel._core.validation import KinrelError

        raise KinrelError("quaternion: expected a non-zero quaternion, got norm 0")
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(R: ArrayLike) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z), w >= 0 (Shepperd's stable branch choice)."""
    R = as_float_array(R, "rotation", tail=(3, 3))
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s01, s02, s12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    cand = np.stack(
        [
            np.stack([1 + tr, d21, d02, d10], -1),
            np.stack([d21, 1 + m00 - m11 - m22, s01, s02], -1),
            np.stack([d02, s01, 1 - m00 + m11 - m22, s12], -1),
            np.stack([d10, s02, s12, 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )  # (..., 4 candidates, 4)
    pick = np.argmax(np.stack([tr, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(cand, pick[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def rotvec_to_matrix(v: ArrayLike) -> np.ndarray:
    """Rotation vector (axis * angle) -> rotation matrix (Rodrigues, series near 0)."""
    v = as_float_array(v, "rotvec", tail=(3,))
    th = np.linalg.norm(v, axis=-1)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1 - th**2 / 6 + th**4 / 120, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24 + th**4 / 720, (1 - np.cos(ths)) / ths**2)
    K = skew(v)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def matrix_to_rotvec(R: ArrayLike) -> np.ndarray:
    """Rotation matrix -> rotation vector with angle in [0, pi]; exact near 0 and near pi."""
    q = matrix_to_quat(R)  # w >= 0 so the angle is in [0, pi]
    s = np.linalg.norm(q[..., 1:], axis=-1)
    ang = 2 * np.arctan2(s, q[..., 0])
    small = s < 1e-12
    scale = np.where(small, 2.0 / np.where(q[..., 0] == 0, 1.0, q[..., 0]), ang / np.where(small, 1.0, s))
    return q[..., 1:] * scale[..., None]


def is_rotation(R: ArrayLike, tol: float = 1e-9) -> np.ndarray:
    """Whether each (3, 3) block is orthonormal with determinant +1 to ``tol``."""
    R = np.asarray(R, dtype=np.float64)
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    return (err <= tol) & (np.abs(np.linalg.det(R) - 1) <= tol)


def make_transform(R: ArrayLike | None = None, p: ArrayLike | None = None) -> np.ndarray:
    """Homogeneous transform(s) (..., 4, 4) from rotation (..., 3, 3) and translation (..., 3)."""
    R = np.eye(3) if R is None else as_float_array(R, "R", tail=(3, 3), finite=False)
    p = np.zeros(3) if p is None else as_float_array(p, "p", tail=(3,), finite=False)
    try:
        shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    except ValueError:
        raise KinrelError(f"R, p: batch shapes {R.shape[:-2]} and {p.shape[:-1]} do not broadcast") from None
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def invert_transform(T: ArrayLike) -> np.ndarray:
    """Inverse of rigid transform(s) (..., 4, 4) without a general matrix inverse."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_transform(Rt, -(Rt @ T[..., :3, 3:])[..., 0])


def wpr_rate_matrix(wpr: ArrayLike) -> np.ndarray:
    """E(w, p, r) with ``omega_world = E @ d(w, p, r)`` for ``R = Rz(r) Ry(p) Rx(w)``; (..., 3, 3).

    Columns: ``Rz(r) Ry(p) e_x``, ``Rz(r) e_y``, ``e_z``. det E = cos p: it is singular at
    the gimbal lock ``p = +-pi/2``, which is why absolute W,P,R differences misbehave there.
    """
    a = as_float_array(wpr, "wpr", tail=(3,))
    p, r = a[..., 1], a[..., 2]
    cp, sp, cr, sr = np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    E = np.zeros(a.shape[:-1] + (3, 3))
    E[..., 0, 0], E[..., 1, 0], E[..., 2, 0] = cr * cp, sr * cp, -sp
    E[..., 0, 1], E[..., 1, 1] = -sr, cr
    E[..., 2, 2] = 1.0
    return E
