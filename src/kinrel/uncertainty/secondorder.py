"""Second-order propagation: the exact parameter Hessian of the pose deviation and its moments.

The pose deviation ``x = (dp, dw)`` (see docs/DEVELOPING.md) is a function of the parameter
errors ``e`` through the elementary chain ``T(e) = ... E_a(v_a + e_a) ... E_b(v_b + e_b) ...``.
Each elementary is ``exp(v X)`` with ``X`` a constant twist, so with ``Pre_a`` the chain up to
and including ``E_a``, ``dT/de_a = Pre_a X_a Pre_a^-1 T``. In the nominal tool frame
``D(e) = T_nom^-1 T(e) = [dR, dp; 0, 1]`` that derivative is the twist matrix
``Xi_a = [w_a^, v_a; 0, 0]`` whose vector ``(v_a, w_a)`` is the tool-frame Jacobian column,
and the second derivatives are ordered products of those twists: ``d2D/de_a de_b = Xi_a Xi_b``
for ``a`` before ``b`` in the chain (``Xi_a^2`` on the diagonal). Exactly, at ``e = 0``::

    d2 dp / de_a de_b = w_a x v_b                  (a before b; a = b included)
    d2 dw / de_a de_b = 1/2 w_a x w_b              (a before b; 0 on the diagonal)

(the rotation part from ``log(I + A) = A - A^2/2 + ...``: the Hessian of ``dw`` is the skew
part of ``Xi_a Xi_b``'s rotation block). No finite differences: the Hessian is closed form
in the first-order columns and the chain order (:func:`deviation_hessian_checked`).

With ``e = mu + z``, ``z ~ N(0, Sigma)``, each component of the quadratic model is
``y_k = c_k + a_k^T z + 1/2 z^T H_k z`` with ``a_k = J_k + H_k mu`` and
``c_k = J_k mu + 1/2 mu^T H_k mu``; its moments are the standard results for quadratic forms
in Gaussians (:func:`quadratic_moments`)::

    E y_k          = c_k + 1/2 tr(H_k Sigma)
    cov(y_i, y_j)  = a_i^T Sigma a_j + 1/2 tr(H_i Sigma H_j Sigma)
    kappa3(y_k)    = tr((H_k Sigma)^3) + 3 a_k^T Sigma H_k Sigma a_k
    kappa4(y_k)    = 3 tr((H_k Sigma)^4) + 12 a_k^T Sigma (H_k Sigma)^2 a_k

(skewness ``kappa3 / kappa2^1.5``, excess kurtosis ``kappa4 / kappa2^2``). These are exact for
the quadratic model under Gaussian inputs, not for the exact kinematics (whose cubic and
higher terms they leave out).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel.geometry.kinematics import fk_checked, jacobians_checked
from kinrel.geometry.model import RobotModel
from kinrel.uncertainty.errormodel import ErrorModel

__all__ = ["SecondOrder", "chain_positions", "deviation_hessian_checked", "parameter_hessian", "quadratic_moments",
           "propagate_second_order", "propagate_second_order_checked"]


def chain_positions(model: RobotModel) -> np.ndarray:
    """Position (P,) of each parameter's elementary in the model's full chain (the order of the Hessian's products)."""
    ch = model._chain_full
    pos = np.full(len(model.parameter_names), -1, dtype=np.int64)
    for e, p in enumerate(ch.params):
        if p >= 0:
            pos[p] = e
    return pos


def _hessian_from_columns(J: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Hessian (..., 6, k, k) of (dp, dw) from the tool-frame columns J (..., 6, k) and chain positions (k,)."""
    v = np.swapaxes(J[..., :3, :], -1, -2)  # (..., k, 3)
    w = np.swapaxes(J[..., 3:, :], -1, -2)
    Cp = np.cross(w[..., :, None, :], v[..., None, :, :])  # (..., k, k, 3): w_a x v_b
    Cw = 0.5 * np.cross(w[..., :, None, :], w[..., None, :, :])
    before = (pos[:, None] <= pos[None, :])[..., None]  # a before (or at) b
    Hp = np.where(before, Cp, np.swapaxes(Cp, -2, -3))
    Hw = np.where(before, Cw, np.swapaxes(Cw, -2, -3))
    H = np.concatenate([Hp, Hw], axis=-1)  # (..., k, k, 6)
    return np.moveaxis(H, -1, -3)


def deviation_hessian_checked(model: RobotModel, qm: np.ndarray, indices: ArrayLike | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Tool-frame parameter Jacobian and Hessian of the deviation at *mechanical* angles ``qm`` (..., n).

    Parameters
    ----------
    model : RobotModel
    qm : (..., n) float64
        Mechanical joint angles (rad); nothing is validated.
    indices : (k,) int, optional
        Parameters (positions in ``model.parameter_names``); default all.

    Returns
    -------
    J : (..., 6, k)
        First derivatives of ``(dp, dw)``.
    H : (..., 6, k, k)
        Second derivatives (symmetric in the last two axes), exact.
    """
    idx = np.arange(len(model.parameter_names)) if indices is None else np.asarray(indices, dtype=np.int64)
    J = jacobians_checked(model, qm, tool_frame=True)[1][..., idx]
    return J, _hessian_from_columns(J, chain_positions(model)[idx])


def parameter_hessian(model: RobotModel, q: ArrayLike, *, limits: Literal["raise", "warn", "ignore"] = "ignore") -> np.ndarray:
    """Hessian (..., 6, P, P) of the pose deviation ``(dp, dw)`` with respect to every geometric parameter.

    ``q`` (..., n) in the user joint convention (rad); columns follow ``model.parameter_names``.
    """
    qm = model.to_mechanical(model.check_joints(q, limits=limits))
    return deviation_hessian_checked(model, qm)[1]


def quadratic_moments(J: np.ndarray, H: np.ndarray, mu: np.ndarray, S: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean (..., m), covariance (..., m, m), third and fourth cumulants (..., m) of the quadratic model.

    ``y = J e + 1/2 e^T H e`` per component, ``e ~ N(mu, S)``; ``J`` (..., m, k), ``H`` (..., m, k, k).
    """
    a = J + np.einsum("...ij,j->...i", H, mu)
    c = J @ mu + 0.5 * np.einsum("i,...ij,j->...", mu, H, mu)
    M = H @ S  # (..., m, k, k): H_k Sigma
    mean = c + 0.5 * np.trace(M, axis1=-2, axis2=-1)
    Sa = a @ S  # (..., m, k): (Sigma a_k)^T
    cov = Sa @ np.swapaxes(a, -1, -2) + 0.5 * np.einsum("...iab,...jba->...ij", M, M)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    M2 = M @ M
    k3 = np.einsum("...iab,...iba->...i", M2, M) + 3.0 * np.einsum("...ia,...iab,...ib->...i", Sa, H, Sa)
    HSa = np.einsum("...iab,...ib->...ia", H, Sa)  # H_k Sigma a_k
    k4 = 3.0 * np.einsum("...iab,...iba->...i", M2, M2) + 12.0 * np.einsum("...ia,ab,...ib->...i", HSa, S, HSa)
    return mean, cov, k3, k4


@dataclass(frozen=True, eq=False)
class SecondOrder:
    """The second-order (quadratic) model of the pose deviation at one or more configurations.

    Attributes
    ----------
    pose : (..., 4, 4)       nominal tool pose (world)
    jacobian : (..., 6, k)   first derivatives with respect to the error-model parameters
    hessian : (..., 6, k, k) second derivatives (exact, closed form)
    first_mean, first_cov : (..., 6), (..., 6, 6)  the first-order moments ``J mu``, ``J Sigma J^T``
    mean, cov : (..., 6), (..., 6, 6)  second-order moments (Gaussian inputs, quadratic model)
    cumulant3, cumulant4 : (..., 6)    third and fourth cumulants of each component
    names : tuple of str     the parameters
    """

    pose: np.ndarray
    jacobian: np.ndarray
    hessian: np.ndarray
    first_mean: np.ndarray
    first_cov: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    cumulant3: np.ndarray
    cumulant4: np.ndarray
    names: tuple[str, ...]

    @property
    def mean_shift(self) -> np.ndarray:
        """Second-order minus first-order mean (..., 6): ``1/2 tr(H Sigma) + 1/2 mu^T H mu``."""
        return self.mean - self.first_mean

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diagonal(self.cov, axis1=-2, axis2=-1), 0, None))

    @property
    def skewness(self) -> np.ndarray:
        """``kappa3 / kappa2^1.5`` per component (..., 6); 0 where the component has no variance."""
        v = np.diagonal(self.cov, axis1=-2, axis2=-1)
        return np.divide(self.cumulant3, v**1.5, out=np.zeros_like(v), where=v > 0)

    @property
    def excess_kurtosis(self) -> np.ndarray:
        """``kappa4 / kappa2^2`` per component (..., 6); 0 where the component has no variance."""
        v = np.diagonal(self.cov, axis1=-2, axis2=-1)
        return np.divide(self.cumulant4, v**2, out=np.zeros_like(v), where=v > 0)


def propagate_second_order(error_model: ErrorModel, q: ArrayLike, *,
                           limits: Literal["raise", "warn", "ignore"] = "raise") -> SecondOrder:
    """Second-order pose moments at configurations ``q`` (..., n) (user convention, rad).

    The moments use the laws' means and covariance and Gaussian higher moments (exact for
    all-normal error models; an approximation for other laws).
    """
    model = error_model.model
    q = model.check_joints(q, limits=limits)
    return propagate_second_order_checked(error_model, model.to_mechanical(q))


def propagate_second_order_checked(error_model: ErrorModel, qm: np.ndarray) -> SecondOrder:
    """:func:`propagate_second_order` at already-checked *mechanical* angles ``qm`` (..., n)."""
    model = error_model.model
    J, H = deviation_hessian_checked(model, qm, error_model.indices)
    mu, S = error_model.mean, error_model.covariance
    m1 = J @ mu
    c1 = J @ S @ np.swapaxes(J, -1, -2)
    c1 = 0.5 * (c1 + np.swapaxes(c1, -1, -2))
    mean, cov, k3, k4 = quadratic_moments(J, H, mu, S)
    return SecondOrder(fk_checked(model, qm), J, H, m1, c1, mean, cov, k3, k4, error_model.names)
