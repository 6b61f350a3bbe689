"""First-order forms of a tolerance domain: quadratic blocks and interval rows on ``x = (dp, dw)``.

:func:`linearize` turns every domain of :mod:`kinrel.domains` except
:class:`~kinrel.domains.Predicate` into quadratic blocks ``|Ah (P x - c)|^2 <= 1``
(:class:`Quad`) and interval rows ``lo <= g . x <= hi`` (:class:`Row`). Position geometry
is exact; orientation geometry is first order (see :func:`linearize`). These are the sets
whose Gaussian probability :func:`kinrel.reliability.analytic.probability` computes, and the
first-order control of the ``cv`` Monte Carlo estimator.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

import kinrel.domains as dom
from kinrel._core.validation import KinrelError
from kinrel.geometry.rotations import matrix_to_wpr

__all__ = ["Quad", "Row", "linearize"]

Forms = tuple[list["Quad"], list["Row"]]


@dataclass(frozen=True, eq=False)
class Quad:
    """Quadratic block ``|Ah (P x - c)|^2 <= 1`` on the deviation ``x`` (6,).

    ``group`` says which part of ``x`` it involves: ``"p"`` position, ``"o"`` orientation,
    ``"m"`` both (a coupled domain).
    """

    P: np.ndarray  # (k, 6) coordinates
    c: np.ndarray  # (k,) centre
    Ah: np.ndarray  # (k, k): constraint |Ah (P x - c)|^2 <= 1
    group: str  # "p", "o" or "m"

    @cached_property
    def H(self) -> np.ndarray:
        """``Ah P`` (k, 6): the block is ``|H x - Ac|^2 <= 1``."""
        return self.Ah @ self.P

    @cached_property
    def Ac(self) -> np.ndarray:
        """``Ah c`` (k,)."""
        return self.Ah @ self.c


@dataclass(frozen=True, eq=False)
class Row:
    """Interval row ``lo <= g . x <= hi`` (``group`` as for :class:`Quad`)."""

    g: np.ndarray  # (6,)
    lo: float
    hi: float
    group: str


def _group(P: np.ndarray) -> str:
    pos = np.any(P[..., :3] != 0)
    ori = np.any(P[..., 3:] != 0)
    return "m" if (pos and ori) else ("o" if ori else "p")


def _emb(rows3: np.ndarray, part: str) -> np.ndarray:
    out = np.zeros(rows3.shape[:-1] + (6,))
    if part == "p":
        out[..., :3] = rows3
    else:
        out[..., 3:] = rows3
    return out


def _rows_from(G: np.ndarray, lo, hi) -> list[Row]:
    out = []
    for g, a, b in zip(G, lo, hi):
        if np.isinf(a) and np.isinf(b):
            continue
        out.append(Row(g.copy(), float(a), float(b), _group(g)))
    return out


def _body_rate_matrix(wpr: np.ndarray) -> np.ndarray:
    """E with ``dw_body = E @ d(w, p, r)`` for ``R = Rz(r) Ry(p) Rx(w)`` (det E = cos p)."""
    w, p = wpr[0], wpr[1]
    cw, sw, cp, sp = np.cos(w), np.sin(w), np.cos(p), np.sin(p)
    return np.array([[1.0, 0.0, -sp], [0.0, cw, sw * cp], [0.0, -sw, cw * cp]])


def _lin_sphere(d: dom.Sphere) -> Forms:
    return [Quad(_emb(np.eye(3), "p"), d.center.copy(), np.eye(3) / d.radius, "p")], []


def _lin_ellipsoid(d: dom.Ellipsoid) -> Forms:
    R = d.axes_rotation
    return [Quad(_emb(R.T, "p"), R.T @ d.center, np.diag(1 / d.semi_axes), "p")], []


def _lin_cylinder(d: dom.Cylinder) -> Forms:
    E = np.stack(dom.perp_basis(d.axis))
    q = Quad(_emb(E, "p"), E @ d.center, np.eye(2) / d.radius, "p")
    off = d.axis @ d.center
    lo, hi = d.limits
    return [q], _rows_from(_emb(d.axis[None, :], "p"), [lo + off], [hi + off])


def _lin_box(d: dom.Box) -> Forms:
    R = d.rotation
    off = R.T @ d.center
    return [], _rows_from(_emb(R.T, "p"), d.lower + off, d.upper + off)


def _lin_anglebox(d: dom.AngleBox) -> Forms:
    if d.mode == "deviation":
        M = np.eye(3)  # first order: W, P, R of R_dev = (dw_x, dw_y, dw_z)
    else:
        wpr = matrix_to_wpr(d.nominal_rotation)
        E = _body_rate_matrix(wpr)
        if abs(np.cos(wpr[1])) < 1e-9:
            raise KinrelError(
                "domain: absolute W,P,R angles are singular at the gimbal lock of the nominal "
                f"orientation (P = {np.degrees(wpr[1]):.6g} deg); use mode='deviation'"
            )
        M = np.linalg.inv(E)  # d(w, p, r) = E^-1 dw to first order
    if d.convention == "zyx":
        M = M[::-1]
    return [], _rows_from(_emb(M, "o"), -d.delta, d.delta)


def _lin_cone(d: dom.Cone) -> Forms:
    e1, e2 = dom.perp_basis(d.axis)
    return [Quad(_emb(np.stack([e1, e2]), "o"), np.zeros(2), np.eye(2) / d.max_tilt, "o")], []


def _lin_geodesic(d: dom.GeodesicBall) -> Forms:
    return [Quad(_emb(np.eye(3), "o"), np.zeros(3), np.eye(3) / d.max_angle, "o")], []


def _lin_coupled(d: dom.Coupled) -> Forms:
    E = np.stack(dom.perp_basis(d.axis))
    P = np.zeros((4, 6))
    P[:2, :3] = E
    P[2:, 3:] = E
    c = np.concatenate([E @ d.center, np.zeros(2)])
    Ah = np.diag([1 / d.radius_max] * 2 + [1 / d.tilt_max] * 2)
    off = d.axis @ d.center
    lo, hi = d.limits
    return [Quad(P, c, Ah, "m")], _rows_from(_emb(d.axis[None, :], "p"), [lo + off], [hi + off])


def _lin_product(d: dom.Product) -> Forms:
    q1, r1 = linearize(d.position)
    q2, r2 = linearize(d.orientation)
    return q1 + q2, r1 + r2


def _lin_intersection(d: dom.Intersection) -> Forms:
    qs, rs = [], []
    for part in d.domains:
        q, r = linearize(part)
        qs += q
        rs += r
    return qs, rs


def _lin_predicate(d: dom.Predicate) -> Forms:
    raise KinrelError(
        "domain: a Predicate has no analytic probability; use the Monte Carlo estimator (kinrel.reliability.montecarlo)"
    )


_LINEARIZERS: dict[type, Callable[..., Forms]] = {
    dom.Sphere: _lin_sphere,
    dom.Ellipsoid: _lin_ellipsoid,
    dom.Cylinder: _lin_cylinder,
    dom.Box: _lin_box,
    dom.AngleBox: _lin_anglebox,
    dom.Cone: _lin_cone,
    dom.GeodesicBall: _lin_geodesic,
    dom.Coupled: _lin_coupled,
    dom.Product: _lin_product,
    dom.Intersection: _lin_intersection,
    dom.Predicate: _lin_predicate,
}


def linearize(domain: dom.Domain) -> Forms:
    """First-order constraint blocks of ``domain`` on the deviation vector x (6,).

    Parameters
    ----------
    domain : kinrel.domains.Domain
        Any domain except :class:`~kinrel.domains.Predicate`.

    Returns
    -------
    quads : list of Quad
        Quadratic blocks ``|Ah (P x - c)|^2 <= 1``.
    rows : list of Row
        Interval rows ``lo <= g . x <= hi``.

    Raises
    ------
    KinrelError
        For a domain without an analytic form (a Predicate, an unknown type, absolute
        W,P,R angles at the gimbal lock).

    Notes
    -----
    Position domains are exact (linear in ``dp``). Orientation domains use the first-order
    identities of the deviation rotation: the W,P,R (or ZYX) angles of ``R_dev`` equal
    ``dw`` (reordered for ZYX); the tilt of the tool axis is ``|P_perp dw|`` (a disc); the
    rotation angle is ``|dw|``; absolute angle differences are ``E(R_nom)^-1 dw`` with the
    body-frame rate matrix ``E`` (singular at the gimbal lock, ``det E = cos P``, so the
    variance of W and R grows without bound near it: the artefact of paper section 5.1).
    """
    if not isinstance(domain, dom.Domain):
        raise KinrelError(f"domain: expected a kinrel.domains.Domain, got {type(domain).__name__}")
    forms = _FORMS.get(domain)
    if forms is None:
        fn = _LINEARIZERS.get(type(domain))
        if fn is None:
            raise KinrelError(f"domain: no analytic form for {type(domain).__name__}; use Monte Carlo")
        forms = fn(domain)
        for form in forms[0] + forms[1]:
            for a in vars(form).values():
                if isinstance(a, np.ndarray):
                    a.setflags(write=False)
        _FORMS[domain] = forms
    return list(forms[0]), list(forms[1])


# A domain is immutable (a frozen dataclass of read-only arrays), so its forms are computed once
# per domain object (read-only, new lists each call); a one-pose probability otherwise spends
# a tenth of its time here.
_FORMS: "weakref.WeakKeyDictionary[dom.Domain, Forms]" = weakref.WeakKeyDictionary()
