"""The error model from data: parameter variances (and chosen covariances) fitted to the
sample covariances of repeated measurements, and their cross-validation.

* :func:`fit_error_model`, :func:`cross_validate_error_model` — generic: parameter
  Jacobians (K, d, m) and sample covariances (K, d, d).
* :func:`fit_robot_error_model`, :func:`cross_validate_robot_error_model` — a robot: the
  exact parameter Jacobians at the measured configurations, parameters by name or group,
  samples in World (registered) or as tool-frame deviations; then the generic fit.

Fitting across configurations needs a common, registered frame (the tracker frame is fixed
while the arm moves, so an unknown rotation would mix into every Jacobian).
"""
from __future__ import annotations

import warnings
from typing import Literal, Sequence

import numpy as np

from kinrel._core.quantiles import normal_quantile
from kinrel._core.validation import KinrelError, KinrelWarning, as_float_array, check_choice, check_probability
from kinrel.geometry.kinematics import parameter_jacobian
from kinrel.geometry.model import RobotModel
from kinrel.measurement._common import _per_configuration
from kinrel.measurement._robot import _configurations, _is_study, _noise_matrix, _sample_list
from kinrel.measurement.covmodel import _cov_inverse, _CovModel, _fit_core
from kinrel.measurement.fitresults import CrossValidation, ErrorModelFit, RobotErrorFit, _term_is_angle
from kinrel.measurement.parameters import _check_names, confounded_groups, resolve_parameters
from kinrel.measurement.registration import _apply_registration, _orientation_deviations
from kinrel.measurement.stattests import _sample_cov, _wishart_deviance

__all__ = [
    "fit_error_model",
    "cross_validate_error_model",
    "fit_robot_error_model",
    "cross_validate_robot_error_model",
]

_FIT_METHODS = {"ml": "ml", "nnls": "nnls"}
_UNCERTAINTY = {"fisher": "fisher", "bootstrap": "bootstrap"}
_NOISE_NAMES = ("noise_x", "noise_y", "noise_z", "noise_rx", "noise_ry", "noise_rz")


def _prepare(jacobians, covariances, n_samples, noise_cov, names, correlated):
    """Checked inputs of the generic fit: J, symmetrised S, ν, N (K, d, d), names, pair indices."""
    J = as_float_array(jacobians, "jacobians", tail=(None, None))
    if J.ndim != 3:
        raise KinrelError(f"jacobians: expected shape (K, d, m), got {J.shape}")
    K, d, m = J.shape
    S = as_float_array(covariances, "covariances", tail=(None, None))
    if S.shape != (K, d, d):
        raise KinrelError(f"covariances: expected shape ({K}, {d}, {d}) to match jacobians, got {S.shape}")
    if not np.allclose(S, np.swapaxes(S, -1, -2), rtol=1e-9, atol=1e-300):
        raise KinrelError("covariances: expected symmetric matrices")
    nn = np.asarray(n_samples)
    if nn.ndim == 0:
        nn = np.full(K, nn)
    try:
        nn_int = nn.astype(np.int64)
    except (TypeError, ValueError):
        raise KinrelError(f"n_samples: expected integers, got {n_samples!r}") from None
    if nn.shape != (K,) or np.any(nn_int != nn) or np.any(nn_int < 2):
        raise KinrelError(f"n_samples: expected {K} integers >= 2 (repeats per configuration), got {n_samples!r}")
    nu = (nn_int - 1).astype(np.float64)
    if noise_cov is None:
        N = np.zeros((K, d, d))
    else:
        N = _per_configuration(as_float_array(noise_cov, "noise_cov", tail=(d, d)), d, K, "noise_cov")
    names = _check_names(names, m)
    pairs = []
    for pr in correlated:
        if len(pr) != 2 or pr[0] not in names or pr[1] not in names or pr[0] == pr[1]:
            raise KinrelError(f"correlated: expected pairs of two different parameter names, got {pr!r}")
        i, j = sorted((names.index(pr[0]), names.index(pr[1])))
        if (i, j) not in pairs:
            pairs.append((i, j))
    return J, 0.5 * (S + np.swapaxes(S, -1, -2)), nu, N, names, pairs


def fit_error_model(
    jacobians,
    covariances,
    n_samples,
    *,
    names: Sequence[str] | None = None,
    noise_cov=None,
    correlated: Sequence[tuple[str, str]] = (),
    method: Literal["ml", "nnls"] = "ml",
    uncertainty: Literal["fisher", "bootstrap"] = "fisher",
    level: float = 0.95,
    n_boot: int = 200,
    seed: int | None = 0,
    units: Sequence[str] | None = None,
    rcond: float = 1e-8,
    max_iter: int = 200,
) -> ErrorModelFit:
    """Estimate parameter variances from measured pose covariances.

    Fits ``Σ_k = J_k Σq J_kᵀ + N_k`` to the sample covariances ``S_k`` of K
    configurations, ``Σq`` diagonal with ``Σq_ii ≥ 0`` plus the covariances of the pairs
    in ``correlated``. The model is linear in ``θ = (Σq_11, …, Σq_mm, Σq_ij…)``.

    * ``"nnls"``: bounded least squares on the unique entries of every ``S_k``, each
      weighted by its Wishart standard deviation ``sqrt((Σ_ij² + Σ_ii Σ_jj)/ν)`` taken
      from a preliminary unweighted fit (two reweighting passes).
    * ``"ml"``: Gaussian (Wishart) maximum likelihood with ``ν_k = n_k − 1``, by
      iteratively reweighted generalised least squares started from the NNLS fit (Fisher
      scoring; bounds kept, step halving). Needs every ``Σ_k`` non-singular (give
      ``noise_cov`` when ``d`` exceeds the Jacobian rank).

    Uncertainty: ``"fisher"`` — standard errors from the inverse Fisher information (ML)
    or the sandwich covariance of the weighted NNLS estimate; ``"bootstrap"`` —
    parametric bootstrap (``n_boot`` Gaussian re-samples of each configuration's repeats
    from the fitted ``Σ_k``, with ``seed``), percentile intervals. Sigma intervals are the
    square roots of the variance intervals clipped at 0.

    Identifiability: the rank of the stacked design matrix (unique entries × θ, columns
    scaled to unit norm); groups of confounded parameters come from its null space
    (:func:`confounded_groups`). Their variances are not unique: their standard errors
    are inf and the TOML marks them.

    Parameters
    ----------
    jacobians : array_like, shape (K, d, m)
        Parameter Jacobians ``J_k`` at the K measured configurations (d = 3 or 6).
    covariances : array_like, shape (K, d, d)
        Sample covariances ``S_k`` (n − 1 normalisation), SI units.
    n_samples : int or array_like of int, shape (K,)
        Number of repeats behind each ``S_k``.
    names : sequence of str, length m, optional
    noise_cov : array_like, shape (d, d) or (K, d, d), optional
        Measurement-noise covariance (known), added to the model.
    correlated : sequence of (str, str)
        Pairs of parameters whose covariance is also fitted.
    method : {"ml", "nnls"}
    uncertainty : {"fisher", "bootstrap"}
    level : float
        Interval level.
    n_boot : int
        Bootstrap replicates.
    seed : int or None
        Bootstrap seed.
    units : sequence of str, optional
        Parameter units for the TOML comments.
    rcond : float
        Relative singular-value threshold of the identifiability analysis.
    max_iter : int
        Iteration cap of the ML fit.

    Returns
    -------
    ErrorModelFit
    """
    method = check_choice(method, "method", _FIT_METHODS)
    uncertainty = check_choice(uncertainty, "uncertainty", _UNCERTAINTY)
    level = check_probability(level, "level")
    J, S, nu, N, names, pairs = _prepare(jacobians, covariances, n_samples, noise_cov, names, correlated)
    K, d, m = J.shape
    if units is not None:
        units = tuple(str(u) for u in units)
        if len(units) != m:
            raise KinrelError(f"units: expected {m} units (one per parameter), got {len(units)}")
    model = _CovModel(J, S, nu, N, pairs)
    tnames = list(names) + [f"{names[i]}:{names[j]}" for i, j in pairs]
    rank, groups, ident_t = confounded_groups(model.A, tnames, rcond=rcond)
    theta, it, conv = _fit_core(model, method, max_iter)
    z = normal_quantile(level)
    if uncertainty == "fisher":
        if method == "ml":
            cov_t = _cov_inverse(model.fisher(theta), ident_t)
        else:
            B, meat = model.sandwich_nnls(theta)
            Binv = _cov_inverse(B, ident_t)
            Bf = np.where(np.isfinite(Binv), Binv, 0.0)
            cov_t = Bf @ meat @ Bf
            dg = np.diag(cov_t).copy()
            dg[~ident_t] = np.inf
            np.fill_diagonal(cov_t, dg)
        se_t = np.sqrt(np.clip(np.diag(cov_t), 0, None))
        lo_v = np.maximum(theta[:m] - z * se_t[:m], 0.0)
        hi_v = theta[:m] + z * se_t[:m]
        intervals = np.stack([np.sqrt(lo_v), np.sqrt(hi_v)], axis=1)
    else:
        n_boot = int(n_boot)
        if n_boot < 10:
            raise KinrelError(f"n_boot: expected at least 10 replicates, got {n_boot}")
        rng = np.random.default_rng(seed)
        Sig = model.sigma(theta)
        w, V = np.linalg.eigh(Sig)
        root = V * np.sqrt(np.clip(w, 0, None))[:, None, :]  # Sig = root root^T
        nk = (nu + 1).astype(int)
        boots = np.empty((n_boot, model.t))
        for bidx in range(n_boot):
            Sb = np.empty_like(S)
            for k in range(K):
                Sb[k] = _sample_cov(rng.standard_normal((nk[k], d)) @ root[k].T)[2]
            mb = _CovModel(J, Sb, nu, N, pairs)
            try:
                boots[bidx] = _fit_core(mb, method, max_iter)[0]
            except KinrelError:
                boots[bidx] = np.nan
        se_t = np.nanstd(boots, axis=0, ddof=1)
        se_t[~ident_t] = np.inf
        sig_b = np.sqrt(np.clip(boots[:, :m], 0, None))
        q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
        intervals = np.nanpercentile(sig_b, q, axis=0).T
        intervals[~ident_t[:m]] = [0.0, np.inf]
    se_t = np.where(ident_t, se_t, np.inf)
    var = np.clip(theta[:m], 0, None)
    sig = np.sqrt(var)
    intervals = np.where(ident_t[:m, None], intervals, np.array([0.0, np.inf]))
    Q = np.diag(var)
    corr = []
    for p, (i, j) in enumerate(pairs):
        c = theta[m + p]
        Q[i, j] = Q[j, i] = c
        denom = sig[i] * sig[j]
        corr.append((names[i], names[j], float(c / denom) if denom > 0 else float("nan"), float(se_t[m + p])))
    if pairs and np.linalg.eigvalsh(Q)[0] < -1e-12 * max(np.max(var), 1e-300):
        warnings.warn("fitted parameter covariance is not positive semi-definite (|correlation| > 1 somewhere)",
                      KinrelWarning, stacklevel=2)
    if method == "ml" and not conv:
        warnings.warn(f"ML fit did not converge in {max_iter} iterations", KinrelWarning, stacklevel=2)
    return ErrorModelFit(
        names=names, sigmas=sig, variances=var, variance_se=se_t[:m], sigma_intervals=intervals,
        covariance=Q, correlations=tuple(corr), method=method, uncertainty=uncertainty, level=level,
        rank=rank, confounded=groups, identifiable=ident_t[:m] & np.array(
            [all(names[i] not in g for g in groups) for i in range(m)]),
        deviance=model.deviance(theta), deviance_df=int(K * d * (d + 1) // 2 - rank), iterations=it,
        converged=conv, units=units or (),
    )


def cross_validate_error_model(
    jacobians,
    covariances,
    n_samples,
    *,
    noise_cov=None,
    correlated: Sequence[tuple[str, str]] = (),
    names: Sequence[str] | None = None,
    method: Literal["ml", "nnls"] = "ml",
    folds: int | None = None,
    seed: int | None = 0,
    max_iter: int = 200,
) -> CrossValidation:
    """Cross-validate the error-model fit over configurations.

    Parameters
    ----------
    jacobians, covariances, n_samples, noise_cov, correlated, names, method, max_iter
        As in :func:`fit_error_model`.
    folds : int, optional
        Number of folds (default: K, leave one configuration out). Configurations are
        assigned to folds by a permutation drawn with ``seed``.
    seed : int or None

    Returns
    -------
    CrossValidation
    """
    method = check_choice(method, "method", _FIT_METHODS)
    J, S, nu, N, names, pairs = _prepare(jacobians, covariances, n_samples, noise_cov, names, correlated)
    K, d, _ = J.shape
    nf = K if folds is None else int(folds)
    if not (2 <= nf <= K):
        raise KinrelError(f"folds: expected an integer in [2, {K}], got {folds!r}")
    if nf == K:
        fold = np.arange(K)
    else:
        perm = np.random.default_rng(seed).permutation(K)
        fold = np.empty(K, dtype=np.int64)
        fold[perm] = np.arange(K) % nf
    dev = np.empty(K)
    trerr = np.empty(K)
    for f in range(nf):
        test = fold == f
        train = ~test
        mtrain = _CovModel(J[train], S[train], nu[train], N[train], pairs)
        theta = _fit_core(mtrain, method, max_iter)[0]
        Sig = _CovModel(J[test], S[test], nu[test], N[test], pairs).sigma(theta)
        dev[test] = _wishart_deviance(Sig, S[test], nu[test])
        trace_s = np.trace(S[test], axis1=-2, axis2=-1)
        trerr[test] = (np.trace(Sig, axis1=-2, axis2=-1) - trace_s) / trace_s
    return CrossValidation(fold, dev, trerr, d * (d + 1) / 2.0)


def _fit_inputs(model, configurations, samples, parameters, noise_cov, frame, registration):
    """The generic fit's inputs for a robot: Jacobians restricted to the named parameters (plus
    one column per fitted noise term), the sample covariances and the noise covariance."""
    if _is_study(model):
        model = model.model
    if not isinstance(model, RobotModel):
        raise KinrelError(f"model: expected a RobotModel or a Study, got {type(model).__name__}")
    frame = check_choice(frame, "frame", ("world", "tool"))
    names = resolve_parameters(model, parameters)
    Q = _configurations(model, configurations)
    K = Q.shape[0]
    X = _sample_list(samples, K, "samples")
    d = X[0].shape[1]
    if registration is not None:
        if frame != "world":
            raise KinrelError("registration: only for samples measured in a frame registered to World (frame='world')")
        X = [_apply_registration(registration, x) for x in X]
    J = parameter_jacobian(model, Q, frame=frame)[:, :d, :][:, :, [model.parameter_index[n] for n in names]]
    S = np.empty((K, d, d))
    ns = np.empty(K, dtype=np.int64)
    for k, x in enumerate(X):
        dev = np.array(x)
        if frame == "world" and d == 6:
            dev[:, 3:] = _orientation_deviations(x[:, 3:])
        S[k] = _sample_cov(dev)[2]
        ns[k] = x.shape[0]
    noise_names: tuple[str, ...] = ()
    N = None
    if isinstance(noise_cov, str):
        if noise_cov != "fit":
            raise KinrelError(f"noise_cov: expected a (d, d) covariance, None or 'fit', got {noise_cov!r}")
        noise_names = _NOISE_NAMES[:d]
        J = np.concatenate([J, np.broadcast_to(np.eye(d), (K, d, d))], axis=2)
    elif noise_cov is not None:
        N = _noise_matrix(noise_cov, d, K)
    units = tuple("rad" if _term_is_angle(n) else "m" for n in names + noise_names)
    return model, names, noise_names, frame, Q, J, S, ns, N, d, units


def fit_robot_error_model(
    model,
    configurations,
    samples,
    *,
    parameters,
    noise_cov=None,
    frame: Literal["world", "tool"] = "world",
    registration=None,
    correlated: Sequence[tuple[str, str]] = (),
    method: Literal["ml", "nnls"] = "ml",
    uncertainty: Literal["fisher", "bootstrap"] = "fisher",
    level: float = 0.95,
    n_boot: int = 200,
    seed: int | None = 0,
    rcond: float = 1e-8,
    max_iter: int = 200,
) -> RobotErrorFit:
    """Fit the sigmas (and chosen correlations) of robot parameters to repeated measurements.

    At each configuration ``q_k`` the sample covariance ``S_k`` of the repeated measurements
    is modelled as ``J_k Σq J_kᵀ + N`` with ``J_k`` the exact parameter Jacobian
    (:func:`kinrel.geometry.parameter_jacobian`, position rows — and orientation rows for
    6-column samples — in the frame of the samples) restricted to ``parameters``; the fit
    is :func:`kinrel.measurement.fit_error_model`. Identifiability is reported by name
    (:attr:`RobotErrorFit.confounded`).

    Parameters
    ----------
    model : RobotModel or Study
    configurations : array_like, shape (K, n)
        Joint angles (rad, the model's user convention).
    samples : sequence of K arrays, shape (n_k, 3) or (n_k, 6)
        ``frame="world"``: measured tool points (m) in World, optionally followed by the
        measured W,P,R angles (rad). ``frame="tool"``: deviation vectors ``(dp, dw)`` in
        the nominal tool frame (m, rad).
    parameters : str or sequence of str
        Parameter names and/or groups (see :func:`resolve_parameters`).
    noise_cov : array_like, shape (d, d) or (K, d, d), or "fit", optional
        Known measurement-noise covariance in the frame of the samples, or ``"fit"`` to
        estimate one variance per axis of that frame (terms ``noise_x, noise_y, noise_z``
        [, ``noise_rx`` ...]). Needed by ``method="ml"`` when a Jacobian leaves an axis
        without variance (e.g. a planar arm).
    frame : {"world", "tool"}
    registration : array_like, shape (4, 4), optional
        Measurement frame -> World, applied to world-frame samples first.
    correlated : sequence of (str, str)
        Parameter pairs whose covariance is also fitted.
    method, uncertainty, level, n_boot, seed, rcond, max_iter
        As in :func:`kinrel.measurement.fit_error_model`.

    Returns
    -------
    RobotErrorFit
    """
    model, names, noise_names, frame, Q, J, S, ns, N, d, units = _fit_inputs(
        model, configurations, samples, parameters, noise_cov, frame, registration)
    fit = fit_error_model(J, S, ns, names=names + noise_names, noise_cov=N, correlated=correlated, method=method,
                          uncertainty=uncertainty, level=level, n_boot=n_boot, seed=seed, units=units, rcond=rcond,
                          max_iter=max_iter)
    return RobotErrorFit(fit, model.name, names, noise_names, frame, d, Q, ns)


def cross_validate_robot_error_model(
    model,
    configurations,
    samples,
    *,
    parameters,
    noise_cov=None,
    frame: Literal["world", "tool"] = "world",
    registration=None,
    correlated: Sequence[tuple[str, str]] = (),
    method: Literal["ml", "nnls"] = "ml",
    folds: int | None = None,
    seed: int | None = 0,
    max_iter: int = 200,
) -> CrossValidation:
    """Held-out configurations: refit without each fold and score the left-out ones.

    Arguments as in :func:`fit_robot_error_model`; ``folds`` (default K: leave one
    configuration out) and ``seed`` as in :func:`kinrel.measurement.cross_validate_error_model`.

    Returns
    -------
    CrossValidation
        Held-out Wishart deviances (about ``d(d+1)/2`` each for a good model) and relative
        trace errors, in configuration order.
    """
    model, names, noise_names, frame, Q, J, S, ns, N, d, _ = _fit_inputs(
        model, configurations, samples, parameters, noise_cov, frame, registration)
    return cross_validate_error_model(J, S, ns, noise_cov=N, correlated=correlated, names=names + noise_names,
                                      method=method, folds=folds, seed=seed, max_iter=max_iter)
