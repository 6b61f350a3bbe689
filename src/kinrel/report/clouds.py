"""Pose clouds: sampled pose deviations at a target with the tolerance to scale and the model ellipse.

* :func:`pose_cloud` — sampled position deviations in a tool-frame plane with a density
  colouring, the nominal point, the tolerance section to scale and the first-order 95 %
  ellipse (the paper's Figures 8, 10);
* :func:`pose_cloud_3d` — the same in 3-D with the tolerance surface and the 95 % ellipsoid
  (Figure 12); :func:`pose_cloud_views` puts them side by side;
* :func:`ellipse_parameters` and :func:`tolerance_sections` — the geometry they draw.

Inputs are SI (m, m^2) in the nominal tool frame; the axes show mm.
"""
from __future__ import annotations

import copy
import math
from typing import Sequence

import matplotlib as mpl
import numpy as np
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Ellipse, Patch, Rectangle
from matplotlib.ticker import MaxNLocator
from scipy import ndimage, stats

from kinrel._core.validation import KinrelError
from kinrel.report.style import (
    AXIS_NAMES,
    ELLIPSE_COLOR,
    MM,
    NOMINAL_COLOR,
    OUTSIDE_COLOR,
    TOLERANCE_COLOR,
    as_samples,
    figure_axes,
    new_figure,
    plane_axes,
    position_cov,
    square_limits,
    styled,
)

__all__ = ["ellipse_parameters", "tolerance_sections", "pose_cloud", "pose_cloud_3d", "pose_cloud_views",
           "pose_cloud_panel"]


def _fmt_mm(v: float) -> str:
    return f"{v * MM:.3g} mm"


# ----------------------------------------------------------------------------- geometry
def ellipse_parameters(cov, confidence: float = 0.95) -> tuple[float, float, float]:
    """Full axes and orientation of the ``confidence`` ellipse of a 2-D Gaussian.

    The ellipse is ``{x : x^T cov^-1 x <= chi2_2(confidence)}``.

    Parameters
    ----------
    cov : array_like, shape (2, 2)
        Covariance (any consistent unit).
    confidence : float
        Probability content, in (0, 1).

    Returns
    -------
    width, height : float
        Full lengths of the major and minor axes (same unit as ``sqrt(cov)``).
    angle : float
        Angle of the major axis from the first coordinate axis (degrees, in (-90, 90]).
    """
    c = np.asarray(cov, dtype=float)
    if c.shape != (2, 2):
        raise KinrelError(f"cov: expected a (2, 2) covariance, got shape {c.shape}")
    if not 0.0 < confidence < 1.0:
        raise KinrelError(f"confidence: expected a probability in (0, 1), got {confidence}")
    w, V = np.linalg.eigh(0.5 * (c + c.T))
    w = np.clip(w, 0.0, None)
    k = stats.chi2.ppf(confidence, 2)
    major = V[:, 1]
    angle = math.degrees(math.atan2(major[1], major[0]))
    if angle <= -90.0:
        angle += 180.0
    elif angle > 90.0:
        angle -= 180.0
    return 2.0 * math.sqrt(k * w[1]), 2.0 * math.sqrt(k * w[0]), angle


def _position_primitives(domain) -> list:
    if domain is None:
        return []
    prims = domain.primitives() if hasattr(domain, "primitives") else [domain]
    return [p for p in prims if getattr(p, "kind", None) == "position" or type(p).__name__ == "Coupled"]


def _aligned_axis(axis) -> int | None:
    a = np.asarray(axis, dtype=float)
    k = int(np.argmax(np.abs(a)))
    return k if abs(abs(a[k]) - 1.0) < 1e-9 else None


_BIG = 1e3  # m: stands in for an infinite extent (clipped by the axes limits)


def tolerance_sections(domain, plane: str = "xy") -> list[dict]:
    """Exact sections of the position tolerance by a tool-frame plane through the nominal point.

    Parameters
    ----------
    domain : Domain or None
        A tolerance domain (its position primitives are used; orientation parts are
        ignored; a ``Coupled`` constraint is cut at zero tilt, i.e. its cylinder of
        ``radius_max``).
    plane : {"xy", "xz", "yz"}

    Returns
    -------
    list of dict
        One entry per primitive, in SI (m): ``{"shape": "circle", "center": (u, v),
        "radius": r}``, ``{"shape": "rectangle", "lower": (u0, v0), "upper": (u1, v1)}``
        (infinite sides replaced by +-1000 m), ``{"shape": "ellipse", "center", "width",
        "height"}`` or ``{"shape": "margin", "domain": prim}`` when the section has no
        simple form (then the boundary is contoured from the margin); each with a
        ``"label"``. Empty sections are left out.
    """
    i, j = plane_axes(plane)
    k = 3 - i - j
    out: list[dict] = []
    for p in _position_primitives(domain):
        name = type(p).__name__
        c = np.asarray(getattr(p, "center", np.zeros(3)), dtype=float)
        if name == "Sphere":
            r2 = p.radius**2 - c[k] ** 2
            if r2 > 0:
                out.append({"shape": "circle", "center": (c[i], c[j]), "radius": math.sqrt(r2),
                            "label": f"tolerance: sphere r = {_fmt_mm(p.radius)}"})
        elif name in ("Cylinder", "Coupled"):
            r = p.radius if name == "Cylinder" else p.radius_max
            lo, hi = p.limits
            lo, hi = max(lo, -_BIG), min(hi, _BIG)
            ax = _aligned_axis(p.axis)
            sign = 1.0 if ax is None else float(np.sign(p.axis[ax]))
            what = f"cylinder r = {_fmt_mm(r)}" + ("" if math.isinf(p.height) else f", h = {_fmt_mm(p.height)}")
            if name == "Coupled":
                what = f"coupled, at zero tilt: r = {_fmt_mm(r)}"
            label = f"tolerance: {what}"
            if ax is None:
                out.append({"shape": "margin", "domain": p, "label": label})
            elif ax == k:
                z0, z1 = sorted((c[k] + sign * lo, c[k] + sign * hi))
                if z0 <= 0.0 <= z1:
                    out.append({"shape": "circle", "center": (c[i], c[j]), "radius": r, "label": label})
            else:
                r2 = r**2 - c[k] ** 2
                if r2 <= 0:
                    continue
                h = math.sqrt(r2)
                a0, a1 = sorted((c[ax] + sign * lo, c[ax] + sign * hi))
                other = j if ax == i else i
                lower = {ax: a0, other: c[other] - h}
                upper = {ax: a1, other: c[other] + h}
                out.append({"shape": "rectangle", "lower": (lower[i], lower[j]), "upper": (upper[i], upper[j]),
                            "label": label})
        elif name == "Box":
            if np.allclose(p.rotation, np.eye(3)):
                lo = np.clip(c + p.lower, -_BIG, _BIG)
                hi = np.clip(c + p.upper, -_BIG, _BIG)
                if lo[k] <= 0.0 <= hi[k]:
                    fin = [f"{(p.upper[m] - p.lower[m]) * MM:.3g}" for m in (i, j) if np.isfinite(p.upper[m] - p.lower[m])]
                    out.append({"shape": "rectangle", "lower": (lo[i], lo[j]), "upper": (hi[i], hi[j]),
                                "label": "tolerance: box" + (f" {' x '.join(fin)} mm" if fin else "")})
            else:
                out.append({"shape": "margin", "domain": p, "label": "tolerance: box"})
        elif name == "Ellipsoid" and np.allclose(p.axes_rotation, np.eye(3)):
            s = 1.0 - (c[k] / p.semi_axes[k]) ** 2
            if s > 0:
                out.append({"shape": "ellipse", "center": (c[i], c[j]), "width": 2 * p.semi_axes[i] * math.sqrt(s),
                            "height": 2 * p.semi_axes[j] * math.sqrt(s), "label": "tolerance: ellipsoid"})
        else:
            out.append({"shape": "margin", "domain": p, "label": f"tolerance: {name.lower()}"})
    return out


def _draw_sections(ax, sections, plane, limits):
    """Add tolerance patches (mm) to ``ax``; returns legend handles."""
    i, j = plane_axes(plane)
    handles, seen = [], set()
    face = to_rgba(TOLERANCE_COLOR, 0.16)
    for s in sections:
        kw = dict(facecolor=face, edgecolor=TOLERANCE_COLOR, linewidth=1.6, zorder=1, gid="tolerance")
        if s["shape"] == "circle":
            patch = Circle((s["center"][0] * MM, s["center"][1] * MM), s["radius"] * MM, **kw)
        elif s["shape"] == "rectangle":
            (u0, v0), (u1, v1) = s["lower"], s["upper"]
            patch = Rectangle((u0 * MM, v0 * MM), (u1 - u0) * MM, (v1 - v0) * MM, **kw)
        elif s["shape"] == "ellipse":
            patch = Ellipse((s["center"][0] * MM, s["center"][1] * MM), s["width"] * MM, s["height"] * MM, **kw)
        else:
            (x0, x1), (y0, y1) = limits
            u, v = np.meshgrid(np.linspace(x0, x1, 241), np.linspace(y0, y1, 241))
            pts = np.zeros(u.shape + (6,))
            pts[..., i], pts[..., j] = u / MM, v / MM
            m = np.asarray(s["domain"].margin(pts), dtype=float)
            if np.nanmin(m) < 0.0 < np.nanmax(m):
                ax.contourf(u, v, m, levels=[0.0, np.inf], colors=[face], zorder=1)
                ax.contour(u, v, m, levels=[0.0], colors=[TOLERANCE_COLOR], linewidths=1.6, zorder=1)
            patch = None
        if patch is not None:
            ax.add_patch(patch)
            # the outline again above the cloud, so that the boundary stays visible
            edge = copy.copy(patch)
            edge.set_facecolor("none")
            edge.set_zorder(3.5)
            edge.set_gid("tolerance-edge")
            ax.add_patch(edge)
        if s["label"] not in seen:
            seen.add(s["label"])
            handles.append(Patch(facecolor=face, edgecolor=TOLERANCE_COLOR, label=s["label"]))
    return handles


def _density(u, v, bins=60) -> np.ndarray:
    """Per-point value of a lightly smoothed 2-D histogram (a cheap KDE), normalised to max 1."""
    if u.size == 0:
        return np.zeros(0)
    H, xe, ye = np.histogram2d(u, v, bins=bins)
    H = ndimage.gaussian_filter(H, 1.0, mode="constant")
    iu = np.clip(np.searchsorted(xe, u, side="right") - 1, 0, H.shape[0] - 1)
    iv = np.clip(np.searchsorted(ye, v, side="right") - 1, 0, H.shape[1] - 1)
    d = H[iu, iv]
    return d / max(d.max(), 1.0)


def _thin(x: np.ndarray, max_points: int, seed: int = 0) -> np.ndarray:
    if max_points and x.shape[0] > max_points:
        idx = np.random.default_rng(seed).choice(x.shape[0], max_points, replace=False)
        return x[np.sort(idx)]
    return x


def _section_boxes(sections):
    boxes = []
    for s in sections:
        if s["shape"] == "circle":
            (cu, cv), r = s["center"], s["radius"]
            boxes.append([[cu - r, cv - r], [cu + r, cv + r]])
        elif s["shape"] == "rectangle":
            lo, hi = np.array(s["lower"]), np.array(s["upper"])
            lo = np.where(np.abs(lo) >= _BIG, np.nan, lo)
            hi = np.where(np.abs(hi) >= _BIG, np.nan, hi)
            boxes.append([lo, hi])
        elif s["shape"] == "ellipse":
            (cu, cv) = s["center"]
            boxes.append([[cu - s["width"] / 2, cv - s["height"] / 2], [cu + s["width"] / 2, cv + s["height"] / 2]])
    return [np.array(b, dtype=float) * MM for b in boxes]


# ----------------------------------------------------------------------------- pose cloud
@styled
def pose_cloud(samples, *, plane: str = "xy", cov=None, mean=None, domain=None, confidence: float = 0.95,
               bins: int = 60, max_points: int = 20000, title: str | None = None, legend: bool = True,
               colorbar: bool = True, inside=None, limits=None, ax=None) -> Figure:
    """Scatter of sampled position deviations in a tool-frame plane (the paper's Figures 8, 10).

    Parameters
    ----------
    samples : array_like, shape (n, 2), (n, 3) or (n, 6)
        Pose deviations ``(dp[, dw])`` in the nominal tool frame (m); only ``dp`` is drawn.
    plane : {"xy", "xz", "yz"}
        Tool-frame plane.
    cov : array_like, shape (2, 2), (3, 3) or (6, 6), optional
        First-order covariance of the deviation (m^2); its ``confidence`` ellipse is drawn.
    mean : array_like, optional
        Mean of the first-order model (m); default 0 (the nominal point).
    domain : Domain, optional
        Tolerance; its section by the plane is drawn to scale (:func:`tolerance_sections`).
    confidence : float
        Probability content of the ellipse (``chi2_2`` quantile).
    bins : int
        Bins per axis of the 2-D histogram giving each point's density colour.
    max_points : int
        At most this many points are drawn (a random subset; 0 = all).
    title : str, optional
    legend, colorbar : bool
    inside : array_like of bool, shape (n,), optional
        Whether each sample's pose lies in Ω (all six coordinates); the samples outside
        are drawn on top as red crosses (``gid="outside"``).
    limits : ((u0, u1), (v0, v1)), optional
        Axes limits in mm (default: square limits around the data), e.g. one scale for
        several panels.
    ax : matplotlib Axes, optional
        Draw into these axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        Axes in mm. The tolerance patches carry ``gid="tolerance"``, the ellipse
        ``gid="ellipse"``, the nominal marker ``gid="nominal"``, the scatter ``gid="cloud"``.
    """
    i, j = plane_axes(plane)
    x = as_samples(samples)
    n_all = x.shape[0]
    out_mask = None
    if inside is not None:
        ins = np.asarray(inside, dtype=bool).reshape(-1)
        if ins.shape != (n_all,):
            raise KinrelError(f"inside: expected {n_all} flags, got shape {ins.shape}")
        x = np.column_stack([x, ~ins])
    x = _thin(x, max_points)
    if inside is not None:
        out_mask = x[:, -1].astype(bool)
        x = x[:, :-1]
    u, v = x[:, i] * MM, x[:, j] * MM
    fig, ax = figure_axes(ax, (5.2, 4.4))
    dens = _density(u, v, bins)
    order = np.argsort(dens, kind="stable")
    sc = ax.scatter(u[order], v[order], c=dens[order], s=3.0, cmap="viridis", vmin=0.0, vmax=1.0,
                    linewidths=0, rasterized=True, zorder=2, gid="cloud")
    handles = [Line2D([], [], ls="", marker="o", ms=4, color=mpl.colormaps["viridis"](0.6),
                      label=f"samples (n = {x.shape[0]:,})")]
    if out_mask is not None and out_mask.any():
        ax.scatter(u[out_mask], v[out_mask], s=7, marker="x", color=OUTSIDE_COLOR, linewidths=0.6, zorder=3.6,
                   rasterized=True, gid="outside")
        handles.append(Line2D([], [], ls="", marker="x", ms=5, color=OUTSIDE_COLOR,
                              label=f"outside Ω ({100 * out_mask.mean():.1f} %)"))
    sections = tolerance_sections(domain, plane)
    boxes = _section_boxes(sections)
    ell_box = []
    ell = None
    if cov is not None:
        c3 = position_cov(cov)
        m = np.zeros(3) if mean is None else np.asarray(mean, dtype=float).reshape(-1)[:3]
        if m.size < 3:
            m = np.pad(m, (0, 3 - m.size))
        w, h, ang = ellipse_parameters(c3[np.ix_([i, j], [i, j])] * MM**2, confidence)
        ell = Ellipse((m[i] * MM, m[j] * MM), w, h, angle=ang, facecolor="none", edgecolor=ELLIPSE_COLOR,
                      linewidth=1.4, zorder=4, gid="ellipse")
        r = 0.5 * max(w, h)
        ell_box = [np.array([[m[i] * MM - r, m[j] * MM - r], [m[i] * MM + r, m[j] * MM + r]])]
        handles.append(Line2D([], [], color=ELLIPSE_COLOR, lw=1.4,
                              label=f"{confidence:.0%} ellipse, first-order model".replace("%", " %")))
    lims = square_limits(np.column_stack([u, v]) if u.size else np.zeros((0, 2)), boxes + ell_box) \
        if limits is None else limits
    handles = _draw_sections(ax, sections, plane, lims) + handles
    if ell is not None:
        ax.add_patch(ell)
    ax.plot([0.0], [0.0], ls="", marker="+", ms=11, mew=2.0, color=NOMINAL_COLOR, zorder=5, gid="nominal")
    handles.append(Line2D([], [], ls="", marker="+", ms=9, mew=2.0, color=NOMINAL_COLOR, label="nominal pose"))
    ax.set_xlim(*lims[0])
    ax.set_ylim(*lims[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"tool {AXIS_NAMES[i]} deviation (mm)")
    ax.set_ylabel(f"tool {AXIS_NAMES[j]} deviation (mm)")
    ax.set_title(title if title is not None else f"Tool {AXIS_NAMES[i]}{AXIS_NAMES[j]} plane")
    if legend:
        ax.legend(handles=handles, loc="upper left", fontsize=7)
    if colorbar:
        fig.colorbar(sc, ax=ax, shrink=0.85, label="relative point density")
    return fig


def _unit_sphere(n=24):
    t, p = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n))
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)


@styled
def pose_cloud_3d(samples, *, cov=None, mean=None, domain=None, confidence: float = 0.95, max_points: int = 5000,
                  title: str | None = None, ax=None) -> Figure:
    """3-D scatter of position deviations with the tolerance and the first-order ellipsoid (Figure 12).

    Parameters
    ----------
    samples : array_like, shape (n, 3) or (n, 6)
        Pose deviations in the nominal tool frame (m).
    cov : array_like, shape (3, 3) or (6, 6), optional
        First-order covariance (m^2): the ``chi2_3(confidence)`` ellipsoid is drawn as a wireframe.
    mean : array_like, optional
        Model mean (m), default 0.
    domain : Domain, optional
        Tolerance: spheres and tool-axis-aligned cylinders are drawn as surfaces and
        axis-aligned boxes as edges.
    confidence : float
    max_points : int
    title : str, optional
    ax : Axes3D, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    x = _thin(as_samples(samples), max_points) * MM
    fig, ax = figure_axes(ax, (5.2, 4.6), projection="3d")
    if x.shape[0]:
        H, edges = np.histogramdd(x[:, :3], bins=20)
        idx = [np.clip(np.searchsorted(e, x[:, d], side="right") - 1, 0, H.shape[d] - 1) for d, e in enumerate(edges)]
        dens = H[tuple(idx)]
        dens = dens / max(dens.max(), 1.0)
        order = np.argsort(dens, kind="stable")
        ax.scatter(x[order, 0], x[order, 1], x[order, 2], c=dens[order], cmap="viridis", s=2.0, linewidths=0,
                   depthshade=False, rasterized=True, gid="cloud")
    handles = [Line2D([], [], ls="", marker="o", ms=4, color=mpl.colormaps["viridis"](0.6),
                      label=f"samples (n = {x.shape[0]:,})")]
    if cov is not None:
        c3 = position_cov(cov) * MM**2
        m = np.zeros(3) if mean is None else np.asarray(mean, dtype=float).reshape(-1)[:3] * MM
        w, V = np.linalg.eigh(0.5 * (c3 + c3.T))
        k = stats.chi2.ppf(confidence, 3)
        s = _unit_sphere(18)
        e = (s * np.sqrt(np.clip(w, 0, None) * k)) @ V.T + m
        ax.plot_wireframe(e[..., 0], e[..., 1], e[..., 2], color=ELLIPSE_COLOR, linewidth=0.4, alpha=0.6,
                          rstride=2, cstride=2)
        handles.append(Line2D([], [], color=ELLIPSE_COLOR, lw=1.0,
                              label=f"{confidence:.0%} ellipsoid, first-order model".replace("%", " %")))
    drawn = False
    for p in _position_primitives(domain):
        name = type(p).__name__
        c = np.asarray(getattr(p, "center", np.zeros(3)), dtype=float) * MM
        if name == "Sphere":
            s = _unit_sphere(20) * p.radius * MM + c
            ax.plot_surface(s[..., 0], s[..., 1], s[..., 2], color=TOLERANCE_COLOR, alpha=0.12, linewidth=0)
            drawn = True
        elif name in ("Cylinder", "Coupled") and _aligned_axis(p.axis) is not None:
            a = _aligned_axis(p.axis)
            r = (p.radius if name == "Cylinder" else p.radius_max) * MM
            lo, hi = p.limits
            span = np.abs(x[:, a]).max() if x.shape[0] else r
            lo = lo * MM if np.isfinite(lo) else -1.2 * span
            hi = hi * MM if np.isfinite(hi) else 1.2 * span
            th, hh = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.array([lo, hi]) * np.sign(p.axis[a]))
            b, cc = [d for d in range(3) if d != a]
            P = [None, None, None]
            P[a], P[b], P[cc] = hh + c[a], r * np.cos(th) + c[b], r * np.sin(th) + c[cc]
            ax.plot_surface(P[0], P[1], P[2], color=TOLERANCE_COLOR, alpha=0.14, linewidth=0)
            for row in range(2):
                ax.plot(P[0][row], P[1][row], P[2][row], color=TOLERANCE_COLOR, lw=1.0)
            drawn = True
        elif name == "Box" and np.allclose(p.rotation, np.eye(3)):
            lo = np.clip(c + p.lower * MM, -1e6, 1e6)
            hi = np.clip(c + p.upper * MM, -1e6, 1e6)
            if np.all(np.isfinite(p.lower)) and np.all(np.isfinite(p.upper)):
                for d in range(3):
                    o = [e for e in range(3) if e != d]
                    for s0 in (lo[o[0]], hi[o[0]]):
                        for s1 in (lo[o[1]], hi[o[1]]):
                            P = np.zeros((2, 3))
                            P[:, d] = (lo[d], hi[d])
                            P[:, o[0]], P[:, o[1]] = s0, s1
                            ax.plot(P[:, 0], P[:, 1], P[:, 2], color=TOLERANCE_COLOR, lw=1.0)
                drawn = True
    if drawn:
        handles.insert(0, Patch(facecolor=to_rgba(TOLERANCE_COLOR, 0.2), edgecolor=TOLERANCE_COLOR, label="tolerance"))
    ax.plot([0.0], [0.0], [0.0], ls="", marker="+", ms=10, mew=2.0, color=NOMINAL_COLOR)
    handles.append(Line2D([], [], ls="", marker="+", ms=9, mew=2.0, color=NOMINAL_COLOR, label="nominal pose"))
    if x.shape[0]:
        span = np.abs(x[:, :3]).max(axis=0) * 1.15
        span = np.maximum(span, 0.05 * max(float(span.max()), 1e-6))
        for setter, sp in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), span):
            setter(-sp, sp)
        ax.set_box_aspect(tuple(np.maximum(span, 1e-9) / np.maximum(span, 1e-9).max()))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.set_xlabel("tool x (mm)")
    ax.set_ylabel("tool y (mm)")
    ax.set_zlabel("tool z (mm)")
    ax.set_title(title if title is not None else "Position deviation, 3-D")
    ax.legend(handles=handles, loc="upper left", fontsize=7)
    return fig


@styled
def pose_cloud_views(samples, *, cov=None, mean=None, domain=None, planes: Sequence[str] = ("xy", "xz", "yz"),
                     include_3d: bool = True, confidence: float = 0.95, max_points: int = 20000,
                     title: str | None = None, inside=None) -> Figure:
    """Panels of :func:`pose_cloud` in each plane, then :func:`pose_cloud_3d` (one row; 2 x 2 for four panels).

    Parameters are those of :func:`pose_cloud`; ``planes`` lists the tool-frame planes.
    One colour bar (on the last plane) and one legend serve the figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = len(planes) + int(include_3d)
    if n == 0:
        raise KinrelError("planes: expected at least one plane or include_3d=True")
    rows, cols = (2, 2) if n == 4 else (1, n)  # three planes and 3-D: a 2 x 2 grid, readable at page width
    fig = new_figure((4.3 * cols, 4.2 * rows))
    for k, pl in enumerate(planes):
        ax = fig.add_subplot(rows, cols, k + 1)
        pose_cloud(samples, plane=pl, cov=cov, mean=mean, domain=domain, confidence=confidence,
                   max_points=max_points, ax=ax, legend=(k == 0), colorbar=(k == len(planes) - 1), inside=inside)
    if include_3d:
        ax3 = fig.add_subplot(rows, cols, n, projection="3d")
        pose_cloud_3d(samples, cov=cov, mean=mean, domain=domain, confidence=confidence,
                      max_points=min(max_points or 5000, 5000), ax=ax3)
        ax3.get_legend().remove()
    first = fig.axes[0]
    leg = first.get_legend()
    if leg is not None:
        handles, labels = leg.legend_handles, [t.get_text() for t in leg.get_texts()]
        leg.remove()
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4), fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


@styled
def pose_cloud_panel(clouds: Sequence[dict], *, domain=None, planes: Sequence[str] = ("xy", "yz"),
                     confidence: float = 0.95, max_points: int = 6000, title: str | None = None) -> Figure:
    """The targets side by side on one scale (the paper's Figure 8): one column per target, one row per plane.

    Parameters
    ----------
    clouds : sequence of dict
        Per target: ``name``, ``samples`` ((n, 3) or (n, 6), m), and optionally ``inside``
        ((n,) bool, drawn as red crosses where False), ``reliability`` (written on the
        panel), ``cov`` and ``mean`` (the first-order ellipse).
    domain : Domain, optional
        The tolerance, drawn to scale in every panel.
    planes : sequence of {"xy", "xz", "yz"}
    confidence : float
    max_points : int
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        Every panel of a row has the same axes limits (one scale across the targets), with
        the text ``R = ...`` (``gid="R-label"``) when a reliability is given; one colour
        bar and one legend for the figure.
    """
    if not clouds:
        raise KinrelError("clouds: expected at least one target, got none")
    nt, npl = len(clouds), len(planes)
    fig = new_figure((3.1 * nt + 0.8, 3.0 * npl + 0.7))
    sc = None
    for r, pl in enumerate(planes):
        i, j = plane_axes(pl)
        pts = [as_samples(c["samples"])[:, [i, j]] * MM for c in clouds]
        boxes = _section_boxes(tolerance_sections(domain, pl))
        lims = square_limits(np.concatenate(pts), boxes)
        for k, c in enumerate(clouds):
            ax = fig.add_subplot(npl, nt, r * nt + k + 1)
            pose_cloud(c["samples"], plane=pl, cov=c.get("cov"), mean=c.get("mean"), domain=domain,
                       confidence=confidence, max_points=max_points, ax=ax, legend=(r == 0 and k == 0),
                       colorbar=False, inside=c.get("inside"), limits=lims, title=f"{c['name']} — tool {pl}")
            if c.get("reliability") is not None:
                ax.text(0.97, 0.03, f"R = {float(c['reliability']):.4f}", transform=ax.transAxes, ha="right",
                        va="bottom", fontsize=8, fontweight="bold", gid="R-label",
                        bbox=dict(boxstyle="round,pad=0.2", facecolor="white", alpha=0.85, linewidth=0))
            if k:
                ax.set_ylabel("")
            sc = next((coll for coll in ax.collections if coll.get_gid() == "cloud"), sc)
    first = fig.axes[0]
    leg = first.get_legend()
    if leg is not None:
        handles, labels = leg.legend_handles, [t.get_text() for t in leg.get_texts()]
        leg.remove()
        labels = [lab.split(" (n =")[0] if lab.startswith("samples") else lab for lab in labels]
        labels = ["outside Ω" if lab.startswith("outside") else lab for lab in labels]
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 5), fontsize=8)
    if sc is not None:
        fig.colorbar(sc, ax=fig.axes, shrink=0.7, label="relative point density")
    if title:
        fig.suptitle(title)
    return fig

