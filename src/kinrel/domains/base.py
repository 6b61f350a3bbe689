"""The tolerance-domain interface and the helpers the concrete domains share.

Every domain acts on the 6-vector ``x = (dp, dw)`` of ``docs/DEVELOPING.md``: ``dp`` is the
position deviation in the nominal tool frame (m) and ``dw`` the rotation vector of the
deviation rotation ``R_dev = R_nom.T @ R`` (rad, tool frame). Batches are ``(..., 6)``;
``(..., 3)`` (position only) and ``(..., 2)`` (planar ``dx, dy``) are accepted and padded
with zeros.

Each domain offers

* ``contains(x) -> bool (...)`` — exact membership (the nonlinear orientation geometry is
  used as defined, e.g. the true tilt of the tool axis);
* ``margin(x) -> float (...)`` — a signed margin, > 0 inside, 0 on the boundary, < 0
  outside: metres for position domains, radians for orientation domains, and for
  products and intersections the minimum of the parts' margins (only its sign and the
  parts' values are meaningful then, since units mix);
* ``encode() -> (codes int64, params float64)`` for the Numba side
  (:mod:`kinrel.domains.encoding`, whose module notes give the encoding contract);
* ``to_dict()`` and :func:`kinrel.domains.dicts.from_dict` for study files (SI units).

The concrete domains live in :mod:`~kinrel.domains.position` (sphere, ellipsoid,
cylinder, box), :mod:`~kinrel.domains.orientation` (angle box, cone, geodesic ball) and
:mod:`~kinrel.domains.pose` (coupled, product, intersection, predicate).
"""
from __future__ import annotations

import abc
import dataclasses
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_positive
from kinrel.geometry.rotations import is_rotation, rotvec_to_matrix

__all__ = ["Domain", "Side", "as_deviation", "axis_vector", "perp_basis"]

Side = Literal["centered", "positive", "negative"]

_AXES = {"tool_x": (1.0, 0.0, 0.0), "tool_y": (0.0, 1.0, 0.0), "tool_z": (0.0, 0.0, 1.0)}


# ----------------------------------------------------------------------------- the interface
class Domain(abc.ABC):
    """Base class of tolerance domains; see the module notes for the common interface.

    Concrete domains are frozen dataclasses; their constructor arguments (dataclass
    fields) are their plain-data form, which :meth:`to_dict` writes under the key
    :attr:`type_name`.
    """

    kind: str = "pose"  # "position", "orientation" or "pose" (acts on both)
    #: The ``type`` of this domain in study files (see :func:`kinrel.domains.from_dict`).
    type_name: ClassVar[str] = ""
    #: Constructor arguments that :meth:`to_dict` leaves out (an alternative spelling of others).
    _dict_omit: ClassVar[tuple[str, ...]] = ()

    @abc.abstractmethod
    def margin(self, x: ArrayLike) -> np.ndarray:
        """Signed margin of deviation vectors ``x`` (..., 6): > 0 inside, 0 on the boundary."""

    def contains(self, x: ArrayLike) -> np.ndarray:
        """Membership of deviation vectors ``x`` (..., 6) -> bool (...); boundary included."""
        return self.margin(x) >= 0.0

    def primitives(self) -> list[Domain]:
        """The primitive domains whose margins are minimised (products are flattened)."""
        return [self]

    def _encode_one(self) -> tuple[int, list[float]]:
        """(primitive type code, parameters) of a primitive domain; composites flatten instead."""
        raise KinrelError(f"domain: {type(self).__name__} is not a primitive domain and has no encoding of its own")

    def encode(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat encoding for :func:`kinrel.domains.encoding.margin_encoded`.

        Returns
        -------
        codes : numpy.ndarray of int64, shape (1 + 2 n,)
            ``[n, type_0, offset_0, ...]``.
        params : numpy.ndarray of float64
            Concatenated primitive parameters (SI).
        """
        prims = self.primitives()
        codes = [len(prims)]
        params: list[float] = []
        for p in prims:
            t, pars = p._encode_one()
            codes += [t, len(params)]
            params += [float(v) for v in pars]
        return np.array(codes, dtype=np.int64), np.array(params, dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for study files (SI).

        ``{"type": type_name, argument: value, ...}`` with the constructor arguments in
        their declaration order; arrays become lists and nested domains dicts; arguments
        that are ``None`` or named in ``_dict_omit`` are left out.
        """
        out: dict[str, Any] = {"type": self.type_name}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]  # every concrete domain is a dataclass
            if not f.init or f.name in self._dict_omit:
                continue
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = _plain(value)
        return out


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Domain):
        return value.to_dict()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


# ----------------------------------------------------------------------------- helpers
def as_deviation(x: ArrayLike, name: str = "x") -> np.ndarray:
    """Deviation vectors as ``(..., 6)``; ``(..., 3)`` and ``(..., 2)`` are zero-padded.

    Parameters
    ----------
    x : array_like, shape (..., 6), (..., 3) or (..., 2)
        ``(dp, dw)``, ``dp`` alone, or the planar ``(dx, dy)``.
    name : str
        Field name for error messages.

    Returns
    -------
    numpy.ndarray, shape (..., 6)
    """
    a = as_float_array(x, name, ndim_min=1)
    k = a.shape[-1]
    if k == 6:
        return a
    if k not in (2, 3):
        raise KinrelError(f"{name}: expected trailing size 6, 3 or 2, got shape {a.shape}")
    out = np.zeros(a.shape[:-1] + (6,))
    out[..., :k] = a
    return out


def axis_vector(axis: str | ArrayLike, name: str = "axis") -> np.ndarray:
    """A unit 3-vector from ``"tool_x" | "tool_y" | "tool_z"`` or any non-zero 3-vector."""
    if isinstance(axis, str):
        return np.array(check_choice(axis, name, _AXES), dtype=np.float64)
    v = as_float_array(axis, name)
    if v.shape != (3,):
        raise KinrelError(f"{name}: expected 'tool_x', 'tool_y', 'tool_z' or a 3-vector, got shape {v.shape}")
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise KinrelError(f"{name}: expected a non-zero direction, got {v.tolist()}")
    return v / n


def perp_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) completing the unit vector ``a`` (3,) to a right-handed orthonormal frame (e1, e2, a)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = helper - a * (helper @ a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def _vec3(value: ArrayLike | None, name: str, default: float = 0.0) -> np.ndarray:
    if value is None:
        return np.full(3, float(default))
    v = as_float_array(value, name)
    if v.ndim == 0:
        return np.full(3, float(v))
    if v.shape != (3,):
        raise KinrelError(f"{name}: expected a 3-vector, got shape {v.shape}")
    return v.copy()


#: a rotation matrix typed with fewer digits is accepted up to this error of R^T R - I (and re-orthonormalised)
ROTATION_TOL = 1e-6


def _rotation(value: ArrayLike | None, name: str) -> np.ndarray:
    if value is None:
        return np.eye(3)
    R = as_float_array(value, name)
    if R.shape != (3, 3):
        raise KinrelError(f"{name}: expected a (3, 3) rotation matrix, got shape {R.shape}; in a study file the angles "
                          f"{name}_wpr_deg = [W, P, R], {name}_zyx_deg = [Z, Y, X] or a rotation vector {name}_vector_deg "
                          "work too")
    if bool(is_rotation(R, 1e-12)):
        return R.copy()
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > ROTATION_TOL or det <= 0:
        raise KinrelError(f"{name}: expected an orthonormal matrix with determinant +1 (to {ROTATION_TOL:g}), got "
                          f"max |R^T R - I| = {err:.2g} and det = {det:.6g}; give the angles instead "
                          f"({name}_wpr_deg = [W, P, R] or {name}_zyx_deg in a study file)")
    U, _, Vt = np.linalg.svd(R)  # the nearest rotation (polar factor)
    return U @ Vt


#: the angle forms of a rotation field: key suffix -> (what it holds, matrix builder)
ROTATION_FORMS = {"wpr": "W, P, R angles (Rz(R) Ry(P) Rx(W))", "zyx": "Z, Y, X Euler angles (Rz Ry Rx)",
                  "vector": "a rotation vector (axis times angle)"}


def rotation_from(form: str, value: ArrayLike, name: str) -> np.ndarray:
    """The rotation matrix of ``value`` (rad) in one of :data:`ROTATION_FORMS`: ``"wpr"``, ``"zyx"`` or ``"vector"``."""
    from kinrel.geometry.rotations import wpr_to_matrix, zyx_to_matrix

    check_choice(form, f"{name} form", ROTATION_FORMS)
    v = as_float_array(value, f"{name}_{form}")
    if v.shape != (3,):
        raise KinrelError(f"{name}_{form}: expected 3 values ({ROTATION_FORMS[form]}), got shape {v.shape}")
    return {"wpr": wpr_to_matrix, "zyx": zyx_to_matrix, "vector": rotvec_to_matrix}[form](v)


def _radius(value: Any, name: str, *, allow_inf: bool = False) -> float:
    if allow_inf and isinstance(value, (int, float, np.floating)) and np.isposinf(value):
        return float("inf")
    return check_positive(value, name)


def _frozen(arr: ArrayLike) -> np.ndarray:
    out = np.array(arr, dtype=np.float64)
    out.setflags(write=False)
    return out


def _set(obj: object, **kw: Any) -> None:
    for k, v in kw.items():
        object.__setattr__(obj, k, v)


def _side_limits(height: float, side: str, name: str) -> tuple[float, float]:
    half = {"centered": (-0.5, 0.5), "positive": (0.0, 1.0), "negative": (-1.0, 0.0)}
    lo_f, hi_f = check_choice(side, name, half)
    lo = lo_f * height if lo_f != 0.0 else 0.0
    hi = hi_f * height if hi_f != 0.0 else 0.0
    return lo, hi


def _angle_up_to_pi(value: Any, name: str) -> float:
    """An angle in (0, pi] rad (a tilt or rotation bound)."""
    t = check_positive(value, name)
    if t > np.pi:
        raise KinrelError(f"{name}: expected an angle in (0, pi] rad, got {t:g}")
    return t


class _Axial:
    """Mixin of the domains with an axis (:class:`~kinrel.domains.position.Cylinder`,
    :class:`~kinrel.domains.pose.Coupled`): axial limits and radial distance.

    The subclass's dataclass fields ``height``, ``axis``, ``side`` and ``center`` are
    validated by :meth:`_set_axis_geometry` (called from its ``__post_init__``), which
    also stores the axial limits ``_lo, _hi`` and the radial basis ``_e1, _e2``.
    """

    _lo: float
    _hi: float
    _e1: np.ndarray
    _e2: np.ndarray

    @property
    def limits(self) -> tuple[float, float]:
        """Axial limits ``(lo, hi)`` (m) along ``axis`` from ``center``."""
        return self._lo, self._hi

    def _set_axis_geometry(self) -> None:
        obj: Any = self
        h = _radius(obj.height, "height", allow_inf=True)
        a = axis_vector(obj.axis)
        lo, hi = _side_limits(h, obj.side, "side")
        e1, e2 = perp_basis(a)
        _set(self, height=h, axis=_frozen(a), center=_frozen(_vec3(obj.center, "center")))
        _set(self, _lo=lo, _hi=hi, _e1=_frozen(e1), _e2=_frozen(e2))

    def _axial_radial(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axial coordinate and radial distance (...,) of the position part of ``x`` (..., 6)."""
        obj: Any = self
        v = x[..., :3] - obj.center
        return v @ obj.axis, np.hypot(v @ self._e1, v @ self._e2)


def _tilt(dw: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Angle between axis ``a`` and ``R_dev a`` for rotation vectors ``dw`` (..., 3)."""
    Ra = rotvec_to_matrix(dw) @ a
    return np.arctan2(np.linalg.norm(np.cross(a, Ra), axis=-1), Ra @ a)
