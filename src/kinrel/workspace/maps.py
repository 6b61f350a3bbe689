"""Reliability maps (the paper's Figures 9 and 17): R over a 2-D grid of configurations or poses.

Two kinds of map, both returned as a :class:`ReliabilityMap`:

* :func:`joint_map` — R over a grid of any two joints with the others fixed (the paper's
  theta2 x theta3 surface). Cells outside the joint limits are *unreachable*.
* :func:`plane_map` — R over a workspace plane (``origin + u * axis_u + v * axis_v``, e.g.
  x, y at fixed z) for a fixed tool orientation: every cell is solved by inverse
  kinematics and the most reliable reachable branch is kept. Cells without an IK
  solution inside the joint limits are unreachable. With a symmetric tool
  (``free_axis="tool_z"``) every cell also takes its most reliable rotation about the tool
  axis (:func:`kinrel.workspace.selection.free_axis_search`), kept in ``angle``.

Unreachable cells are NaN with ``reachable = False``, never 0.

Methods (the engine is :mod:`kinrel.workspace.batch`)
-------
``analytic`` (default)
    First-order Gaussian pose at every cell: one vectorised :func:`~kinrel.uncertainty.propagate`
    over the whole grid and :func:`~kinrel.reliability.analytic.probability_batch` (the same numbers as a
    per-cell ``estimate(Problem(...), "analytic")``).
``cv``
    Exact-kinematics Monte Carlo with the first-order model as a control variate, per cell,
    to a 95 % half-width ``ci_half_width`` (default 1e-3), with the estimator and interval
    of :func:`kinrel.reliability.montecarlo.cv`, batched over the cells in rounds
    (:func:`kinrel.workspace.batch.sampled_reliability`).
``mc``
    Plain Monte Carlo of the exact kinematics per cell, Wilson interval.

Random streams: cell ``i`` (flat, C order) uses the key of
``SeedSequence(seed, spawn_key=(i,))`` (its ``i``-th spawned child), so a cell's value
depends only on the seed and its index — never on the chunking, the worker or the
thread count.

Workspace pre-screening: :meth:`ReliabilityMap.region` (R >= R_min). Output:
:meth:`ReliabilityMap.to_csv` (long format, ``pandas.read_csv(path, comment="#")``) and
:meth:`ReliabilityMap.to_npz` / :meth:`ReliabilityMap.from_npz`.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from kinrel._core.display import dataframe, field_item, summary, vector_columns
from kinrel._core.files import atomic_write
from kinrel._core.jsonio import jsonable
from kinrel._core.validation import KinrelError, as_float_array
from kinrel.geometry.kinematics import fk
from kinrel.geometry.model import RobotModel
from kinrel.geometry.rotations import make_transform
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.workspace.batch import (
    FLOAT_FIELDS,
    LIMITING,
    SING_FIELDS,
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
from kinrel.workspace.execution import Execution, check_execution, run_chunks, stored_spec
from kinrel.workspace.redundancy import check_free_axis, rotate_tool
from kinrel.workspace.selection import free_axis_search, ik_candidates

__all__ = ["ReliabilityMap", "joint_map", "plane_map"]


# ==================================================================== the map container
@summary("kind", "method", field_item(lambda m: " x ".join(m.axis_names), "axes"), field_item("reliability", "grid"),
         field_item(lambda m: int(m.reachable.sum()), "reachable"),
         field_item(lambda m: (np.nanmin(m.reliability), np.nanmax(m.reliability)) if m.reachable.any() else None, "R_range", fmt="prob"))
@dataclass(frozen=True, eq=False)
class ReliabilityMap:
    """A reliability map over a 2-D grid (arrays of shape (n0, n1), C order).

    Attributes
    ----------
    kind : {"joints", "plane"}
    axis_names : (str, str)
        E.g. ``("J2", "J3")`` (rad) or ``("u", "v")`` (m, plane coordinates).
    axes : (ndarray (n0,), ndarray (n1,))
        Coordinate values (rad for joints, m for plane coordinates).
    reachable : (n0, n1) bool
        Inside the joint limits (joints) / an IK solution exists (plane).
    reliability, failure_probability : (n0, n1) float
        R and 1 - R (NaN where unreachable).
    position_reliability, orientation_reliability : (n0, n1) float
        First-order R of the position / orientation part alone.
    limiting : (n0, n1) int8
        0 position, 1 orientation (the lower of the two), -1 unreachable.
    half_width : (n0, n1) float
        95 % half-width (sampled methods; the analytic error bound for ``analytic``).
    samples : (n0, n1) int64
        Samples used per cell (0 for analytic).
    analytic : (n0, n1) float
        The first-order R (equal to ``reliability`` for ``analytic``).
    condition_number, sigma_min, elbow, wrist, shoulder : (n0, n1) float
        Dexterity measures (:func:`kinrel.geometry.singularity_distances`).
    position_sigma, orientation_sigma : (n0, n1, 3) float
        Per tool axis standard deviations (m, rad).
    position_sigma_max, orientation_sigma_max : (n0, n1) float
        Square roots of the largest eigenvalue of the position / orientation covariance.
    q : (n0, n1, n) float
        Configuration of each cell (user convention, rad); for plane maps NaN where unreachable.
    branch : (n0, n1) int16
        Index into ``branch_labels`` (plane maps), -1 where unreachable / joint maps.
    branch_labels : tuple of str
    position : (n0, n1, 3) float
        Tool position in World (m).
    method : str
    metadata : mapping
        Study, robot, grid, seed entropy, target half-width, timings, chunk bookkeeping.
    angle : (n0, n1) float or None
        Plane maps with a free tool axis: the chosen rotation about the tool z axis (rad; the
        cell's pose is ``T Rz(angle)``), NaN where unreachable; None otherwise.
    excluded : (n0, n1) bool or None
        Maps with a keep-out (:mod:`kinrel.workspace.keepout`): cells the arm reaches only by
        entering a keep-out volume (they are also unreachable); None without a keep-out.
    """

    kind: str
    axis_names: tuple
    axes: tuple
    reachable: np.ndarray
    reliability: np.ndarray
    failure_probability: np.ndarray
    position_reliability: np.ndarray
    orientation_reliability: np.ndarray
    limiting: np.ndarray
    half_width: np.ndarray
    samples: np.ndarray
    analytic: np.ndarray
    condition_number: np.ndarray
    sigma_min: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    shoulder: np.ndarray
    position_sigma: np.ndarray
    orientation_sigma: np.ndarray
    position_sigma_max: np.ndarray
    orientation_sigma_max: np.ndarray
    q: np.ndarray
    branch: np.ndarray
    branch_labels: tuple
    position: np.ndarray
    method: str = "analytic"
    metadata: Mapping[str, Any] = field(default_factory=dict)
    angle: np.ndarray | None = None
    excluded: np.ndarray | None = None
    #: Second-order minus first-order R per cell (n0, n1) (the validity indicator's shift;
    #: NaN where unreachable); None for maps made without it (e.g. read back from a file).
    first_order_shift: np.ndarray | None = None

    ARRAYS = ("reachable", "reliability", "failure_probability", "position_reliability", "orientation_reliability",
              "limiting", "half_width", "samples", "analytic", "condition_number", "sigma_min", "elbow", "wrist",
              "shoulder", "position_sigma", "orientation_sigma", "position_sigma_max", "orientation_sigma_max", "q",
              "branch", "position")

    def __post_init__(self):
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        for name in self.ARRAYS + self._optional() + (("first_order_shift",) if self.first_order_shift is not None else ()):
            a = np.asarray(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def _optional(self) -> tuple[str, ...]:
        return tuple(k for k in ("angle", "excluded") if getattr(self, k) is not None)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.reliability.shape)

    @property
    def envelope(self) -> np.ndarray | None:
        """The operational envelope (n0, n1) bool: reachable cells where the first-order R is trusted.

        ``|first_order_shift| <= TRUST_SHIFT`` (:mod:`kinrel.reliability.analytic.secondorder`,
        calibrated against exact Monte Carlo: docs/beyond-first-order.md); None without the layer.
        """
        if self.first_order_shift is None:
            return None
        from kinrel.reliability.analytic.secondorder import TRUST_SHIFT

        with np.errstate(invalid="ignore"):
            return self.reachable & (np.abs(self.first_order_shift) <= TRUST_SHIFT)

    def region(self, r_min: float) -> np.ndarray:
        """Workspace pre-screening: the (n0, n1) mask of reachable cells with R >= ``r_min``."""
        r_min = float(r_min)
        if not 0 <= r_min <= 1:
            raise KinrelError(f"r_min: expected a number in [0, 1], got {r_min:g}")
        with np.errstate(invalid="ignore"):
            return self.reachable & (self.reliability >= r_min)

    def best(self) -> dict:
        """The most reliable reachable cell: indices, coordinates, R, q, branch."""
        if not self.reachable.any():
            raise KinrelError("map: no reachable cell")
        i, j = np.unravel_index(int(np.nanargmax(np.where(self.reachable, self.reliability, -np.inf))), self.shape)
        return self.cell(i, j)

    def worst(self) -> dict:
        if not self.reachable.any():
            raise KinrelError("map: no reachable cell")
        i, j = np.unravel_index(int(np.nanargmin(np.where(self.reachable, self.reliability, np.inf))), self.shape)
        return self.cell(i, j)

    def cell(self, i: int, j: int) -> dict:
        """One cell as a JSON-ready record (SI)."""
        b = int(self.branch[i, j])
        lim = int(self.limiting[i, j])
        f = lambda v: None if not np.isfinite(v) else float(v)  # noqa: E731
        return {
            "index": [int(i), int(j)],
            self.axis_names[0]: float(self.axes[0][i]),
            self.axis_names[1]: float(self.axes[1][j]),
            "reachable": bool(self.reachable[i, j]),
            "reliability": f(self.reliability[i, j]),
            "half_width": f(self.half_width[i, j]),
            "position_reliability": f(self.position_reliability[i, j]),
            "orientation_reliability": f(self.orientation_reliability[i, j]),
            "limiting": LIMITING[lim] if lim >= 0 else None,
            "condition_number": f(self.condition_number[i, j]),
            "q": [float(v) for v in self.q[i, j]],
            "branch": self.branch_labels[b] if b >= 0 and self.branch_labels else None,
            "position": [float(v) for v in self.position[i, j]],
            **({} if self.angle is None else {"angle": f(self.angle[i, j])}),
        }

    def summary(self, r_min: float | None = None) -> dict:
        """JSON-ready summary: grid, method, reachable count, R range, best/worst cells."""
        out = {
            "kind": self.kind,
            "method": self.method,
            "axes": {self.axis_names[0]: [float(self.axes[0][0]), float(self.axes[0][-1]), len(self.axes[0])],
                     self.axis_names[1]: [float(self.axes[1][0]), float(self.axes[1][-1]), len(self.axes[1])]},
            "cells": int(self.reliability.size),
            "reachable": int(self.reachable.sum()),
            "metadata": jsonable(dict(self.metadata)),
        }
        if self.reachable.any():
            out["reliability_min"] = float(np.nanmin(self.reliability))
            out["reliability_max"] = float(np.nanmax(self.reliability))
            out["best"] = self.best()
            out["worst"] = self.worst()
            lim = self.limiting[self.reachable]
            out["limiting_counts"] = {n: int(np.sum(lim == k)) for k, n in enumerate(LIMITING)}
            if self.method != "analytic":
                out["samples_total"] = int(self.samples.sum())
                out["half_width_max"] = float(np.nanmax(self.half_width))
        if r_min is not None:
            reg = self.region(r_min)
            out["region"] = {"r_min": float(r_min), "cells": int(reg.sum()),
                             "fraction_of_reachable": float(reg.sum() / max(1, self.reachable.sum()))}
        return out

    # ---------------------------------------------------------------- output
    def csv_columns(self) -> list[str]:
        """Column names of :meth:`to_csv` (documented in docs/maps.md)."""
        u = "rad" if self.kind == "joints" else "m"
        n = self.q.shape[-1]
        return (["i", "j", f"{self.axis_names[0]}_{u}", f"{self.axis_names[1]}_{u}", "reachable", "reliability",
                 "failure_probability", "half_width", "samples", "analytic", "position_reliability",
                 "orientation_reliability", "limiting", "condition_number", "sigma_min", "elbow_rad", "wrist_rad",
                 "shoulder_m", "position_sigma_max_m", "orientation_sigma_max_rad"]
                + [f"position_sigma_{a}_m" for a in "xyz"] + [f"orientation_sigma_{a}_rad" for a in "xyz"]
                + ["branch"] + (["angle_rad"] if self.angle is not None else [])
                + (["keep_out"] if self.excluded is not None else []) + [f"q{k + 1}_rad" for k in range(n)]
                + [f"{a}_m" for a in "xyz"])

    def to_csv(self, path) -> None:
        """Long format, one row per cell (C order), SI units in the column names.

        Line 1 is a comment, ``# kinrel reliability map: {json}`` (kind, method, metadata),
        so ``pandas.read_csv(path, comment="#")`` reads the table; line 2 is the header.
        """
        n0, n1 = self.shape
        with atomic_write(path, newline="") as fh:
            w = csv.writer(fh)
            write_comment(fh, "kinrel reliability map", {"kind": self.kind, "method": self.method,
                                                         "metadata": jsonable(dict(self.metadata))})
            w.writerow(self.csv_columns())
            g = csv_float
            for i in range(n0):
                for j in range(n1):
                    b = int(self.branch[i, j])
                    lim = int(self.limiting[i, j])
                    row = [i, j, repr(float(self.axes[0][i])), repr(float(self.axes[1][j])),
                           int(self.reachable[i, j]), g(self.reliability[i, j]), g(self.failure_probability[i, j]),
                           g(self.half_width[i, j]), int(self.samples[i, j]), g(self.analytic[i, j]),
                           g(self.position_reliability[i, j]), g(self.orientation_reliability[i, j]),
                           LIMITING[lim] if lim >= 0 else "", g(self.condition_number[i, j]),
                           g(self.sigma_min[i, j]), g(self.elbow[i, j]), g(self.wrist[i, j]), g(self.shoulder[i, j]),
                           g(self.position_sigma_max[i, j]), g(self.orientation_sigma_max[i, j])]
                    row += [g(v) for v in self.position_sigma[i, j]] + [g(v) for v in self.orientation_sigma[i, j]]
                    row += [self.branch_labels[b] if b >= 0 and self.branch_labels else ""]
                    row += [] if self.angle is None else [g(self.angle[i, j])]
                    row += [] if self.excluded is None else [int(self.excluded[i, j])]
                    row += [g(v) for v in self.q[i, j]] + [g(v) for v in self.position[i, j]]
                    w.writerow(row)

    def to_dataframe(self):
        """One row per cell (C order) as a ``pandas.DataFrame``, in user units (needs pandas).

        Columns: ``i``, ``j``, the grid coordinates ``{axis}_deg`` (joint maps) or
        ``{axis}_mm`` (plane maps), ``reachable``, ``reliability``, ``half_width`` and the
        interval ``ci_low``/``ci_high`` = R -/+ half-width clipped to [0, 1], ``failure_probability``,
        ``samples``, ``analytic``, ``position_reliability``, ``orientation_reliability``,
        ``limiting`` (name; None where unreachable), ``condition_number``, ``branch`` (label or
        None), ``angle_deg`` (free tool axis only), ``q1_deg`` ... and the tool position
        ``x_mm``, ``y_mm``, ``z_mm``. NaN where unreachable.
        """
        unit = "deg" if self.kind == "joints" else "mm"
        g0, g1 = np.meshgrid(self.axes[0], self.axes[1], indexing="ij")
        i, j = np.indices(self.shape)
        r, hw = self.reliability.ravel(), self.half_width.ravel()
        lim, br = self.limiting.ravel(), self.branch.ravel()
        cols = {"i": i.ravel(), "j": j.ravel(), **vector_columns(np.stack([g0, g1], -1), self.axis_names, unit),
                "reachable": self.reachable.ravel(), "reliability": r, "half_width": hw,
                "ci_low": np.clip(r - hw, 0.0, 1.0), "ci_high": np.clip(r + hw, 0.0, 1.0),
                "failure_probability": self.failure_probability.ravel(), "samples": self.samples.ravel(),
                "analytic": self.analytic.ravel(), "position_reliability": self.position_reliability.ravel(),
                "orientation_reliability": self.orientation_reliability.ravel(),
                "limiting": [LIMITING[k] if k >= 0 else None for k in lim.tolist()],
                "condition_number": self.condition_number.ravel(),
                "branch": [self.branch_labels[b] if b >= 0 and self.branch_labels else None for b in br.tolist()]}
        if self.angle is not None:
            cols.update(vector_columns(self.angle[..., None], ["angle"], "deg"))
        cols.update(vector_columns(self.q, [f"q{k + 1}" for k in range(self.q.shape[-1])], "deg"))
        cols.update(vector_columns(self.position, ["x", "y", "z"], "mm"))
        return dataframe(cols, "ReliabilityMap")

    def to_npz(self, path) -> None:
        """Every array plus the axes and a JSON header (``np.load(path)``; :meth:`from_npz`)."""
        arrays = {k: getattr(self, k) for k in self.ARRAYS + self._optional()}
        header = {"kind": self.kind, "axis_names": list(self.axis_names), "branch_labels": list(self.branch_labels),
                  "method": self.method, "metadata": jsonable(dict(self.metadata))}
        with atomic_write(path, "wb") as fh:
            np.savez_compressed(fh, axis0=self.axes[0], axis1=self.axes[1], header=np.array(json.dumps(header)), **arrays)

    @classmethod
    def from_npz(cls, path) -> "ReliabilityMap":
        with np.load(path, allow_pickle=False) as z:
            h = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in cls.ARRAYS + tuple(k for k in ("angle", "excluded") if k in z.files)}
            return cls(kind=h["kind"], axis_names=tuple(h["axis_names"]), axes=(z["axis0"], z["axis1"]),
                       branch_labels=tuple(h["branch_labels"]), method=h["method"], metadata=h["metadata"], **arrays)


# ===================================================================== the chunk worker
@dataclass(frozen=True, eq=False)
class MapJob:
    """Everything a chunk of a map needs (picklable; shipped once to Dask workers).

    ``kind`` ``"joints"``: cell (i, j) has ``q = q_ref`` with joints ``joints`` set to
    ``axes[0][i], axes[1][j]``. ``kind`` ``"plane"``: pose ``origin + u axis_u + v axis_v``
    with rotation ``rotation``.
    """

    errors: Any  # PortableErrors
    domain: Any
    kind: str
    axes: tuple
    method: str
    ci_half_width: float
    seed_entropy: int
    q_ref: np.ndarray | None = None
    joints: tuple = ()
    origin: np.ndarray | None = None
    plane_axes: np.ndarray | None = None
    rotation: np.ndarray | None = None
    max_samples: int = 1 << 22
    free_axis: str = "none"
    angles: int = 36
    keep_out: Any = None  # kinrel.workspace.keepout.KeepOut
    validity: bool = False  # also the first-order validity layer (first_order_shift)

    @property
    def shape(self):
        return (len(self.axes[0]), len(self.axes[1]))

    @property
    def cells(self) -> int:
        return self.shape[0] * self.shape[1]


def map_chunk(job: MapJob, start: int, stop: int) -> dict:
    """Compute cells ``start .. stop - 1`` (flat, C order) of a map job.

    Returns
    -------
    dict of arrays with leading size ``stop - start`` (the fields of :class:`ReliabilityMap`).
    """
    errors = job.errors.errors if isinstance(job.errors, PortableErrors) else job.errors
    model = errors.model
    n = model.n
    idx = np.arange(start, stop)
    m = idx.size
    i0, i1 = np.unravel_index(idx, job.shape)
    a0, a1 = np.asarray(job.axes[0])[i0], np.asarray(job.axes[1])[i1]
    branch = np.full(m, -1, dtype=np.int16)
    if job.kind == "joints":
        q = np.broadcast_to(np.asarray(job.q_ref, float), (m, n)).copy()
        q[:, job.joints[0]] = a0
        q[:, job.joints[1]] = a1
        reach = model.within_limits(q)
        if job.keep_out is not None:
            blocked = reach & job.keep_out.collides(model, q)
            reach = reach & ~blocked
        pos_w = fk(model, q, limits="ignore")[:, :3, 3]
    elif job.free_axis == "tool_z":
        P = job.origin + a0[:, None] * job.plane_axes[0] + a1[:, None] * job.plane_axes[1]
        poses = make_transform(np.broadcast_to(job.rotation, (m, 3, 3)), P)
        q, angle, _, pick = free_axis_search(errors, job.domain, poses, angles=job.angles).best()
        reach = pick >= 0
        if job.keep_out is not None:  # the chosen angle and branch only (docs/maps.md)
            blocked = reach & job.keep_out.collides(model, np.where(reach[:, None], q, np.nan))
            reach = reach & ~blocked
        branch = pick.astype(np.int16)
        pos_w = P
    else:
        P = job.origin + a0[:, None] * job.plane_axes[0] + a1[:, None] * job.plane_axes[1]
        poses = make_transform(np.broadcast_to(job.rotation, (m, 3, 3)), P)
        Qc, valid, _ = ik_candidates(model, poses)
        if job.keep_out is not None:  # the most reliable branch among those that stay out
            before = valid.any(axis=1)
            rows, cols = np.nonzero(valid)
            valid = valid.copy()
            valid[rows, cols] = ~job.keep_out.collides(model, Qc[rows, cols])
            blocked = before & ~valid.any(axis=1)
        reach = valid.any(axis=1)
        rows, cols = np.nonzero(valid)
        ev = evaluate_checked(errors, job.domain, Qc[rows, cols], singularities=False, parts=False)
        score = np.full(valid.shape, -np.inf)
        score[rows, cols] = ev["reliability"]
        pick = np.argmax(score, axis=1)
        q = Qc[np.arange(m), pick]
        branch = np.where(reach, pick, -1).astype(np.int16)
        pos_w = P
    out = {
        "reachable": reach,
        "q": q if job.kind == "joints" else np.where(reach[:, None], q, np.nan),
        "branch": branch,
        "position": np.where(reach[:, None], pos_w, np.nan),
    }
    if job.free_axis == "tool_z":
        out["angle"] = np.where(reach, angle, np.nan)
    if job.keep_out is not None:
        out["excluded"] = blocked
    fl = np.full(m, np.nan)
    for k in FLOAT_FIELDS + SING_FIELDS + ("half_width", "analytic") + (("first_order_shift",) if job.validity else ()):
        out[k] = fl.copy()
    out["position_sigma"] = np.full((m, 3), np.nan)
    out["orientation_sigma"] = np.full((m, 3), np.nan)
    out["limiting"] = np.full(m, -1, np.int8)
    out["samples"] = np.zeros(m, np.int64)
    r = np.flatnonzero(reach)
    if r.size:
        ev = cell_reliability(errors, job.domain, q[r], idx[r], method=job.method, ci_half_width=job.ci_half_width,
                              seed_entropy=job.seed_entropy, max_samples=job.max_samples, validity=job.validity)
        for k, v in ev.items():
            out[k][r] = v
    out.pop("analytic_error", None)
    return out


def _assemble(job: MapJob, parts: list[dict], method: str, metadata: dict, axis_names, labels) -> ReliabilityMap:
    n0, n1 = job.shape
    arrays = {}
    for k in ReliabilityMap.ARRAYS + tuple(k for k in ("angle", "excluded", "first_order_shift") if k in parts[0]):
        v = np.concatenate([p[k] for p in parts], axis=0)
        arrays[k] = v.reshape((n0, n1) + v.shape[1:])
    return ReliabilityMap(kind=job.kind, axis_names=tuple(axis_names), axes=tuple(np.asarray(a) for a in job.axes),
                          branch_labels=tuple(labels), method=method, metadata=metadata, **arrays)


def _run(job: MapJob, execution: Execution, *, spec_extra, axis_names, labels) -> ReliabilityMap:
    t0 = time.perf_counter()
    errors = job.errors.errors
    spec = {"job": "map", "kind": job.kind, "axes": [np.asarray(a).tolist() for a in job.axes], "method": job.method,
            "ci_half_width": job.ci_half_width if job.method != "analytic" else None,
            "seed_entropy": job.seed_entropy if job.method != "analytic" else None,
            "model": fingerprint(errors, job.domain), **({"validity": True} if job.validity else {}), **spec_extra}
    run = run_chunks(map_chunk, job, job.cells, spec=spec, execution=execution, label=f"{job.kind} map")
    meta = {"robot": errors.model.name, "grid": list(job.shape), "method": job.method,
            "ci_half_width": job.ci_half_width if job.method != "analytic" else None,
            "seed_entropy": job.seed_entropy if job.method != "analytic" else None,
            "elapsed_s": time.perf_counter() - t0, **run.info(), **spec_extra}
    return _assemble(job, list(run.results), job.method, meta, axis_names, labels)


#: the largest map: its arrays take about 400 bytes a cell (20 GB here), beyond it a run cannot finish
MAX_CELLS = 50_000_000


def check_cells(sizes) -> None:
    """Refuse a grid of more than :data:`MAX_CELLS` cells (it would exhaust memory or never finish)."""
    try:
        n = int(sizes[0]) * int(sizes[1])
    except (TypeError, ValueError, IndexError):
        return  # the per-axis checks name the bad size
    if n > MAX_CELLS:
        raise KinrelError(f"size: {int(sizes[0]):,} x {int(sizes[1]):,} = {n:,} cells is more than a map can hold "
                          f"(at most {MAX_CELLS:,}); use a coarser grid or split the ranges into several maps")


def _grid_axis(rng, size, name) -> np.ndarray:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or int(size) <= 0:
        raise KinrelError(f"{name}: expected a grid size (integer >= 1), got {size!r}")
    r = as_float_array(rng, f"{name} range")
    if r.shape != (2,):
        raise KinrelError(f"{name} range: expected (low, high), got shape {r.shape}")
    if int(size) > 1 and not r[0] < r[1]:
        raise KinrelError(f"{name} range: expected low < high, got {r.tolist()}")
    return np.linspace(r[0], r[1], int(size)) if int(size) > 1 else np.array([0.5 * (r[0] + r[1])])


def _grid_axes(ranges, sizes, names) -> tuple[np.ndarray, np.ndarray]:
    """The two coordinate axes of a grid: ``sizes[k]`` points over the (low, high) ``ranges[k]``."""
    try:
        sizes = tuple(sizes)
    except TypeError:
        raise KinrelError(f"sizes: expected two grid sizes, got {sizes!r}") from None
    if len(sizes) != 2:
        raise KinrelError(f"sizes: expected two grid sizes, got {len(sizes)}")
    ranges = list(ranges)
    if len(ranges) != 2:
        raise KinrelError(f"ranges: expected two (low, high) pairs, got {len(ranges)}")
    check_cells(sizes)
    return _grid_axis(ranges[0], sizes[0], names[0]), _grid_axis(ranges[1], sizes[1], names[1])


# =========================================================================== public maps
def joint_map(
    errors: ErrorModel,
    domain,
    q_ref,
    joints: Sequence[int] = (2, 3),
    ranges=None,
    sizes: Sequence[int] = (50, 50),
    *,
    method: Literal["analytic", "cv", "mc"] = "analytic",
    ci_half_width: float = 1e-3,
    seed: int | None = 0,
    execution: Execution | None = None,
    metadata: Mapping | None = None,
    keep_out=None,
    validity: bool = False,
) -> ReliabilityMap:
    """R over a grid of two joints, the others fixed at ``q_ref`` (paper Figure 9).

    Parameters
    ----------
    errors : ErrorModel
    domain : Domain
    q_ref : (n,) float
        The fixed joints (user convention, rad).
    joints : (int, int)
        1-based joint numbers of the two axes (J1 = 1), e.g. (2, 3).
    ranges : ((lo, hi), (lo, hi)) float, optional
        Ranges of the two joints (user convention, rad); default: their mechanical limits
        (cells whose *mechanical* angles leave the limits are unreachable).
    sizes : (int, int)
        Grid sizes (>= 1).
    method : {"analytic", "cv", "mc"}
    ci_half_width : float
        Target 95 % half-width per cell of the sampled methods.
    seed : int or None
        Seed of the sampled methods (None: fresh entropy, recorded in ``metadata``).
    execution : Execution, optional
        Chunking (default 4096 cells per chunk for analytic, 512 for sampled methods),
        scale-out, incremental output and progress (:class:`kinrel.workspace.Execution`).
    metadata : mapping, optional
        Recorded in the map's metadata and the run specification.
    keep_out : KeepOut, optional
        Keep-out volumes (:mod:`kinrel.workspace.keepout`): configurations that enter one
        are unreachable and flagged in ``excluded``.
    validity : bool
        Also the first-order validity layer ``first_order_shift`` and with it
        :attr:`ReliabilityMap.envelope` (the second-order R per cell: several times the
        first-order cost, so off by default; the report turns it on).

    Returns
    -------
    ReliabilityMap
        Axes ``("J<a>", "J<b>")`` in rad.
    """
    model = errors.model
    method = check_method(method)
    h = check_half_width(ci_half_width)
    execution = check_execution(execution)
    js = []
    for k, j in enumerate(tuple(joints)):
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= int(j) <= model.n:
            raise KinrelError(f"joints[{k}]: expected a joint number 1..{model.n} of {model.name}, got {j!r}")
        js.append(int(j) - 1)
    if len(js) != 2 or js[0] == js[1]:
        raise KinrelError(f"joints: expected two different joint numbers, got {tuple(joints)!r}")
    q_ref = model.check_joints(q_ref, name="q_ref", limits="ignore")
    if q_ref.shape != (model.n,):
        raise KinrelError(f"q_ref: expected {model.n} joint values, got shape {q_ref.shape}")
    names = (f"J{js[0] + 1}", f"J{js[1] + 1}")
    if ranges is None:
        ranges = [_user_range(model, j, q_ref) for j in js]
    axes = _grid_axes(ranges, sizes, names)
    if method == "analytic":
        errors.require_gaussian("the analytic map (use method='mc')")
    elif method == "cv":
        errors.require_gaussian("the control-variate map (use method='mc')")
    job = MapJob(PortableErrors(errors), domain, "joints", axes, method, h, _seed_for(seed, execution),
                 q_ref=q_ref, joints=tuple(js), keep_out=keep_out, validity=bool(validity))
    return _run(job, execution.with_chunk_size(4096 if method == "analytic" else 512), axis_names=names, labels=(),
                spec_extra={"q_ref": q_ref.tolist(), "joints": [j + 1 for j in js], **_keep_out_spec(keep_out),
                            **dict(metadata or {})})


def _keep_out_spec(keep_out) -> dict:
    """The keep-out's entry of a map's specification and metadata (none without one)."""
    return {} if keep_out is None else {"keep_out": keep_out.to_dict()}


def _user_range(model: RobotModel, j: int, q_ref) -> tuple[float, float]:
    """Range of user joint j spanned by its mechanical limits with the others at q_ref (approx.)."""
    C = model.coupling
    if np.count_nonzero(C[:, j]) == 1 and C[j, j] == 1 and np.count_nonzero(C[j]) == 1:
        return float(model.limits[j, 0]), float(model.limits[j, 1])
    # coupled joint (FANUC J3 = J3_mech - J2): span the user range that covers its mechanical limits
    lo, hi = np.inf, -np.inf
    for qv in np.linspace(-2 * np.pi, 2 * np.pi, 2001):
        q = np.array(q_ref, float)
        q[j] = qv
        if model.within_limits(q):
            lo, hi = min(lo, qv), max(hi, qv)
    if not np.isfinite(lo):
        return float(model.limits[j, 0]), float(model.limits[j, 1])
    return float(lo), float(hi)


def _seed_for(seed, execution: Execution) -> int:
    """The seed entropy: a resumed ``seed=None`` run reuses the one in its manifest."""
    if seed is None and execution.resume:
        spec = stored_spec(execution.out)
        if spec is not None and spec.get("seed_entropy") is not None:
            return int(spec["seed_entropy"])
    return resolve_seed(seed)


def plane_map(
    errors: ErrorModel,
    domain,
    rotation,
    origin,
    plane_axes=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ranges=((-0.9, 0.9), (-0.9, 0.9)),
    sizes: Sequence[int] = (50, 50),
    *,
    method: Literal["analytic", "cv", "mc"] = "analytic",
    ci_half_width: float = 1e-3,
    seed: int | None = 0,
    execution: Execution | None = None,
    metadata: Mapping | None = None,
    free_axis: Literal["none", "tool_z"] = "none",
    angles: int = 36,
    keep_out=None,
    validity: bool = False,
) -> ReliabilityMap:
    """R over a workspace plane for a fixed tool orientation (paper Figure 17).

    Cell (i, j) is the tool pose ``(rotation, origin + u_i a + v_j b)``; every IK branch
    is evaluated and the most reliable (first-order R) is kept — with ``cv``/``mc`` that
    branch is then corrected by exact-kinematics Monte Carlo.

    Parameters
    ----------
    errors : ErrorModel
    domain : Domain
    rotation : (3, 3) float
        Tool orientation in World.
    origin : (3,) float
        A point of the plane (m), e.g. (0, 0, z) for the x-y plane at height z.
    plane_axes : (2, 3) float
        Two in-plane directions (normalised here; they must not be parallel).
    ranges : ((u_lo, u_hi), (v_lo, v_hi)) float
        Plane coordinates (m).
    sizes : (int, int)
    method, ci_half_width, seed, metadata
        As for :func:`joint_map`.
    execution : Execution, optional
        As for :func:`joint_map` (default 2048 cells per chunk for analytic, 512 for sampled
        methods).
    free_axis : {"none", "tool_z"}
        ``tool_z``: a symmetric tool; every cell takes the most reliable rotation about the
        tool z axis (``angles`` grid over one turn, then refined) and its branch.
    angles : int
    keep_out : KeepOut, optional
        Keep-out volumes (:mod:`kinrel.workspace.keepout`): each cell keeps the most
        reliable branch that stays out of them (with a free axis: the chosen branch and
        angle are tested); cells without one are unreachable and flagged in ``excluded``.
    validity : bool
        As for :func:`joint_map`.

    Returns
    -------
    ReliabilityMap
        Axes ``("u", "v")`` in m; ``branch`` indexes ``branch_labels``.

    Raises
    ------
    KinrelError
        Bad inputs, or no cell of the plane is reachable.
    """
    from kinrel.geometry.rotations import is_rotation

    model = errors.model
    method = check_method(method)
    h = check_half_width(ci_half_width)
    execution = check_execution(execution)
    Rm = as_float_array(rotation, "rotation")
    if Rm.shape != (3, 3) or not is_rotation(Rm, 1e-6):
        raise KinrelError("rotation: expected a 3x3 rotation matrix")
    o = as_float_array(origin, "origin")
    if o.shape != (3,):
        raise KinrelError(f"origin: expected 3 coordinates, got shape {o.shape}")
    A = as_float_array(plane_axes, "plane_axes")
    if A.shape != (2, 3):
        raise KinrelError(f"plane_axes: expected two 3-vectors, got shape {A.shape}")
    nrm = np.linalg.norm(A, axis=1)
    if np.any(nrm < 1e-12):
        raise KinrelError("plane_axes: expected non-zero directions")
    A = A / nrm[:, None]
    if np.linalg.norm(np.cross(A[0], A[1])) < 1e-9:
        raise KinrelError("plane_axes: the two directions are parallel")
    axes = _grid_axes(ranges, sizes, ("u", "v"))
    errors.require_gaussian("the plane map's branch selection (first-order R)")
    free = check_free_axis(free_axis)
    # whole-plane reachability check first (cheap: IK only; a free axis at 8 angles)
    U, V = np.meshgrid(axes[0], axes[1], indexing="ij")
    P = o + U.reshape(-1, 1) * A[0] + V.reshape(-1, 1) * A[1]
    F = make_transform(np.broadcast_to(Rm, (P.shape[0], 3, 3)), P)
    if free:
        F = rotate_tool(F[:, None], np.linspace(-np.pi, np.pi, 8, endpoint=False)[None]).reshape(-1, 4, 4)
    _, valid, labels = ik_candidates(model, F)
    if not valid.any():
        raise KinrelError(
            f"plane: no cell of the {len(axes[0])}x{len(axes[1])} grid is reachable by {model.name} with this tool "
            f"orientation (origin {np.round(o, 4).tolist()} m, u in {ranges[0]}, v in {ranges[1]}); "
            "check the plane's height, ranges and the orientation"
        )
    job = MapJob(PortableErrors(errors), domain, "plane", axes, method, h, _seed_for(seed, execution),
                 origin=o, plane_axes=A, rotation=Rm, free_axis="tool_z" if free else "none", angles=int(angles),
                 keep_out=keep_out, validity=bool(validity))
    extra = {"free_axis": "tool_z", "angles": int(angles)} if free else {}
    return _run(job, execution.with_chunk_size(2048 if method == "analytic" else 512), axis_names=("u", "v"),
                labels=labels,
                spec_extra={"origin": o.tolist(), "plane_axes": A.tolist(), "rotation": Rm.tolist(), **extra,
                            **_keep_out_spec(keep_out),
                            **dict(metadata or {})})
