"""One estimator interface: a reliability *problem* in, an immutable *result* out.

A :class:`Problem` joins the separate pieces (OpenTURNS-style): the uncertain inputs
(:class:`~kinrel.uncertainty.ErrorModel`, which carries the robot model), the configuration
``q`` and the event (a tolerance domain). Every estimator is a function
``estimator(problem, *, option=...) -> ReliabilityResult`` named in the static table
:data:`kinrel.reliability.registry.ESTIMATORS` (its options: :mod:`kinrel.reliability.options`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from kinrel._core.display import dataframe, estimate, field_item, quantity, summary
from kinrel._core.jsonio import jsonable
from kinrel._core.validation import KinrelError
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.uncertainty.propagation import PoseDistribution, propagate

__all__ = ["Problem", "ReliabilityResult"]


@summary("name", field_item(lambda p: p.errors.model.name, "robot"), "q", field_item(lambda p: type(p.domain).__name__, "domain"))
@dataclass(frozen=True, eq=False)
class Problem:
    """Reliability problem R = P(pose deviation at ``q`` in ``domain``).

    Attributes
    ----------
    errors : ErrorModel
    q : (n,) float
        Configuration, user joint convention (rad).
    domain : Domain
        Tolerance domain on the pose deviation ``(dp, dw)`` in the nominal tool frame.
    name : str
        Target name for reports.
    """

    errors: ErrorModel
    q: np.ndarray
    domain: Any
    name: str = "target"

    def __post_init__(self) -> None:
        q = self.errors.model.check_joints(self.q, name="q", limits="warn")
        if q.ndim != 1:
            raise KinrelError(f"q: expected one configuration of shape ({self.errors.model.n},), got {q.shape}")
        object.__setattr__(self, "q", q)

    @property
    def model(self) -> Any:
        """The robot model of the error model."""
        return self.errors.model

    @cached_property
    def first_order(self) -> PoseDistribution:
        """The first-order (linearised) Gaussian pose model at ``q``."""
        return propagate(self.errors, self.q, limits="ignore")

    @cached_property
    def nominal_pose(self) -> np.ndarray:
        """The nominal tool pose (4, 4) at ``q``."""
        return self.first_order.pose


@summary("method", estimate("R", "reliability", ci="ci", level="confidence"), field_item("samples", "n"),
         quantity(None, "elapsed_s", "ms", fmt=".3g"), "target", field_item(lambda r: len(r.warnings) or None, "warnings"))
@dataclass(frozen=True, eq=False)
class ReliabilityResult:
    """Outcome of one estimator on one problem.

    Attributes
    ----------
    method : str
    reliability : float
        Estimate of R.
    ci : (float, float) or None
        Confidence interval for R (level in ``confidence``); None for approximations.
    failure_probability : float
        1 - R, computed directly where that is more accurate (rare events).
    position_reliability, orientation_reliability : float or None
        R of the position part and of the orientation part of the domain alone.
    samples : int or None
        Model evaluations used (Monte Carlo); None for analytic methods.
    elapsed_s : float
        Wall time of the estimate's own work (s), without the one-time set-up.
    setup_s : float or None
        Wall time of the one-time set-up the estimate met (s): loading compiled code from
        Numba's cache (or compiling it), building quadrature rules, compiling the problem
        for the kernels (see :mod:`kinrel._core.timing`). Large for the first estimate of a
        process, near zero after; every estimator of the registry sets it (None only for a
        result made by hand).
    exact : bool
        True if the value is of the exact kinematics (Monte Carlo) or exact for the
        first-order model (analytic); False for labelled approximations (FORM, ...).
    model : str
        ``"exact kinematics"`` or ``"first-order Gaussian"``.
    history : tuple of (N, R, low, high)
        Convergence history.
    notes, warnings : tuple of str
    details : mapping
        Method-specific extras (approximations, beta, design point, importance, ...).
    """

    method: str
    reliability: float
    ci: tuple[float, float] | None = None
    failure_probability: float | None = None
    position_reliability: float | None = None
    orientation_reliability: float | None = None
    samples: int | None = None
    elapsed_s: float = 0.0
    setup_s: float | None = None
    confidence: float = 0.95
    exact: bool = True
    model: str = "exact kinematics"
    target: str = "target"
    history: tuple[tuple[int, float, float, float], ...] = ()
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.failure_probability is None:
            object.__setattr__(self, "failure_probability", 1.0 - float(self.reliability))
        object.__setattr__(self, "details", MappingProxyType(dict(self.details)))
        if not np.isfinite(self.reliability):
            raise KinrelError(f"{self.method}: the estimate is not a finite number ({self.reliability})")

    @property
    def half_width(self) -> float | None:
        return None if self.ci is None else 0.5 * (self.ci[1] - self.ci[0])

    def to_dataframe(self):
        """The convergence history, one row per checkpoint (needs pandas): ``samples``,
        ``reliability``, ``ci_low``, ``ci_high`` (empty for a result without history)."""
        h = np.asarray(self.history, dtype=float).reshape(-1, 4)
        return dataframe({"samples": h[:, 0].astype(np.int64), "reliability": h[:, 1], "ci_low": h[:, 2],
                          "ci_high": h[:, 3]}, "ReliabilityResult")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record (SI)."""
        fp = self.failure_probability
        assert fp is not None  # set by __post_init__
        out = {
            "target": self.target,
            "method": self.method,
            "reliability": float(self.reliability),
            "failure_probability": float(fp),
            "position_reliability": None if self.position_reliability is None else float(self.position_reliability),
            "orientation_reliability": None if self.orientation_reliability is None else float(self.orientation_reliability),
            "elapsed_s": float(self.elapsed_s),
            "setup_s": None if self.setup_s is None else float(self.setup_s),
            "model": self.model,
            "exact": self.exact,
        }
        if self.ci is not None:
            out["ci"] = [float(self.ci[0]), float(self.ci[1])]
            out["confidence"] = self.confidence
        if self.samples is not None:
            out["samples"] = int(self.samples)
        if self.notes:
            out["notes"] = list(self.notes)
        if self.warnings:
            out["warnings"] = list(self.warnings)
        out["details"] = jsonable(dict(self.details))
        return out
