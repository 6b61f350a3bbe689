"""Model vs measured: repeated measured poses against a first-order model covariance.

* :func:`compare_model` — samples (n, d) against a model covariance (d, d): variance
  differences, principal axes (divergence, angles, RMS semi-axis error), normality and the
  likelihood-ratio test, with a verdict (:class:`ModelComparison`).
* :func:`compare_to_model` — a robot's error model against measurements at one or more
  configurations (:class:`RobotModelComparison` of :class:`ConfigurationComparison`).

Frames
------
A laser tracker measures in its own frame. With a registered frame (``frame="world"``, or a
``registration`` transform measurement -> World, e.g. from
:func:`~kinrel.measurement.register_frame`) the deviations are rotated into the nominal tool
frame, where the first-order model covariance of :func:`kinrel.uncertainty.propagate`
lives, and :func:`compare_model` gives every figure. Without registration
(``"unregistered"``) only quantities that do not change when the measured covariance is
rotated are compared: the principal variances, their divergence, the RMS semi-axis error,
the trace, Mardia's tests and Shapiro–Wilk on the measured principal components, and a
rotation-invariant eigenvalue test whose p-value is calibrated by Monte Carlo under the
model (:class:`~kinrel.measurement.stattests.EigenvalueTest`).

Orientation samples are W,P,R angles (rad); their deviations are the rotation vectors
``log(R_j R̄ᵀ)`` about the chordal mean ``R̄``, rotated into the tool frame when registered.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from kinrel._core.display import dataframe, field_item, quantity, summary, vector_columns
from kinrel._core.units import LENGTH_UNITS
from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_positive, check_probability
from kinrel.measurement._common import _output_scales, _readonly, _tuple_of
from kinrel.measurement._robot import _is_study, _noise_matrix, _pose_samples, _targets
from kinrel.measurement.registration import _apply_registration, _blockdiag_rot, _orientation_deviations
from kinrel.measurement.stattests import (
    CovarianceTest,
    EigenvalueTest,
    NormalityTests,
    _blocks,
    _cov_lrt,
    _eigenvalue_test,
    _normality,
    _normality_reasons,
    _sample_cov,
)
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.uncertainty.propagation import propagate

__all__ = [
    "PrincipalComparison",
    "ModelComparison",
    "compare_model",
    "ConfigurationComparison",
    "RobotModelComparison",
    "compare_to_model",
]


@summary("block", "rms_error", "mean_divergence", quantity("major_axis_angle", "major_axis_angle", "deg", fmt=".3g"))
@dataclass(frozen=True)
class PrincipalComparison:
    """Model vs measured principal axes of one block (position or orientation).

    Attributes
    ----------
    block : str
        ``"position"`` or ``"orientation"`` (``"all"`` for other dimensions).
    eigvals_measured, eigvals_model : numpy.ndarray, shape (b,)
        Variances along the principal axes, descending.
    axes_measured, axes_model : numpy.ndarray, shape (b, b)
        Principal axes as columns, in the same order.
    divergence : numpy.ndarray, shape (b,)
        ``(λ_meas − λ_model) / λ_model`` per principal axis.
    axis_angles : numpy.ndarray, shape (b,)
        Angle between corresponding axes (rad, in [0, π/2]); ill-defined for (nearly)
        equal eigenvalues.
    rms_error : float
        ``sqrt(mean_i (sqrt(λ_meas,i) − sqrt(λ_model,i))²)``: RMS difference of the 1σ
        semi-axes, in the block's unit (the paper's "RMS model error").
    """

    block: str
    eigvals_measured: np.ndarray
    eigvals_model: np.ndarray
    axes_measured: np.ndarray
    axes_model: np.ndarray
    divergence: np.ndarray
    axis_angles: np.ndarray
    rms_error: float

    def __post_init__(self):
        for f in ("eigvals_measured", "eigvals_model", "axes_measured", "axes_model", "divergence", "axis_angles"):
            object.__setattr__(self, f, _readonly(as_float_array(getattr(self, f), f, ndim_min=1, finite=False)))
        object.__setattr__(self, "rms_error", float(self.rms_error))

    @property
    def major_axis_angle(self) -> float:
        """Angle between the major axes (rad)."""
        return float(self.axis_angles[0])

    @property
    def mean_divergence(self) -> float:
        """Mean of ``|divergence|`` (the paper's "mean divergence on the principal axes")."""
        return float(np.mean(np.abs(self.divergence)))


@summary("n", "verdict", "first_order_ok", "trace_rel_diff", field_item("covariance_test.p_value", "covariance_p"))
@dataclass(frozen=True)
class ModelComparison:
    """Measured samples vs a first-order model covariance (see :func:`compare_model`)."""

    n: int
    mean: np.ndarray
    sample_cov: np.ndarray
    model_cov: np.ndarray
    variance_rel_diff: np.ndarray
    trace_rel_diff: float
    principal: tuple[PrincipalComparison, ...]
    normality: NormalityTests
    covariance_test: CovarianceTest
    first_order_ok: bool
    verdict: str
    reasons: tuple[str, ...] = ()

    def __post_init__(self):
        for f in ("mean", "sample_cov", "model_cov", "variance_rel_diff"):
            object.__setattr__(self, f, _readonly(as_float_array(getattr(self, f), f, ndim_min=1, finite=False)))
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "trace_rel_diff", float(self.trace_rel_diff))
        object.__setattr__(self, "first_order_ok", bool(self.first_order_ok))
        object.__setattr__(self, "principal", tuple(self.principal))
        object.__setattr__(self, "reasons", tuple(self.reasons))

    @property
    def mean_variance_diff(self) -> float:
        """Mean of ``|variance_rel_diff|`` (the paper's "mean variance (%)", as a fraction)."""
        return float(np.mean(np.abs(self.variance_rel_diff)))


def _principal(S: np.ndarray, M: np.ndarray, block: str) -> PrincipalComparison:
    """Measured (S) vs model (M) principal axes of one block."""
    ls, vs = np.linalg.eigh(S)
    lm, vm = np.linalg.eigh(M)
    ls, vs = ls[::-1], vs[:, ::-1]
    lm, vm = lm[::-1], vm[:, ::-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        div = (ls - lm) / lm
    cosang = np.clip(np.abs(np.sum(vs * vm, axis=0)), 0.0, 1.0)
    ang = np.arccos(cosang)
    rms = float(np.sqrt(np.mean((np.sqrt(np.clip(ls, 0, None)) - np.sqrt(np.clip(lm, 0, None))) ** 2)))
    return PrincipalComparison(block, ls, lm, vs, vm, div, ang, rms)


def _trace_rel_diff(S: np.ndarray, M: np.ndarray) -> float:
    """``(tr S − tr M) / tr M``."""
    return float((np.trace(S) - np.trace(M)) / np.trace(M))


def _large_discrepancies(principal, rel_tol: float, angle_tol: float | None = None) -> list[str]:
    """Principal discrepancies of practical size: a divergence above ``rel_tol`` and, with
    ``angle_tol``, a major axis tilted by more than ``angle_tol`` where the model's major axis
    is well defined (its two largest eigenvalues differ by more than ``rel_tol``)."""
    big = []
    for pc in principal:
        worst = np.max(np.abs(pc.divergence))
        if worst > rel_tol:
            big.append(f"{pc.block} principal variances differ by up to {worst:.0%}")
        if angle_tol is not None:
            lam = pc.eigvals_model
            distinct = lam.size > 1 and (lam[0] - lam[1]) > rel_tol * lam[0]
            if distinct and pc.major_axis_angle > angle_tol:
                big.append(f"{pc.block} major axis tilted by {math.degrees(pc.major_axis_angle):.1f} deg")
    return big


def _verdict(reasons: list[str], consistent: str) -> tuple[bool, str]:
    """(first_order_ok, verdict): ``consistent`` without reasons, else the reasons."""
    if reasons:
        return False, "first-order model fails: " + "; ".join(reasons)
    return True, consistent


def compare_model(
    samples,
    model_cov,
    *,
    alpha: float = 0.05,
    rel_tol: float = 0.2,
    angle_tol: float = math.radians(10.0),
) -> ModelComparison:
    """Compare measured pose deviations with a first-order model covariance.

    Computes the relative variance difference per axis and of the trace, the principal
    axes of measured and model covariance (per block: position = first 3 components,
    orientation = last 3 when d = 6) with their divergence, angles and RMS semi-axis
    error (the paper's Table 11), normality tests (Shapiro–Wilk, skewness, kurtosis,
    Mardia) and the likelihood-ratio test of ``Σ = Σ_model``.

    The first-order model is flagged as failing (``first_order_ok = False``) when

    * the samples are not normal: a Mardia p-value < ``alpha`` or a Shapiro–Wilk p-value
      < ``alpha / d`` (Bonferroni), or
    * the covariance test rejects ``Σ = Σ_model`` at ``alpha`` *and* the discrepancy is of
      practical size: a principal divergence or relative variance difference above
      ``rel_tol`` in magnitude, or a major-axis angle above ``angle_tol`` (only counted
      when the two largest model eigenvalues differ by more than ``rel_tol``).

    Parameters
    ----------
    samples : array_like, shape (n, d)
        Measured deviations (or poses; only their spread is used), n > d.
    model_cov : array_like, shape (d, d)
        Model covariance, symmetric positive definite, same units as ``samples``.
    alpha : float
        Significance level of the tests.
    rel_tol : float
        Relative discrepancy considered practically large (default 20 %, the paper's
        breakdown boundary).
    angle_tol : float
        Major-axis angle considered practically large (rad).

    Returns
    -------
    ModelComparison
    """
    X = as_float_array(samples, "samples", tail=(None, None))
    if X.ndim != 2:
        raise KinrelError(f"samples: expected shape (n, d), got {X.shape}")
    n, d = X.shape
    if n <= d:
        raise KinrelError(f"samples: expected more samples than dimensions (n > {d}), got n = {n}")
    M = as_float_array(model_cov, "model_cov", tail=(None, None))
    if M.shape != (d, d):
        raise KinrelError(f"model_cov: expected shape ({d}, {d}) to match samples, got {M.shape}")
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-300):
        raise KinrelError("model_cov: expected a symmetric matrix")
    M = 0.5 * (M + M.T)
    if np.linalg.eigvalsh(M)[0] <= 0:
        raise KinrelError("model_cov: expected a positive definite matrix")
    alpha = check_probability(alpha, "alpha")
    rel_tol = check_positive(rel_tol, "rel_tol")
    angle_tol = check_positive(angle_tol, "angle_tol")
    mean, _, S = _sample_cov(X)
    var_rel = (np.diag(S) - np.diag(M)) / np.diag(M)
    tr_rel = _trace_rel_diff(S, M)
    principal = tuple(_principal(S[b, b], M[b, b], name) for name, b in _blocks(d))
    normal = _normality(X)
    ctest = _cov_lrt(S, M, n)
    reasons = _normality_reasons(normal, alpha, "not normal along axis {axes} (Shapiro-Wilk)")
    if ctest.p_value < alpha:
        big = _large_discrepancies(principal, rel_tol, angle_tol)
        if np.max(np.abs(var_rel)) > rel_tol and not big:
            big.append(f"axis variances differ by up to {np.max(np.abs(var_rel)):.0%}")
        if big:
            reasons.append(f"covariance differs from the model (LRT p = {ctest.p_value:.2g}): " + "; ".join(big))
    ok, verdict = _verdict(reasons, f"first-order model consistent with the measurements (trace {tr_rel:+.1%}, "
                                    f"mean |variance difference| {np.mean(np.abs(var_rel)):.1%}, "
                                    f"LRT p = {ctest.p_value:.2g})")
    return ModelComparison(n, mean, S, M, var_rel, tr_rel, principal, normal, ctest, ok, verdict, tuple(reasons))


@summary("name", "n", "frame", "verdict", "first_order_ok", "trace_rel_diff", "p_value")
@dataclass(frozen=True)
class ConfigurationComparison:
    """Measured scatter vs the first-order model at one configuration.

    Attributes
    ----------
    name : str
        Target name (or ``"q<k>"``).
    q : numpy.ndarray, shape (n,)
        Joint angles (rad).
    frame : {"world", "unregistered"}
    n, d : int
        Number of measurements and dimension (3: position, 6: position + orientation).
    sample_cov : numpy.ndarray, shape (d, d)
        Measured covariance (n − 1): in the nominal tool frame when registered, in the
        measurement frame otherwise.
    model_cov : numpy.ndarray, shape (d, d)
        Model covariance (plus measurement noise) in the nominal tool frame.
    trace_rel_diff : float
        ``(tr S − tr M) / tr M``.
    principal : tuple of PrincipalComparison
        Per block; ``axis_angles`` are nan without registration.
    normality : NormalityTests
        On the tool-frame axes (registered) or the measured principal components.
    first_order_ok : bool
    verdict : str
    reasons : tuple of str
    comparison : ModelComparison or None
        The full comparison (registered frames only).
    eigen_test : EigenvalueTest or None
        The rotation-invariant test (unregistered only).
    mean_deviation : numpy.ndarray, shape (3,), or None
        Mean measured position minus nominal, in the tool frame (m); registered only.
    """

    name: str
    q: np.ndarray
    frame: str
    n: int
    d: int
    sample_cov: np.ndarray
    model_cov: np.ndarray
    trace_rel_diff: float
    principal: tuple[PrincipalComparison, ...]
    normality: NormalityTests
    first_order_ok: bool
    verdict: str
    reasons: tuple[str, ...] = ()
    comparison: ModelComparison | None = None
    eigen_test: EigenvalueTest | None = None
    mean_deviation: np.ndarray | None = None

    def __post_init__(self):
        for f in ("q", "sample_cov", "model_cov", "mean_deviation"):
            object.__setattr__(self, f, _readonly(getattr(self, f)))
        object.__setattr__(self, "principal", tuple(self.principal))
        object.__setattr__(self, "reasons", tuple(self.reasons))
        check_choice(self.frame, "frame", ("world", "unregistered"))

    @property
    def registered(self) -> bool:
        return self.frame == "world"

    @property
    def mean_variance_diff(self) -> float | None:
        """Mean ``|S_ii − M_ii| / M_ii`` over the tool axes (None without registration)."""
        return None if self.comparison is None else self.comparison.mean_variance_diff

    @property
    def mean_divergence(self) -> float:
        """Mean ``|λ_meas − λ_model| / λ_model`` on the position principal axes."""
        return self.principal[0].mean_divergence

    @property
    def major_axis_angle(self) -> float | None:
        """Angle between the measured and model major position axes (rad; None unregistered)."""
        return self.principal[0].major_axis_angle if self.registered else None

    @property
    def rms_error(self) -> float:
        """RMS difference of the 1σ position semi-axes (m)."""
        return self.principal[0].rms_error

    @property
    def p_value(self) -> float:
        """p-value of the covariance test (LRT registered, eigenvalue test otherwise)."""
        return self.comparison.covariance_test.p_value if self.comparison is not None else self.eigen_test.p_value

    def to_dict(self, length_unit: str = "mm", angle_unit: str = "deg") -> dict:
        """JSON-ready dictionary; lengths in ``length_unit``, angles in ``angle_unit``."""
        ls, an = _output_scales(length_unit, angle_unit)
        blocks = []
        for pc in self.principal:
            s = ls if pc.block == "position" else an
            blocks.append({
                "block": pc.block,
                "sigma_measured": [float(math.sqrt(max(v, 0.0))) * s for v in pc.eigvals_measured],
                "sigma_model": [float(math.sqrt(max(v, 0.0))) * s for v in pc.eigvals_model],
                "divergence": [float(v) for v in pc.divergence],
                "mean_divergence": pc.mean_divergence,
                "axis_angles": [float(v) * an for v in pc.axis_angles] if self.registered else None,
                "rms_error": pc.rms_error * s,
            })
        out = {
            "target": self.name,
            "q": [float(v) * an for v in self.q],
            "frame": self.frame,
            "n": self.n,
            "trace_rel_diff": self.trace_rel_diff,
            "mean_variance_diff": self.mean_variance_diff,
            "variance_rel_diff": None if self.comparison is None else [float(v) for v in self.comparison.variance_rel_diff],
            "mean_divergence": self.mean_divergence,
            "major_axis_angle": None if self.major_axis_angle is None else self.major_axis_angle * an,
            "rms_error": self.rms_error * ls,
            "principal": blocks,
            "normality": {
                "mardia_skewness_p": self.normality.mardia_skewness_p,
                "mardia_kurtosis_p": self.normality.mardia_kurtosis_p,
                "shapiro_p": [float(v) for v in self.normality.shapiro_p],
                "skewness": [float(v) for v in self.normality.skewness],
                "excess_kurtosis": [float(v) for v in self.normality.excess_kurtosis],
            },
            "test": ({"kind": "lrt", "statistic": self.comparison.covariance_test.statistic,
                      "df": self.comparison.covariance_test.df, "p_value": self.comparison.covariance_test.p_value}
                     if self.comparison is not None else
                     {"kind": "eigenvalues (Monte Carlo)", "statistic": self.eigen_test.statistic,
                      "n_mc": self.eigen_test.n_mc, "p_value": self.eigen_test.p_value}),
            "mean_deviation": None if self.mean_deviation is None else [float(v) * ls for v in self.mean_deviation],
            "first_order_ok": self.first_order_ok,
            "verdict": self.verdict,
        }
        return out


@summary("robot", field_item(lambda c: len(c.configurations), "configurations"), "first_order_ok",
         field_item(lambda c: tuple(x.verdict for x in c.configurations), "verdicts"))
@dataclass(frozen=True)
class RobotModelComparison:
    """Model vs measured at one or more configurations (the paper's Table 11, per row)."""

    configurations: tuple[ConfigurationComparison, ...]
    robot: str = ""

    def __post_init__(self):
        object.__setattr__(self, "configurations",
                           _tuple_of(self.configurations, ConfigurationComparison, "configurations"))

    @property
    def first_order_ok(self) -> bool:
        """Whether the model holds at every configuration."""
        return all(c.first_order_ok for c in self.configurations)

    def __getitem__(self, i) -> ConfigurationComparison:
        if isinstance(i, str):
            for c in self.configurations:
                if c.name == i:
                    return c
            raise KinrelError(f"target: expected one of {', '.join(c.name for c in self.configurations)}; got {i!r}")
        return self.configurations[i]

    def __len__(self) -> int:
        return len(self.configurations)

    def to_dict(self, length_unit: str = "mm", angle_unit: str = "deg") -> dict:
        return {"units": {"length": length_unit, "angle": angle_unit}, "robot": self.robot,
                "first_order_ok": self.first_order_ok,
                "configurations": [c.to_dict(length_unit, angle_unit) for c in self.configurations]}

    def to_dataframe(self):
        """One row per configuration as a ``pandas.DataFrame`` (needs pandas): ``name``, ``n``,
        ``frame``, ``trace_rel_diff``, ``mean_variance_diff`` (NaN where not registered),
        ``mean_divergence``, ``major_axis_angle_deg``, ``rms_error_mm``, ``mardia_p`` (the smaller
        of the two Mardia p-values), ``p_value``, ``first_order_ok``, ``verdict``."""
        cs = self.configurations
        f = lambda v: np.nan if v is None else float(v)  # noqa: E731
        cols = {"name": [c.name for c in cs], "n": np.array([c.n for c in cs]), "frame": [c.frame for c in cs],
                "trace_rel_diff": np.array([c.trace_rel_diff for c in cs]),
                "mean_variance_diff": np.array([f(c.mean_variance_diff) for c in cs]),
                "mean_divergence": np.array([c.mean_divergence for c in cs]),
                **vector_columns(np.array([[f(c.major_axis_angle)] for c in cs]).reshape(-1, 1), ["major_axis_angle"], "deg"),
                **vector_columns(np.array([[c.rms_error] for c in cs]).reshape(-1, 1), ["rms_error"], "mm"),
                "mardia_p": np.array([min(c.normality.mardia_skewness_p, c.normality.mardia_kurtosis_p) for c in cs]),
                "p_value": np.array([c.p_value for c in cs]), "first_order_ok": [c.first_order_ok for c in cs],
                "verdict": [c.verdict for c in cs]}
        return dataframe(cols, "RobotModelComparison")

    def table(self, length_unit: str = "mm") -> str:
        """Plain text: one row per configuration (position block; Table 11 columns)."""
        ls = 1.0 / check_choice(length_unit, "length_unit", LENGTH_UNITS)
        w = max([8] + [len(c.name) + 1 for c in self.configurations])
        head = (f"{'target':<{w}} {'n':>4} {'frame':>12} {'trace':>8} {'var diff':>9} {'diverg.':>8} "
                f"{'axis ang':>9} {'RMS err':>9} {'Mardia p':>9} {'test p':>8}  verdict")
        unit = (f"{'':<{w}} {'':>4} {'':>12} {'(%)':>8} {'(%)':>9} {'(%)':>8} {'(deg)':>9} "
                f"{'(' + length_unit + ')':>9} {'':>9} {'':>8}")
        lines = [f"model vs measured{': ' + self.robot if self.robot else ''}", head, unit]
        for c in self.configurations:
            mp = min(c.normality.mardia_skewness_p, c.normality.mardia_kurtosis_p)
            vd = "-" if c.mean_variance_diff is None else f"{100 * c.mean_variance_diff:.1f}"
            ang = "-" if c.major_axis_angle is None else f"{math.degrees(c.major_axis_angle):.1f}"
            lines.append(
                f"{c.name:<{w}} {c.n:>4} {c.frame:>12} {100 * c.trace_rel_diff:>+8.1f} {vd:>9} "
                f"{100 * c.mean_divergence:>8.1f} {ang:>9} {c.rms_error * ls:>9.4f} {mp:>9.3g} {c.p_value:>8.3g}  "
                f"{'ok' if c.first_order_ok else 'FAILS'}"
            )
        for c in self.configurations:
            if not c.first_order_ok:
                lines.append(f"{c.name}: {c.verdict}")
        if any(not c.registered for c in self.configurations):
            lines.append("unregistered frame: only rotation-invariant figures (principal variances, trace, RMS "
                         "error); the test compares eigenvalues (Monte Carlo p-value).")
        return "\n".join(lines)




def _isotropic_blocks(N: np.ndarray, d: int) -> bool:
    """Whether the noise N (d, d) is a multiple of the identity per block (blocks uncorrelated)."""
    for _, b in _blocks(d):
        blk = N[b, b]
        if not np.allclose(blk, np.eye(3) * blk[0, 0], rtol=1e-9, atol=1e-300):
            return False
    return d == 3 or np.allclose(N[:3, 3:], 0.0, atol=1e-300)


def _nonsingular(M: np.ndarray, name: str, axis: str) -> np.ndarray:
    """The model covariance M of target ``name``, else an error asking for the measurement noise."""
    if np.linalg.eigvalsh(0.5 * (M + M.T))[0] <= 0:
        raise KinrelError(f"target {name}: the model covariance is singular (some {axis} gets no variance); "
                          "give the measurement noise (noise_cov / --noise-mm)")
    return M


def _compare_one(name, q, X, dist, N, frame, d, alpha, rel_tol, angle_tol, n_mc, rng) -> ConfigurationComparison:
    """Samples X (n, d) at configuration q against the propagated pose distribution ``dist`` plus noise N."""
    T = dist.pose
    Rn = T[:3, :3]
    M = np.array(dist.cov[:d, :d])
    n = X.shape[0]
    dev = np.empty((n, d))
    if frame == "world":
        B = _blockdiag_rot(Rn, d)
        dev[:, :3] = (X[:, :3] - T[:3, 3]) @ Rn          # R_nomᵀ (p − p_nom)
        if d == 6:
            dev[:, 3:] = _orientation_deviations(X[:, 3:]) @ Rn
        M = _nonsingular(M + B.T @ N @ B, name, "tool axis")
        cmp = compare_model(dev, M, alpha=alpha, rel_tol=rel_tol, angle_tol=angle_tol)
        return ConfigurationComparison(
            name, q, "world", n, d, cmp.sample_cov, cmp.model_cov, cmp.trace_rel_diff, cmp.principal, cmp.normality,
            cmp.first_order_ok, cmp.verdict, cmp.reasons, comparison=cmp, mean_deviation=cmp.mean[:3],
        )
    # unregistered: only rotation-invariant quantities
    if not _isotropic_blocks(N, d):
        raise KinrelError("noise_cov: without registration the measurement noise must be isotropic "
                          "(a multiple of the identity per block)")
    dev[:, :3] = X[:, :3]
    if d == 6:
        dev[:, 3:] = _orientation_deviations(X[:, 3:])
    M = _nonsingular(M + N, name, "axis")
    _, Z, S = _sample_cov(dev)
    blocks = _blocks(d)
    # axis angles need the frame: not reported
    principal = [dataclasses.replace(_principal(S[b, b], M[b, b], bname), axis_angles=np.full(3, np.nan))
                 for bname, b in blocks]
    scores = np.empty_like(Z)
    for pc, (_, b) in zip(principal, blocks):
        scores[:, b] = Z[:, b] @ pc.axes_measured
    etest = _eigenvalue_test(S, M, [pc.eigvals_model for pc in principal], n, blocks, n_mc, rng)
    p = etest.p_value
    normal = _normality(scores)
    reasons = _normality_reasons(normal, alpha, "a principal component is not normal (Shapiro-Wilk)")
    if p < alpha:
        big = _large_discrepancies(principal, rel_tol)
        if big:
            reasons.append(f"principal variances differ from the model (eigenvalue test p = {p:.2g}): " + "; ".join(big))
    tr_rel = _trace_rel_diff(S, M)
    ok, verdict = _verdict(reasons, f"first-order model consistent with the measured scatter (unregistered frame: "
                                    f"shape and size only; trace {tr_rel:+.1%}, mean |divergence| "
                                    f"{principal[0].mean_divergence:.1%}, p = {p:.2g})")
    return ConfigurationComparison(name, q, "unregistered", n, d, S, M, tr_rel, tuple(principal), normal, ok, verdict,
                                   tuple(reasons), eigen_test=etest)


_COMPARE_FRAMES = ("world", "unregistered")


def compare_to_model(
    study_or_errors,
    q,
    measured_positions,
    orientations=None,
    *,
    frame: Literal["world", "unregistered"] | None = None,
    registration=None,
    noise_cov=None,
    names: Sequence[str] | None = None,
    alpha: float = 0.05,
    rel_tol: float = 0.2,
    angle_tol: float = math.radians(10.0),
    n_mc: int = 2000,
    seed: int | None = 0,
) -> RobotModelComparison:
    """Compare measured repeated poses of a robot with its first-order error model.

    For each configuration the model covariance comes from
    :func:`kinrel.uncertainty.propagate` (nominal tool frame), plus the measurement noise.
    With a registered frame the measured deviations ``R_nomᵀ(p − p_nom)`` (and the rotation
    vectors of the orientations about their mean, rotated likewise) are compared by
    :func:`kinrel.measurement.compare_model`: relative variance difference, divergence and
    angles of the principal axes, RMS semi-axis error, normality and the LRT. Without
    registration only rotation-invariant figures are compared (see the module docstring).

    Parameters
    ----------
    study_or_errors : Study or ErrorModel
        The error model (a study's ``errors``); a study also resolves target names in ``q``.
    q : array_like, shape (n,) or (K, n), or str, or sequence of str
        Configurations (rad, user convention) or target names of the study.
    measured_positions : array_like, shape (m, 3), or sequence of K such arrays
        Repeated measured tool points (m) per configuration, in the measurement frame.
    orientations : array_like, shape (m, 3), or sequence of K such arrays, optional
        Measured W,P,R angles (rad) per repeat; the comparison is then 6-dimensional.
    frame : {"world", "unregistered"}, optional
        Default: ``"world"`` when ``registration`` is given, else ``"unregistered"``.
    registration : array_like, shape (4, 4), optional
        Transform measurement frame -> World (see :func:`register_frame`); implies
        ``frame="world"``.
    noise_cov : array_like, shape (d, d), optional
        Measurement-noise covariance in the measurement frame (m², rad²), added to the
        model. Must be isotropic per block without registration.
    names : sequence of str, optional
        Names of the configurations (default: target names or ``q1, q2, ...``).
    alpha, rel_tol, angle_tol : float
        As in :func:`kinrel.measurement.compare_model`.
    n_mc : int
        Monte Carlo draws of the unregistered eigenvalue test.
    seed : int or None
        Seed of those draws.

    Returns
    -------
    RobotModelComparison
    """
    if _is_study(study_or_errors):
        errors, study = study_or_errors.errors, study_or_errors
    elif isinstance(study_or_errors, ErrorModel):
        errors, study = study_or_errors, None
    else:
        raise KinrelError(f"study_or_errors: expected a Study or an ErrorModel, got {type(study_or_errors).__name__}")
    model = errors.model
    if frame is None:
        frame = "world" if registration is not None else "unregistered"
    frame = check_choice(frame, "frame", _COMPARE_FRAMES)
    if registration is not None and frame != "world":
        raise KinrelError("frame: a registration maps the measurements to World; use frame='world' with it")
    alpha = check_probability(alpha, "alpha")
    n_mc = int(n_mc)
    if n_mc < 99:
        raise KinrelError(f"n_mc: expected at least 99 Monte Carlo draws, got {n_mc}")
    Q, labels, single = _targets(study, model, q)
    K = Q.shape[0]
    if names is not None:
        labels = [str(x) for x in names]
        if len(labels) != K:
            raise KinrelError(f"names: expected {K} names, got {len(labels)}")
    X = _pose_samples(measured_positions, orientations, K, single)
    d = X[0].shape[1]
    if registration is not None:
        X = [_apply_registration(registration, x) for x in X]
    N = _noise_matrix(noise_cov, d, 1)[0]
    rng = np.random.default_rng(seed)
    out = []
    for k in range(K):
        dist = propagate(errors, Q[k])
        out.append(_compare_one(labels[k], Q[k], X[k], dist, N, frame, d, alpha, rel_tol, angle_tol, n_mc, rng))
    return RobotModelComparison(tuple(out), model.name)
