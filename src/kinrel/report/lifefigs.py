"""Life figures: cumulative failures with the fitted NHPP, and R(t) with calibrations (the paper's Figure 14).

* :func:`failure_curve` — cumulative failures and the failure intensity, with the fitted
  power law, its shape's interval and the trend test's verdict;
* :func:`reliability_over_time` — R(t) of one configuration;
* :func:`reliability_forecasts` — R(t) of every target with its forecast band and its own
  calibration times.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from kinrel._core.validation import KinrelError
from kinrel.report.style import OKABE_ITO, figure_axes, new_figure, styled

__all__ = ["failure_curve", "reliability_over_time", "reliability_forecasts", "equal_count_bins"]


def equal_count_bins(event_times, end_time: float, n_bins: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Bins holding (about) equally many failures, the last ending at the end of observation.

    A fixed-width histogram of a time-truncated log ends in an empty bin whenever the
    observation goes on after the last failure, so the binned intensity falls to 0 where
    the process did not stop. Here the inner edges sit at failure times (every ``n / b``-th
    failure), the last bin runs to ``end_time`` and holds at least ``n / b`` failures.

    Parameters
    ----------
    event_times : array_like, shape (n,)
        Failure times (h), sorted or not.
    end_time : float
        End of observation (h), at or after the last failure.
    n_bins : int

    Returns
    -------
    edges : (b + 1,) float
    intensity : (b,) float
        Failures per hour in each bin (count / width); b = min(n_bins, n).
    """
    t = np.sort(np.asarray(event_times, dtype=float).reshape(-1))
    if t.size == 0:
        return np.array([0.0, float(end_time)]), np.zeros(1)
    b = max(1, min(int(n_bins), t.size))
    k = t.size // b
    inner = [float(t[m * k - 1]) for m in range(1, b)]
    edges = np.unique(np.concatenate([[0.0], inner, [max(float(end_time), float(t[-1]))]]))
    counts = np.array([np.count_nonzero((t > a) & (t <= c)) if m else np.count_nonzero(t <= c)
                       for m, (a, c) in enumerate(zip(edges[:-1], edges[1:]))], dtype=float)
    return edges, counts / np.diff(edges)


@styled
def failure_curve(data, *, intensity: bool = True, fit=None, trend=None, title: str | None = None) -> Figure:
    """Cumulative failures with the fitted power-law N(t), and the intensity (Figure 14).

    Parameters
    ----------
    data : NHPPPlotData
        From :func:`kinrel.lifetime.nhpp_plot_data`.
    intensity : bool
        Add a second panel with the observed intensity in equal-count bins
        (:func:`equal_count_bins`, never an empty last bin) and the fitted u(t).
    fit : PowerLawFit, optional
        Its shape β and β's interval go into the legend.
    trend : TrendTest, optional
        Its verdict (p-value, HPP or trend) is written on the figure (``gid="verdict"``):
        β > 1 alone reads as wear-out even when the trend test does not reject a constant rate.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        First axes: the observed step line (``gid="observed"``, x = 0, the event times and
        the end of observation) and the fitted line (``gid="fitted"``, x = ``data.grid``).
    """
    fig = new_figure((8.6 if intensity else 4.8, 3.6))
    ax = fig.add_subplot(1, 2 if intensity else 1, 1)
    end = float(np.max(data.grid))
    t = np.concatenate([[0.0], np.asarray(data.event_times, float), [end]])  # flat to the end of observation
    n = np.asarray(data.observed_count)
    n = np.concatenate([[0], n, n[-1:] if n.size else [0]])
    ax.step(t, n, where="post", color=OKABE_ITO[0], lw=1.5, label="observed failures", gid="observed")
    lab = "power-law NHPP N(t)"
    if fit is not None:
        lo, hi = fit.beta_ci
        lab += f", β = {fit.beta:.2f} [{lo:.2f}, {hi:.2f}]"
    ax.plot(data.grid, data.expected_count, color=OKABE_ITO[1], lw=1.5, ls="--", label=lab, gid="fitted")
    if trend is not None:
        hpp = trend.p_value >= 0.05
        verdict = (f"{trend.name}: p = {trend.p_value:.2f}\n→ "
                   + ("no trend: model HPP (constant rate)" if hpp else f"trend ({trend.direction}): NHPP"))
        ax.text(0.98, 0.04, verdict, transform=ax.transAxes, ha="right", va="bottom", fontsize=7.5, gid="verdict",
                bbox=dict(boxstyle="round,pad=0.3", facecolor="#fff6e0" if hpp else "#fdecec", edgecolor="0.7"))
    ax.set_xlabel("operating time (h)")
    ax.set_ylabel("cumulative failures")
    ax.set_xlim(0, float(np.max(data.grid)))
    ax.set_ylim(0, None)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title("Cumulative failures")
    if intensity:
        ax2 = fig.add_subplot(1, 2, 2)
        edges, rate = equal_count_bins(data.event_times, float(np.max(data.grid)))
        ax2.stairs(rate * 1e3, edges, baseline=None, color=OKABE_ITO[0], lw=1.5, label="observed (equal-count bins)",
                   gid="binned")
        ax2.plot(data.grid, np.asarray(data.intensity) * 1e3, color=OKABE_ITO[1], lw=1.5, ls="--",
                 label="power-law u(t)")
        ax2.set_xlabel("operating time (h)")
        ax2.set_ylabel("failures per 1000 h")
        ax2.set_xlim(0, float(np.max(data.grid)))
        top = np.nanmax(np.concatenate([rate, np.asarray(data.intensity)[1:]])) * 1e3
        ax2.set_ylim(0, 1.2 * top if np.isfinite(top) and top > 0 else None)
        ax2.legend(loc="upper left")
        ax2.set_title("Failure intensity")
    if title:
        fig.suptitle(title)
    return fig


@styled
def reliability_over_time(times, reliability, *, calibrations: Sequence[float] = (), r_min: float | None = None,
                          title: str | None = None, ax=None) -> Figure:
    """R(t) with calibration resets and the R_min line (planning view of Figure 14).

    Parameters
    ----------
    times : array_like, shape (m,)
        Operating hours.
    reliability : array_like, shape (m,)
        R at those times (e.g. :func:`kinrel.lifetime.reliability_curve`).
    calibrations : sequence of float
        Calibration times (h), drawn as vertical dotted lines.
    r_min : float, optional
        Required reliability, a horizontal dashed line.
    title : str, optional
    ax : Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
        Line ``gid="R(t)"``; calibration lines ``gid="calibration"``; ``gid="r_min"``.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    r = np.asarray(reliability, dtype=float).reshape(-1)
    if t.shape != r.shape:
        raise KinrelError(f"reliability: expected the shape of times {t.shape}, got {r.shape}")
    fig, ax = figure_axes(ax, (5.6, 3.6))
    ax.plot(t, r, color=OKABE_ITO[0], lw=1.6, label="R(t)", gid="R(t)")
    for k, c in enumerate(calibrations):
        ax.axvline(float(c), color=OKABE_ITO[2], ls=":", lw=1.3, gid="calibration",
                   label="calibration" if k == 0 else None)
    if r_min is not None:
        ax.axhline(float(r_min), color=OKABE_ITO[1], ls="--", lw=1.2, label=f"R_min = {r_min:g}", gid="r_min")
    ax.set_xlabel("operating time (h)")
    ax.set_ylabel("reliability R")
    ax.set_xlim(float(t.min()), float(t.max()))
    ax.legend(loc="best")
    ax.set_title(title if title is not None else "Reliability over operating time")
    return fig



@styled
def reliability_forecasts(curves, *, r_min: float | None = None, title: str | None = None, ax=None) -> Figure:
    """R(t) of several targets, each with its forecast band and its calibration times.

    Parameters
    ----------
    curves : sequence of dict
        Per target: ``name``, ``times`` (m,) h, ``reliability`` (m,), optionally ``lower`` and
        ``upper`` (m,) (the forecast band, drawn shaded) and ``calibrations`` (h, drawn as
        short ticks in the target's colour at the top of the axes and as dotted lines).
    r_min : float, optional
    title : str, optional
    ax : Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
        Lines ``gid="R(t):<name>"``, bands ``gid="band:<name>"``, calibration lines
        ``gid="calibration:<name>"``, ``gid="r_min"``.
    """
    curves = list(curves)
    if not curves:
        raise KinrelError("curves: expected at least one target, got none")
    fig, ax = figure_axes(ax, (6.4, 3.9))
    lows = []
    for k, c in enumerate(curves):
        t = np.asarray(c["times"], float).reshape(-1)
        r = np.asarray(c["reliability"], float).reshape(-1)
        if t.shape != r.shape:
            raise KinrelError(f"curves[{k}].reliability: expected the shape of times {t.shape}, got {r.shape}")
        color = OKABE_ITO[k % len(OKABE_ITO)]
        ax.plot(t, r, color=color, lw=1.6, label=str(c["name"]), gid=f"R(t):{c['name']}", zorder=3)
        lows.append(float(np.nanmin(r)))
        if c.get("lower") is not None and c.get("upper") is not None:
            lo, hi = np.asarray(c["lower"], float), np.asarray(c["upper"], float)
            ax.fill_between(t, lo, hi, color=color, alpha=0.18, linewidth=0, gid=f"band:{c['name']}", zorder=2)
            lows.append(float(np.nanmin(lo)))
        for j, cal in enumerate(c.get("calibrations", ())):
            ax.axvline(float(cal), color=color, ls=":", lw=1.1, gid=f"calibration:{c['name']}", zorder=1,
                       label=f"{c['name']}: calibration" if j == 0 else None)
    if r_min is not None:
        ax.axhline(float(r_min), color="0.25", ls="--", lw=1.1, label=f"R_min = {r_min:g}", gid="r_min")
        lows.append(float(r_min))
    ax.set_xlabel("operating time (h)")
    ax.set_ylabel("reliability R")
    t_all = np.concatenate([np.asarray(c["times"], float).reshape(-1) for c in curves])
    ax.set_xlim(float(t_all.min()), float(t_all.max()))
    hi = max(float(np.nanmax(np.asarray(c.get("upper", c["reliability"]), float))) for c in curves)
    lo = min(lows)
    ax.set_ylim(lo - 0.08 * (hi - lo + 1e-9), hi + 0.05 * (hi - lo + 1e-9))
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=7)
    ax.set_title(title if title is not None else "Reliability over operating time (first order, forecast bands)")
    return fig
