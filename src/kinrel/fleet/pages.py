"""The dashboard's HTML: the fleet table and a page per robot, figures embedded as PNG data URIs.

Every string that comes from the database or the user (serials, cells, models, components,
notes, alert texts) goes through :func:`html.escape`; the pages load nothing from outside
(the server also sends a Content-Security-Policy that forbids it).
"""
from __future__ import annotations

import base64
import math
from html import escape
from typing import Sequence
from urllib.parse import quote

import numpy as np

__all__ = ["fleet_page", "robot_page", "robot_figures"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.4em} h2{font-size:1.15em;margin-top:1.6em}
table{border-collapse:collapse;font-size:0.9em} th,td{border:1px solid #ccc;padding:3px 7px;text-align:left}
th{background:#f0f0f0} td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.alert td{background:#fff1ef} .alert{color:#b3261e} .overdue{font-weight:600} .ok{color:#2e7d32} .muted{color:#666}
img{max-width:100%;height:auto;border:1px solid #ddd;margin:0.4em 0}
.figs{display:flex;flex-wrap:wrap;gap:12px} .figs figure{margin:0;max-width:640px}
"""


def _doc(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>{body}</body></html>\n")


#: Marks a next recalibration at or before the last check (due now).
_OVERDUE = " <span class=\"alert overdue\">overdue</span>"
_EMPTY_ROW = "<tr><td colspan=\"{n}\" class=\"muted\">{what}</td></tr>"


def _num(x, fmt: str = "{:,.0f}", empty: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return empty
    return escape(fmt.format(x))


def fleet_page(status, *, title: str = "kinrel fleet") -> str:
    """The fleet table, most urgent first (a :class:`kinrel.fleet.FleetStatus`)."""
    rows = []
    for r in status.robots:
        rmin_now = min((t.r_now for t in r.targets), default=None)
        alerts = "<br>".join(f"<span class=\"alert\">{escape(a.message)}</span>" for a in r.alerts)
        if not alerts:
            alerts = "<span class=\"muted\">" + escape("; ".join(r.notes)) + "</span>" if r.notes else "<span class=\"ok\">ok</span>"
        rows.append(
            f"<tr class=\"{'alert' if r.alerts else ''}\"><td><a href=\"/robots/{quote(r.serial, safe='')}\">{escape(r.serial)}</a></td>"
            f"<td>{escape(r.cell)}</td><td>{escape(r.model)}</td><td>{escape((r.last_check or '')[:10])}</td>"
            f"<td class=\"num\">{_num(r.last_hours)}</td>"
            f"<td class=\"num\">{_num(None if r.growth is None else 100 * r.growth, '{:.0f} %')}</td>"
            f"<td class=\"num\">{_num(rmin_now, '{:.4f}')}</td>"
            f"<td class=\"num\">{_num(r.next_recalibration_h)}{_OVERDUE if r.overdue else ''}</td>"
            f"<td>{escape(r.next_recalibration_date or '')}</td><td class=\"num\">{r.n_failures}</td><td>{alerts}</td></tr>")
    n_alert = sum(1 for r in status.robots if r.alerts)
    si = status.shared_intensity
    fail = f"<p>Failures: {escape(si.conclusion())}.</p>" if si is not None else ""
    s = status.settings
    body = (f"<h1>{escape(title)}</h1><p>{len(status.robots)} robots, <span class=\"{'alert' if n_alert else 'ok'}\">"
            f"{n_alert} with alerts</span>. Triggers: σ² growth above {100 * s['growth_limit']:.0f} % since calibration; "
            f"R below R_min within {s['within_h']:g} operating hours of the last check.</p>{fail}"
            "<table id=\"fleet\"><thead><tr><th>serial</th><th>cell</th><th>model</th><th>last check</th><th>hours</th>"
            "<th>σ² growth</th><th>lowest R now</th><th>next recal. (h)</th><th>date</th><th>failures</th><th>alerts</th>"
            "</tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
            "<p class=\"muted\">JSON: <a href=\"/api/fleet\">/api/fleet</a>, <a href=\"/api/mcf\">/api/mcf</a>.</p>")
    return _doc(title, body)


# ----------------------------------------------------------------------------- figures
def _png_uri(fig) -> str:
    from kinrel.report.style import figure_png

    return "data:image/png;base64," + base64.b64encode(figure_png(fig, dpi=90)).decode("ascii")


def _reliability_figure(forecast, status, robot):
    from kinrel.report.lifefigs import reliability_over_time
    from kinrel.report.style import OKABE_ITO

    cal = [c["hours"] for c in robot.calibrations]
    t = forecast.times
    fig = reliability_over_time(t, forecast.reliability[0], calibrations=[c for c in cal if t[0] <= c <= t[-1]],
                                r_min=forecast.r_min, title=f"R(t) since {status.epoch_start_h:,.0f} h, with the forecast band")
    ax = fig.axes[0]
    for j, name in enumerate(forecast.targets):
        col = OKABE_ITO[(j + 3) % len(OKABE_ITO)]
        if j:
            ax.plot(t, forecast.reliability[j], color=col, lw=1.6, label=f"R(t) {name}")
        else:
            ax.lines[0].set_label(f"R(t) {name}")
            ax.lines[0].set_color(col)
        ax.fill_between(t, forecast.lower[j], forecast.upper[j], color=col, alpha=0.2, lw=0)
    if status.last_hours is not None:
        ax.axvline(status.last_hours, color="0.4", lw=1, ls="-.", label="last check")
    ax.legend(loc="best", fontsize=7)
    return fig


def _sigma_figure(robot, status):
    from kinrel.report.style import OKABE_ITO, new_figure, styled

    @styled
    def draw():
        fig = new_figure((5.6, 3.6))
        ax = fig.add_subplot(1, 1, 1)
        h = np.array([c["hours"] for c in robot.checks])
        y = np.array([c["measure"] for c in robot.checks])
        kind = robot.checks[0]["measure_kind"] if robot.checks else "trace"
        ax.plot(h, y, "o", ms=2.5, color=OKABE_ITO[0], label="checks")
        for k, c in enumerate(robot.calibrations):
            ax.axvline(c["hours"], color=OKABE_ITO[2], ls=":", lw=1.3, label="calibration" if k == 0 else None)
        f = status.fit
        if f is not None and f.get("model") == "weibull" and h.size:
            from kinrel.lifetime import weibull_phi

            tt = np.linspace(status.epoch_start_h, h.max(), 100)
            ax.plot(tt, f["intercept"] + f["slope"] * weibull_phi(tt, f["shape"], f["scale_h"]), color=OKABE_ITO[1],
                    lw=1.5, label="fit since the last calibration (or commissioning)")
        ax.set_xlabel("operating time (h)")
        ax.set_ylabel("σ² measure: tr(Σ) (mm²)" if kind == "trace" else "RP² (mm²)")
        ax.set_title("σ²(t) with calibration resets")
        ax.legend(loc="best", fontsize=7)
        return fig

    return draw()


def _failure_figure(robot, status, mcf):
    from kinrel.report.style import OKABE_ITO, new_figure, styled

    @styled
    def draw():
        fig = new_figure((5.6, 3.6))
        ax = fig.add_subplot(1, 1, 1)
        if mcf is not None:
            t = np.concatenate([[0.0], mcf.times])
            ax.step(t, np.concatenate([[0.0], mcf.mcf]), where="post", color=OKABE_ITO[0], lw=1.4, label="fleet MCF (Nelson)")
            ax.fill_between(t, np.concatenate([[0.0], mcf.lower]), np.concatenate([[0.0], mcf.upper]), step="post",
                            color=OKABE_ITO[0], alpha=0.2, lw=0, label=f"{100 * mcf.confidence:.0f} % bounds")
        ft = np.array([f["hours"] for f in robot.failures])
        if ft.size:
            ax.step(np.concatenate([[0.0], ft]), np.arange(ft.size + 1), where="post", color=OKABE_ITO[1], lw=1.4,
                    label="this robot")
        ca = status.crow_amsaa
        if ca and "beta" in ca:
            tt = np.linspace(0, ca["end_h"], 100)
            ax.plot(tt, ca["lam"] * tt ** ca["beta"], color=OKABE_ITO[2], ls="--", lw=1.3,
                    label=f"Crow-AMSAA, β = {ca['beta']:.2f}")
        ax.set_xlabel("operating time (h)")
        ax.set_ylabel("cumulative failures")
        ax.set_title("Failures: this robot and the fleet's MCF")
        ax.set_ylim(0, None)
        ax.legend(loc="upper left", fontsize=7)
        return fig

    return draw()


def robot_figures(robot, status, forecast, mcf) -> list[tuple[str, str]]:
    """(caption, PNG data URI) of the robot page's figures."""
    figs = []
    if forecast is not None:
        figs.append(("R(t) per target with the forecast band (current calibration interval)",
                     _png_uri(_reliability_figure(forecast, status, robot))))
    if robot.checks:
        figs.append(("Accuracy checks: σ² measure over operating time, calibrations as resets",
                     _png_uri(_sigma_figure(robot, status))))
    figs.append(("Failures of this robot, its Crow-AMSAA fit and the fleet's mean cumulative function",
                 _png_uri(_failure_figure(robot, status, mcf))))
    return figs


def _kv(rows: Sequence[tuple[str, str]]) -> str:
    return "<table>" + "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"


def robot_page(robot, status, forecast, mcf) -> str:
    """One robot: its data, alerts, targets, R(t), σ(t), failures and the MCF."""
    alerts = "".join(f"<li class=\"alert\">{escape(a.message)}</li>" for a in status.alerts) or "<li class=\"ok\">none</li>"
    notes = "".join(f"<li class=\"muted\">{escape(n)}</li>" for n in status.notes)
    info = _kv([("serial", escape(robot.serial)), ("model", escape(f"{robot.model} ({robot.model_kind})")),
                ("cell", escape(robot.cell)), ("commissioned", escape(robot.commissioned)),
                ("checks", f"{status.n_checks} ({status.n_epoch_checks} since {status.epoch_start_h:,.0f} h)"),
                ("last check", escape(f"{(status.last_check or '-')} at {_num(status.last_hours)} h")),
                ("σ² growth since calibration", _num(None if status.growth is None else 100 * status.growth, "{:.1f} %", "-")),
                ("next recalibration", escape(f"{_num(status.next_recalibration_h, '{:,.0f} h', '-')} "
                                              f"{status.next_recalibration_date or ''}")
                 + (_OVERDUE + escape(f" (at or before the last check, {status.last_hours:,.0f} h)") if status.overdue else "")),
                ("failures", str(status.n_failures))])
    trows = "".join(f"<tr><td>{escape(t.name)}</td><td class=\"num\">{t.r_now:.4f}</td>"
                    f"<td class=\"num\">{_num(t.crossing_h, '{:,.0f}', 'not before ' + _num(status.t_max))}</td></tr>"
                    for t in status.targets)
    targets = ("<table><thead><tr><th>target</th><th>R at the last check</th><th>below R_min at (h)</th></tr></thead>"
               f"<tbody>{trows}</tbody></table>" if trows else "<p class=\"muted\">no targets with a forecast</p>")
    frows = "".join(f"<tr><td>{escape(f['date'][:10])}</td><td class=\"num\">{f['hours']:,.1f}</td>"
                    f"<td>{escape(f['component'])}</td><td>{'yes' if f['accuracy'] else 'no'}</td></tr>"
                    for f in robot.failures[-50:])
    crows = "".join(f"<tr><td>{escape(c['date'][:10])}</td><td class=\"num\">{c['hours']:,.1f}</td><td>{escape(c['reset'])}</td>"
                    f"<td>{_num(c['gamma'], '{:g}')}</td><td>{escape(c['note'])}</td></tr>" for c in robot.calibrations)
    figs = "".join(f"<figure><img alt=\"{escape(cap)}\" src=\"{uri}\"><figcaption>{escape(cap)}</figcaption></figure>"
                   for cap, uri in robot_figures(robot, status, forecast, mcf))
    body = (f"<p><a href=\"/\">← fleet</a></p><h1>Robot {escape(robot.serial)}</h1>{info}"
            f"<h2>Alerts</h2><ul id=\"alerts\">{alerts}{notes}</ul><h2>Targets</h2>{targets}"
            f"<h2>Figures</h2><div class=\"figs\">{figs}</div>"
            "<h2>Calibrations</h2><table><thead><tr><th>date</th><th>hours</th><th>reset</th><th>γ</th><th>note</th></tr>"
            f"</thead><tbody>{crows or _EMPTY_ROW.format(n=5, what='no calibration recorded')}</tbody></table>"
            "<h2>Failures (last 50)</h2><table><thead><tr><th>date</th><th>hours</th><th>component</th><th>accuracy</th></tr>"
            f"</thead><tbody>{frows or _EMPTY_ROW.format(n=4, what='no failure recorded')}</tbody></table>"
            f"<p class=\"muted\">JSON: <a href=\"/api/robots/{quote(robot.serial, safe='')}\">/api/robots/{escape(robot.serial)}</a></p>")
    return _doc(f"kinrel fleet: {robot.serial}", body)
