"""Stochastic error model: named geometric/joint error parameters, their laws and correlations.

Every geometric error parameter of a :class:`~kinrel.geometry.RobotModel` (``a_i, d_i,
alpha_i, theta_i, beta_i`` per joint; ``base_*`` and ``tool_*``) can carry a mean (a
systematic offset, default 0) and a random deviation with one of these laws:

* :class:`Normal` (default), :class:`Uniform` (``mean +- half_width``),
  :class:`TruncatedNormal` (a normal cut to ``[lower, upper]`` around the mean) and
  :class:`Mixture` (two-component normal mixture, the paper's §9.5 suggestion for skewed
  errors).

Correlations are given between any parameters. For normal marginals they are the Pearson
correlations of the parameters; for other laws they are the correlations of the Gaussian
copula (the sampler draws correlated standard normals and maps each through its marginal's
quantile function), which is how they are sampled exactly by the Monte Carlo engine.
Analytic (first-order Gaussian) estimators apply to the all-normal case and refuse others
(:meth:`ErrorModel.require_gaussian`).

Parameters with zero deviation and zero mean cost nothing: they are not part of the model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.display import field_item, summary
from kinrel._core.validation import KinrelError, check_choice, check_nonnegative, check_positive, check_probability
from kinrel.geometry.kinematics import parameter_jacobian
from kinrel.geometry.model import RobotModel

__all__ = [
    "Normal",
    "Uniform",
    "TruncatedNormal",
    "Mixture",
    "ErrorModel",
    "GROUPS",
    "parameter_group",
    "is_angle",
    "sigma_from_repeatability",
    "ISO9283_RP_FACTOR",
]

# ISO 9283 RP_l = mean(l) + 3 S_l for an isotropic 3-D Gaussian of per-axis sigma:
# E[l] = 2 sqrt(2/pi) sigma, sd(l) = sqrt(3 - 8/pi) sigma  ->  RP = 3.6161 sigma (REFERENCE.md).
ISO9283_RP_FACTOR = 2 * math.sqrt(2 / math.pi) + 3 * math.sqrt(3 - 8 / math.pi)


@dataclass(frozen=True)
class Normal:
    """Normal deviation N(0, sigma^2) around the parameter's mean."""

    sigma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", check_nonnegative(self.sigma, "sigma"))

    @property
    def std(self) -> float:
        return self.sigma

    @property
    def offset(self) -> float:
        """Expected value of the deviation (0: the law is centred)."""
        return 0.0

    def ppf(self, u: ArrayLike) -> np.ndarray:
        from scipy.special import ndtri

        return self.sigma * ndtri(u)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "normal", "sigma": self.sigma}


@dataclass(frozen=True)
class Uniform:
    """Uniform deviation on [-half_width, +half_width] (a tolerance band); sd = w / sqrt(3)."""

    half_width: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "half_width", check_nonnegative(self.half_width, "half_width"))

    @property
    def std(self) -> float:
        return self.half_width / math.sqrt(3)

    @property
    def offset(self) -> float:
        return 0.0

    def ppf(self, u: ArrayLike) -> np.ndarray:
        return self.half_width * (2 * np.asarray(u) - 1)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "uniform", "half_width": self.half_width}


@dataclass(frozen=True)
class TruncatedNormal:
    """Normal N(0, sigma^2) truncated to [lower, upper] (deviation units, lower < 0 < upper allowed anywhere)."""

    sigma: float
    lower: float
    upper: float

    def __post_init__(self) -> None:
        check_positive(self.sigma, "sigma")
        if not (float(self.lower) < float(self.upper)):
            raise KinrelError(f"truncated normal: expected lower < upper, got [{self.lower}, {self.upper}]")

    @property
    def _dist(self) -> Any:
        from scipy import stats  # lazy: scipy.stats costs ~0.7 s to import

        return stats.truncnorm(self.lower / self.sigma, self.upper / self.sigma, scale=self.sigma)

    @property
    def std(self) -> float:
        return float(self._dist.std())

    @property
    def offset(self) -> float:
        return float(self._dist.mean())

    def ppf(self, u: ArrayLike) -> np.ndarray:
        return self._dist.ppf(u)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "truncnormal", "sigma": self.sigma, "lower": self.lower, "upper": self.upper}


@dataclass(frozen=True)
class Mixture:
    """Two-component normal mixture ``w N(m1, s1^2) + (1 - w) N(m2, s2^2)``."""

    weight: float
    means: tuple[float, float]
    sigmas: tuple[float, float]

    def __post_init__(self) -> None:
        check_probability(self.weight, "mixture weight")
        if len(self.means) != 2 or len(self.sigmas) != 2:
            raise KinrelError("mixture: expected two means and two sigmas")
        object.__setattr__(self, "means", tuple(float(m) for m in self.means))
        object.__setattr__(self, "sigmas", tuple(check_positive(s, "mixture sigma") for s in self.sigmas))

    @property
    def offset(self) -> float:
        return self.weight * self.means[0] + (1 - self.weight) * self.means[1]

    @property
    def std(self) -> float:
        w, (m1, m2), (s1, s2) = self.weight, self.means, self.sigmas
        second = w * (s1**2 + m1**2) + (1 - w) * (s2**2 + m2**2)
        return math.sqrt(max(second - self.offset**2, 0.0))

    def cdf(self, x: ArrayLike) -> np.ndarray:
        w, (m1, m2), (s1, s2) = self.weight, self.means, self.sigmas
        from scipy.special import ndtr

        return w * ndtr((np.asarray(x) - m1) / s1) + (1 - w) * ndtr((np.asarray(x) - m2) / s2)

    def ppf(self, u: ArrayLike) -> np.ndarray:
        """Quantile by bracketed Newton/bisection on the mixture CDF (vectorised)."""
        u = np.asarray(u, dtype=float)
        lo = np.full(u.shape, min(self.means) - 40 * max(self.sigmas))
        hi = np.full(u.shape, max(self.means) + 40 * max(self.sigmas))
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            c = self.cdf(mid)
            lo = np.where(c < u, mid, lo)
            hi = np.where(c < u, hi, mid)
        return 0.5 * (lo + hi)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "mixture", "weight": self.weight, "means": list(self.means), "sigmas": list(self.sigmas)}


Distribution = Normal | Uniform | TruncatedNormal | Mixture

# Sources of error, the way a user thinks of them.
GROUPS: Mapping[str, str] = MappingProxyType(
    {
        "manufacturing": "link lengths and offsets: a_i, d_i (x_i, y_i, z_i of general frames, <joint>.x/.y/.z of URDF)",
        "misalignment": "axis misalignment: alpha_i, beta_i (rx_i, ry_i, rz_i; <joint>.roll/.pitch/.yaw of URDF)",
        "encoder": "joint control/encoder error: theta_i (<joint>.theta, or .d of a prismatic joint)",
        "tool": "tool offsets: tool_x ... tool_rz",
        "base": "base placement: base_x ... base_rz",
    }
)


# parameters named after a joint (URDF): <joint>.<suffix> -> (group, is an angle)
_NAMED_JOINT_PARAMETERS = {
    "x": ("manufacturing", False), "y": ("manufacturing", False), "z": ("manufacturing", False),
    "roll": ("misalignment", True), "pitch": ("misalignment", True), "yaw": ("misalignment", True),
    "theta": ("encoder", True), "d": ("encoder", False),
}


def parameter_group(name: str) -> str:
    """The source group of a parameter name."""
    if "." in name:
        return _named_joint_parameter(name)[0]
    if name.startswith("tool_"):
        return "tool"
    if name.startswith("base_"):
        return "base"
    kind = name.rpartition("_")[0]
    if kind in ("a", "d", "x", "y", "z"):
        return "manufacturing"
    if kind in ("alpha", "beta", "rx", "ry", "rz"):
        return "misalignment"
    if kind == "theta":
        return "encoder"
    raise KinrelError(f"parameter: cannot classify {name!r}")


def _named_joint_parameter(name: str) -> tuple[str, bool]:
    suffix = name.rpartition(".")[2]
    if suffix not in _NAMED_JOINT_PARAMETERS:
        raise KinrelError(f"parameter: cannot classify {name!r}; a joint's parameters end in "
                          f"{', '.join('.' + k for k in _NAMED_JOINT_PARAMETERS)}")
    return _NAMED_JOINT_PARAMETERS[suffix]


def is_angle(name: str) -> bool:
    """Whether a parameter is an angle (rad) rather than a length (m)."""
    if "." in name:
        return _named_joint_parameter(name)[1]
    kind = name.rpartition("_")[0] if not name.startswith(("tool_", "base_")) else name.split("_", 1)[1]
    return kind in ("alpha", "beta", "theta", "rx", "ry", "rz")


@summary(field_item("model.name", "robot"), field_item("size", "parameters"), field_item("is_gaussian", "gaussian"),
         field_item(lambda e: tuple(sorted(e.per_move)) or None, "per_move"))
@dataclass(frozen=True, eq=False)
class ErrorModel:
    """Random geometric and joint errors of one robot model.

    Build it with :meth:`from_spec`; the constructor takes already-resolved pieces.

    Attributes
    ----------
    model : RobotModel
    names : tuple of str
        The parameters that carry a mean or a deviation, in the model's parameter order.
    means : (k,) float
        Systematic offsets (SI).
    laws : tuple of Distribution
        Deviation law of each parameter.
    correlation : (k, k) float
        Correlation matrix (Pearson for normal laws; Gaussian copula otherwise).
    """

    model: RobotModel
    names: tuple[str, ...]
    means: np.ndarray
    laws: tuple[Distribution, ...]
    correlation: np.ndarray
    per_move: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        k = len(self.names)
        idx = self.model.parameter_index
        for n in self.names:
            if n not in idx:
                raise KinrelError(
                    f"error model: unknown parameter {n!r} for robot {self.model.name}; "
                    f"valid names: {', '.join(self.model.parameter_names)}"
                )
        if len(set(self.names)) != k:
            raise KinrelError("error model: a parameter is listed twice")
        order = sorted(range(k), key=lambda i: idx[self.names[i]])
        if order != list(range(k)):
            raise KinrelError("error model: names must follow the model's parameter order (use from_spec)")
        means = np.asarray(self.means, dtype=float)
        if means.shape != (k,) or not np.all(np.isfinite(means)):
            raise KinrelError(f"error model means: expected {k} finite values, got shape {means.shape}")
        if len(self.laws) != k:
            raise KinrelError(f"error model laws: expected {k}, got {len(self.laws)}")
        C = np.asarray(self.correlation, dtype=float)
        _check_correlation(C, self.names)
        for n in self.per_move:
            if n not in self.names:
                raise KinrelError(f"per_move: {n!r} is not a parameter of the error model")
        means.setflags(write=False)
        C = C.copy()
        C.setflags(write=False)
        object.__setattr__(self, "means", means)
        object.__setattr__(self, "correlation", C)
        object.__setattr__(self, "per_move", frozenset(self.per_move))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_spec(
        cls,
        model: RobotModel,
        *,
        groups: Mapping[str, float] | None = None,
        sigma: Mapping[str, float] | None = None,
        mean: Mapping[str, float] | None = None,
        laws: Mapping[str, Distribution] | None = None,
        correlations: Sequence[tuple[str, str, float]] | Mapping[tuple[str, str], float] | None = None,
        per_move: Sequence[str] = (),
    ) -> ErrorModel:
        """Build an error model from group sigmas, per-parameter overrides and correlations.

        Parameters
        ----------
        model : RobotModel
        groups : mapping group -> sigma (SI), optional
            A standard deviation for every parameter of a group (see :data:`GROUPS`).
            Group ``"manufacturing"`` covers a_i and d_i of *every* joint — including those
            whose nominal value is 0 — and ``"misalignment"`` covers alpha_i and beta_i.
            Use ``sigma`` overrides to set single ones (0 removes a parameter).
        sigma : mapping name -> sigma (SI), optional
            Normal standard deviation of single parameters; overrides the group value.
        mean : mapping name -> offset (SI), optional
            Systematic offsets.
        laws : mapping name -> distribution, optional
            Non-normal laws (overrides ``sigma`` for that parameter).
        correlations : sequence of (name, name, rho), optional
        per_move : sequence of names
            Parameters redrawn at every move (joint repeatability), as opposed to static
            geometric errors of one robot (used by trajectory reliability).
        """
        groups = dict(groups or {})
        for g, v in groups.items():
            check_choice(g, "error group", GROUPS)
            check_nonnegative(v, f"groups.{g}")
        sig: dict[str, float] = {}
        for n in model.parameter_names:
            g = parameter_group(n)
            if g in groups:
                sig[n] = float(groups[g])
        valid = model.parameter_index
        for label, table in (("sigma", sigma), ("mean", mean), ("laws", laws)):
            for n in table or {}:
                if n not in valid:
                    raise KinrelError(
                        f"{label}: unknown parameter {n!r} for robot {model.name}; valid names: "
                        f"{', '.join(model.parameter_names)}"
                    )
        for n, v in (sigma or {}).items():
            sig[n] = check_nonnegative(v, f"sigma.{n}")
        mu = {n: float(v) for n, v in (mean or {}).items()}
        for n, v in mu.items():
            if not math.isfinite(v):
                raise KinrelError(f"mean.{n}: expected a finite number, got {v}")
        law: dict[str, Distribution] = {n: Normal(s) for n, s in sig.items()}
        law.update(dict(laws or {}))
        for n, lw in law.items():
            if not isinstance(lw, (Normal, Uniform, TruncatedNormal, Mixture)):
                raise KinrelError(f"laws.{n}: expected Normal, Uniform, TruncatedNormal or Mixture, got {lw!r}")
        active = [n for n in model.parameter_names if (n in law and law[n].std > 0) or mu.get(n, 0.0) != 0.0]
        k = len(active)
        pos = {n: i for i, n in enumerate(active)}
        C = np.eye(k)
        if isinstance(correlations, Mapping):
            triples: Iterable[tuple[str, str, float]] = ((a, b, rho) for (a, b), rho in correlations.items())
        else:
            triples = ((a, b, rho) for a, b, rho in (correlations or ()))
        for a, b, rho in triples:
            for n in (a, b):
                if n not in valid:
                    raise KinrelError(f"correlation: unknown parameter {n!r} for robot {model.name}")
                if n not in pos:
                    raise KinrelError(f"correlation: parameter {n!r} has no deviation (sigma = 0), so it cannot be correlated")
            if a == b:
                raise KinrelError(f"correlation: a parameter with itself ({a!r})")
            rho = float(rho)
            if not (-1.0 <= rho <= 1.0):
                raise KinrelError(f"correlation {a}-{b}: expected a value in [-1, 1], got {rho:g}")
            C[pos[a], pos[b]] = C[pos[b], pos[a]] = rho
        means = np.array([mu.get(n, 0.0) for n in active])
        laws_t = tuple(law.get(n, Normal(0.0)) for n in active)
        return cls(model, tuple(active), means, laws_t, C, frozenset(per_move))

    # ------------------------------------------------------------------ properties
    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def indices(self) -> np.ndarray:
        """Positions of :attr:`names` in the model's parameter vector."""
        idx = self.model.parameter_index
        return np.array([idx[n] for n in self.names], dtype=np.int64)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of each parameter (SI)."""
        return np.array([lw.std for lw in self.laws])

    @property
    def mean(self) -> np.ndarray:
        """Expected deviation of each parameter: systematic offset + the law's own mean."""
        return self.means + np.array([lw.offset for lw in self.laws])

    @property
    def covariance(self) -> np.ndarray:
        """Covariance matrix of the parameters (exact for normal laws), (k, k)."""
        s = self.std
        return self.correlation * np.outer(s, s)

    @property
    def is_gaussian(self) -> bool:
        return all(isinstance(lw, Normal) for lw in self.laws)

    def require_gaussian(self, what: str = "the analytic estimator") -> None:
        """Raise a clear error when a non-normal law is present."""
        bad = [n for n, lw in zip(self.names, self.laws) if not isinstance(lw, Normal)]
        if bad:
            raise KinrelError(
                f"{what} needs normal parameter errors, but {', '.join(bad)} "
                f"{'has' if len(bad) == 1 else 'have'} another law; use a Monte Carlo method (e.g. --method mc)"
            )

    def cholesky(self) -> np.ndarray:
        """Lower factor L with L L^T = correlation (PSD-safe: eigen-factor when singular)."""
        try:
            return np.linalg.cholesky(self.correlation)
        except np.linalg.LinAlgError:
            w, V = np.linalg.eigh(self.correlation)
            return V * np.sqrt(np.clip(w, 0, None))

    def subset(self, names: Iterable[str]) -> ErrorModel:
        """The error model restricted to some parameters (e.g. joint errors only)."""
        wanted = set(names)
        keep = [i for i, n in enumerate(self.names) if n in wanted]
        return ErrorModel(
            self.model,
            tuple(self.names[i] for i in keep),
            self.means[keep],
            tuple(self.laws[i] for i in keep),
            self.correlation[np.ix_(keep, keep)],
            frozenset(n for n in self.per_move if n in wanted),
        )

    def with_model(self, model: RobotModel) -> ErrorModel:
        """The same errors on another model with the same parameter names (e.g. a new tool)."""
        return ErrorModel(model, self.names, self.means, self.laws, self.correlation, self.per_move)

    def with_covariance(self, cov: ArrayLike) -> ErrorModel:
        """The same parameters with normal laws of covariance ``cov`` (k, k) (e.g. a degraded Σq(t))."""
        self.require_gaussian("with_covariance")
        S = np.asarray(cov, dtype=float)
        if S.shape != (self.size, self.size):
            raise KinrelError(f"cov: expected shape ({self.size}, {self.size}), got {S.shape}")
        s = np.sqrt(np.clip(np.diag(S), 0, None))
        if np.any(s <= 0):
            raise KinrelError("cov: expected positive variances on the diagonal")
        C = S / np.outer(s, s)
        C = 0.5 * (C + C.T)
        np.fill_diagonal(C, 1.0)
        return ErrorModel(self.model, self.names, self.means, tuple(Normal(x) for x in s), C, self.per_move)

    def scaled(self, factor: float) -> ErrorModel:
        """Every deviation scaled by ``factor`` (means unchanged); used for degradation."""
        check_nonnegative(factor, "factor")
        laws: list[Distribution] = []
        for lw in self.laws:
            if isinstance(lw, Normal):
                laws.append(Normal(lw.sigma * factor))
            elif isinstance(lw, Uniform):
                laws.append(Uniform(lw.half_width * factor))
            elif isinstance(lw, TruncatedNormal):
                laws.append(TruncatedNormal(lw.sigma * factor, lw.lower * factor, lw.upper * factor))
            else:
                (m1, m2), (s1, s2) = lw.means, lw.sigmas
                laws.append(Mixture(lw.weight, (m1 * factor, m2 * factor), (s1 * factor, s2 * factor)))
        return ErrorModel(self.model, self.names, self.means, tuple(laws), self.correlation, self.per_move)

    def sample(self, n: int, rng: int | np.random.Generator | None = None) -> np.ndarray:
        """Deviations (n, k) drawn exactly from the laws and copula (NumPy reference sampler)."""
        from scipy.special import ndtr

        rng = np.random.default_rng(rng)
        z = rng.standard_normal((int(n), self.size)) @ self.cholesky().T
        out = np.empty_like(z)
        for j, lw in enumerate(self.laws):
            out[:, j] = lw.sigma * z[:, j] if isinstance(lw, Normal) else lw.ppf(ndtr(z[:, j]))
        return out + self.means

    def table(self) -> list[dict[str, Any]]:
        """Rows (name, group, law, mean, std, unit) in SI for reports."""
        return [
            {
                "name": n,
                "group": parameter_group(n),
                "law": lw.to_dict()["type"],
                "mean": float(m),
                "std": float(lw.std),
                "unit": "rad" if is_angle(n) else "m",
            }
            for n, m, lw in zip(self.names, self.means, self.laws)
        ]


def _check_correlation(C: np.ndarray, names: Sequence[str]) -> None:
    k = len(names)
    if C.shape != (k, k):
        raise KinrelError(f"correlation: expected a ({k}, {k}) matrix, got {C.shape}")
    if not np.all(np.isfinite(C)):
        raise KinrelError("correlation: expected finite values")
    if not np.allclose(C, C.T, atol=1e-12):
        raise KinrelError("correlation: expected a symmetric matrix")
    if not np.allclose(np.diag(C), 1.0, atol=1e-12):
        raise KinrelError("correlation: expected ones on the diagonal")
    if np.any(np.abs(C) > 1 + 1e-12):
        raise KinrelError("correlation: expected entries in [-1, 1]")
    if k:
        w = np.linalg.eigvalsh(C)
        if w[0] < -1e-10:
            raise KinrelError(
                f"correlation: the matrix is not positive semidefinite (smallest eigenvalue {w[0]:.3g}); "
                "these correlations cannot hold together"
            )


def sigma_from_repeatability(model: RobotModel, q: ArrayLike, rp: float, *, joints: Sequence[int] | None = None) -> float:
    """Joint-angle sigma (rad) that reproduces a datasheet ISO 9283 repeatability at ``q``.

    The datasheet RP (m) is read as an isotropic 3-D Gaussian of per-axis sigma
    ``rp / 3.6161`` (:data:`ISO9283_RP_FACTOR`); equal independent joint-angle (theta_i) sigmas ``s`` give a
    first-order position covariance ``s^2 J J^T``, whose trace is matched to ``3 sigma^2``.

    Parameters
    ----------
    model : RobotModel
    q : (n,) array_like
        Reference configuration (user convention, rad).
    rp : float
        Quoted pose repeatability (m).
    joints : sequence of int, optional
        0-based joints that carry the error (default all).
    """
    check_positive(rp, "rp")
    names = model.joint_value_parameters
    js = [j for j in range(model.n) if not model.prismatic[j]] if joints is None else joints
    cols = [model.parameter_index[names[j]] for j in js]
    J = parameter_jacobian(model, q)[..., :3, cols]
    sigma_pos = rp / ISO9283_RP_FACTOR
    tr = float(np.trace(J @ J.T))
    if tr <= 0:
        raise KinrelError("rp: the joints given do not move the tool at this configuration")
    return sigma_pos * math.sqrt(3.0 / tr)
