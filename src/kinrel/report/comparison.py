"""Comparisons: estimators against each other, the pose variance by parameter, model against measurement.

* :func:`method_comparison` — R with 95 % intervals for each estimator and target (the
  paper's Figure 11); :func:`convergence` — R and its interval against the sample count;
* :func:`importance_factors` — which parameters drive the pose variance;
* :func:`measured_vs_model` and :func:`variance_comparison` — measured vs model error
  ellipses and variances (Figures 15, 16).

Inputs are SI (m, m^2) in the nominal tool frame; the axes show mm.
"""
from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from kinrel._core.validation import KinrelError
from kinrel.report.clouds import ellipse_parameters
from kinrel.report.style import (
    AXIS_NAMES,
    ELLIPSE_COLOR,
    MM,
    NOMINAL_COLOR,
    OKABE_ITO,
    as_samples,
    figure_axes,
    new_figure,
    plane_axes,
    position_cov,
    square_limits,
    styled,
)

__all__ = ["method_comparison", "convergence", "importance_factors", "measured_vs_model", "variance_comparison",
           "sigma_ratio"]


# ----------------------------------------------------------------------------- estimators
def _as_record(r) -> dict:
    if isinstance(r, Mapping):
        return {"target": str(r.get("target", "target")), "method": str(r["method"]),
                "reliability": float(r["reliability"]), "ci": r.get("ci"), "samples": r.get("samples"),
                "history": r.get("history", ())}
    return {"target": str(getattr(r, "target", "target")), "method": str(r.method),
            "reliability": float(r.reliability), "ci": getattr(r, "ci", None),
            "samples": getattr(r, "samples", None), "history": getattr(r, "history", ())}


@styled
def method_comparison(results: Iterable, *, r_min: float | None = None, title: str | None = None,
                      annotate: bool = True, reference: str = "analytic") -> Figure:
    """Failure probability 1 − R with its 95 % interval for every estimator and target (the paper's Figure 11).

    Reliabilities near 1 differ in the third or fourth decimal; on a linear R axis the
    Monte Carlo intervals (±0.001) are smaller than the markers. The left panel draws
    1 − R on a log axis (the interval of 1 − R is ``[1 − high, 1 − low]``); the right panel
    the difference of each method from ``reference`` (in units of 10⁻³) with the interval
    of that difference, so that a first-order error shows as a bar that misses zero.

    Parameters
    ----------
    results : iterable of ReliabilityResult or mapping
        Each with ``target``, ``method``, ``reliability`` and ``ci`` (None for methods
        without an interval, drawn as a marker only).
    r_min : float, optional
        A required reliability, drawn as the dashed line ``1 − r_min``.
    title : str, optional
    annotate : bool
        Print each 1 − R (3 significant digits) next to its marker.
    reference : str
        The method the right panel subtracts (skipped when it did not run).

    Returns
    -------
    matplotlib.figure.Figure
        Axes 0: one marker line per method (``gid="R:<method>"``, y data 1 − R) and, for
        methods with intervals, one error-bar container (label ``"<method>"``) whose bars
        span ``[1 − high, 1 − low]``. Axes 1 (when ``reference`` ran and another method has
        an interval): ``gid="diff:<method>"`` markers at ``R − R_reference`` (×10³).
    """
    recs = [_as_record(r) for r in results]
    if not recs:
        raise KinrelError("results: expected at least one result, got none")
    targets = list(dict.fromkeys(r["target"] for r in recs))
    methods = list(dict.fromkeys(r["method"] for r in recs))
    ref = {r["target"]: r["reliability"] for r in recs if r["method"] == reference}
    others = [m for m in methods if m != reference and any(r["ci"] is not None for r in recs if r["method"] == m)]
    two = bool(ref) and bool(others)
    fig = new_figure((max(4.8, 1.8 + 1.4 * len(targets)) * (1.9 if two else 1.0), 3.9))
    ax = fig.add_subplot(1, 2 if two else 1, 1)
    width = 0.7
    step = width / max(len(methods), 1)
    vals = []
    for mi, m in enumerate(methods):
        rs = [r for r in recs if r["method"] == m]
        xs = np.array([targets.index(r["target"]) - width / 2 + step * (mi + 0.5) for r in rs])
        ys = np.array([1.0 - r["reliability"] for r in rs])
        color = OKABE_ITO[mi % len(OKABE_ITO)]
        ax.plot(xs, ys, ls="", marker="os^Dv<>p"[mi % 8], ms=5, color=color, label=m, zorder=3, gid=f"R:{m}")
        vals += [v for v in ys if v > 0]
        with_ci = [(x, r) for x, r in zip(xs, rs) if r["ci"] is not None]
        if with_ci:
            cx = np.array([x for x, _ in with_ci])
            cy = np.array([1.0 - r["reliability"] for _, r in with_ci])
            lo = np.array([1.0 - float(r["ci"][1]) for _, r in with_ci])
            hi = np.array([1.0 - float(r["ci"][0]) for _, r in with_ci])
            ax.errorbar(cx, cy, yerr=np.vstack([cy - lo, hi - cy]), fmt="none", ecolor=color, elinewidth=1.4,
                        capsize=5, capthick=1.2, zorder=2, label=m)
            vals += [v for v in lo if v > 0] + list(hi)
        if annotate:
            for x, r in zip(xs, rs):
                f = 1.0 - r["reliability"]
                ax.annotate(f"{f:.3g}", (x, f), xytext=(6, 0), textcoords="offset points", ha="left", va="center",
                            fontsize=7, color="0.2")
    if r_min is not None:
        ax.axhline(1.0 - r_min, color="0.3", ls="--", lw=1.0, label=f"1 − R_min = {1 - r_min:.3g}")
        vals.append(1.0 - r_min)
    ax.set_yscale("log")
    if vals:
        lo, hi = min(vals), max(vals)
        ax.set_ylim(lo / 1.6, hi * 1.6)
    ax.set_xticks(range(len(targets)), targets)
    ax.set_xlim(-0.6, len(targets) - 0.4)
    ax.set_xlabel("target")
    ax.set_ylabel("failure probability 1 − R (log)")
    ax.grid(axis="x", visible=False)
    h, lab = ax.get_legend_handles_labels()
    keep = {}
    for hh, ll in zip(h, lab):
        keep.setdefault(ll, hh)
    ax.legend(keep.values(), keep.keys(), loc="best", fontsize=7)
    ax.set_title("1 − R by method (95 % intervals)")
    if two:
        ax2 = fig.add_subplot(1, 2, 2)
        for mi, m in enumerate(methods):
            if m not in others:
                continue
            color = OKABE_ITO[mi % len(OKABE_ITO)]
            rs = [r for r in recs if r["method"] == m and r["target"] in ref and r["ci"] is not None]
            xs = np.array([targets.index(r["target"]) - width / 2 + step * (mi + 0.5) for r in rs])
            d = np.array([r["reliability"] - ref[r["target"]] for r in rs]) * 1e3
            lo = np.array([float(r["ci"][0]) - ref[r["target"]] for r in rs]) * 1e3
            hi = np.array([float(r["ci"][1]) - ref[r["target"]] for r in rs]) * 1e3
            ax2.errorbar(xs, d, yerr=np.vstack([d - lo, hi - d]), fmt="none", ecolor=color, elinewidth=1.4, capsize=5,
                         zorder=2)
            ax2.plot(xs, d, ls="", marker="os^Dv<>p"[mi % 8], ms=5, color=color, zorder=3, gid=f"diff:{m}",
                     label=f"{m} − {reference}")
            if annotate:
                for x, v in zip(xs, d):
                    ax2.annotate(f"{v:+.2f}", (x, v), xytext=(6, 0), textcoords="offset points", ha="left",
                                 va="center", fontsize=7, color="0.2")
        ax2.axhline(0.0, color="0.3", lw=0.9)
        ax2.set_xticks(range(len(targets)), targets)
        ax2.set_xlim(-0.6, len(targets) - 0.4)
        ax2.set_xlabel("target")
        ax2.set_ylabel(f"R − R_{reference} (×10⁻³)")
        ax2.grid(axis="x", visible=False)
        ax2.legend(loc="best", fontsize=7)
        ax2.set_title(f"Difference from {reference} (95 % intervals)")
    if title:
        fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------- convergence
@styled
def convergence(results: Iterable, *, title: str | None = None, relative: bool | None = None) -> Figure:
    """R and its interval against the number of samples, per estimator (log x).

    Parameters
    ----------
    results : iterable of ReliabilityResult or mapping
        Results with a ``history`` of ``(N, R, low, high)`` rows (one row per checkpoint
        of the stopping rule) are drawn as a line with markers and a shaded interval (left
        panel) and their interval half-width (right panel, log-log, with an ``N^-1/2`` guide
        through the last checkpoint, drawn beneath the data); results without a history
        (analytic methods) as horizontal dashed lines **in the colour of their target**, so
        each reference line matches its Monte Carlo curve. The legend sits below the panels.
    title : str, optional
    relative : bool, optional
        Draw ``R − R_reference`` (×10³) instead of R on the left, so that the intervals of
        several targets are visible on one axis. Default: with several targets, when every
        target with a history has a reference (an analytic result).

    Returns
    -------
    matplotlib.figure.Figure
        Left axes: one line per result with a history (``gid="history:<method>"``, or
        ``"history:<target>:<method>"`` with several targets), its x data N and y data R;
        the reference lines ``gid="reference:<target>"``.
    """
    recs = [_as_record(r) for r in results]
    fig = new_figure((8.6, 4.0))
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    targets = list(dict.fromkeys(r["target"] for r in recs))
    several = len(targets) > 1
    refs = {r["target"]: r["reliability"] for r in recs if not len(r["history"])}
    hist_targets = {r["target"] for r in recs if len(r["history"])}
    # several targets on one R axis make each interval thinner than its line: draw R − R_reference
    relative = several and bool(hist_targets) and hist_targets <= set(refs) if relative is None else relative
    any_hist = False
    guide = None
    for r in recs:
        color = OKABE_ITO[targets.index(r["target"]) % len(OKABE_ITO)]
        lab = r["method"] if not several else f"{r['target']}: {r['method']}"
        off = refs.get(r["target"], 0.0) if relative else 0.0
        f = 1e3 if relative else 1.0
        h = np.asarray(r["history"], dtype=float) if len(r["history"]) else np.zeros((0, 4))
        if h.ndim == 2 and h.shape[0] and h.shape[1] >= 4:
            any_hist = True
            gid = f"history:{r['method']}" if not several else f"history:{r['target']}:{r['method']}"
            ax.plot(h[:, 0], (h[:, 1] - off) * f, color=color, lw=1.4, marker="o", ms=3.5, label=lab, gid=gid,
                    zorder=3)
            ax.fill_between(h[:, 0], (h[:, 2] - off) * f, (h[:, 3] - off) * f, color=color, alpha=0.2, linewidth=0,
                            zorder=2)
            if h.shape[0] == 1:  # one checkpoint (a fixed sample count): a band of one point is invisible
                ax.errorbar(h[:, 0], (h[:, 1] - off) * f, yerr=[(h[:, 1] - h[:, 2]) * f, (h[:, 3] - h[:, 1]) * f],
                            fmt="none", ecolor=color, capsize=4, zorder=3)
            ax2.plot(h[:, 0], 0.5 * (h[:, 3] - h[:, 2]), color=color, lw=1.4, marker="o", ms=3.5, label=lab, zorder=3)
            hw = 0.5 * float(h[-1, 3] - h[-1, 2])
            if h[-1, 0] > 0 and hw > 0 and (guide is None or hw < guide[1]):
                guide = (float(h[-1, 0]), hw)
        else:
            # relative: every reference is the zero line; interleaved dashes keep each colour visible
            k = targets.index(r["target"])
            ls = (3.0 * k, (3.0, 3.0 * (len(targets) - 1))) if relative and several else "--"
            ax.axhline((r["reliability"] - off) * f, color=color, ls=ls, lw=1.3, zorder=1,
                       gid=f"reference:{r['target']}", label=f"{lab} (R = {r['reliability']:.4f})")
    if any_hist:
        ax.set_xscale("log")
        ax2.set_xscale("log")
        ax2.set_yscale("log")
        ns = [np.asarray(r["history"], float)[:, 0] for r in recs if len(r["history"])]
        if guide is not None:
            lo_n = min(float(n.min()) for n in ns)
            nn = np.geomspace(lo_n, max(float(n.max()) for n in ns), 20)
            ax2.plot(nn, 0.7 * guide[1] * np.sqrt(guide[0] / nn), color="0.6", ls=":", lw=1.0, zorder=1,
                     label="∝ N^-1/2 (slope reference, below the data)")
    else:
        ax2.text(0.5, 0.5, "no sampling history", transform=ax2.transAxes, ha="center", va="center", color="0.4")
    ax.set_xlabel("samples N")
    ax.set_ylabel("R − R_analytic (×10⁻³)" if relative else "reliability R")
    ax.set_title("Estimate and 95 % interval" + (", from each target's analytic R" if relative else ""))
    ax2.set_xlabel("samples N")
    ax2.set_ylabel("interval half-width")
    ax2.set_title("Interval half-width")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    keep = dict(zip(l1, h1))
    for hh, ll in zip(h2, l2):
        keep.setdefault(ll, hh)
    if keep:
        fig.legend(list(keep.values()), list(keep.keys()), loc="outside lower center", ncols=min(len(keep), 3),
                   fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------- importance
@styled
def importance_factors(importance: Mapping, *, top: int = 12, title: str | None = None) -> Figure:
    """Horizontal bars: each parameter's share of the pose variance.

    Parameters
    ----------
    importance : mapping
        Either :meth:`PoseDistribution.importance` output (``{"names", "position",
        "orientation"}`` with 1-D shares adding up to 1; one panel per block with a
        non-zero total) or a plain mapping ``name -> share`` (one panel).
    top : int
        Show the ``top`` largest shares (by magnitude) per panel.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        Bar widths are the shares in percent, largest at the top; negative shares (a
        correlation that cancels variance) are drawn in another colour.
    """
    if "names" in importance:
        names = list(importance["names"])
        blocks = [(k, np.asarray(importance[k], dtype=float).reshape(-1)) for k in ("position", "orientation")
                  if k in importance]
        blocks = [(k, v) for k, v in blocks if v.size == len(names) and np.any(v != 0)]
    else:
        names = list(importance.keys())
        blocks = [("share", np.array([float(v) for v in importance.values()]))]
    if not blocks or not names:
        raise KinrelError("importance: expected parameter names and non-zero shares, got none")
    n = min(top, len(names))
    fig = new_figure((4.2 * len(blocks), 0.6 + 0.26 * n + 0.6))
    for b, (key, share) in enumerate(blocks):
        ax = fig.add_subplot(1, len(blocks), b + 1)
        order = np.argsort(-np.abs(share), kind="stable")[:n][::-1]
        vals = share[order] * 100.0
        colors = [OKABE_ITO[0] if v >= 0 else OKABE_ITO[1] for v in vals]
        bars = ax.barh(np.arange(n), vals, color=colors, height=0.7, gid=f"importance:{key}")
        ax.set_yticks(np.arange(n), [names[i] for i in order])
        for bar, v in zip(bars, vals):
            ax.annotate(f"{v:.1f} %", (bar.get_width(), bar.get_y() + bar.get_height() / 2), xytext=(3 if v >= 0 else -3, 0),
                        textcoords="offset points", ha="left" if v >= 0 else "right", va="center", fontsize=7)
        hi = max(float(np.max(vals)), 0.0)
        lo = min(float(np.min(vals)), 0.0)
        ax.set_xlim(lo * 1.25 - (5 if lo < 0 else 0), hi * 1.22 + 1)
        ax.axvline(0, color="0.3", lw=0.8)
        ax.grid(axis="y", visible=False)
        ax.set_xlabel(f"share of {key} variance (%)" if key != "share" else "share (%)")
        ax.set_title({"position": "Position", "orientation": "Orientation"}.get(key, "Importance"))
    if title:
        fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------- measurement
@styled
def measured_vs_model(measured, model_cov, *, plane: str = "xy", model_mean=None, confidence: float = 0.95,
                      title: str | None = None, ax=None) -> Figure:
    """Measured deviations and the measured vs model error ellipses (the paper's Figure 15).

    Parameters
    ----------
    measured : array_like, shape (n, 3)
        Measured position deviations in the nominal tool frame (m).
    model_cov : array_like, shape (3, 3)
        First-order model covariance of the position deviation (m^2).
    plane : {"xy", "xz", "yz"}
    model_mean : array_like (3,), optional
        Model mean (m), default 0; the measured ellipse is centred on the sample mean.
    confidence : float
    title : str, optional
    ax : Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
        Ellipses ``gid="ellipse:measured"`` (from the sample covariance, ddof = 1) and
        ``gid="ellipse:model"``, in mm.
    """
    i, j = plane_axes(plane)
    X = as_samples(measured, "measured")[:, :3]
    if X.shape[0] < 3:
        raise KinrelError(f"measured: expected at least 3 samples, got {X.shape[0]}")
    M = position_cov(model_cov, "model_cov")
    mm = np.zeros(3) if model_mean is None else np.asarray(model_mean, dtype=float).reshape(3)
    fig, ax = figure_axes(ax, (5.0, 4.4))
    S = np.cov(X, rowvar=False)
    xm = X.mean(axis=0)
    ax.scatter(X[:, i] * MM, X[:, j] * MM, s=9, color=OKABE_ITO[5], alpha=0.7, linewidths=0,
               label=f"measured (n = {X.shape[0]})", zorder=2)
    pts = [X[:, [i, j]] * MM]
    ells = []
    for cov, cen, color, ls, lab, gid in ((S, xm, OKABE_ITO[1], "-", "measured", "ellipse:measured"),
                                          (M, mm, ELLIPSE_COLOR, "--", "model (first-order)", "ellipse:model")):
        w, h, ang = ellipse_parameters(cov[np.ix_([i, j], [i, j])] * MM**2, confidence)
        ells.append(((cen[i] * MM, cen[j] * MM), w, h, ang, color, ls, gid))
        ax.add_patch(Ellipse((cen[i] * MM, cen[j] * MM), w, h, angle=ang, facecolor="none", edgecolor=color, lw=1.6,
                             ls=ls, zorder=3, gid=gid))
        r = 0.5 * max(w, h)
        pts.append(np.array([[cen[i] * MM - r, cen[j] * MM - r], [cen[i] * MM + r, cen[j] * MM + r]]))
        ax.plot([], [], color=color, ls=ls, lw=1.6, label=f"{confidence:.0%} ellipse, {lab}".replace("%", " %"))
    ax.plot([0.0], [0.0], ls="", marker="+", ms=11, mew=2.0, color=NOMINAL_COLOR, label="nominal pose")
    lims = square_limits(np.concatenate(pts), [])
    ax.set_xlim(*lims[0])
    ax.set_ylim(*lims[1])
    ax.set_aspect("equal", adjustable="box")
    ratio = sigma_ratio(X, M)
    if ratio > INSET_RATIO or ratio < 1.0 / INSET_RATIO:
        # the smaller ellipse is invisible at this scale: an inset around the measured points
        ins = ax.inset_axes([1.08, 0.3, 0.5, 0.5])  # beside the axes, over nothing
        for (c, w, h, ang, color, ls, gid) in ells:
            ins.add_patch(Ellipse(c, w, h, angle=ang, facecolor="none", edgecolor=color, lw=1.2, ls=ls))
        ins.scatter(X[:, i] * MM, X[:, j] * MM, s=5, color=OKABE_ITO[5], alpha=0.7, linewidths=0)
        il = square_limits(np.concatenate([pts[0], pts[1]]), [])
        ins.set_xlim(*il[0])
        ins.set_ylim(*il[1])
        ins.set_aspect("equal", adjustable="box")
        ins.tick_params(labelsize=6)
        ins.set_title(f"measured, zoomed ×{(lims[0][1] - lims[0][0]) / (il[0][1] - il[0][0]):.0f}", fontsize=7)
        ins.set_gid("inset")
    ax.set_xlabel(f"tool {AXIS_NAMES[i]} deviation (mm)")
    ax.set_ylabel(f"tool {AXIS_NAMES[j]} deviation (mm)")
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(title if title is not None else "Measured vs model error ellipse")
    return fig


#: Ratio of model to measured standard deviation beyond which the figures zoom (inset) and the report warns.
INSET_RATIO = 10.0


def sigma_ratio(measured, model_cov) -> float:
    """Model over measured standard deviation: the square roots of the largest position-covariance eigenvalues.

    Parameters
    ----------
    measured : array_like, shape (n, 3)
        Measured position deviations (m).
    model_cov : array_like, shape (3, 3)
        Model position covariance (m^2).

    Returns
    -------
    float
        ``inf`` when the measured spread is zero.
    """
    X = as_samples(measured, "measured")[:, :3]
    sm = float(np.sqrt(max(np.linalg.eigvalsh(np.cov(X, rowvar=False)).max(), 0.0)))
    sd = float(np.sqrt(max(np.linalg.eigvalsh(position_cov(model_cov, "model_cov")).max(), 0.0)))
    return float("inf") if sm == 0.0 else sd / sm


@styled
def variance_comparison(measured: Sequence, model_covs: Sequence, labels: Sequence[str] | None = None, *,
                        title: str | None = None) -> Figure:
    """Per-axis variances of measured and model position errors per configuration (Figure 16).

    Parameters
    ----------
    measured : sequence of array_like, each (n_i, 3)
        Measured position deviations per configuration (m).
    model_covs : sequence of array_like, each (3, 3)
        Model covariances (m^2), same order.
    labels : sequence of str, optional
        Configuration names.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        One panel per tool axis; per configuration a "model" and a "measured" bar whose
        heights are the variances in mm^2 (sample variance with ddof = 1), on a log axis
        where all are positive (measured repeatability and model accuracy often differ by
        orders of magnitude).
    """
    if len(measured) != len(model_covs) or not measured:
        raise KinrelError(f"measured/model_covs: expected equally many (>= 1), got {len(measured)} and {len(model_covs)}")
    labels = [f"config {k + 1}" for k in range(len(measured))] if labels is None else [str(s) for s in labels]
    if len(labels) != len(measured):
        raise KinrelError(f"labels: expected {len(measured)}, got {len(labels)}")
    mv = np.array([np.var(as_samples(m, "measured")[:, :3], axis=0, ddof=1) for m in measured]) * MM**2
    dv = np.array([np.diag(position_cov(c, "model_covs")) for c in model_covs]) * MM**2
    fig = new_figure((3.2 * 3, 3.4))
    xs = np.arange(len(labels))
    for a in range(3):
        ax = fig.add_subplot(1, 3, a + 1)
        ax.bar(xs - 0.19, dv[:, a], 0.36, color=OKABE_ITO[0], label="model", gid=f"model:{AXIS_NAMES[a]}")
        ax.bar(xs + 0.19, mv[:, a], 0.36, color=OKABE_ITO[1], label="measured", gid=f"measured:{AXIS_NAMES[a]}")
        ax.set_xticks(xs, labels)
        ax.grid(axis="x", visible=False)
        if np.all(dv[:, a] > 0) and np.all(mv[:, a] > 0):
            ax.set_yscale("log")
        elif not np.any(dv[:, a] > 0) and not np.any(mv[:, a] > 0):
            ax.text(0.5, 0.5, "no variance on this axis", transform=ax.transAxes, ha="center", color="0.4")
        ax.set_ylabel("variance (mm²)")
        ax.set_title(f"tool {AXIS_NAMES[a]}")
        if a == 0:
            ax.legend(loc="upper left")
    if title:
        fig.suptitle(title)
    return fig

