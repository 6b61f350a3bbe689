"""First-order propagation of parameter errors to the tool pose.

The pose deviation is the 6-vector ``x = (dp, dw)`` in the nominal tool frame (see
docs/DEVELOPING.md). To first order ``x = J_p (e - 0)`` with ``J_p`` the closed-form
parameter Jacobian restricted to the error model's parameters, so

    mean  mu_X    = J_p mu_e
    cov   Sigma_X = J_p Sigma_e J_p^T.

Checked entry point
-------------------
:func:`propagate` validates its joint angles once (the ``limits`` policy) and converts
them to mechanical angles; :func:`propagate_checked` does the work at already-checked
mechanical angles (a float64 array (..., n)), for callers that validated at their edge.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.display import field_item, quantity, summary
from kinrel.geometry.kinematics import poses_jacobians_checked
from kinrel.geometry.rotations import matrix_to_wpr, wpr_rate_matrix
from kinrel.uncertainty.errormodel import ErrorModel

__all__ = ["PoseDistribution", "propagate", "propagate_checked", "absolute_wpr_covariance"]


@summary(quantity("position_sigma", "position_sigma", "mm", fmt=".4g"),
         quantity("orientation_sigma", "orientation_sigma", "deg", fmt=".4g"), field_item(lambda d: len(d.names), "parameters"))
@dataclass(frozen=True, eq=False)
class PoseDistribution:
    """First-order Gaussian model of the tool-pose deviation at one or more configurations.

    Attributes
    ----------
    pose : (..., 4, 4)  nominal tool pose (world)
    mean : (..., 6)     mean deviation (dp [m], dw [rad]) in the tool frame
    cov : (..., 6, 6)   covariance of the deviation
    jacobian : (..., 6, k)  sensitivity to the error-model parameters (tool frame)
    names : tuple of str    the parameters (columns of ``jacobian``)
    param_cov : (k, k)      their covariance
    """

    pose: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    jacobian: np.ndarray
    names: tuple[str, ...]
    param_cov: np.ndarray

    @property
    def position_cov(self) -> np.ndarray:
        return self.cov[..., :3, :3]

    @property
    def orientation_cov(self) -> np.ndarray:
        return self.cov[..., 3:, 3:]

    @property
    def position_sigma(self) -> np.ndarray:
        """Per-axis standard deviations of the position deviation (..., 3), m."""
        return np.sqrt(np.clip(np.diagonal(self.position_cov, axis1=-2, axis2=-1), 0, None))

    @property
    def orientation_sigma(self) -> np.ndarray:
        """Per-axis standard deviations of the rotation-vector deviation (..., 3), rad."""
        return np.sqrt(np.clip(np.diagonal(self.orientation_cov, axis1=-2, axis2=-1), 0, None))

    def importance(self) -> dict[str, Any]:
        """Each parameter's share of the position and of the orientation variance.

        ``share_i = sum_rows J[:, i] * (J Sigma_e)[:, i] / trace``: the shares add up to 1
        (with correlations a share can be negative: that parameter's correlation cancels
        variance). Returns ``{"names", "position" (..., k), "orientation" (..., k)}``.
        """
        JS = self.jacobian @ self.param_cov
        contrib = self.jacobian * JS  # (..., 6, k)
        out: dict[str, Any] = {"names": self.names}
        for key, sl in (("position", slice(0, 3)), ("orientation", slice(3, 6))):
            c = contrib[..., sl, :].sum(axis=-2)
            tot = c.sum(axis=-1, keepdims=True)
            out[key] = np.divide(c, tot, out=np.zeros_like(c), where=tot > 0)
        return out


def propagate(error_model: ErrorModel, q: ArrayLike, *, limits: Literal["raise", "warn", "ignore"] = "raise") -> PoseDistribution:
    """First-order pose distribution at configurations ``q`` (..., n) (user convention, rad).

    Works for any error law through its mean and covariance; a Gaussian pose results only
    when every law is normal (estimators check that).
    """
    model = error_model.model
    q = model.check_joints(q, limits=limits)
    return propagate_checked(error_model, model.to_mechanical(q))


def propagate_checked(error_model: ErrorModel, qm: np.ndarray) -> PoseDistribution:
    """:func:`propagate` at already-checked *mechanical* joint angles ``qm`` (..., n) (float64); nothing is validated."""
    model = error_model.model
    T, _, Jfull = poses_jacobians_checked(model, qm, tool_frame=True)
    J = Jfull[..., error_model.indices]
    S = error_model.covariance
    mean = J @ error_model.mean
    cov = J @ S @ np.swapaxes(J, -1, -2)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    return PoseDistribution(T, mean, cov, J, error_model.names, S)


def absolute_wpr_covariance(dist: PoseDistribution) -> np.ndarray:
    """Covariance (..., 3, 3) of absolute W,P,R differences WPR(R) - WPR(R_nom), to first order.

    ``d(wpr) = E(wpr)^-1 R_nom dw``; E is singular at P = +-90 deg (gimbal lock), where these
    variances blow up — the artefact of the paper's §5.1. Kept for comparison only.
    """
    R = dist.pose[..., :3, :3]
    E = wpr_rate_matrix(matrix_to_wpr(R))
    G = np.linalg.solve(E, R)  # (..., 3, 3)
    return G @ dist.orientation_cov @ np.swapaxes(G, -1, -2)
