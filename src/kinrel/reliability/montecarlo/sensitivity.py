"""Variance-based (Sobol') sensitivity of the failure indicator to groups of error sources.

The quantity is the failure indicator ``f = 1[X not in Omega]`` of the exact pose
deviation ``X`` (the fused kernels' exact kinematics and membership), and its variance
``V = P_f (1 - P_f)`` is split over *groups* of error parameters (the error model's
sources: manufacturing, misalignment, encoder, tool, base; or groups the user names):

* first-order index ``S_g = Var(E[f | e_g]) / V`` — the share of the failure variance
  that fixing group g's errors would remove on its own;
* total index ``T_g = E[Var(f | e_~g)] / V`` — the share that involves group g at all
  (with its interactions); ``1 - T_g`` is what remains when only g is made perfect.

Estimation: exact Monte Carlo, pick-freeze. Independent standard-normal matrices A and
B (N x k, the whitened parameters of the kernels: the Cholesky factor and the Gaussian
copula are applied in the kernel) and, per group g, ``A_B^(g)``: A with group g's
columns taken from B. First order by Saltelli et al. (2010),
``V_g = mean(f_B (f_ABg - f_A))``; total by Jansen (1999),
``V_Tg = mean((f_A - f_ABg)^2) / 2``; ``V`` from f_A and f_B together. Cost: N (G + 2)
exact evaluations.

Correlations. Sobol' indices of groups need groups that are independent of each other:
groups are the units of independence. Correlations *inside* a group are kept (the
whitened columns of a group map to that group's parameters only, because the lower
Cholesky factor of a correlation matrix with no cross-group entries has none either);
a correlation *between* two groups raises a :class:`~kinrel.KinrelError` that names the
pair and the way out (put both parameters in one group with ``groups={...}``).

Intervals: the central limit theorem on the estimators (delta method). Every estimator
is a smooth function of means of per-sample products of indicators (``f_A``, ``f_B``,
``f_A f_B``, ``f_B f_ABg``, ``f_A f_ABg``, ``f_ABg``); their joint covariance is estimated
from the same samples, so the interval costs nothing extra. Those sums are integer
counts, accumulated exactly: the same seed gives the same indices bit for bit whatever
the thread count or ``chunk`` (the normals of sample i come from the counter-based
stream of the seed, :func:`kinrel._numba.rng.normals_block`). With few failures (fewer
than :data:`MIN_FAILURES` in A and B) the normal approximation is poor: a warning says so.

The first-order *variance shares* of the pose (``PoseDistribution.importance``, summed
per group) are reported beside the indices: they are what kinrel gave before, linear and
about the pose, not about failure.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from kinrel._core.jsonio import jsonable
from kinrel._core.timing import Stopwatch
from kinrel._core.validation import KinrelError, KinrelWarning, check_choice, check_probability
from kinrel._numba.rng import ZIG_R, ZIG_X, normals_block, seed_key
from kinrel.reliability.montecarlo.results import compiled
from kinrel.reliability.montecarlo.sampling import margins
from kinrel.reliability.montecarlo.stopping import normal_quantile, wilson
from kinrel.reliability.problem import Problem
from kinrel.uncertainty.errormodel import GROUPS, ErrorModel, parameter_group

__all__ = ["SobolResult", "sobol_indices", "parameter_groups", "MIN_FAILURES", "GROUPINGS"]

#: Fewer failures than this among the 2N samples of A and B: the CLT intervals are poor (a warning).
MIN_FAILURES = 100

#: Built-in groupings: ``"sources"`` (the error model's groups, :data:`kinrel.uncertainty.GROUPS`)
#: or ``"parameters"`` (every parameter its own group).
GROUPINGS: Mapping[str, str] = MappingProxyType({
    "sources": "the error model's source groups (manufacturing, misalignment, encoder, tool, base)",
    "parameters": "every parameter on its own",
})


@dataclass(frozen=True, eq=False)
class SobolResult:
    """First-order and total Sobol' indices of the failure indicator, per group, with intervals.

    Attributes
    ----------
    target : str
    groups : tuple of str
        Group names (G), in the order of the arrays.
    members : tuple of tuple of str
        The parameters of each group.
    first, total : (G,) float
        First-order (Saltelli 2010) and total (Jansen) indices; estimates, not clipped
        to [0, 1] (a small index can come out slightly negative).
    first_ci, total_ci : (G, 2) float
        Their intervals at ``confidence`` (CLT, delta method).
    first_sum : float
        Sum of the first-order indices (<= 1 for independent groups; 1 - first_sum is
        the share of interactions), with ``first_sum_ci``.
    failure_probability : float
        P_f from the 2N samples of A and B, with its Wilson interval ``failure_ci``.
    variance : float
        Estimated variance of the failure indicator ``P_f (1 - P_f)``.
    failures : int
        Failures among the 2N samples of A and B.
    shares : mapping
        First-order variance shares of the pose summed per group: ``{"position": (G,),
        "orientation": (G,)}`` (:meth:`kinrel.uncertainty.PoseDistribution.importance`).
    samples : int
        N, the rows of A and B.
    evaluations : int
        Exact model evaluations, N (G + 2).
    confidence : float
    seed_entropy : int or None
    elapsed_s, setup_s : float
        The estimate's own work, and the one-time set-up it met (kernel loading, the
        problem's compile).
    notes, warnings : tuple of str
    """

    target: str
    groups: tuple[str, ...]
    members: tuple[tuple[str, ...], ...]
    first: np.ndarray
    first_ci: np.ndarray
    total: np.ndarray
    total_ci: np.ndarray
    first_sum: float
    first_sum_ci: tuple[float, float]
    failure_probability: float
    failure_ci: tuple[float, float]
    variance: float
    failures: int
    shares: Mapping[str, np.ndarray]
    samples: int
    evaluations: int
    confidence: float = 0.95
    seed_entropy: int | None = None
    elapsed_s: float = 0.0
    setup_s: float = 0.0
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("first", "first_ci", "total", "total_ci"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "shares", MappingProxyType({k: np.asarray(v, dtype=float) for k, v in self.shares.items()}))

    @property
    def most_important(self) -> str | None:
        """The group with the largest total index (None when the indices are undefined)."""
        if not np.any(np.isfinite(self.total)):
            return None
        return self.groups[int(np.nanargmax(self.total))]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record (NaN -> null through :mod:`kinrel._core.jsonio`)."""
        rows = []
        for g, name in enumerate(self.groups):
            rows.append({
                "group": name,
                "parameters": list(self.members[g]),
                "first": float(self.first[g]),
                "first_ci": [float(x) for x in self.first_ci[g]],
                "total": float(self.total[g]),
                "total_ci": [float(x) for x in self.total_ci[g]],
                **{f"{k}_share": float(v[g]) for k, v in self.shares.items()},
            })
        return jsonable({
            "target": self.target,
            "method": "sobol (Saltelli 2010 first order, Jansen total; pick-freeze, exact kinematics)",
            "indices": rows,
            "first_sum": float(self.first_sum),
            "first_sum_ci": [float(x) for x in self.first_sum_ci],
            "most_important": self.most_important,
            "failure_probability": float(self.failure_probability),
            "failure_ci": [float(x) for x in self.failure_ci],
            "failures": int(self.failures),
            "variance": float(self.variance),
            "samples": int(self.samples),
            "evaluations": int(self.evaluations),
            "confidence": float(self.confidence),
            "seed_entropy": self.seed_entropy,
            "elapsed_s": float(self.elapsed_s),
            "setup_s": float(self.setup_s),
            "notes": list(self.notes),
            "warnings": list(self.warnings),
        })


# ----------------------------------------------------------------------------- groups
def parameter_groups(errors: ErrorModel, groups: str | Mapping[str, Sequence[str]] | None = None
                     ) -> tuple[tuple[str, ...], tuple[tuple[int, ...], ...]]:
    """The groups of an error model's parameters: (names, column indices per group).

    Parameters
    ----------
    errors : ErrorModel
    groups : "sources", "parameters" or mapping name -> parameter names, optional
        ``None``/``"sources"``: the source groups (:data:`kinrel.uncertainty.GROUPS`
        order); ``"parameters"``: one group per parameter. A mapping names user groups;
        the parameters it does not name keep their source group (a user group may not
        take the name of a source group that keeps parameters).

    Returns
    -------
    names : tuple of str
        Group names, user groups first.
    columns : tuple of tuple of int
        The error model's parameter indices (whitened columns) of each group.

    Raises
    ------
    KinrelError
        Unknown or repeated parameters, an empty group, a name clash, or a correlation
        between two groups (the groups must be independent).
    """
    names = errors.names
    pos = {n: i for i, n in enumerate(names)}
    out: list[tuple[str, tuple[int, ...]]]
    if groups is None or isinstance(groups, str):
        kind = "sources" if groups is None else groups
        check_choice(kind, "groups", GROUPINGS)
        if kind == "parameters":
            out = [(n, (i,)) for i, n in enumerate(names)]
        else:
            out = []
            for g in GROUPS:
                cols = tuple(i for i, n in enumerate(names) if parameter_group(n) == g)
                if cols:
                    out.append((g, cols))
    elif isinstance(groups, Mapping):
        taken: dict[int, str] = {}
        out = []
        for gname, members in groups.items():
            if not isinstance(gname, str) or not gname:
                raise KinrelError(f"groups: expected group names as non-empty strings, got {gname!r}")
            if isinstance(members, str):
                members = [members]
            cols_l: list[int] = []
            for n in members:
                if n not in pos:
                    raise KinrelError(f"groups.{gname}: {n!r} is not a random parameter of the error model; "
                                      f"valid names: {', '.join(names)}")
                i = pos[n]
                if i in taken:
                    raise KinrelError(f"groups: parameter {n!r} is in both {taken[i]!r} and {gname!r}; a parameter "
                                      "belongs to one group")
                taken[i] = gname
                cols_l.append(i)
            if not cols_l:
                raise KinrelError(f"groups.{gname}: expected at least one parameter, got none")
            out.append((gname, tuple(sorted(cols_l))))
        user = {g for g, _ in out}
        for g in GROUPS:
            cols = tuple(i for i, n in enumerate(names) if parameter_group(n) == g and i not in taken)
            if cols:
                if g in user:
                    raise KinrelError(f"groups: the user group {g!r} has the name of a source group that keeps "
                                      f"parameters ({', '.join(names[i] for i in cols)}); rename it or list those too")
                out.append((g, cols))
    else:
        raise KinrelError(f"groups: expected 'sources', 'parameters' or a mapping name -> parameters, got {groups!r}")
    label = {i: g for g, cols in out for i in cols}
    C = errors.correlation
    rows, cols_ = np.nonzero(np.triu(C, 1))
    for i, j in zip(rows.tolist(), cols_.tolist()):
        if label[i] != label[j]:
            raise KinrelError(
                f"groups: {names[i]} ({label[i]}) and {names[j]} ({label[j]}) are correlated (rho = {C[i, j]:.3g}), "
                "but Sobol' groups must be independent of each other; put both in one group, "
                f"e.g. groups={{'{label[i]}+{label[j]}': [...]}}"
            )
    return tuple(g for g, _ in out), tuple(c for _, c in out)


def _check_factor(cp: Any, columns: Sequence[Sequence[int]], gnames: Sequence[str]) -> None:
    """The kernels' correlation factor must not couple whitened columns of different groups."""
    label = np.empty(cp.k, dtype=np.int64)
    for g, cols in enumerate(columns):
        label[list(cols)] = g
    f = cp.fixed
    bad = np.flatnonzero(label[f.orow] != label[f.ocol])
    if bad.size:  # only a singular correlation (eigen-factor) can get here
        r, c = int(f.orow[bad[0]]), int(f.ocol[bad[0]])
        raise KinrelError(
            f"groups: the correlation factor couples {f.names[r]} ({gnames[label[r]]}) and {f.names[c]} "
            f"({gnames[label[c]]}) (a singular correlation matrix); make the correlation within each group positive "
            "definite or merge the groups"
        )


def _group_shares(problem: Problem, columns: Sequence[Sequence[int]]) -> dict[str, np.ndarray]:
    imp = problem.first_order.importance()
    return {k: np.array([float(np.sum(np.asarray(imp[k])[list(c)])) for c in columns]) for k in ("position", "orientation")}


# ----------------------------------------------------------------------------- estimator
def _features(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Per-sample products (n, 3 + 3G): a, b, ab, b c_g, a c_g, c_g (0/1 values)."""
    return np.column_stack([a, b, a * b, b[:, None] * c, a[:, None] * c, c]).astype(np.float64)


def _indices(m: np.ndarray, S: np.ndarray, n: int, G: int, z: float) -> dict[str, Any]:
    """Estimates and delta-method intervals from feature means m (p,) and covariance S (p, p)."""
    p = m.size
    ia, ib, iab = 0, 1, 2
    ibc, iac, ic = 3 + np.arange(G), 3 + G + np.arange(G), 3 + 2 * G + np.arange(G)
    mu = 0.5 * (m[ia] + m[ib])
    V = mu - mu * mu
    dV = np.zeros(p)
    dV[ia] = dV[ib] = 0.5 * (1 - 2 * mu)
    first, total = np.empty(G), np.empty(G)
    gf, gt = np.zeros((G, p)), np.zeros((G, p))
    for g in range(G):
        num = m[ibc[g]] - m[iab]
        first[g] = num / V
        gf[g, ibc[g]] += 1 / V
        gf[g, iab] -= 1 / V
        gf[g] -= first[g] * dV / V
        numt = 0.5 * (m[ia] + m[ic[g]] - 2 * m[iac[g]])
        total[g] = numt / V
        gt[g, ia] += 0.5 / V
        gt[g, ic[g]] += 0.5 / V
        gt[g, iac[g]] -= 1 / V
        gt[g] -= total[g] * dV / V
    gs = gf.sum(axis=0)

    def se(grad: np.ndarray) -> np.ndarray:
        return np.sqrt(np.clip(np.einsum("...i,ij,...j->...", grad, S, grad), 0, None) / n)

    sf, st, ss = se(gf), se(gt), float(se(gs))
    fs = float(first.sum())
    return {"first": first, "total": total, "first_ci": np.column_stack([first - z * sf, first + z * sf]),
            "total_ci": np.column_stack([total - z * st, total + z * st]), "first_sum": fs,
            "first_sum_ci": (fs - z * ss, fs + z * ss), "variance": float(V), "mu": float(mu)}


def sobol_indices(problem: Problem, *, groups: Literal["sources", "parameters"] | Mapping[str, Sequence[str]] | None = None,
                  n: int = 100_000, seed: int | None = 0, confidence: float = 0.95, chunk: int = 1 << 15) -> SobolResult:
    """First-order and total Sobol' indices of the failure indicator per group of error sources.

    Parameters
    ----------
    problem : Problem
    groups : "sources", "parameters" or mapping name -> parameter names, optional
        The groups (see :func:`parameter_groups`); default: the error model's sources.
        Groups must be independent of each other (a cross-group correlation raises).
    n : int
        Rows N of the pick-freeze matrices A and B (> 1); the cost is N (G + 2) exact
        evaluations.
    seed : int or None
        Default 0; None draws fresh entropy (recorded in ``seed_entropy``). The same seed
        gives the same indices for any thread count or ``chunk``.
    confidence : float
        Level of the intervals, in (0, 1).
    chunk : int
        Rows evaluated at a time (memory only; the results do not depend on it).

    Returns
    -------
    SobolResult
        Indices (G,), their intervals (G, 2), P_f with its interval, the first-order
        variance shares per group, the cost.

    Notes
    -----
    The indices are undefined when no sample (or every sample) fails (V = 0): they are
    NaN then, with a :class:`~kinrel.KinrelWarning` and the same text in ``warnings``.
    """
    if not isinstance(problem, Problem):
        raise KinrelError(f"problem: expected a kinrel.reliability.Problem, got {type(problem).__name__}")
    for label, v, lo in (("n", n, 2), ("chunk", chunk, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < lo:
            raise KinrelError(f"{label}: expected an integer >= {lo}, got {v!r}")
    n, chunk = int(n), int(chunk)
    confidence = check_probability(confidence, "confidence")
    clock = Stopwatch()
    gnames, columns = parameter_groups(problem.errors, groups)
    key, entropy = seed_key(seed)
    cp = compiled(problem)
    _check_factor(cp, columns, gnames)
    k, G = cp.k, len(gnames)
    p = 3 + 3 * G
    sums = np.zeros(p, dtype=np.int64)
    cross = np.zeros((p, p), dtype=np.int64)
    Z = np.empty((min(chunk, n), 2 * k))
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        Zc = Z[:m]
        normals_block(np.uint64(key), np.int64(start), Zc, ZIG_X, ZIG_R)
        A = np.ascontiguousarray(Zc[:, :k])
        B = np.ascontiguousarray(Zc[:, k:])
        fa = ~(margins(cp, A) >= 0.0)
        fb = ~(margins(cp, B) >= 0.0)
        fc = np.empty((m, G), dtype=bool)
        for g, cols in enumerate(columns):
            AB = A.copy()
            AB[:, list(cols)] = B[:, list(cols)]
            fc[:, g] = ~(margins(cp, AB) >= 0.0)
        Y = _features(fa, fb, fc)
        sums += np.rint(Y.sum(axis=0)).astype(np.int64)  # integer sums: exact, any chunking
        cross += np.rint(Y.T @ Y).astype(np.int64)
    mvec = sums / n
    Scov = cross / n - np.outer(mvec, mvec)
    z = normal_quantile(confidence)
    failures = int(sums[0] + sums[1])
    pf_ci = wilson(failures, 2 * n, confidence)
    warns: list[str] = []
    if 0 < failures < 2 * n:
        est = _indices(mvec, Scov, n, G, z)
    else:
        nan = np.full(G, np.nan)
        est = {"first": nan, "total": nan, "first_ci": np.full((G, 2), np.nan), "total_ci": np.full((G, 2), np.nan),
               "first_sum": math.nan, "first_sum_ci": (math.nan, math.nan), "variance": 0.0, "mu": failures / (2 * n)}
        warns.append(f"sobol: {'no' if failures == 0 else 'every'} sample of {2 * n:,} "
                     f"{'fails' if failures == 0 else 'failed'}, so the failure indicator has no variance and its "
                     "Sobol' indices are undefined; use more samples (n) or a tighter tolerance")
    if 0 < failures < MIN_FAILURES or 0 < 2 * n - failures < MIN_FAILURES:
        few = min(failures, 2 * n - failures)
        warns.append(f"sobol: only {few} {'failures' if few == failures else 'successes'} among {2 * n:,} samples; "
                     f"the normal-approximation intervals need more (>= {MIN_FAILURES}); raise n")
    for w in warns:
        warnings.warn(w, KinrelWarning, stacklevel=2)
    shares = _group_shares(problem, columns)
    notes = (
        "Sobol' indices of the failure indicator 1[X not in Omega] over independent groups of error sources "
        "(exact kinematics, pick-freeze: Saltelli 2010 first order, Jansen total); intervals by the CLT (delta method)",
        "first-order variance shares: each group's share of the linearised pose variance (no tolerance, no nonlinearity)",
    )
    return SobolResult(
        target=problem.name,
        groups=gnames,
        members=tuple(tuple(problem.errors.names[i] for i in c) for c in columns),
        first=est["first"], first_ci=est["first_ci"], total=est["total"], total_ci=est["total_ci"],
        first_sum=float(est["first_sum"]), first_sum_ci=(float(est["first_sum_ci"][0]), float(est["first_sum_ci"][1])),
        failure_probability=failures / (2 * n), failure_ci=pf_ci, variance=float(est["variance"]), failures=failures,
        shares=shares, samples=n, evaluations=n * (G + 2), confidence=float(confidence), seed_entropy=entropy,
        elapsed_s=clock.elapsed, setup_s=clock.setup, notes=notes, warnings=tuple(warns),
    )
