"""Compile an error model, a domain and configurations into the flat arrays of the kernels.

:func:`batch_chain` is the one compile. For every configuration ("cell": a problem's
``q``, the cells of a reliability map, the points of a path) it folds the elementary
chain of ``model.chain(keep=mask)`` (mask = the error-model parameters), with the inverse
nominal pose prepended, so that every maximal run of *unperturbed* elementaries becomes
one constant 4x4: the kernels apply only the perturbed elementaries and a few constants,
and the pose they end with is already ``T_nom^-1 T`` (``p`` is ``dp``, ``R`` is
``R_dev``). Per cell it also stores the cosine/sine of each perturbed rotation's nominal
value (the kernels rotate by the small deviation with a series, exact to rounding) and the
tool-frame parameter Jacobian (the linear control variate). Once, for all cells
(:class:`Fixed`): the error laws (codes, parameters), the means, the sparse lower Cholesky
factor of the correlation (Gaussian copula), the domain's encoding for
:func:`kinrel.domains.margin_encoded` and its first-order form (:func:`linear_domain`).

:func:`compile_errors` is the one-cell case (a :class:`Compiled`: views of a one-cell
:class:`BatchChain`), so a problem's arrays are bitwise those of the same configuration
in a map.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import ndtr as sndtr

from kinrel._core.validation import KinrelError
from kinrel._numba.special import GENNORM, MIXTURE, NORMAL, TRUNCNORM, UNIFORM
from kinrel.domains import Domain
from kinrel.domains.encoding import LANE_KINDS, present_kinds
from kinrel.geometry.kinematics import poses_jacobians_checked
from kinrel.geometry.model import CONST, RX, RY, RZ
from kinrel.geometry.rotations import invert_transform
from kinrel.reliability.analytic.linearise import linearize
from kinrel.reliability.problem import Problem
from kinrel.uncertainty.errormodel import ErrorModel, GeneralizedNormal, Mixture, Normal, TruncatedNormal, Uniform

__all__ = ["Fixed", "BatchChain", "Compiled", "batch_chain", "compile_errors", "law_arrays", "encode_domain",
           "linear_domain"]

#: First-order domain arrays ``(qM, qo, qptr, rG, rlo, rhi)`` (see :func:`linear_domain`).
LinearDomain = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True, eq=False)
class Fixed:
    """The configuration-independent kernel arrays of one error model and domain.

    Attributes
    ----------
    means : (k,) float
        Parameter means (SI).
    codes, lpar : (k,) int, (k, 7) float
        Law codes and parameters (:func:`law_arrays`).
    ldiag, orow, ocol, oval : arrays
        The lower Cholesky factor of the correlation: its diagonal (k,) and its non-zero
        off-diagonal entries (row, column, value), scaled by sigma on normal rows.
    nonnormal : (m,) int
        Rows whose law is not normal (the copula path).
    dcodes, dparams : arrays
        The domain's encoding (:func:`encode_domain`).
    lin : LinearDomain
        The first-order domain (:func:`linear_domain`); empty without an analytic form.
    k : int
        Number of parameters.
    names : tuple of str
        Parameter names, in the error model's order.
    """

    means: np.ndarray
    codes: np.ndarray
    lpar: np.ndarray
    ldiag: np.ndarray
    orow: np.ndarray
    ocol: np.ndarray
    oval: np.ndarray
    nonnormal: np.ndarray
    dcodes: np.ndarray
    dparams: np.ndarray
    lin: LinearDomain
    k: int
    names: tuple[str, ...]

    @property
    def has_linear(self) -> bool:
        """Whether the domain has a first-order form (the control variate is available)."""
        return self.lin[2].shape[0] > 1 or self.lin[3].shape[0] > 0

    def laws(self) -> tuple[np.ndarray, ...]:
        """The law arrays in kernel argument order (means .. nonnormal)."""
        return (self.means, self.codes, self.lpar, self.ldiag, self.orow, self.ocol, self.oval, self.nonnormal)


@dataclass(frozen=True, eq=False)
class BatchChain:
    """The kernel arrays of many configurations ("cells") of one error model and domain.

    Attributes
    ----------
    kinds, pmap, cidx : (S,) int
        Per elementary of the folded chain (shared by every cell): its kind (``CONST`` or
        a translation/rotation), the parameter it carries (-1 for a constant) and the index
        of its constant (-1 otherwise).
    vals, c0, s0 : (C, S) float
        Nominal value of each elementary per cell, and its cosine/sine.
    consts : (C, NC, 4, 4) float
        The folded constants per cell.
    J : (C, 6, k) float
        Tool-frame parameter Jacobian per cell.
    fixed : Fixed
        The configuration-independent arrays.
    """

    kinds: np.ndarray
    pmap: np.ndarray
    cidx: np.ndarray
    vals: np.ndarray
    c0: np.ndarray
    s0: np.ndarray
    consts: np.ndarray
    J: np.ndarray
    fixed: Fixed

    @property
    def cells(self) -> int:
        """Number of cells C."""
        return int(self.vals.shape[0])

    def args(self) -> tuple[np.ndarray, ...]:
        """Positional arguments of the cell kernels (the order of :meth:`Compiled.args`, cell axis leading)."""
        f = self.fixed
        return (self.kinds, self.vals, self.c0, self.s0, self.pmap, self.cidx, self.consts, *f.laws(),
                f.dcodes, f.dparams, self.J, *f.lin)

    def count_args(self, *, specialise: bool = True) -> tuple[np.ndarray | int | None, ...]:
        """:meth:`args` for the counting kernel, with the domain's primitive-type arguments
        (:func:`~kinrel.domains.encoding.present_kinds`) after ``dparams``.

        With ``specialise``, ``nonnormal`` is None when every law is normal and a type the
        domain lacks is None: the kernel then compiles without the law quantiles and without
        that type's membership (Numba drops a branch that tests an argument typed None), so a
        first run compiles only what its problem uses. ``specialise=False``: the general
        kernel (every law and type compiled in; the same counts)."""
        a: tuple[np.ndarray | int | None, ...] = self.args()
        i = 7 + len(self.fixed.laws()) - 1  # the chain's 7 arrays, then the laws, nonnormal last
        kinds = present_kinds(self.fixed.dcodes) if specialise else (1,) * len(LANE_KINDS)
        if specialise and not self.fixed.nonnormal.size:
            a = a[:i] + (None,) + a[i + 1:]
        j = i + 3  # nonnormal, dcodes, dparams
        return a[:j] + kinds + a[j:]

    def cell(self, c: int) -> "Compiled":
        """Cell ``c`` as a :class:`Compiled` (views of this batch's arrays, nothing copied)."""
        if not 0 <= c < self.cells:
            raise KinrelError(f"cell: expected an index in 0..{self.cells - 1}, got {c}")
        one = self if self.cells == 1 else BatchChain(
            self.kinds, self.pmap, self.cidx, self.vals[c:c + 1], self.c0[c:c + 1], self.s0[c:c + 1],
            self.consts[c:c + 1], self.J[c:c + 1], self.fixed)
        return Compiled(one.vals[0], one.c0[0], one.s0[0], one.consts[0], one.J[0], one)


@dataclass(frozen=True, eq=False)
class Compiled:
    """The kernel arrays of one configuration: cell 0 of :attr:`batch` (made by :func:`compile_errors`).

    ``vals, c0, s0`` (S,), ``consts`` (NC, 4, 4) and ``J`` (6, k) are that cell's arrays;
    the shared ones are those of ``batch`` and ``batch.fixed``.
    """

    vals: np.ndarray
    c0: np.ndarray
    s0: np.ndarray
    consts: np.ndarray
    J: np.ndarray
    batch: BatchChain

    @property
    def fixed(self) -> Fixed:
        return self.batch.fixed

    @property
    def k(self) -> int:
        """Number of parameters."""
        return self.batch.fixed.k

    @property
    def names(self) -> tuple[str, ...]:
        return self.batch.fixed.names

    @property
    def dcodes(self) -> np.ndarray:
        return self.batch.fixed.dcodes

    @property
    def lin(self) -> LinearDomain:
        return self.batch.fixed.lin

    def args(self) -> tuple[np.ndarray, ...]:
        """Positional arguments shared by every one-configuration kernel (after the kernel's own)."""
        b, f = self.batch, self.batch.fixed
        return (b.kinds, self.vals, self.c0, self.s0, b.pmap, b.cidx, self.consts, *f.laws(),
                f.dcodes, f.dparams, self.J, *f.lin)


def encode_domain(domain: Domain) -> tuple[np.ndarray, np.ndarray]:
    """(codes, params) of a domain, or a clear error for one without a Numba encoding."""
    enc = getattr(domain, "encode", None)
    if enc is None:
        raise KinrelError(f"domain: expected a kinrel domain with encode(), got {type(domain).__name__}")
    codes, params = enc()
    return np.ascontiguousarray(codes, dtype=np.int64), np.ascontiguousarray(params, dtype=np.float64)


def law_arrays(laws: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Codes (k,) and parameters (k, 7) of error laws for :func:`kinrel._numba.special.law_quantile`."""
    k = len(laws)
    codes = np.zeros(k, dtype=np.int64)
    par = np.zeros((k, 7))
    for j, lw in enumerate(laws):
        if isinstance(lw, Normal):
            codes[j], par[j, 0] = NORMAL, lw.sigma
        elif isinstance(lw, Uniform):
            codes[j], par[j, 0] = UNIFORM, lw.half_width
        elif isinstance(lw, TruncatedNormal):
            a, b = lw.lower / lw.sigma, lw.upper / lw.sigma
            codes[j] = TRUNCNORM
            par[j] = [lw.sigma, a, b, sndtr(a), sndtr(b), sndtr(-a), sndtr(-b)]
        elif isinstance(lw, Mixture):
            codes[j] = MIXTURE
            par[j, :5] = [lw.weight, lw.means[0], lw.means[1], lw.sigmas[0], lw.sigmas[1]]
        elif isinstance(lw, GeneralizedNormal):
            codes[j] = GENNORM
            par[j, :3] = [lw.scale, lw.shape, math.lgamma(1.0 / lw.shape)]
        else:  # pragma: no cover - ErrorModel validates its laws
            raise KinrelError(f"error model: law {type(lw).__name__} has no kernel encoding")
    return codes, par


def linear_domain(domain: Domain) -> LinearDomain:
    """The first-order domain of :func:`kinrel.reliability.analytic.linearize` as flat arrays.

    Quadratic blocks ``|Ah (P x - c)|^2 <= 1`` become rows ``M = Ah P`` and offsets
    ``Ah c`` (block b owns rows qptr[b]..qptr[b+1]); interval rows ``lo <= g.x <= hi``.
    This is the set whose Gaussian probability :func:`kinrel.reliability.analytic.probability`
    computes, so the control variate's expectation is known exactly. A domain without an
    analytic form (``linearize`` raises :class:`~kinrel.KinrelError`: a Predicate, absolute
    angles at the gimbal lock) gives empty arrays: the control variate is then unavailable.
    """
    try:
        quads, rows = linearize(domain)
    except KinrelError:
        return (np.zeros((0, 6)), np.zeros(0), np.zeros(1, dtype=np.int64), np.zeros((0, 6)), np.zeros(0), np.zeros(0))
    qM: list[np.ndarray] = []
    qo: list[float] = []
    qptr = [0]
    for q in quads:
        M = np.asarray(q.Ah) @ np.asarray(q.P)
        qM.extend(M)
        qo.extend(np.asarray(q.Ah) @ np.asarray(q.c))
        qptr.append(len(qM))
    rG = [np.asarray(r.g, dtype=float) for r in rows]
    return (
        np.array(qM, dtype=np.float64).reshape(-1, 6), np.array(qo, dtype=np.float64), np.array(qptr, dtype=np.int64),
        np.array(rG, dtype=np.float64).reshape(-1, 6), np.array([r.lo for r in rows], dtype=np.float64),
        np.array([r.hi for r in rows], dtype=np.float64),
    )


def _fixed(errors: ErrorModel, domain: Domain) -> Fixed:
    """The laws, Cholesky factor and domain arrays (independent of the configuration)."""
    k = errors.size
    codes, lpar = law_arrays(errors.laws)
    L = errors.cholesky()
    L = np.where(np.abs(L) < 1e-300, 0.0, L)
    scale = np.where(codes == NORMAL, lpar[:, 0], 1.0)  # sigma on normal rows
    ldiag = np.diag(L) * scale
    orow, ocol = np.nonzero((L != 0.0) & ~np.eye(k, dtype=bool))  # row by row, as the kernels add them
    oval = L[orow, ocol] * scale[orow]
    dcodes, dparams = encode_domain(domain)
    ints = lambda x: np.array(x, dtype=np.int64)  # noqa: E731
    return Fixed(np.asarray(errors.means, dtype=np.float64).copy(), codes, lpar, ldiag, ints(orow), ints(ocol),
                 np.array(oval, dtype=np.float64), ints(np.flatnonzero(codes != NORMAL)), dcodes, dparams,
                 linear_domain(domain), k, tuple(errors.names))


def _elementary(kind: int, v: np.ndarray) -> np.ndarray:
    """The 4x4 transforms (C, 4, 4) of one elementary (translation or rotation) at values v (C,)."""
    T = np.zeros(v.shape + (4, 4))
    T[..., 0, 0] = T[..., 1, 1] = T[..., 2, 2] = T[..., 3, 3] = 1.0
    if kind < 3:
        T[..., kind, 3] = v
    else:
        c, s = np.cos(v), np.sin(v)
        i, j = {RX: (1, 2), RY: (2, 0), RZ: (0, 1)}[kind]
        T[..., i, i], T[..., i, j], T[..., j, i], T[..., j, j] = c, -s, s, c
    return T


def batch_chain(errors: ErrorModel, domain: Domain, q: ArrayLike) -> BatchChain:
    """Compile ``errors`` and ``domain`` at every configuration of ``q`` for the kernels.

    Parameters
    ----------
    errors : ErrorModel
        At least one parameter with a deviation or a mean.
    domain : kinrel.domains.Domain
        The tolerance domain.
    q : array_like (C, n) or (n,)
        Configurations (user joint convention, rad); not checked against the joint limits.

    Returns
    -------
    BatchChain
        C cells; the chain is folded per cell as described in the module notes,
        vectorised over cells.
    """
    model = errors.model
    k = errors.size
    if k == 0:
        raise KinrelError("error model: expected at least one parameter with a deviation or a mean, got none")
    qa = np.asarray(q, dtype=float)
    if qa.ndim not in (1, 2) or qa.shape[-1] != model.n:
        raise KinrelError(f"q: expected configurations of shape (C, {model.n}), got {qa.shape}")
    q2 = np.ascontiguousarray(model.check_joints(qa.reshape(-1, model.n), limits="ignore"))  # finite
    C = q2.shape[0]
    pidx = errors.indices
    mask = np.zeros(len(model.parameter_names), dtype=bool)
    mask[pidx] = True
    ch = model.chain(keep=mask)
    qm = model.to_mechanical(q2)
    where = {int(p): j for j, p in enumerate(pidx)}
    kinds: list[int] = []
    pmap: list[int] = []
    cidx: list[int] = []
    vals: list[np.ndarray] = []
    consts: list[np.ndarray] = []
    # the nominal poses and the tool-frame parameter Jacobian in one pass of the Jacobian kernel
    T_nom, _, J_all = poses_jacobians_checked(model, model.to_mechanical(q2), tool_frame=True)
    acc = invert_transform(T_nom)
    acc_identity = False
    seen: set[int] = set()
    identity = np.broadcast_to(np.eye(4), (C, 4, 4))  # read-only: a product with it is a new array

    def flush() -> None:
        nonlocal acc, acc_identity
        if not acc_identity:
            kinds.append(CONST)
            pmap.append(-1)
            cidx.append(len(consts))
            vals.append(np.zeros(C))
            consts.append(acc)
        acc = identity
        acc_identity = True

    for e in range(ch.size):
        kd = int(ch.kinds[e])
        v = np.full(C, float(ch.values[e]))
        if ch.joints[e] >= 0:
            v = v + qm[:, ch.joints[e]]
        if kd == CONST:
            acc = acc @ ch.consts[ch.const_index[e]]
            acc_identity = False
            continue
        j = where.get(int(ch.params[e]), -1)
        if j < 0:
            acc = acc @ _elementary(kd, v)
            acc_identity = False
            continue
        if j in seen:  # pragma: no cover - every parameter is one elementary
            raise KinrelError(f"error model: parameter {errors.names[j]!r} appears twice in the chain")
        seen.add(j)
        flush()
        kinds.append(kd)
        pmap.append(j)
        cidx.append(-1)
        vals.append(v)
    flush()
    missing = [errors.names[j] for j in range(k) if j not in seen]
    if missing:  # pragma: no cover
        raise KinrelError(f"error model: parameters {missing} are not in the kinematic chain")
    V = np.ascontiguousarray(np.stack(vals, axis=1)) if vals else np.zeros((C, 0))
    Cs = np.ascontiguousarray(np.stack(consts, axis=1)) if consts else np.zeros((C, 1, 4, 4))
    J = np.ascontiguousarray(J_all[..., pidx])
    ints = lambda x: np.array(x, dtype=np.int64)  # noqa: E731
    return BatchChain(ints(kinds), ints(pmap), ints(cidx), V, np.cos(V), np.sin(V), Cs, J, _fixed(errors, domain))


def compile_errors(problem: Problem, errors: ErrorModel | None = None) -> Compiled:
    """Compile ``problem`` (optionally with another error model on the same robot): the one-cell batch."""
    return batch_chain(problem.errors if errors is None else errors, problem.domain, problem.q[None, :]).cell(0)
