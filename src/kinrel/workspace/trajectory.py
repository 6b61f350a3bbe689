"""Reliability along a Cartesian path: per point and for the whole operation.

The path and its continuous IK branch come from :mod:`kinrel.workspace.paths`.

Per point
    :func:`trajectory_reliability` evaluates every point like a map cell (first order, or
    exact kinematics to a target half-width with ``method="cv"``/``"mc"``).

Two kinds of error (``ErrorModel.per_move``)
    *Static* errors (geometry of one robot) are drawn once and stay the same along the
    path, so the waypoint events are strongly dependent: ``P(all) = P(e in  A_1 ∩ ... ∩ A_K)``
    for ONE draw of e — not the product of the marginals. *Per-move* errors (joint
    repeatability) are drawn anew at every point; given the static draw the waypoint
    events are independent, so ``P(all) = E_static[ prod_k P_k(success | static) ]``.

    :func:`operation_reliability` samples the static parameters, evaluates the exact
    kinematics at every point for each draw and, for the per-move part, either
    ``per_move="conditional"`` — ``P_k(success | static)`` = the Gaussian probability of
    the first-order per-move deviation around the exact static deviation (the per-move
    sigmas are repeatabilities, far inside the linear range) — or ``per_move="sampled"`` —
    one per-move draw per point, exact kinematics (unbiased, noisier).
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Literal, Mapping

import numpy as np

from kinrel._core.display import dataframe, estimate, field_item, quantity, summary, vector_columns
from kinrel._core.files import atomic_write
from kinrel._core.jsonio import jsonable
from kinrel._core.validation import KinrelError, check_choice, check_probability
from kinrel.geometry.kinematics import parameter_jacobian
from kinrel.geometry.rotations import matrix_to_rotvec
from kinrel.reliability.montecarlo import batch_chain, cell_deviations
from kinrel.reliability.montecarlo.stopping import normal_quantile, wilson_bounds
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.workspace.batch import (
    LIMITING,
    PortableErrors,
    cell_reliability,
    check_half_width,
    check_method,
    csv_float,
    evaluate_checked,
    fingerprint,
    resolve_seed,
    write_comment,
)
from kinrel.workspace.execution import Execution, check_execution, run_chunks
from kinrel.workspace.paths import BranchPath, check_poses, choose_checked

__all__ = ["operation_reliability", "OperationReliability", "trajectory_reliability", "TrajectoryResult"]

PER_MOVE = ("conditional", "sampled")


# ================================================================ operation probability
@summary(estimate("R", "reliability", ci="ci", level=0.95), "per_move", "draws",
         field_item("product_of_marginals", "R_product", fmt="prob"), quantity(None, "elapsed_s", "ms", fmt=".3g"))
@dataclass(frozen=True, eq=False)
class OperationReliability:
    """P(every point of the path succeeds), with its interval.

    Attributes
    ----------
    reliability : float
    ci : (float, float)
        95 % interval (Wilson for 0/1 outcomes, Student/normal on the conditional products).
    draws : int
        Static draws (outer Monte Carlo).
    per_move : str
        ``"none"`` (no per-move parameters), ``"conditional"`` or ``"sampled"``.
    static_parameters, per_move_parameters : tuple of str
    product_of_marginals : float or None
        prod_k R_k of the first-order marginals, for comparison (an approximation that
        ignores the dependence through the static errors).
    first_failure : (K,) int
        How many draws failed first at each point (``"none"``/``"sampled"``: exact
        indicators; ``"conditional"``: expected counts).
    """

    reliability: float
    ci: tuple
    draws: int
    per_move: str
    static_parameters: tuple
    per_move_parameters: tuple
    product_of_marginals: float | None = None
    first_failure: np.ndarray | None = None
    elapsed_s: float = 0.0
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "details", MappingProxyType(dict(self.details)))

    @property
    def half_width(self) -> float:
        return 0.5 * (self.ci[1] - self.ci[0])

    def to_dict(self) -> dict:
        return jsonable({"reliability": self.reliability, "ci": list(self.ci), "draws": self.draws,
                          "per_move": self.per_move, "static_parameters": list(self.static_parameters),
                          "per_move_parameters": list(self.per_move_parameters),
                          "product_of_marginals": self.product_of_marginals, "elapsed_s": self.elapsed_s,
                          "details": dict(self.details)})


@dataclass(frozen=True, eq=False)
class _OpJob:
    errors: Any  # PortableErrors
    domain: Any
    q: np.ndarray
    chunk_size: int
    seed_entropy: int
    per_move: str  # "none", "conditional" or "sampled"
    static: tuple  # indices of the static parameters in errors.names
    moving: tuple  # indices of the per-move parameters


def _split(errors: ErrorModel):
    names = errors.names
    pm = [i for i, n in enumerate(names) if n in errors.per_move]
    st = [i for i, n in enumerate(names) if n not in errors.per_move]
    if pm and st:
        C = np.asarray(errors.correlation)
        if np.any(C[np.ix_(st, pm)] != 0):
            raise KinrelError("per_move: a per-move parameter is correlated with a static one; "
                              "per-move errors are redrawn at every move, so they cannot be")
    return st, pm


def operation_chunk(job: _OpJob, start: int, stop: int) -> dict:
    """Static draws ``start .. stop - 1`` of an operation estimate (chunk = draws // chunk_size).

    Returns ``{"value": (m,) per-draw success probability, "first": (m,) first failing
    point (-1 none) or, for "conditional", the per-point failure probabilities summed}``.
    """
    from kinrel.reliability.analytic.gaussian import probability_batch

    errors = job.errors.errors
    domain = job.domain
    st, pm = list(job.static), list(job.moving)
    cid = start // job.chunk_size
    rng = np.random.default_rng(np.random.SeedSequence(job.seed_entropy, spawn_key=(int(cid),)))
    m = stop - start
    K = job.q.shape[0]
    k = errors.size
    E = np.zeros((m, k))
    if st:
        E[:, st] = errors.subset([errors.names[i] for i in st]).sample(m, rng)
    bc = batch_chain(errors, domain, job.q)
    sub_pm = errors.subset([errors.names[i] for i in pm]) if pm else None
    if job.per_move == "sampled" and pm:
        Ek = np.broadcast_to(E, (K, m, k)).copy()
        Ek[:, :, pm] = sub_pm.sample(K * m, rng).reshape(K, m, len(pm))
        _, inside = cell_deviations(bc, Ek)
    else:
        X, inside = cell_deviations(bc, E)  # (K, m, 6), per-move at 0
    if job.per_move == "conditional" and pm:
        J = parameter_jacobian(errors.model, job.q, frame="tool")[..., errors.indices[pm]]  # (K, 6, p)
        S = sub_pm.covariance
        cov = J @ S @ np.swapaxes(J, -1, -2)
        mu = J @ sub_pm.mean
        means = X + mu[:, None, :]
        covs = np.broadcast_to(0.5 * (cov + np.swapaxes(cov, -1, -2))[:, None], (K, m, 6, 6))
        P = probability_batch(domain, means, covs).reliability  # (K, m)
        P = np.clip(P, 0.0, 1.0)
        with np.errstate(divide="ignore"):
            logp = np.log(P).sum(axis=0)
        value = np.exp(logp)
        # expected number of first failures at each point
        surv = np.cumprod(np.vstack([np.ones((1, m)), P[:-1]]), axis=0)
        first = (surv * (1 - P)).sum(axis=1)
        return {"value": value, "first": first[None, :]}
    ok = inside.all(axis=0)
    first_idx = np.where(ok, -1, np.argmax(~inside, axis=0))
    counts = np.bincount(first_idx[first_idx >= 0], minlength=K)
    return {"value": ok.astype(float), "first": counts[None, :]}


def operation_reliability(
    errors: ErrorModel,
    domain,
    q,
    *,
    draws: int = 4096,
    per_move: Literal["conditional", "sampled"] = "conditional",
    seed: int | None = 0,
    confidence: float = 0.95,
    execution: Execution | None = None,
) -> OperationReliability:
    """P(all points of a path succeed) under static and per-move errors, exact kinematics.

    Parameters
    ----------
    errors : ErrorModel
        ``errors.per_move`` names the parameters redrawn at every point; the others are
        static (one draw per path). Per-move parameters must be uncorrelated with static ones.
    domain : Domain
    q : (K, n) float
        Configurations along the path (e.g. :attr:`BranchPath.q`).
    draws : int
        Static draws (outer Monte Carlo sample size).
    per_move : {"conditional", "sampled"}
        How the per-move part is integrated (see the module notes); ignored without per-move
        parameters.
    seed : int or None
        Draw chunk c uses ``SeedSequence(seed, spawn_key=(c,))`` — identical results for the
        same seed and chunk size wherever the chunks run.
    confidence : float
        Level of the interval, in (0, 1).
    execution : Execution, optional
        Chunking (default 256 static draws per chunk), scale-out, incremental output and
        progress (:class:`kinrel.workspace.Execution`).

    Returns
    -------
    OperationReliability
    """
    model = errors.model
    q = np.ascontiguousarray(model.check_joints(q, name="q", limits="ignore"))
    if q.ndim != 2 or q.shape[0] < 1:
        raise KinrelError(f"q: expected (K, {model.n}) configurations, got shape {q.shape}")
    draws, per_move = _check_operation(draws, per_move)
    return _operation(errors, domain, q, draws=draws, per_move=per_move, seed_entropy=resolve_seed(seed),
                      confidence=check_probability(confidence, "confidence"),
                      execution=check_execution(execution).with_chunk_size(256))


def _check_operation(draws, per_move) -> tuple[int, str]:
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 2:
        raise KinrelError(f"draws: expected an integer >= 2, got {draws!r}")
    return int(draws), check_choice(per_move, "per_move", PER_MOVE)


def _operation(errors: ErrorModel, domain, q: np.ndarray, *, draws: int, per_move: str, seed_entropy: int,
               confidence: float, execution: Execution) -> OperationReliability:
    """:func:`operation_reliability` on checked inputs (``execution`` with its chunk size)."""
    t0 = time.perf_counter()
    st, pm = _split(errors)
    mode = "none" if not pm else per_move
    if mode == "conditional":
        errors.subset([errors.names[i] for i in pm]).require_gaussian("the conditional per-move probability")
    ent = seed_entropy
    chunk_size = execution.chunk_size
    job = _OpJob(PortableErrors(errors), domain, q, chunk_size, ent, mode, tuple(st), tuple(pm))
    spec = {"job": "operation", "q": q.tolist(), "draws": draws, "per_move": mode, "seed_entropy": ent,
            "chunk_size": chunk_size, "model": fingerprint(errors, domain)}
    run = run_chunks(operation_chunk, job, draws, spec=spec, execution=execution, label="operation")
    vals = np.concatenate([r["value"] for r in run.results])
    first = np.sum([r["first"][0] for r in run.results], axis=0)
    n = vals.size
    est = float(vals.mean())
    z = normal_quantile(confidence)
    if mode == "conditional":
        sd = float(vals.std(ddof=1))
        hw = z * sd / math.sqrt(n)
        ci = (max(0.0, est - hw), min(1.0, est + hw))
        note = "static: exact kinematics, outer Monte Carlo; per-move: Gaussian first order around the static pose"
    else:
        lo, hi = wilson_bounds(np.array(est * n), np.array(float(n)), z)
        ci = (float(lo), float(hi))
        note = ("static: exact kinematics, one draw per path" if mode == "none" else
                "static once per path, per-move redrawn at every point; exact kinematics")
    marg = evaluate_checked(errors, domain, q, singularities=False)["reliability"] if errors.is_gaussian else None
    return OperationReliability(
        reliability=est, ci=ci, draws=n, per_move=mode,
        static_parameters=tuple(errors.names[i] for i in st), per_move_parameters=tuple(errors.names[i] for i in pm),
        product_of_marginals=None if marg is None else float(np.prod(marg)), first_failure=first,
        elapsed_s=time.perf_counter() - t0, details={"note": note, "seed_entropy": ent, **run.info()})


# ================================================================== the whole analysis
@summary("method", field_item(lambda t: t.reliability.size, "points"),
         field_item(lambda t: float(t.reliability.min()), "R_min", fmt="prob"),
         field_item(lambda t: int(np.argmin(t.reliability)), "argmin"),
         field_item(lambda t: None if t.r_min is None else int(t.below.sum()), "below_r_min"),
         estimate("R_operation", "operation.reliability", ci="operation.ci", level=0.95))
@dataclass(frozen=True, eq=False)
class TrajectoryResult:
    """Reliability along a path.

    Attributes
    ----------
    poses : (K, 4, 4) float
    path : BranchPath
    reliability : (K,) float
        Per-point R (first order, or Monte-Carlo corrected with ``method="cv"``/``"mc"``).
    half_width : (K,) float
        95 % half-width (sampled) or analytic error bound.
    samples : (K,) int
    analytic : (K,) float
        First-order R.
    position_reliability, orientation_reliability : (K,) float
    limiting : (K,) int8
    condition_number : (K,) float
    below : (K,) bool
        Points with R < r_min.
    r_min : float or None
    operation : OperationReliability or None
    method : str
    metadata : mapping
    """

    poses: np.ndarray
    path: BranchPath
    reliability: np.ndarray
    half_width: np.ndarray
    samples: np.ndarray
    analytic: np.ndarray
    position_reliability: np.ndarray
    orientation_reliability: np.ndarray
    limiting: np.ndarray
    condition_number: np.ndarray
    below: np.ndarray
    r_min: float | None
    operation: OperationReliability | None
    method: str
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    def below_segments(self) -> list[tuple[int, int]]:
        """Runs (first, last) of consecutive points with R < r_min."""
        out, k, b = [], 0, self.below
        while k < b.size:
            if b[k]:
                j = k
                while j + 1 < b.size and b[j + 1]:
                    j += 1
                out.append((k, j))
                k = j + 1
            else:
                k += 1
        return out

    def summary(self) -> dict:
        i = int(np.argmin(self.reliability))
        return jsonable({
            "points": int(self.reliability.size), "method": self.method,
            "min_reliability": float(self.reliability.min()), "argmin": i,
            "mean_reliability": float(self.reliability.mean()),
            "branches": sorted(set(self.path.branch)), "joint_motion_rad": self.path.motion,
            "r_min": self.r_min, "below_r_min": int(self.below.sum()), "below_segments": self.below_segments(),
            "operation": None if self.operation is None else self.operation.to_dict(),
            "metadata": dict(self.metadata),
        })

    def csv_columns(self, n: int) -> list[str]:
        return (["k", "x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad", "branch"]
                + (["angle_rad"] if self.path.angle is not None else []) + [f"q{j + 1}_rad" for j in range(n)]
                + ["reliability", "half_width", "samples", "analytic", "position_reliability",
                   "orientation_reliability", "limiting", "condition_number", "below_r_min"])

    def to_dataframe(self):
        """One row per path point as a ``pandas.DataFrame``, in user units (needs pandas).

        Columns: ``k``, the requested tool position ``x_mm``, ``y_mm``, ``z_mm`` and rotation
        vector ``rx_deg``, ``ry_deg``, ``rz_deg``, ``branch``, ``angle_deg`` (free tool axis
        only), ``q1_deg`` ..., ``reliability``, ``half_width``, ``ci_low``/``ci_high`` (R -/+
        half-width clipped to [0, 1]), ``samples``, ``analytic``, ``position_reliability``,
        ``orientation_reliability``, ``limiting``, ``condition_number``, ``below_r_min``.
        """
        r, hw = self.reliability, self.half_width
        cols = {"k": np.arange(r.size), **vector_columns(self.poses[:, :3, 3], ["x", "y", "z"], "mm"),
                **vector_columns(matrix_to_rotvec(self.poses[:, :3, :3]), ["rx", "ry", "rz"], "deg"),
                "branch": list(self.path.branch)}
        if self.path.angle is not None:
            cols.update(vector_columns(self.path.angle[:, None], ["angle"], "deg"))
        cols.update(vector_columns(self.path.q, [f"q{j + 1}" for j in range(self.path.q.shape[1])], "deg"))
        cols.update({"reliability": r, "half_width": hw, "ci_low": np.clip(r - hw, 0.0, 1.0),
                     "ci_high": np.clip(r + hw, 0.0, 1.0), "samples": self.samples, "analytic": self.analytic,
                     "position_reliability": self.position_reliability,
                     "orientation_reliability": self.orientation_reliability,
                     "limiting": [LIMITING[int(v)] for v in self.limiting], "condition_number": self.condition_number,
                     "below_r_min": self.below})
        return dataframe(cols, "TrajectoryResult")

    def to_csv(self, path) -> None:
        """One row per path point (SI; rotation vector of the tool orientation).

        Line 1 is a comment, ``# kinrel trajectory: {json summary}``, so
        ``pandas.read_csv(path, comment="#")`` reads the table; line 2 is the header. With a
        free tool axis the column ``angle_rad`` (after ``branch``) holds the chosen rotation
        about the tool z axis (the pose columns are the requested poses ``T_k``).
        """
        n = self.path.q.shape[1]
        rv = matrix_to_rotvec(self.poses[:, :3, :3])
        g = csv_float
        with atomic_write(path, newline="") as fh:
            w = csv.writer(fh)
            write_comment(fh, "kinrel trajectory", jsonable({k: v for k, v in self.summary().items() if k != "metadata"}))
            w.writerow(self.csv_columns(n))
            for k in range(self.reliability.size):
                ang = [] if self.path.angle is None else [g(self.path.angle[k])]
                w.writerow([k, *[g(v) for v in self.poses[k, :3, 3]], *[g(v) for v in rv[k]], self.path.branch[k],
                            *ang, *[g(v) for v in self.path.q[k]], g(self.reliability[k]), g(self.half_width[k]),
                            int(self.samples[k]), g(self.analytic[k]), g(self.position_reliability[k]),
                            g(self.orientation_reliability[k]), LIMITING[int(self.limiting[k])],
                            g(self.condition_number[k]), int(self.below[k])])


@dataclass(frozen=True, eq=False)
class _PointJob:
    errors: Any  # PortableErrors
    domain: Any
    q: np.ndarray
    method: str
    ci_half_width: float
    seed_entropy: int


def points_chunk(job: _PointJob, start: int, stop: int) -> dict:
    """Per-point reliability of points ``start .. stop - 1`` (keys from the point index)."""
    ev = cell_reliability(job.errors.errors, job.domain, job.q[start:stop], np.arange(start, stop), method=job.method,
                          ci_half_width=job.ci_half_width, seed_entropy=job.seed_entropy)
    return {k: ev[k] for k in POINT_FIELDS}


#: The per-point arrays of a points chunk.
POINT_FIELDS = ("reliability", "analytic_error", "position_reliability", "orientation_reliability", "limiting",
                "condition_number", "analytic", "half_width", "samples")


def trajectory_reliability(
    errors: ErrorModel,
    domain,
    poses,
    *,
    method: Literal["analytic", "cv", "mc"] = "analytic",
    ci_half_width: float = 1e-3,
    seed: int | None = 0,
    r_min: float | None = None,
    max_step: float = math.radians(20.0),
    start_branch: str | None = None,
    q_start=None,
    operation: bool = True,
    draws: int = 4096,
    per_move: Literal["conditional", "sampled"] = "conditional",
    execution: Execution | None = None,
    free_axis: Literal["none", "tool_z"] = "none",
) -> TrajectoryResult:
    """Branch choice, per-point R and the whole-operation probability along a path.

    Parameters
    ----------
    errors, domain
    poses : (K, 4, 4) float
        Path points (see :func:`kinrel.workspace.make_path`).
    method : {"analytic", "cv", "mc"}
        Per-point R: first order, or exact kinematics to ``ci_half_width`` per point.
    r_min : float, optional
        Report the points with R < r_min.
    max_step, start_branch, q_start, free_axis
        See :func:`kinrel.workspace.choose_branches` (a free tool axis on a 6-joint arm, the
        self-motion of a 7-joint arm: chosen continuously along the path; the multi-start
        seed of the self-motion is ``seed``).
    operation : bool
        Also estimate P(all points succeed) (:func:`operation_reliability`, ``draws``,
        ``per_move``).
    execution : Execution, optional
        Chunking (default 256 points / static draws per chunk), scale-out and progress for
        both runs; ``out`` gets two sub-directories, ``points`` and ``operation``, and
        ``max_chunks`` bounds the chunks of both together.

    Returns
    -------
    TrajectoryResult
    """
    t0 = time.perf_counter()
    method = check_method(method)
    h = check_half_width(ci_half_width)
    if r_min is not None:
        r_min = check_probability(r_min, "r_min", open_interval=False)
    if operation:
        draws, per_move = _check_operation(draws, per_move)
    execution = check_execution(execution).with_chunk_size(256)
    errors.require_gaussian("the branch choice (first-order R)")
    T = check_poses(poses)
    ent = resolve_seed(seed)
    bp = choose_checked(errors, domain, T, max_step=max_step, start_branch=start_branch, q_start=q_start,
                        free_axis=free_axis, seed=ent)
    job = _PointJob(PortableErrors(errors), domain, bp.q, method, h, ent)
    spec = {"job": "points", "q": bp.q.tolist(), "method": method, "ci_half_width": h if method != "analytic" else None,
            "seed_entropy": ent if method != "analytic" else None, "model": fingerprint(errors, domain)}
    run = run_chunks(points_chunk, job, bp.q.shape[0], spec=spec, execution=execution.inside("points"), label="points")
    cat = {k: np.concatenate([r[k] for r in run.results]) for k in run.results[0]}
    op = None
    if operation:
        left = None if execution.max_chunks is None else execution.max_chunks - len(run.computed)
        op = _operation(errors, domain, bp.q, draws=draws, per_move=per_move, seed_entropy=ent, confidence=0.95,
                        execution=replace(execution.inside("operation"), max_chunks=left))
    R = cat["reliability"]
    below = R < r_min if r_min is not None else np.zeros(R.size, bool)
    return TrajectoryResult(
        poses=T, path=bp, reliability=R, half_width=cat["half_width"], samples=cat["samples"], analytic=cat["analytic"],
        position_reliability=cat["position_reliability"], orientation_reliability=cat["orientation_reliability"],
        limiting=cat["limiting"], condition_number=cat["condition_number"], below=below,
        r_min=r_min, operation=op, method=method,
        metadata={"robot": errors.model.name, "seed_entropy": ent, "max_step_rad": bp.max_step,
                  "elapsed_s": time.perf_counter() - t0, **run.info()})
