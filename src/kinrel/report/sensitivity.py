"""Global sensitivity: Sobol' indices of failure per error source beside the first-order variance shares.

* :func:`sensitivity_indices` — per target, horizontal bars for each group of error
  sources: its share of the first-order position and orientation variance (what the
  linear model says), and its first-order and total Sobol' indices of the failure
  indicator (exact kinematics, with their intervals).

Input: :class:`kinrel.reliability.montecarlo.SobolResult` objects or their ``to_dict()``
records (duck-typed: this layer does not need the estimator).
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import numpy as np
from matplotlib.figure import Figure

from kinrel._core.validation import KinrelError
from kinrel.report.style import OKABE_ITO, new_figure, styled

__all__ = ["sensitivity_indices"]

_BARS = (  # key, label, colour, hatch
    ("position_share", "first-order share of the position variance", "#9ecae1", None),
    ("orientation_share", "first-order share of the orientation variance", "#d9d9d9", None),
    ("first", "Sobol' first-order index of failure", OKABE_ITO[0], None),
    ("total", "Sobol' total index of failure", OKABE_ITO[1], None),
)


def _record(r: Any) -> dict:
    """One target's rows as plain arrays (from a SobolResult or its to_dict())."""
    if isinstance(r, Mapping):
        rows = list(r.get("indices") or [])
        if not rows:
            raise KinrelError("sensitivity: expected a record with 'indices' rows (SobolResult.to_dict()), got none")

        def col(key: str) -> np.ndarray:
            return np.array([np.nan if row.get(key) is None else float(row[key]) for row in rows])

        def ci(key: str) -> np.ndarray:
            return np.array([[np.nan, np.nan] if row.get(key) is None else [np.nan if v is None else float(v)
                                                                              for v in row[key]] for row in rows])

        return {"target": str(r.get("target", "target")), "groups": [str(row["group"]) for row in rows],
                "first": col("first"), "total": col("total"), "first_ci": ci("first_ci"), "total_ci": ci("total_ci"),
                "position_share": col("position_share"), "orientation_share": col("orientation_share"),
                "confidence": float(r.get("confidence", 0.95)), "pf": r.get("failure_probability")}
    try:
        return {"target": str(r.target), "groups": list(r.groups), "first": np.asarray(r.first, dtype=float),
                "total": np.asarray(r.total, dtype=float), "first_ci": np.asarray(r.first_ci, dtype=float),
                "total_ci": np.asarray(r.total_ci, dtype=float),
                "position_share": np.asarray(r.shares["position"], dtype=float),
                "orientation_share": np.asarray(r.shares["orientation"], dtype=float),
                "confidence": float(r.confidence), "pf": float(r.failure_probability)}
    except AttributeError:
        raise KinrelError(f"sensitivity: expected SobolResult objects or their to_dict() records, got {type(r).__name__}") from None


@styled
def sensitivity_indices(results: Any, *, title: str | None = None, shares: bool = True) -> Figure:
    """Bars per error source: first-order variance shares beside Sobol' first-order and total indices.

    Parameters
    ----------
    results : SobolResult, mapping, or iterable of them
        One target or several (one panel each, side by side, sharing the groups' order
        of the first).
    title : str, optional
    shares : bool
        Also draw the first-order variance shares (position, orientation) of the pose.

    Returns
    -------
    matplotlib.figure.Figure
        Values in percent; the Sobol' bars carry their intervals (level of the result) as
        error bars; the panel's title gives the target and its failure probability.
    """
    items: Iterable[Any] = [results] if isinstance(results, Mapping) or hasattr(results, "groups") else results
    recs = [_record(r) for r in items]
    if not recs:
        raise KinrelError("sensitivity: expected at least one result, got none")
    bars = [b for b in _BARS if shares or b[0] in ("first", "total")]
    G = max(len(r["groups"]) for r in recs)
    nb = len(bars)
    height = 0.8 / nb
    fig = new_figure((3.6 * len(recs) + 0.9, 0.9 + 0.22 * G * nb + 0.7))
    axes = [fig.add_subplot(1, len(recs), i + 1) for i in range(len(recs))]
    tops: list[float] = []
    lows: list[float] = []
    for ax, rec in zip(axes, recs):
        g = len(rec["groups"])
        y = np.arange(g)[::-1].astype(float)  # first group at the top
        hi = 0.0
        for b, (key, label, color, hatch) in enumerate(bars):
            vals = rec[key] * 100.0
            off = (b - (nb - 1) / 2) * height
            ys = y - off
            xerr = None
            if key in ("first", "total"):
                ci = rec[f"{key}_ci"] * 100.0
                xerr = np.abs(np.vstack([vals - ci[:, 0], ci[:, 1] - vals]))
                hi = max(hi, float(np.nanmax(ci[:, 1])) if np.any(np.isfinite(ci)) else 0.0)
            ax.barh(ys, np.nan_to_num(vals), height=height * 0.92, color=color, hatch=hatch, label=label,
                    xerr=xerr, error_kw={"elinewidth": 0.8, "capsize": 2, "ecolor": "0.15"}, gid=f"sensitivity:{key}")
            hi = max(hi, float(np.nanmax(vals)) if np.any(np.isfinite(vals)) else 0.0)
            if key in ("first", "total"):
                ends = np.fmax(vals, rec[f"{key}_ci"][:, 1] * 100.0)
                for yy, v, end in zip(ys, vals, ends):
                    if np.isfinite(v):
                        ax.annotate(f"{v:.0f}".replace("-0", "0") if abs(v) < 0.5 else f"{v:.0f}", (max(end, 0.0), yy),
                                    xytext=(3, 0), textcoords="offset points", ha="left", va="center", fontsize=6,
                                    color="0.2")
        ax.set_yticks(y, rec["groups"])
        tops.append(hi)
        lows.append(min(0.0, float(np.nanmin(rec["first_ci"][:, 0] * 100.0)) - 2 if np.any(np.isfinite(rec["first_ci"])) else 0.0))
        ax.axvline(0, color="0.3", lw=0.8)
        ax.axvline(100, color="0.6", lw=0.6, ls=":")
        ax.grid(axis="y", visible=False)
        ax.set_xlabel("%")
        pf = rec.get("pf")
        ax.set_title(rec["target"] + ("" if pf is None else f"  (P_f = {float(pf):.3g})"))
    for ax in axes:  # one scale for every target
        ax.set_xlim(min(lows), min(max(max(tops) * 1.1 + 6, 10.0), 118.0))
    handles, labels = axes[0].get_legend_handles_labels()
    conf = recs[0]["confidence"]
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=7, frameon=False,
               title=f"error bars: {conf * 100:g} % intervals (exact Monte Carlo)", title_fontsize=7)
    if title:
        fig.suptitle(title)
    return fig
