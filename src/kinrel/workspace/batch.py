"""The batch engine: reliability at many configurations at once (maps, paths, selection).

* :func:`evaluate_configurations` — first-order R, its position / orientation parts, the
  sigmas and the dexterity measures at m configurations, one vectorised propagation.
* :func:`sampled_reliability` — exact-kinematics R of many cells to a target half-width.
  Control variate (``cv``): Y = 1{exact pose in Omega}, C = 1{J e in Omega_lin},
  E[C] = the analytic value; estimate ``Y - b (C - R_lin)`` with the optimal b and the
  interval of :func:`kinrel.reliability.montecarlo.cv` (residual variance, honest floor from
  the Wilson bound on the discordance rate when fewer than 30 discordant samples were seen,
  plus ``|b|`` times the analytic error bound). Cells whose first-order model is accurate
  stop after 4096 samples (the least that certifies +-1e-3 when no discordant sample is
  seen); the others get more, in blocks of 1024, in later rounds. Plain Monte Carlo
  (``mc``): Wilson interval. All cells go through one call of
  :func:`kinrel.reliability.montecarlo.count_cells` per round (the fused kernel, with each
  cell's own chain arrays from :func:`kinrel.reliability.montecarlo.batch_chain`), so a
  cell's counts equal those of its own compiled problem for the same key.
* :func:`cell_reliability` — both, as a map cell or a path point needs them.
* Stream keys (:func:`cell_keys`: cell ``i`` uses child ``i`` of ``SeedSequence(seed)``),
  seeds, the picklable error model shipped to Dask workers and run fingerprints.
* The CSV encoding shared by map cells and path points (:func:`write_comment`, :func:`csv_float`).

Entry points of the workspace layer (maps, selection, trajectories) check and convert
their inputs once; the functions here that say *checked* trust what they are given.
"""
from __future__ import annotations

import json
import math
from typing import IO, Any

import numpy as np

from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_positive
from kinrel.geometry.kinematics import condition_number, singularity_distances
from kinrel.geometry.model import RobotModel
from kinrel.reliability.montecarlo import BatchChain, batch_chain, count_cells
from kinrel.reliability.montecarlo.estimators import cv_statistics
from kinrel.reliability.montecarlo.stopping import normal_quantile, wilson_bounds
from kinrel.uncertainty.errormodel import ErrorModel
from kinrel.uncertainty.propagation import propagate

__all__ = [
    "METHODS",
    "BLOCK",
    "LIMITING",
    "evaluate_configurations",
    "evaluate_checked",
    "sampled_reliability",
    "cell_reliability",
    "cell_keys",
    "resolve_seed",
    "check_method",
    "check_half_width",
    "PortableErrors",
    "fingerprint",
    "domain_parts",
    "write_comment",
    "csv_float",
]

METHODS = ("analytic", "cv", "mc")
BLOCK = 1024  # samples per kernel task (the granularity of the sequential rounds)
LIMITING = ("position", "orientation")  # names of the limiting factor codes 0, 1


# ============================================================== checks, seeds, keys
def domain_parts(domain):
    """(position part, orientation part) of a tolerance domain; None where there is none.

    Coupled (mixed) constraints belong to neither part; they only enter the full R.
    """
    import kinrel.domains as dm

    if isinstance(domain, dm.Product):
        return domain.position, domain.orientation
    if isinstance(domain, dm.Intersection):
        pos = [d for d in domain.domains if d.kind == "position"]
        ori = [d for d in domain.domains if d.kind == "orientation"]
        for d in domain.domains:
            if isinstance(d, (dm.Product, dm.Intersection)):
                p, o = domain_parts(d)
                pos += [p] if p is not None else []
                ori += [o] if o is not None else []
        mk = lambda ds: None if not ds else (ds[0] if len(ds) == 1 else dm.Intersection(*ds))  # noqa: E731
        return mk(pos), mk(ori)
    kind = getattr(domain, "kind", "pose")
    if kind == "position":
        return domain, None
    if kind == "orientation":
        return None, domain
    return None, None


def cell_keys(seed_entropy: int, cells: np.ndarray) -> np.ndarray:
    """64-bit stream keys of cells (flat indices): child ``i`` of ``SeedSequence(seed_entropy)``.

    Parameters
    ----------
    seed_entropy : int
        The seed (or the recorded entropy of a ``seed=None`` run).
    cells : (m,) int
        Flat cell (or waypoint) indices.

    Returns
    -------
    (m,) uint64
    """
    out = np.empty(len(cells), dtype=np.uint64)
    for j, i in enumerate(np.asarray(cells, dtype=np.int64)):
        out[j] = np.random.SeedSequence(int(seed_entropy), spawn_key=(int(i),)).generate_state(1, dtype=np.uint64)[0]
    return out


def resolve_seed(seed) -> int:
    """An integer entropy for ``seed`` (a fresh one for None), recorded in results."""
    if seed is None:
        return int(np.random.SeedSequence().entropy)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise KinrelError(f"seed: expected an integer >= 0 or None, got {seed!r}")
    return int(seed)


def check_method(method: str) -> str:
    """``method`` if it is one of :data:`METHODS` (the error lists them)."""
    return check_choice(method, "method", METHODS)


def check_half_width(h) -> float:
    """A target half-width in (0, 0.5) as a float."""
    h = check_positive(h, "ci_half_width")
    if h >= 0.5:
        raise KinrelError(f"ci_half_width: expected a number in (0, 0.5), got {h:g}")
    return h


# ================================================================== CSV encoding
def csv_float(v) -> str:
    """A float as a CSV field: its exact ``repr``, empty for NaN / infinite (not applicable)."""
    return "" if not np.isfinite(v) else repr(float(v))


def write_comment(fh: IO[str], title: str, payload: Any) -> None:
    """Write the ``# title: {json}`` first line of a kinrel CSV.

    A real comment line (not a quoted CSV field), so ``pandas.read_csv(path, comment="#")``
    and ``numpy.loadtxt`` skip it; ``json.dumps`` keeps it on one line. It ends with
    ``\\r\\n`` like the rows the ``csv`` module writes.
    """
    fh.write(f"# {title}: {json.dumps(payload)}\r\n")


# ============================================================================ model I/O
class PortableErrors:
    """A picklable wrapper of an :class:`ErrorModel` (its model holds mapping proxies).

    ``PortableErrors(errors).errors`` rebuilds an equal error model after pickling; used to
    ship the problem to Dask workers once per run.
    """

    def __init__(self, errors: ErrorModel):
        self.errors = errors

    def __reduce__(self):
        e = self.errors
        m = e.model
        state = {f: getattr(m, f) for f in ("name", "convention", "a", "d", "alpha", "offset", "beta", "origins",
                                            "axes", "base", "tool", "limits", "coupling", "joint_convention",
                                            "description", "ik")}
        state["configurations"] = {k: np.asarray(v) for k, v in m.configurations.items()}
        if m.convention != "frame":
            state["origins"] = state["axes"] = None
        else:
            for f in ("a", "d", "alpha", "offset", "beta"):
                state[f] = None
        return (_rebuild_errors, (state, e.names, np.asarray(e.means), tuple(e.laws), np.asarray(e.correlation),
                                  tuple(sorted(e.per_move))))


def _rebuild_errors(state, names, means, laws, corr, per_move):
    model = RobotModel(**state)
    return PortableErrors(ErrorModel(model, tuple(names), means, tuple(laws), corr, frozenset(per_move)))


def fingerprint(errors: ErrorModel, domain) -> dict:
    """A JSON-ready description of an error model and a domain (for run manifests)."""
    m = errors.model
    return {
        "robot": m.summary(),
        "tool": np.round(np.asarray(m.tool), 15).tolist(),
        "base": np.round(np.asarray(m.base), 15).tolist(),
        "parameters": errors.table(),
        "correlation": np.asarray(errors.correlation).tolist(),
        "per_move": sorted(errors.per_move),
        "domain": domain.to_dict() if hasattr(domain, "to_dict") else repr(domain),
    }


# ======================================================================= analytic cells
def evaluate_configurations(errors: ErrorModel, domain, q, *, singularities: bool = True, parts: bool = True) -> dict:
    """First-order reliability and dexterity measures at configurations ``q`` (the public entry).

    Parameters
    ----------
    q : (..., n) array_like
        Configurations (user convention, rad), checked here (finite, trailing size n) and
        flattened to (m, n); no limit check.
    errors, domain, singularities, parts
        As for :func:`evaluate_checked`, which does the work.

    Returns
    -------
    dict of arrays, leading shape (m,)
        See :func:`evaluate_checked`.
    """
    n = errors.model.n
    q = np.ascontiguousarray(as_float_array(q, "q", tail=(n,)).reshape(-1, n))
    return evaluate_checked(errors, domain, q, singularities=singularities, parts=parts)


def evaluate_checked(errors: ErrorModel, domain, q: np.ndarray, *, singularities: bool = True, validity: bool = False,
                     parts: bool = True) -> dict:
    """:func:`evaluate_configurations` on configurations already checked by an entry point.

    Parameters
    ----------
    errors : ErrorModel
        All-normal error model (the analytic probability needs Gaussian laws).
    domain : Domain
        Tolerance on the pose deviation ``(dp, dw)`` in the nominal tool frame.
    q : (m, n) float64, C-contiguous, finite
        Configurations (user convention, rad); no limit check.
    singularities : bool
        Also compute the condition number and the singularity distances.
    parts : bool
        Also compute the position-only / orientation-only reliabilities, the limiting
        factor and the sigmas (False: only R, for optimisers).

    Returns
    -------
    dict of arrays, leading shape (m,)
        ``reliability``, ``failure_probability``, ``analytic_error``,
        ``position_reliability``, ``orientation_reliability`` (1.0 where the domain has no
        such part), ``limiting`` (0 position, 1 orientation), ``position_sigma`` (m, 3) and
        ``orientation_sigma`` (m, 3) per tool axis, ``position_sigma_max`` and
        ``orientation_sigma_max`` (square roots of the largest eigenvalues),
        with ``validity`` ``first_order_shift`` (second-order minus first-order R: the
        validity indicator, :mod:`kinrel.reliability.analytic.secondorder`; it costs several
        times the first-order work, so it is off by default), and with
        ``singularities``: ``condition_number``, ``sigma_min``, ``elbow``, ``wrist``,
        ``shoulder`` (NaN where the robot has no closed form).
    """
    from kinrel.reliability.analytic.gaussian import probability_batch

    errors.require_gaussian("the analytic map")
    m = q.shape[0]
    out: dict = {}
    if m == 0:
        return _empty_eval(singularities)
    d = propagate(errors, q, limits="ignore")
    full = probability_batch(domain, d.mean, d.cov)
    out["reliability"] = full.reliability
    out["failure_probability"] = full.failure_probability
    out["analytic_error"] = full.error
    if not parts:
        return out
    pos, ori = domain_parts(domain)
    rp = probability_batch(pos, d.mean, d.cov).reliability if pos is not None else np.ones(m)
    ro = probability_batch(ori, d.mean, d.cov).reliability if ori is not None else np.ones(m)
    out["position_reliability"] = rp
    out["orientation_reliability"] = ro
    out["limiting"] = np.where(rp <= ro, 0, 1).astype(np.int8)
    out["position_sigma"] = d.position_sigma
    out["orientation_sigma"] = d.orientation_sigma
    if validity:  # second-order minus first-order R: the validity indicator's shift (the envelope layer)
        from kinrel.reliability.analytic.secondorder import first_order_shift_batch

        out["first_order_shift"] = first_order_shift_batch(errors, domain, q, full.reliability)
    out["position_sigma_max"] = np.sqrt(np.clip(np.linalg.eigvalsh(d.position_cov)[..., -1], 0, None))
    out["orientation_sigma_max"] = np.sqrt(np.clip(np.linalg.eigvalsh(d.orientation_cov)[..., -1], 0, None))
    if singularities:
        model = errors.model
        out["condition_number"] = condition_number(model, q)
        sd = singularity_distances(model, q)
        out["sigma_min"] = sd.sigma_min
        for k in ("elbow", "wrist", "shoulder"):
            v = getattr(sd, k)
            out[k] = np.full(m, np.nan) if v is None else v
    return out


#: The (m,) float fields of :func:`evaluate_checked` (``parts=True``) and its dexterity fields
#: (``first_order_shift`` joins them with ``validity``).
FLOAT_FIELDS = ("reliability", "failure_probability", "analytic_error", "position_reliability",
                "orientation_reliability", "position_sigma_max", "orientation_sigma_max")


SING_FIELDS = ("condition_number", "sigma_min", "elbow", "wrist", "shoulder")


def _empty_eval(singularities):
    out = {k: np.zeros(0) for k in FLOAT_FIELDS}
    out["limiting"] = np.zeros(0, np.int8)
    out["position_sigma"] = np.zeros((0, 3))
    out["orientation_sigma"] = np.zeros((0, 3))
    if singularities:
        out.update({k: np.zeros(0) for k in SING_FIELDS})
    return out


def _blocks_needed(cnt, n, r_lin, bias, h, z, linear, horizon: int = 64) -> np.ndarray:
    """Fewest extra blocks after which the predicted half-width meets ``h``.

    The prediction scales the observed counts with the sample size (rates unchanged) and
    re-evaluates the same interval, so the honest floor (which shrinks like 1/N, not
    1/sqrt(N)) is not over-extrapolated; beyond ``horizon`` blocks the usual
    (half-width / target)^2 rule takes over.
    """
    n = n.astype(float)
    ks = np.arange(1, horizon + 1, dtype=float)
    n2 = n[:, None] + BLOCK * ks[None, :]
    f = n2 / n[:, None]
    c = cnt.astype(float)
    if linear:
        _, hs, b, _, _ = cv_statistics(c[:, 0:1] * f, c[:, 1:2] * f, c[:, 2:3] * f, n2, r_lin[:, None], z)
        hw = hs + bias[:, None]
    else:
        lo, hi = wilson_bounds(c[:, 0:1] * f, n2, z)
        hw = 0.5 * (hi - lo)
    ok = hw <= h
    first = np.where(ok.any(axis=1), np.argmax(ok, axis=1) + 1, 0)
    far = first == 0
    if far.any():
        hw0 = hw[far, -1]
        tgt = np.maximum(h - bias[far], 1e-300)
        need = n2[far, -1] * (hw0 / tgt) ** 2 * 1.1
        first[far] = horizon + np.ceil(np.maximum(need - n2[far, -1], BLOCK) / BLOCK)
    return first.astype(np.int64)


def sampled_reliability(bc: BatchChain, keys, r_lin, r_err, *, method: str = "cv", ci_half_width: float = 1e-3,
                        confidence: float = 0.95, min_samples: int = 4096, max_samples: int = 1 << 22) -> dict:
    """Exact-kinematics R at every cell to a target half-width (control variate or plain MC).

    Rounds: every open cell gets ``min_samples``; cells above the target then get the
    fewest whole blocks after which the interval, re-evaluated with the observed rates,
    meets the target; repeated until all meet it or hit ``max_samples``. Deterministic for
    the given keys.

    Returns
    -------
    dict of (C,) arrays: ``reliability``, ``half_width``, ``samples``, ``discordant``
    (cv), ``met`` (bool).
    """
    C = bc.cells
    z = normal_quantile(confidence)
    h = check_half_width(ci_half_width)
    linear = method == "cv"
    n = np.zeros(C, dtype=np.int64)
    cnt = np.zeros((C, 3), dtype=np.int64)
    est = np.full(C, np.nan)
    hw = np.full(C, np.inf)
    disc = np.zeros(C)
    met = np.zeros(C, dtype=bool)
    add = np.full(C, max(1, math.ceil(min_samples / BLOCK)), dtype=np.int64)
    todo = np.arange(C)
    r_lin = np.asarray(r_lin, float)
    r_err = np.asarray(r_err, float)
    while todo.size:
        cells = np.repeat(todo, add[todo])
        first = np.concatenate([n[c] + BLOCK * np.arange(add[c]) for c in todo]) if todo.size else np.zeros(0, int)
        blocks = np.stack([cells, first, np.full(cells.size, BLOCK)], axis=1)
        out = count_cells(bc, keys, blocks, linear=linear)[:, :3]
        np.add.at(cnt, cells, out)
        n[todo] += BLOCK * add[todo]
        t = todo
        if linear:
            e, hs, b, _, d = cv_statistics(cnt[t, 0], cnt[t, 1], cnt[t, 2], n[t], r_lin[t], z)
            bias = np.abs(b) * r_err[t]
            disc[t] = d
        else:
            e = cnt[t, 0] / n[t]
            lo, hi = wilson_bounds(cnt[t, 0].astype(float), n[t].astype(float), z)
            hs = 0.5 * (hi - lo)
            bias = np.zeros(t.size)
        est[t] = np.clip(e, 0.0, 1.0)
        hw[t] = hs + bias
        ok = hw[t] <= h
        met[t] = ok
        target_s = h - bias
        stuck = (~ok) & ((target_s <= 0) | (n[t] >= max_samples))
        go = ~ok & ~stuck
        more = _blocks_needed(cnt[t], n[t], r_lin[t], bias, h, z, linear)
        more = np.minimum(more, np.maximum((max_samples - n[t]) // BLOCK, 1))
        add[t] = more
        todo = t[go]
    return {"reliability": est, "half_width": hw, "samples": n, "discordant": disc, "met": met}


def cell_reliability(errors: ErrorModel, domain, q: np.ndarray, cells: np.ndarray, *, method: str,
                     ci_half_width: float, seed_entropy: int, max_samples: int = 1 << 22,
                     validity: bool = False) -> dict:
    """R of checked configurations as a map cell or a path point reports it.

    The first-order measures of :func:`evaluate_checked`; for ``method`` ``"cv"``/``"mc"``
    the exact-kinematics R of :func:`sampled_reliability` replaces ``reliability``,
    ``failure_probability`` and ``half_width``, with item ``cells[i]``'s stream key.

    Parameters
    ----------
    errors : ErrorModel
    domain : Domain
    q : (m, n) float64, C-contiguous, finite
        Checked configurations (user convention, rad).
    cells : (m,) int
        Flat item indices (map cells, path points): the stream of each.
    method : {"analytic", "cv", "mc"}
    ci_half_width : float
        Checked target half-width of the sampled methods.
    seed_entropy : int
    max_samples : int
    validity : bool
        Also the first-order validity layer ``first_order_shift`` (see :func:`evaluate_checked`).

    Returns
    -------
    dict of arrays, leading shape (m,)
        The fields of :func:`evaluate_checked` plus ``analytic`` (first-order R),
        ``half_width`` (the analytic error bound, or the sampled 95 % half-width) and
        ``samples`` (int64, 0 for ``analytic``).
    """
    ev = evaluate_checked(errors, domain, q, validity=validity)
    ev["analytic"] = ev["reliability"].copy()
    ev["half_width"] = ev["analytic_error"].copy()
    ev["samples"] = np.zeros(q.shape[0], np.int64)
    if method != "analytic":
        s = sampled_reliability(batch_chain(errors, domain, q), cell_keys(seed_entropy, cells), ev["analytic"],
                                ev["analytic_error"], method=method, ci_half_width=ci_half_width,
                                max_samples=max_samples)
        ev["reliability"] = s["reliability"]
        ev["failure_probability"] = 1.0 - s["reliability"]
        ev["half_width"] = s["half_width"]
        ev["samples"] = s["samples"]
    return ev
