"""One self-contained HTML report of a study: inputs, results with intervals, figures, notes.

:func:`render_html` turns a :class:`~kinrel.report.run.StudyRun` (from
:func:`~kinrel.report.run.run_study`) into one HTML file with the figures embedded as base64
PNG (no external CSS, scripts or fonts: it opens offline); :func:`build_report` and
:func:`write_report` run the study and render it. ``kinrel report`` is a thin command-line
layer over :func:`write_report`. The warnings of the run (near a singularity, first-order
model unreliable, interval not reached) are listed in the summary and under each target.

All text is escaped with :func:`html.escape` (:func:`kinrel.report.markup.esc`).
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import platform
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from kinrel import __version__
from kinrel._core.files import atomic_write
from kinrel._core.validation import KinrelError
from kinrel.reliability import ReliabilityResult
from kinrel.reliability.analytic.secondorder import TRUST_SHIFT
from kinrel.report.clouds import pose_cloud_panel, pose_cloud_views
from kinrel.report.comparison import (
    INSET_RATIO,
    convergence,
    importance_factors,
    measured_vs_model,
    method_comparison,
    sigma_ratio,
    variance_comparison,
)
from kinrel.report.lifefigs import failure_curve, reliability_forecasts
from kinrel.report.mapfigs import boundary_note, reliability_map
from kinrel.report.markup import CSS, embed_figure, esc, fmt, fmt_p, table, vec
from kinrel.report.run import StudyRun, TargetRun, run_study
from kinrel.report.sensitivity import sensitivity_indices

__all__ = ["render_html", "build_report", "write_report"]


class _Figures:
    """Numbers the report's figures in the order they are embedded: "Figure k. caption"."""

    def __init__(self, dpi: int):
        self.dpi = dpi
        self.n = 0

    def __call__(self, fig, caption: str) -> str:
        self.n += 1
        return embed_figure(fig, f"Figure {self.n}. {caption}", self.dpi)


# ----------------------------------------------------------------------------- inputs
_LEN_FIELDS = {"radius", "height", "center", "half_widths", "lower", "upper", "semi_axes", "radius_max"}
_ANG_FIELDS = {"delta", "max_tilt", "max_angle", "tilt_max"}


def _value_with_unit(key: str, v) -> tuple[str, str]:
    if key in _LEN_FIELDS:
        scale, unit = 1e3, "mm"
    elif key in _ANG_FIELDS:
        scale, unit = 180.0 / math.pi, "deg"
    else:
        scale, unit = None, ""
    if scale is None:
        if isinstance(v, (list, tuple)) and v and isinstance(v[0], (list, tuple)):
            return "[" + "; ".join(" ".join(f"{float(x):.4g}" for x in row) for row in v) + "]", unit
        if isinstance(v, (list, tuple)):
            return "(" + ", ".join(f"{float(x):.4g}" for x in v) + ")", unit
        return str(v), unit
    a = np.asarray(v, dtype=float) * scale
    if a.ndim == 0:
        return ("∞" if np.isinf(a) else f"{float(a):.4g}"), unit
    return "(" + ", ".join("∞" if np.isinf(x) else ("−∞" if np.isneginf(x) else f"{x:.4g}") for x in a) + ")", unit


def _tolerance_rows(d: Mapping, part: str = "") -> list[list[str]]:
    t = d.get("type", "?")
    if t == "product":
        return _tolerance_rows(d["position"], "position") + _tolerance_rows(d["orientation"], "orientation")
    if t == "intersection":
        return [row for k, sub in enumerate(d["domains"]) for row in _tolerance_rows(sub, f"{part or 'part'} {k + 1}")]
    rows = []
    for k, v in d.items():
        if k == "type":
            continue
        if k == "center" and not np.any(np.asarray(v, dtype=float)):
            continue
        if k == "rotation" and np.allclose(np.asarray(v, float), np.eye(3)):
            continue
        val, unit = _value_with_unit(k, v)
        rows.append([part or "—", t, k, val, unit])
    return rows


def _sigma_cell(row: Mapping) -> tuple[str, str, str]:
    """(mean, std, unit) of an error-model row in mm or deg."""
    if row["unit"] == "rad":
        f, u = 180.0 / math.pi, "deg"
    else:
        f, u = 1e3, "mm"
    return f"{row['mean'] * f:.4g}", f"{row['std'] * f:.4g}", u



def _inputs_section(study) -> str:
    from kinrel.geometry.kinematics import fk
    from kinrel.geometry.rotations import matrix_to_wpr

    m = study.model
    base_p, base_w = m.base[:3, 3], matrix_to_wpr(m.base[:3, :3])
    rows = [
        ["robot", m.name],
        ["description", getattr(m, "description", "")],
        ["joints", m.n],
        ["kinematic convention", m.convention],
        ["joint convention", m.joint_convention],
    ]
    # the tool and base as the user wrote them (the model's internal transforms, e.g. the
    # faceplate convention of a catalogue arm, are not inputs)
    from kinrel._core.units import to_si

    for part, what in (("tool", "relative to the faceplate"), ("base", "World → robot base")):
        raw = study.raw.get(part) if hasattr(study, "raw") else None
        if isinstance(raw, Mapping):
            si = to_si(raw, part)
            rows.append([f"{part} ({what}): position (mm)", vec(si.get("position", [0, 0, 0]), 1e3, ".2f")])
            rows.append([f"{part} ({what}): W, P, R (deg)", vec(si.get("wpr", [0, 0, 0]), 180 / math.pi, ".2f")])
        elif part == "tool":
            rows.append(["tool", "none: the tool point is the faceplate"])
        elif not np.allclose(m.base, np.eye(4)):
            rows += [["robot base (model): position (mm)", vec(base_p, 1e3, ".2f")],
                     ["robot base (model): W, P, R (deg)", vec(base_w, 180 / math.pi, ".2f")]]
    robot = table(["field", "value"], rows)
    trows = []
    for t in study.targets:
        T = fk(m, t.q, limits="ignore")
        trows.append([t.name, vec(t.q, 180 / math.pi, ".2f"), t.source + (f" ({t.branch})" if t.branch else ""),
                      vec(T[:3, 3], 1e3, ".1f"), vec(matrix_to_wpr(T[:3, :3]), 180 / math.pi, ".2f")])
    targets = table(["target", "joints (deg)", "given as", "TCP position (mm)", "TCP W, P, R (deg)"], trows)
    erows = []
    for row in study.errors.table():
        mean, std, unit = _sigma_cell(row)
        erows.append([row["name"], row["group"], row["law"], mean, std, unit])
    errors = table(["parameter", "group", "law", "mean", "σ", "unit"], erows, num=(3, 4))
    C = study.errors.correlation
    names = study.errors.names
    crow = [[names[a], names[b], f"{C[a, b]:+.3f}"] for a in range(len(names)) for b in range(a + 1, len(names))
            if C[a, b] != 0.0]
    none = '<p class="muted">No correlations: the parameters are independent.</p>'
    corr = table(["parameter", "parameter", "ρ"], crow, num=(2,)) if crow else none
    tol = table(["part", "type", "field", "value", "unit"], _tolerance_rows(study.tolerance.to_dict()), num=(3,))
    return (
        '<section id="inputs"><h2>1. Inputs</h2><div class="grid"><div><h3>Robot and tool</h3>' + robot
        + "</div><div><h3>Tolerance Ω (nominal tool frame)</h3>" + tol
        + '<p class="muted">Position deviations are expressed in the nominal tool frame; orientation deviations are '
          "the rotation R<sub>nom</sub><sup>T</sup>R.</p></div></div>"
        + "<h3>Targets</h3>" + targets
        + '<div class="grid"><div><h3>Error model</h3>' + errors + "</div><div><h3>Correlations</h3>" + corr
        + "</div></div></section>"
    )


def _primary(run: StudyRun, t: TargetRun) -> ReliabilityResult | None:
    own = str(run.study.estimator.get("method", "analytic"))
    for r in t.results:
        if r.method == own:
            return r
    return t.results[0] if t.results else None


def _summary_section(run: StudyRun, r_min) -> str:
    cards = []
    for t in run.targets:
        r = _primary(run, t)
        if r is None:
            cards.append(f'<div class="card"><div class="k">{esc(t.name)}</div><div class="v">—</div>'
                         f'<div class="s">no estimate</div></div>')
            continue
        ci = "" if r.ci is None else f"95 % CI [{r.ci[0]:.4f}, {r.ci[1]:.4f}]"
        badge = ""
        if r_min is not None:
            ok = (r.ci[0] if r.ci is not None else r.reliability) >= r_min
            badge = f' <span class="badge {"ok" if ok else "bad"}">{"≥" if ok else "<"} R_min {r_min:g}</span>'
        if t.warnings:
            badge += ' <span class="badge warn">warnings</span>'
        checks = "".join(
            f'<div class="s">check {esc(o.method)}: R = {o.reliability:.4f}'
            + (f" [{o.ci[0]:.4f}, {o.ci[1]:.4f}]" if o.ci is not None else "") + "</div>"
            for o in t.results if o is not r)
        cards.append(f'<div class="card"><div class="k">{esc(t.name)}</div><div class="v">R = {r.reliability:.4f}</div>'
                     f'<div class="s">{esc(r.method)} · 1 − R = {esc(fmt_p(r.failure_probability))}'
                     f'{" · " + esc(ci) if ci else ""}</div>{checks}<div class="s">{badge}</div></div>')
    warn = run.all_warnings
    wl = ""
    if warn:
        wl = ('<div class="warnings"><h3>Warnings</h3><ul>' + "".join(f"<li>{esc(w)}</li>" for w in warn)
              + "</ul></div>")
    return ('<section id="summary"><h2>Summary</h2><div class="cards">' + "".join(cards) + "</div>" + wl
            + f'<p class="muted">Primary estimator: <code>{esc(run.study.estimator.get("method", "analytic"))}</code>; '
              f"methods run: {esc(', '.join(run.methods))}. R is the probability that the tool pose lies in Ω.</p></section>")


def _results_section(run: StudyRun, figs: _Figures, r_min) -> str:
    rows = []
    for t in run.targets:
        for r in t.results:
            rows.append([t.name, r.method, fmt(r.reliability),
                         "—" if r.ci is None else f"[{r.ci[0]:.6f}, {r.ci[1]:.6f}]",
                         fmt_p(r.failure_probability), fmt(r.position_reliability), fmt(r.orientation_reliability),
                         "—" if r.samples is None else f"{r.samples:,}", f"{r.elapsed_s * 1e3:.1f}",
                         _ms(r.setup_s), r.model])
    parts = ['<section id="results"><h2>2. Results</h2>']
    if rows:
        parts.append(table(["target", "method", "R", "95 % CI", "1 − R", "R position", "R orientation", "samples N",
                            "time (ms)", "set-up (ms)", "model"], rows, num=(2, 3, 4, 5, 6, 7, 8, 9)))
        parts.append('<p class="muted">Time: the estimate\'s own work. Set-up: one-time costs it met, reported apart '
                     "(loading compiled code, building quadrature rules, compiling the problem for the kernels; "
                     "large for the first estimate of a run only).</p>")
        parts.append(figs(
            method_comparison(run.results, r_min=r_min),
            "Failure probability 1 − R of each target by method on a log axis (left; bars: 95 % confidence "
            "intervals of the sampling methods) and each sampling estimate's difference from the analytic "
            "first-order value with its 95 % interval, in units of 10⁻³ (right: a bar that misses zero is a "
            "first-order error the sampling resolves). Methods without an interval are exact for their model."))
        hist = [r for r in run.results if len(r.history)]
        if hist:
            analytic = [r for r in run.results if not len(r.history) and r.method == "analytic"]
            parts.append(figs(
                convergence(hist + analytic),
                "Convergence of the sampling estimators: estimate with its 95 % interval (left; with several "
                "targets as the difference from each target's analytic R, ×10⁻³) and interval half-width "
                "(right) against the number of samples N, one marker per checkpoint of the stopping rule; each "
                "target has one colour, its analytic value is the dashed line of that colour; dotted grey: the "
                "N^-1/2 slope, drawn below the data."))
        clouds = [t for t in run.targets if t.cloud is not None]
        if len(clouds) > 1:
            spatial = any(bool(np.ptp(t.cloud[:, 2]) > 1e-12) for t in clouds)
            data = [{"name": t.name, "samples": t.cloud, "inside": t.cloud_inside, "cov": t.distribution.cov,
                     "mean": t.distribution.mean,
                     "reliability": None if _primary(run, t) is None else _primary(run, t).reliability}
                    for t in clouds]
            parts.append(figs(
                pose_cloud_panel(data, domain=run.study.tolerance, planes=("xy", "yz") if spatial else ("xy",)),
                f"Pose clouds of all targets side by side on one scale per row (the paper's Figure 8): "
                f"{clouds[0].cloud.shape[0]:,} exact-kinematics samples per target in the nominal tool frame (mm), "
                "coloured by point density; red crosses: samples whose pose is outside Ω (position or "
                "orientation); green: tolerance section; black: 95 % ellipse of the first-order model; R of the "
                "primary estimator on each panel."))
        sobol = [t.sensitivity for t in run.targets if t.sensitivity is not None]
        if sobol:
            parts.append(figs(
                sensitivity_indices(sobol),
                "Which error source to tighten: per target, each group of error sources' share of the first-order "
                "position and orientation variance (the linear model) beside its Sobol' first-order and total "
                "indices of the failure indicator (exact kinematics, Monte Carlo pick-freeze with "
                f"N = {sobol[0].samples:,} rows; bars: {sobol[0].confidence:.0%} intervals). First order: the failure variance the source "
                "explains alone; total: including its interactions with the others."))
    else:
        parts.append('<p class="muted">No estimator produced a result (see the warnings).</p>')
    parts.append("</section>")
    return "".join(parts)


def _target_section(run: StudyRun, t: TargetRun, k: int, figs: _Figures) -> str:
    d = t.distribution
    ps = d.position_sigma * 1e3
    os_ = d.orientation_sigma * 180 / math.pi
    stats_rows = [
        ["σ position x, y, z (mm)", vec(ps, 1.0, ".4f")],
        ["σ orientation rx, ry, rz (deg)", vec(os_, 1.0, ".4f")],
        ["mean position (mm)", vec(d.mean[:3], 1e3, ".4f")],
    ]
    s = t.singularity
    sing_rows = [["σ_min, length-scaled Jacobian", f"{s['sigma_min']:.4g}"],
                 ["condition number", f"{s['condition']:.4g}"]]
    if "elbow_deg" in s:
        sing_rows += [["elbow from singular (deg)", f"{s['elbow_deg']:.1f}"],
                      ["J5 from wrist singularity (deg)", f"{s['wrist_deg']:.1f}"],
                      ["wrist centre from J1 axis (mm)", f"{s['shoulder_m'] * 1e3:.1f}"]]
    parts = [f'<section id="target-{k}"><h2>3.{k + 1}. Target “{esc(t.name)}”</h2>',
             '<div class="grid"><div><h3>First-order pose model</h3>', table(["quantity", "value"], stats_rows, num=(1,)),
             "</div><div><h3>Distance from singularities</h3>", table(["quantity", "value"], sing_rows, num=(1,)),
             "</div></div>"]
    if t.warnings:
        parts.append('<div class="warnings"><ul>' + "".join(f"<li>{esc(w)}</li>" for w in t.warnings) + "</ul></div>")
    if t.cloud is not None:
        spatial = bool(np.ptp(t.cloud[:, 2]) > 1e-12)  # a planar arm has no z spread: one plane, no 3-D view
        views = pose_cloud_views(t.cloud, cov=d.cov, mean=d.mean, domain=run.study.tolerance,
                                 planes=("xy", "xz", "yz") if spatial else ("xy",), include_3d=spatial,
                                 inside=t.cloud_inside)
        parts.append(figs(
            views,
            f"Pose cloud at “{t.name}”: {t.cloud.shape[0]:,} samples of the {t.cloud_source} in the tool xy, xz "
            "and yz planes and in 3-D, coloured by point density (one colour bar); red crosses: samples outside "
            "Ω; green: tolerance section to scale; black: 95 % ellipse (ellipsoid) of the first-order model; "
            "plus: nominal pose. Tool-frame axes in mm; each panel has its own scale (the side-by-side figure of "
            "section 2 has one)."))
    try:
        imp = d.importance()
        parts.append(figs(
            importance_factors(imp),
            f"Importance factors at “{t.name}”: each parameter's share of the first-order position and "
            "orientation variance (negative: a correlation that cancels variance)."))
    except KinrelError:
        pass
    meas = run.measured.get(t.name)
    if meas is not None:
        ratio = sigma_ratio(meas, d.position_cov)
        if ratio > INSET_RATIO or ratio < 1 / INSET_RATIO:
            parts.append('<div class="warnings"><ul><li>' + esc(_scale_warning(t.name, ratio)) + "</li></ul></div>")
        parts.append(figs(measured_vs_model(meas, d.position_cov, model_mean=d.mean[:3]),
                          f"Measured vs model error ellipse at “{t.name}” (tool xy plane, mm); the measured "
                          "deviations are taken from their own mean, so their centre is the nominal by "
                          "construction. When the two differ by more than a factor "
                          f"{INSET_RATIO:g} an inset zooms on the smaller."))
    parts.append("</section>")
    return "".join(parts)


def _scale_warning(name: str, ratio: float) -> str:
    """The warning for a measured spread orders of magnitude from the model's."""
    return (f"{name}: the model σ is {ratio:.3g} × the measured σ: the measurements (a repeatability set?) and "
            "the model (accuracy over the error model) describe different things; compare like with like before "
            "drawing conclusions")


def _measurement_section(run: StudyRun, figs: _Figures) -> str:
    if not run.measured:
        return ""
    names = [t.name for t in run.targets if t.name in run.measured]
    tr = {t.name: t for t in run.targets}
    fig = variance_comparison([run.measured[n][:, :3] for n in names], [tr[n].distribution.position_cov for n in names],
                              names)
    warn = [_scale_warning(n, r) for n in names for r in [sigma_ratio(run.measured[n], tr[n].distribution.position_cov)]
            if r > INSET_RATIO or r < 1 / INSET_RATIO]
    wl = ('<div class="warnings"><ul>' + "".join(f"<li>{esc(w)}</li>" for w in warn) + "</ul></div>") if warn else ""
    return ('<section id="measurement"><h2>Measured vs model</h2>' + wl
            + figs(fig, "Variances of measured and model position errors per target and tool axis (mm², log axis: "
                        "the two may differ by orders of magnitude).")
            + "</section>")


def _tolerance_short(study) -> str:
    """Ω in one line for figure titles, e.g. "cylinder r = 1 mm, h = 2 mm; angle_box ±(3, 3, 3) deg"."""
    names = {"radius": "r", "height": "h", "delta": "±", "half_widths": "±", "max_tilt": "tilt ≤", "max_angle": "angle ≤"}
    parts: dict[str, list[str]] = {}
    for _part, typ, fld, val, unit in _tolerance_rows(study.tolerance.to_dict()):
        if fld in ("axis", "convention", "mode", "rotation", "side"):
            continue
        key = names.get(fld, fld + " =")
        parts.setdefault(typ, []).append(f"{key}{'' if key.endswith('±') else ' '}{val} {unit}".strip())
    return "; ".join(f"{t} {', '.join(v)}" for t, v in parts.items())


def _plane_overlays(m, keep, scale=1e3):
    """Circles and boxes of a keep-out cut by a horizontal plane map, in the map's (u, v) mm."""
    meta = m.metadata
    o = np.asarray(meta.get("origin", [0, 0, 0]), float)
    A = np.asarray(meta.get("plane_axes", [[1, 0, 0], [0, 1, 0]]), float)
    circles, boxes = [], []
    if keep is None or abs(np.cross(A[0], A[1])[2]) < 1 - 1e-9:
        return circles, boxes  # not a horizontal plane: no outline (the cells still carry the exclusion)
    if keep.column_axis is not None:
        c = np.asarray(keep.column_axis) - o
        circles.append((float(c @ A[0]) * scale, float(c @ A[1]) * scale, keep.column_radius * scale,
                        "robot column about J1 (no tool point above it)"))
    for b in keep.boxes:
        lo, hi = np.asarray(b.lower), np.asarray(b.upper)
        if lo[2] <= o[2] <= hi[2]:
            corners = np.array([[lo[0], lo[1], o[2]], [hi[0], hi[1], o[2]]]) - o
            u, v = corners @ A[0] * scale, corners @ A[1] * scale
            boxes.append(((min(u), min(v)), (max(u), max(v)), f"keep-out box “{b.name}”"))
    return circles, boxes


def _axis_label(vec3, name) -> str:
    v = np.asarray(vec3, float)
    for k, ax in enumerate("XYZ"):
        e = np.zeros(3)
        e[k] = 1
        if np.allclose(v, e):
            return f"World {ax} (mm)"
        if np.allclose(v, -e):
            return f"−World {ax} (mm)"
    return f"{name} along {vec(v, 1.0, '.3g')} (mm)"


def _one_map(run: StudyRun, m, figs: _Figures, r_min, keep) -> str:
    from kinrel.geometry.rotations import matrix_to_wpr

    study = run.study
    tol = _tolerance_short(study)
    excluded = None if m.excluded is None else np.asarray(m.excluded).T
    env = m.envelope
    untrusted = None if env is None else (np.asarray(m.reachable) & ~np.asarray(env)).T
    ut_label = f"first order not trusted (|R₂ − R₁| > {TRUST_SHIFT:.0e})"
    # arrays are (n0, n1) with axis 0 the first coordinate: the first coordinate on x (θ2 / World X)
    R, mask = m.reliability.T, ~m.reachable.T
    if m.kind == "joints":
        x, y = np.degrees(m.axes[0]), np.degrees(m.axes[1])
        xl, yl = f"θ{m.axis_names[0][1:]} = {m.axis_names[0]} (deg)", f"θ{m.axis_names[1][1:]} = {m.axis_names[1]} (deg)"
        js = [int(j) for j in m.metadata.get("joints", [2, 3])]
        q = np.degrees(np.asarray(m.metadata.get("q_ref"), float))
        fixed = ", ".join(f"J{k + 1} = {q[k]:.0f}°" for k in range(q.size) if k + 1 not in js)
        ref = map_reference(study)
        title = f"Joint map at “{ref}”: {fixed}\nΩ: {tol}"
        fig = reliability_map(x, y, R, mask=mask, excluded=excluded, xlabel=xl, ylabel=yl, r_min=r_min, title=title,
                              untrusted=untrusted, untrusted_label=ut_label)
        what = ("two-joint map (the paper's Figure 9, as a colour map), the other joints fixed at the reference "
                f"target “{ref}”; grey hatched cells leave the joint limits")
    else:
        meta = m.metadata
        o = np.asarray(meta.get("origin"), float)
        A = np.asarray(meta.get("plane_axes"), float)
        w = matrix_to_wpr(np.asarray(meta.get("rotation"), float))
        x, y = m.axes[0] * 1e3, m.axes[1] * 1e3
        xl, yl = _axis_label(A[0], "u"), _axis_label(A[1], "v")
        horizontal = abs(np.cross(A[0], A[1])[2]) > 1 - 1e-9
        plane = (f"plane z = {o[2] * 1e3:.0f} mm (top view, World X right, Y up)" if horizontal
                 else f"plane through {vec(o, 1e3, '.0f')} mm")
        title = (f"Workspace map, {plane}\ntool W, P, R = {vec(w, 180 / math.pi, '.0f')}°; Ω: {tol}")
        circles, boxes = _plane_overlays(m, keep)
        fig = reliability_map(x, y, R, mask=mask, excluded=excluded, xlabel=xl, ylabel=yl, r_min=r_min, title=title,
                              equal_aspect=True, circles=circles, boxes=boxes, untrusted=untrusted,
                              untrusted_label=ut_label)
        what = (f"workspace map (the paper's Figure 17) over the {plane}; every cell takes its most reliable IK "
                "branch that stays out of the keep-out; grey hatched cells have no IK solution")
    summ = m.summary(r_min)
    rows = [["cells (reachable)", f"{summ['cells']} ({summ['reachable']})"], ["method", m.method]]
    if m.excluded is not None:
        rows.append(["excluded by the keep-out", f"{int(np.sum(m.excluded))}"])
    if env is not None:
        rows.append(["first order trusted (operational envelope)",
                     f"{int(np.sum(env))} of {int(np.sum(m.reachable))} reachable cells"])
    if summ["reachable"]:
        b = summ["best"]
        i, j = b["index"]
        Z = np.ma.array(R, mask=mask | ~np.isfinite(R))
        note = boundary_note(Z, j, i)
        where = (f"θ = {vec(np.degrees(b['q']), 1.0, '.1f')}°" if m.kind == "joints"
                 else f"World {vec(b['position'], 1e3, '.0f')} mm")
        rows += [["best R", f"{b['reliability']:.6f} at {where}" + (f" — {note}: a boundary value" if note else "")],
                 ["worst R", f"{summ['worst']['reliability']:.6f}"]]
    if "region" in summ:
        rows.append([f"cells with R ≥ {r_min:g}", f"{summ['region']['cells']} "
                     f"({100 * summ['region']['fraction_of_reachable']:.1f} % of reachable)"])
    ko = "" if keep is None else f" Pale red cells are excluded by the keep-out ({keep.describe()})."
    if untrusted is not None:
        ko += (f" Cross-hatched cells lie outside the first-order operational envelope: there the second-order R "
               f"differs from the first-order R by more than {TRUST_SHIFT:.0e} (or the skew guard fails), so the "
               "first-order value should be checked by Monte Carlo or read with `--method second_order`.")
    return (f'<h3>{"Joint map" if m.kind == "joints" else "Workspace map"}</h3>' + table(["map", "value"], rows)
            + figs(fig, f"First-order R over the {what}.{ko} Orange dot: the highest R (labelled when it lies on the "
                        "grid's edge or beside an excluded cell, where the optimum may lie beyond; the star then "
                        "marks the best interior cell); black dot: the lowest R. `kinrel map` computes the map at "
                        "full size, Monte-Carlo corrected on request."))


def map_reference(study) -> str:
    """Name of the target whose joints a joint map keeps fixed (``[map] reference``, default the first)."""
    from kinrel.study.maps import map_settings

    return str(map_settings(study).get("reference", study.targets[0].name))


def _map_section(run: StudyRun, figs: _Figures, r_min) -> str:
    maps = run.maps or ((run.reliability_map,) if run.reliability_map is not None else ())
    if not maps:
        return ""
    from kinrel.study.maps import map_keep_out, map_settings

    if r_min is None:
        r_min = map_settings(run.study).get("r_min")
    keep = map_keep_out(run.study)
    return ('<section id="map"><h2>Reliability maps</h2>' + "".join(_one_map(run, m, figs, r_min, keep) for m in maps)
            + "</section>")


def _lifetime_section(run: StudyRun, figs: _Figures) -> str:
    life = run.lifetime
    if life is None:
        return ""
    parts = ['<section id="lifetime"><h2>Failures and degradation</h2>']
    data = ", ".join(life.sources)
    if data:
        parts.append(f'<p class="muted">Life data: {esc(data)}.</p>')
    synthetic = " (SYNTHETIC example data)" if any("SYNTHETIC" in x for x in life.sources) else ""
    if life.power_law is not None:
        f = life.power_law
        verdict = ""
        if life.trend is not None:
            tr = life.trend
            verdict = ("HPP: no significant trend, a constant failure rate is not rejected" if tr.p_value >= 0.05
                       else f"NHPP: significant {tr.direction} trend")
        rows = [["failures", life.failure_log.n_failures], ["observed until (h)", f"{f.end_time:.1f}"],
                ["NHPP shape β", f"{f.beta:.3f}"], [f"β {f.confidence:.0%} interval".replace("%", " %"),
                                                     vec(f.beta_ci, 1.0, ".3f")],
                ["λ (failures / h^β)", f"{f.lam:.4g}"]]
        if life.trend is not None:
            rows += [[f"{life.trend.name} (U, p)", f"U = {life.trend.statistic:.2f}, p = {life.trend.p_value:.3f}"],
                     ["model", verdict]]
        parts.append(table(["power-law NHPP (Crow-AMSAA)", "value"], rows, num=(1,)))
        lo, hi = f.beta_ci
        cap = (f"Cumulative failures{synthetic} with the fitted power-law NHPP N(t) = λ t^β (β = {f.beta:.2f}, 95 % "
               f"interval [{lo:.2f}, {hi:.2f}])")
        if life.trend is not None:
            cap += (f"; the {life.trend.name} gives p = {life.trend.p_value:.2f}: {verdict}"
                    + (" — β > 1 here is not evidence of wear-out" if life.trend.p_value >= 0.05 and f.beta > 1 else ""))
        cap += ". Right: the observed intensity in bins of equal failure counts (the last bin ends at the end of " \
               "observation) with the fitted u(t)."
        parts.append(figs(failure_curve(life.nhpp, fit=f, trend=life.trend), cap))
    if life.reliability is not None:
        g = "as given in the study" if life.degradation_fit is None else f"{life.degradation_fit.relative_gain:.3f} (fitted)"
        if life.gain_se:
            g += f" ± {life.gain_se:.2g} (standard error)"
        rows = [["degradation gain g (Σq(t) = Σq(0)(1 + g Φ(t)))", g],
                ["R_min", "—" if life.r_min is None else f"{life.r_min:g}"]]
        for fc in life.forecasts:
            rows.append([f"calibrations, “{fc['name']}” (h)",
                         ", ".join(f"{c:.0f}" for c in fc["calibrations"]) or "none needed"])
        parts.append(table(["degradation", "value"], rows))
        band = " with its 95 % forecast band (from the standard error of g)" if life.gain_se else ""
        parts.append(figs(
            reliability_forecasts(life.forecasts, r_min=life.r_min),
            f"First-order R(t) of every target as Σq grows{synthetic}{band}; dotted lines in a target's colour: "
            "the calibration times of its own plan (each resets Σq so that R stays ≥ R_min). The plan follows the "
            "central curve: where the band's lower edge dips below R_min before a calibration, a plan on the lower "
            "bound would calibrate earlier."))
    for n in life.notes:
        parts.append(f'<p class="muted">{esc(n)}</p>')
    parts.append("</section>")
    return "".join(parts)


_METHOD_NOTES = {
    "analytic": "Exact probability of the first-order (linearised) Gaussian pose model in Ω; no sampling error.",
    "mc": "Crude Monte Carlo of the exact (nonlinear) kinematics; binomial 95 % interval.",
    "qmc": "Randomised quasi-Monte Carlo of the exact kinematics.",
    "lhs": "Latin hypercube sampling of the exact kinematics.",
    "cv": "Monte Carlo with the first-order model as control variate.",
    "is": "Importance sampling around the design point (rare events).",
    "subset": "Subset simulation (rare events).",
    "form": "First-order reliability method: an approximation (design point, β).",
    "sorm": "Second-order reliability method: an approximation.",
    "auto": "Method chosen automatically from the expected failure probability.",
}


def _ms(seconds: float | None) -> str:
    return "—" if seconds is None else f"{seconds * 1e3:.1f}"


def _notes_section(run: StudyRun) -> str:
    rows = []
    for m in run.methods:
        rs = [r for r in run.results if r.method == m]
        opts = ", ".join(f"{k} = {v}" for k, v in run.options.get(m, {}).items()) or "defaults"
        if rs:
            n = sum(r.samples or 0 for r in rs)
            t = sum(r.elapsed_s for r in rs)
            setup = [r.setup_s for r in rs if r.setup_s is not None]
            notes = sorted({x for r in rs for x in r.notes})
            rows.append([m, rs[0].model + ("" if rs[0].exact else " (approximation)"), _METHOD_NOTES.get(m, ""),
                         opts, f"{n:,}" if n else "—", f"{t:.3f}", f"{sum(setup):.3f}" if setup else "—",
                         " ".join(notes)])
        else:
            rows.append([m, "—", _METHOD_NOTES.get(m, ""), opts, "—", "—", "—", "not run"])
    clouds = sorted({t.cloud_source for t in run.targets if t.cloud is not None})
    return ('<section id="notes"><h2>Method notes</h2>'
            + table(["method", "model", "approximation", "options", "samples (all targets)", "work (s)", "set-up (s)",
                     "notes"], rows, num=(4, 5, 6))
            + (f'<p class="muted">Pose clouds: {esc("; ".join(clouds))}. Ellipses: χ²₂(0.95) contours of the first-order '
               "covariance in each plane; ellipsoid: χ²₃(0.95).</p>" if clouds else "")
            + f'<p class="muted">Computations (estimators, clouds, life data, maps) {run.elapsed_s:.2f} s; '
              "the figures are drawn after.</p></section>")


def _numbered(sections: Sequence[str], start: int) -> str:
    out, k = [], start
    for sec in sections:
        if sec:
            out.append(sec.replace("<h2>", f"<h2>{k}. ", 1))
            k += 1
    return "".join(out)


def render_html(run: StudyRun, *, dpi: int = 110, r_min: float | None = None, title: str | None = None) -> str:
    """The report of a :class:`StudyRun` as one self-contained HTML document.

    Parameters
    ----------
    run : StudyRun
    dpi : int
        Resolution of the embedded PNG figures.
    r_min : float, optional
        Required reliability (default: the one given to :func:`run_study` for life data).
    title : str, optional

    Returns
    -------
    str
        HTML5 text; figures are ``data:image/png;base64`` images, the style sheet is inline,
        there are no scripts and no external references.
    """
    study = run.study
    if r_min is None and run.lifetime is not None:
        r_min = run.lifetime.r_min
    title = title or f"Reliability report — {study.name}"
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    nav = [("summary", "Summary"), ("inputs", "Inputs"), ("results", "Results")]
    nav += [(f"target-{k}", t.name) for k, t in enumerate(run.targets)]
    if run.reliability_map is not None or run.maps:
        nav.append(("map", "Maps"))
    if run.measured:
        nav.append(("measurement", "Measured"))
    if run.lifetime is not None:
        nav.append(("lifetime", "Failures"))
    nav.append(("notes", "Notes"))
    figs = _Figures(dpi)
    body = [
        f"<header><h1>{esc(title)}</h1><p>{esc(study.description)}</p>",
        f"<p>Study file <code>{esc(study.source)}</code> · robot {esc(study.model.name)} · "
        f"{len(study.errors.names)} random parameters · generated {esc(now)} by kinrel {esc(__version__)}</p>",
        "<nav>" + "".join(f'<a href="#{esc(a)}">{esc(b)}</a>' for a, b in nav) + "</nav></header><main>",
        _summary_section(run, r_min),
        _inputs_section(study),
        _results_section(run, figs, r_min),
        "".join(_target_section(run, t, k, figs) for k, t in enumerate(run.targets)),
        _numbered([_map_section(run, figs, r_min), _measurement_section(run, figs), _lifetime_section(run, figs),
                   _notes_section(run)], 4),
        f"</main><footer>kinrel {esc(__version__)} · Python {esc(platform.python_version())} · "
        "R = P(pose deviation ∈ Ω) · lengths in mm, angles in deg</footer>",
    ]
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>" + "".join(body) + "</body></html>\n"
    )


def build_report(study, *, dpi: int = 110, **options) -> str:
    """Run a study (:func:`run_study`, same keyword options) and return its HTML report.

    Parameters
    ----------
    study : Study
    dpi : int
        Resolution of the embedded figures.
    **options
        Passed to :func:`run_study`.

    Returns
    -------
    str
    """
    run = run_study(study, **options)
    return render_html(run, dpi=dpi, r_min=options.get("r_min"))


def write_report(study, path, *, dpi: int = 110, **options) -> dict:
    """Run a study and write its HTML report to ``path`` (parents are created).

    Parameters
    ----------
    study : Study or path-like
        A study or a study file.
    path : path-like
        The HTML file to write.
    dpi : int
    **options
        Passed to :func:`run_study`.

    Returns
    -------
    dict
        JSON-ready summary: ``report`` (the path written), ``study``, ``methods``,
        ``results`` (each :meth:`ReliabilityResult.to_dict`), ``warnings``, ``elapsed_s``.
    """
    if isinstance(study, (str, Path)):
        from kinrel.study.files import load_study

        study = load_study(study)
    run = run_study(study, **options)
    text = render_html(run, dpi=dpi, r_min=options.get("r_min"))
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(p) as fh:  # a kill never leaves a partial report
            fh.write(text)
    except OSError as exc:
        raise KinrelError(f"output: cannot write {str(p)!r} ({exc.strerror})") from None
    out = {"report": str(p)}
    out.update(run.summary())
    json.dumps(out)  # fail here, not in the caller, if something is not serialisable
    return out
